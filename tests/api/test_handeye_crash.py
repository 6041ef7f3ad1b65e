"""`kill -9` of the server during a hand-eye configuration run loses no logged sample, and the
run, started again on a new server, resumes at the next configuration (each sample is
committed as it is measured; the plan is kept in the step). A real `calbench serve` process
on a temporary data directory with the simulated Robonaut (CALBENCH_SIM_ROBONAUT)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from local_server import free_port

N = 40


def _serve(data: Path, port: int) -> subprocess.Popen:
    env = {**os.environ, "CALBENCH_SIM_ROBONAUT": "1", "CALBENCH_SIM_CAMERA_SCALE": "0.5",
           "CALBENCH_SIM_SEED": "7", "CALBENCH_VISER_PORT": "-1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "calbench.cli", "serve", "--data-dir", str(data),
                             "--port", str(port), "--sim", "0"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end = time.monotonic() + 60
    while time.monotonic() < end:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise AssertionError("the server did not start within 60 s")


def _samples(client: httpx.Client, sid: int) -> list[dict]:
    return client.get(f"/api/v1/sessions/{sid}/handeye/samples").raise_for_status().json()


@pytest.mark.timeout(180)
def test_kill_9_during_a_configuration_run_loses_nothing_and_resumes(tmp_path: Path) -> None:
    made = subprocess.run([sys.executable, "-m", "calbench.cli", "token", "create", "--role",
                           "technician", "--data-dir", str(tmp_path)], capture_output=True,
                          text=True, check=True)
    token = made.stdout.strip().splitlines()[-1]
    port = free_port()
    server = _serve(tmp_path, port)
    base = f"http://127.0.0.1:{port}"
    headers = {"Authorization": f"Bearer {token}"}
    try:
        with httpx.Client(base_url=base, headers=headers, timeout=30) as client:
            sid = client.post("/api/v1/modules/r1/sessions",
                              json={"kind": "handeye-full"}).raise_for_status().json()["id"]
            client.post(f"/api/v1/sessions/{sid}/handeye/configurations/run",
                        json={"source": "fixture", "n": N}).raise_for_status()
            end = time.monotonic() + 60
            while len(_samples(client, sid)) < 6 and time.monotonic() < end:
                time.sleep(0.05)
            os.kill(server.pid, signal.SIGKILL)
            server.wait(10)
    finally:
        if server.poll() is None:
            server.kill()
    server = _serve(tmp_path, port)
    try:
        with httpx.Client(base_url=base, headers=headers, timeout=30) as client:
            before = _samples(client, sid)
            assert 6 <= len(before) < N
            refused = client.get(f"/api/v1/sessions/{sid}/handeye/refused").json()
            resumed = client.post(f"/api/v1/sessions/{sid}/handeye/configurations/run",
                                  json={}).raise_for_status().json()
            assert resumed["planned"] == N
            assert resumed["remaining"] == N - len(before) - len(refused)
            job = resumed["job_id"]
            end = time.monotonic() + 90
            while client.get(f"/api/v1/jobs/{job}").json()["state"] in ("queued", "running"):
                assert time.monotonic() < end
                time.sleep(0.1)
            assert client.get(f"/api/v1/jobs/{job}").json()["state"] == "done"
            after = _samples(client, sid)
            refused = client.get(f"/api/v1/sessions/{sid}/handeye/refused").json()
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(20)
    # nothing logged before the kill is lost or changed
    assert after[: len(before)] == before
    ids = [c["meta"]["config_id"] for c in after] + [r["config_id"] for r in refused]
    assert sorted(ids) == [f"c{k + 1:03d}" for k in range(N)]  # each once: resumed, not redone
    assert [c["meta"]["config_id"] for c in after] == sorted(c["meta"]["config_id"]
                                                             for c in after)
