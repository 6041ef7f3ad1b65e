"""The lab test of a calibrated harvester module, as data (seed 000 §6, seed 002 §3.3-3.5):
fruit placed before the module are located by the rig, transformed with the published
calibration and picked; the report says how well the gripper met them (workflow/labtest_run.py).
"""

from __future__ import annotations

from calbench.workflow.procedures import Procedure, StepSpec

PICK = "pick"
REPORT = "report"

LABTEST = Procedure(
    kind="labtest",
    title="Lab test (pick located fruit)",
    steps=(
        StepSpec(
            name=PICK,
            title="Locate and pick the fruit",
            instructions=(
                "Hang single fake kiwifruit under the canopy frame above the module, apart from "
                "each other, where the cameras see them. The rig locates each by its colour, "
                "the published calibration takes it to the arm's base frame, and the arm drives "
                "the gripper to each fruit it can reach; a fruit it cannot reach is reported "
                "with the joint that limits it and is never driven to. Repeat the run to see the "
                "repeatability. Measure each gripper's offset from its fruit (the simulator "
                "knows it)."
            ),
            capture="fruit", min_captures=1, views=6,
        ),
        StepSpec(
            name=REPORT,
            title="Lab test report",
            instructions=(
                "Success rate, the error at each fruit, the repeatability over the runs and the "
                "time per fruit (localisation, planning, motion), as seed 002 reports them; "
                "the module passes when every error is within the site's threshold."
            ),
            needs=(PICK,), solver="labtest",
        ),
    ),
)
