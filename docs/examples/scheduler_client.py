"""A harvest scheduler's client of calbench's read-only API (docs/scheduler-api.md).

    CALBENCH_URL=http://127.0.0.1:8000 CALBENCH_TOKEN=... python docs/examples/scheduler_client.py

It lists the modules, fetches each published calibration (sending the ETag it already has, so
an unchanged calibration costs a 304 and no body), and turns one point in the world frame into
the arm's base frame. The functions take an `httpx.Client`, so a test can run them against the
demo server or a fake one (`httpx.MockTransport`).
"""

from __future__ import annotations

import os
import sys
from typing import Any

import httpx


def make_client(base_url: str, token: str, **kwargs: Any) -> httpx.Client:
    """A client for calbench at `base_url` that sends the token with every call."""
    return httpx.Client(
        base_url=base_url.rstrip("/") + "/api/v1",
        headers={"Authorization": f"Bearer {token}"},
        timeout=10.0,
        **kwargs,
    )


def list_modules(client: httpx.Client) -> list[dict[str, Any]]:
    """[{"id", "name", "calibration_version"}]: the modules and their published versions."""
    answer = client.get("/modules")
    answer.raise_for_status()
    return answer.json()


def fetch_calibration(
    client: httpx.Client, module_id: str, cache: dict[str, tuple[str, dict[str, Any]]]
) -> dict[str, Any] | None:
    """The module's published calibration, or None when none is published (404).

    `cache` maps a module id to (ETag, document). The ETag is sent as If-None-Match; a 304
    answer means the cached document is still the current one.
    """
    headers = {}
    if module_id in cache:
        headers["If-None-Match"] = cache[module_id][0]
    answer = client.get(f"/modules/{module_id}/calibration", headers=headers)
    if answer.status_code == 304:
        return cache[module_id][1]
    if answer.status_code == 404:
        return None
    answer.raise_for_status()
    document = answer.json()
    cache[module_id] = (answer.headers["ETag"], document)
    return document


def to_base(
    client: httpx.Client, module_id: str, points_world: list[list[float]]
) -> list[dict[str, Any]]:
    """For each point (m, world frame): point_base, point_base_std, joints, reachable, reason."""
    answer = client.post(f"/modules/{module_id}/transform", json={"points_world": points_world})
    answer.raise_for_status()
    return answer.json()


def main() -> int:
    url = os.environ.get("CALBENCH_URL", "http://127.0.0.1:8000")
    token = os.environ.get("CALBENCH_TOKEN")
    if not token:
        print("set CALBENCH_TOKEN (calbench token create --role scheduler)", file=sys.stderr)
        return 2
    cache: dict[str, tuple[str, dict[str, Any]]] = {}
    with make_client(url, token) as client:
        for module in list_modules(client):
            calibration = fetch_calibration(client, module["id"], cache)
            if calibration is None:
                print(f"{module['id']}: no published calibration")
                continue
            print(f"{module['id']}: calibration version {calibration['version']}")
            for answer in to_base(client, module["id"], [[0.0, 0.0, 0.0]]):
                if answer["reachable"]:
                    print(f"  world origin in the base frame: {answer['point_base']} m")
                else:
                    print(f"  world origin not reachable: {answer['reason']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
