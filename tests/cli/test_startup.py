"""`calbench --help` and `calbench COMMAND --help` start at once: no numerical library (numpy,
scipy, OpenCV), no store (SQLAlchemy, argon2) and no server (FastAPI) is imported for them; the
commands import those when they run. And the constants the help texts show written out (to
spare those imports) agree with the ones the code uses."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "cv2", "sqlalchemy", "sqlmodel", "argon2", "fastapi", "uvicorn",
         "plotly", "viser")  # fmt: skip

PATHS = [
    [], ["calibrate"], ["calibrate", "intrinsics"], ["calibrate", "stereo"],
    ["calibrate", "kinematic"], ["calibrate", "hand-eye"], ["evaluate", "kinematic"],
    ["sim", "dataset"], ["plan", "kinematic"], ["serve"], ["demo"], ["worker"],
    ["user", "create"], ["token", "create"], ["token", "list"], ["token", "revoke"],
]  # fmt: skip

CHECK = """
import contextlib, io, json, sys
import calbench.cli
with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
    calbench.cli.main(sys.argv[1:])
print(json.dumps(sorted(m for m in {heavy} if m in sys.modules)))
"""


def loaded_after(argv: list[str]) -> list[str]:
    """The heavy modules a fresh interpreter holds after `calbench ARGV`."""
    code = CHECK.format(heavy=HEAVY)
    got = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert got.returncode == 0, got.stderr
    return json.loads(got.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("path", PATHS, ids=lambda p: " ".join(p) or "calbench")
def test_help_loads_no_numerical_library(path: list[str]) -> None:
    assert loaded_after([*path, "--help"]) == []


def test_the_check_sees_an_import() -> None:
    """The check itself: a command that runs does import numpy."""
    assert "numpy" in loaded_after(["calibrate", "kinematic", "missing.json", "--out", "x.json"])


def test_written_out_constants_agree() -> None:
    from calbench.cli import token, user
    from calbench.store import auth

    assert token.TOKEN_ROLES == auth.TOKEN_ROLES
    assert user.USER_ROLES == auth.USER_ROLES
