"""Where the real calibration data sets are: `../shared/data` beside the checkout.

`CALBENCH_SHARED_DATA` overrides it. Each folder holds third-party images or measurements with
reference results (see its README); the tests compare calbench against them.
"""

import os
from pathlib import Path

SHARED_DATA = Path(
    os.environ.get("CALBENCH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
