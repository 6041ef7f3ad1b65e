"""Test-wide set-up: the tests folder is importable (for `shared_data`), and where the real data
sets are missing, the test modules that read them are skipped, saying where they were looked for."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from shared_data import SHARED_DATA  # noqa: E402


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if SHARED_DATA.is_dir():
        return
    skip = pytest.mark.skip(
        reason=f"real data sets not found at {SHARED_DATA} (set CALBENCH_SHARED_DATA)"
    )
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and getattr(module, "SHARED_DATA", None) is SHARED_DATA:
            item.add_marker(skip)
