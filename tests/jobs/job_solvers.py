"""Solvers of the jobs tests, registered on import (also by `calbench worker --solvers
job_solvers` in the scale-out test, with this folder on PYTHONPATH)."""

from __future__ import annotations

import threading
import time
from typing import Any

from calbench.errors import SolverError
from calbench.jobs import JobContext, register

# gates a "test.gated" job waits on, by name (in-process tests only)
GATES: dict[str, threading.Event] = {}


def sum_solver(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Sums inputs["values"] in steps, reporting progress; counts the bytes of an input blob."""
    values = inputs["values"]
    for i in range(len(values)):
        ctx.progress(i / len(values), f"value {i + 1} of {len(values)}")
    doc: dict[str, Any] = {"sum": sum(values), "n": len(values)}
    if "blob" in inputs:
        doc["blob_bytes"] = len(ctx.blobs.get(inputs["blob"]))
    return doc


def gated_solver(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Reports half way, then waits for its gate (or for cancellation)."""
    ctx.progress(0.5, "half way")
    gate = GATES.setdefault(inputs["gate"], threading.Event())
    deadline = time.monotonic() + 20
    while not gate.wait(0.02):
        ctx.progress(0.5, "half way")
        if time.monotonic() > deadline:
            raise SolverError("gate never opened")
    return {"opened": inputs["gate"]}


def failing_solver(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Fails the way a solver does on bad data."""
    raise SolverError("too few views: 3 of at least 10")


def crashing_solver(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Fails the way a bug does."""
    return {"x": 1 / 0}


register("test.sum", sum_solver)
register("test.gated", gated_solver)
register("test.fail", failing_solver)
register("test.crash", crashing_solver)
