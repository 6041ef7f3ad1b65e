"""Test-wide set-up: the tests folder is importable, for `shared_data`."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
