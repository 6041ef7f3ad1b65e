"""The hand-eye procedures of a module whose cameras ride on a neck (seed 001), as data: a full
calibration (every identifiable DH parameter of arm and neck) and a daily one (the joint
offsets, after a power cycle shifted the relative encoders). Each gathers samples of the
sphere in the hand ("gather": by prerecorded configurations or by observation,
workflow/handeye_gather.py) and solves them ("solve": workflow/handeye_solve.py).
"""

from __future__ import annotations

from calbench.workflow.procedures import Procedure, StepSpec

GATHER = "gather"
SOLVE = "solve"

HANDEYE_FULL = Procedure(
    kind="handeye-full",
    title="Hand-eye calibration (full)",
    steps=(
        StepSpec(
            name=GATHER,
            title="Watch the ball in the hand",
            instructions=(
                "Put the calibration fixture (the sphere) in the hand. Either load a set of "
                "prerecorded configurations and let the arm drive to each in turn while the head "
                "tracks the hand, or move the arm yourself through the workspace (teleoperation, "
                "teach pendant) and log a sample at each still pose; poses far apart, the ball "
                "in view. The measured ball is drawn red, its prediction blue and green; a "
                "sample whose ball is not found or fits poorly is refused with the reason."
            ),
            capture="sphere", min_captures=40, views=150,
        ),
        StepSpec(
            name=SOLVE,
            title="Arm and neck parameters",
            instructions=(
                "Every identifiable DH parameter of the arm and the neck is estimated on half of "
                "the configurations; the other half shows the error on configurations the fit "
                "did not see (seed 001, Experiment 3). Publish when the held-out error is near "
                "the measurement noise."
            ),
            needs=(GATHER,), solver="handeye-full",
        ),
    ),
)

HANDEYE_DAILY = Procedure(
    kind="handeye-daily",
    title="Hand-eye daily calibration (joint offsets)",
    steps=(
        StepSpec(
            name=GATHER,
            title="Watch the ball in the hand",
            instructions=(
                "After the power-up the relative encoders have new offsets. With the sphere in "
                "the hand, drive the prerecorded configurations of the last full hand-eye "
                "calibration, or move the arm through the workspace and log samples; about 40 "
                "poses are enough for the offsets."
            ),
            capture="sphere", min_captures=12, views=40,
        ),
        StepSpec(
            name=SOLVE,
            title="Joint offsets of arm and neck",
            instructions=(
                "The joint offsets alone are estimated against the last full hand-eye "
                "calibration on half of the samples and judged on the other half."
            ),
            needs=(GATHER,), solver="handeye-daily",
        ),
    ),
)
