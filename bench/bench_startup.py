"""Start-up of the command line: `calbench --help` and `calbench calibrate intrinsics --help`
against the same help after importing what the commands' modules imported at start-up before
they imported it lazily (the yardstick: today's command before issue 10's point 7).

Each command is run RUNS times as a fresh `python -c` process, the lazy and the eager one in
turn (so a drift of the machine's speed hits both); wall seconds per run, median, and the
ratio lazy / eager per pair, median. Also which heavy modules the lazy --help loaded (none
expected; tests/cli/test_startup.py is the pass/fail form).

Run: .venv/bin/python bench/bench_startup.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

RUNS = 7
HEAVY = ("numpy", "scipy", "cv2", "sqlalchemy", "sqlmodel", "argon2", "fastapi")
# what cli/*.py imported at module level before the lazy imports
EAGER = ("calbench.io.camera_format", "calbench.io.images", "calbench.vision.detect",
         "calbench.vision.intrinsics", "calbench.vision.stereo", "calbench.io.kinematic_format",
         "calbench.solve.kinematic", "calbench.io.urdf", "calbench.solve.design",
         "calbench.io.robot_format", "calbench.solve.handeye_run", "calbench.hardware.sim",
         "calbench.store.users", "calbench.store.auth", "sqlmodel")  # fmt: skip
CODE = """
import contextlib, io, json, sys
{pre}
import calbench.cli
with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
    calbench.cli.main(sys.argv[1:])
print(json.dumps(sorted(m for m in {heavy} if m in sys.modules)))
"""


def run(argv: list[str], eager: bool) -> tuple[float, list[str]]:
    pre = "".join(f"import {m}\n" for m in EAGER) if eager else ""
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CODE.format(pre=pre, heavy=HEAVY), *argv],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    return time.perf_counter() - t, json.loads(out.strip().splitlines()[-1])


def main() -> None:
    for argv in (["--help"], ["calibrate", "intrinsics", "--help"]):
        lazy, eager, loaded = [], [], []
        for _ in range(RUNS):
            t, loaded = run(argv, eager=False)
            lazy.append(t)
            eager.append(run(argv, eager=True)[0])
        ratio = np.median(np.array(lazy) / np.array(eager))
        print(f"calbench {' '.join(argv):<30} lazy {np.median(lazy):.3f} s   eager (before) "
              f"{np.median(eager):.3f} s   ratio {ratio:.3f}   heavy modules loaded: "
              f"{', '.join(loaded) or 'none'}")


if __name__ == "__main__":
    main()
