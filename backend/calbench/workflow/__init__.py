"""The guided procedures as data: the steps of a full module calibration (seed 000 §4), a daily
check (seed 001), what each step needs, how its captures are checked, what it produces, and the
step solvers that jobs run."""
