"""Test-wide set-up: the tests folder is importable (for `shared_data` and `dh_reference`), and
the `shared_data` fixture, which a test that reads the real data sets asks for: where they are
missing, that test alone is skipped, saying where they were looked for (every synthetic test of
the same module still runs)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from shared_data import SHARED_DATA  # noqa: E402


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real data sets' folder; skips the requesting test when it is not there."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data sets not found at {SHARED_DATA} (set CALBENCH_SHARED_DATA)")
    return SHARED_DATA
