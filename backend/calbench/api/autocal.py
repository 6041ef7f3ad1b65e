"""The demo's unattended calibration: every module's full guided calibration through the HTTP
API, as a technician's browser drives it (start a session; for each step run its automatic
sequence on the simulator's fixture, solve it and wait for the job; publish), two modules at a
time. Returns the seconds each step took, per module."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import httpx

from calbench.errors import SolverError

STEPS = ("intrinsics", "stereo", "camera-to-world", "kinematic", "integration", "verification")


def _wait(client: httpx.Client, job_id: str, timeout_s: float = 600.0) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        job = client.get(f"/api/v1/jobs/{job_id}").raise_for_status().json()
        if job["state"] not in ("queued", "running"):
            if job["state"] != "done":
                raise SolverError(f"job {job['kind']} {job['state']}: {job['error']}")
            return job
        time.sleep(0.2)
    raise SolverError(f"job {job_id} did not finish within {timeout_s:.0f} s")


def calibrate_module(client: httpx.Client, module_id: str) -> dict[str, float]:
    """One module's full calibration, published; seconds per step (and "publish")."""
    session = client.post(f"/api/v1/modules/{module_id}/sessions", json={"kind": "full"})
    sid = session.raise_for_status().json()["id"]
    times: dict[str, float] = {}
    for name in STEPS:
        t0 = time.monotonic()
        step = client.get(f"/api/v1/sessions/{sid}/steps/{name}").raise_for_status().json()
        if step["capture"]:
            run = client.post(f"/api/v1/sessions/{sid}/steps/{name}/run").raise_for_status()
            _wait(client, run.json()["job_id"])
        solve = client.post(f"/api/v1/sessions/{sid}/steps/{name}/solve").raise_for_status()
        if solve.json()["job_id"] is not None:
            _wait(client, solve.json()["job_id"])
        times[name] = time.monotonic() - t0
    t0 = time.monotonic()
    client.post(f"/api/v1/sessions/{sid}/publish").raise_for_status()
    times["publish"] = time.monotonic() - t0
    return times


def auto_calibrate(
    base_url: str, token: str, module_ids: Sequence[str], *,
    echo: Callable[[str], None] = print, parallel: int = 2,
) -> dict[str, dict[str, float]]:
    """Calibrate and publish every module (module docstring); prints a line per module."""
    t0 = time.monotonic()
    headers = {"Authorization": f"Bearer {token}"}

    def one(module_id: str) -> tuple[str, dict[str, float]]:
        with httpx.Client(base_url=base_url, headers=headers, timeout=120.0) as client:
            times = calibrate_module(client, module_id)
        steps = ", ".join(f"{k} {v:.1f} s" for k, v in times.items())
        echo(f"{module_id} published after {time.monotonic() - t0:.1f} s ({steps})")
        return module_id, times

    with ThreadPoolExecutor(max_workers=parallel) as pool:
        out = dict(pool.map(one, module_ids))
    echo(f"all {len(module_ids)} modules published in {time.monotonic() - t0:.1f} s")
    return out
