"""mypy passes on the math core (STYLE.md house rule 3) with the settings of mypy.ini."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_math_core_type_checks() -> None:
    exe = shutil.which("mypy", path=str(Path(sys.executable).parent))
    assert exe is not None, "mypy is not installed in this environment"
    result = subprocess.run(
        [exe, "--config-file", "mypy.ini"], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr
