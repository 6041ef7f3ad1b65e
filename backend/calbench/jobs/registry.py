"""The solvers jobs run, registered by kind.

A solver is `solve(inputs: dict, ctx: JobContext) -> dict`: plain JSON in (blobs named by
sha256), a JSON document out. The api registers the workflow's step solvers at start-up (jobs
may not import workflow); a `calbench worker` process does the same before it consumes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from calbench.errors import ConflictError, InvalidInputError

if TYPE_CHECKING:
    from calbench.jobs.context import JobContext

Solver = Callable[[dict[str, Any], "JobContext"], dict[str, Any]]

_SOLVERS: dict[str, Solver] = {}


def register(kind: str, fn: Solver) -> Solver:
    """Register `fn` as the solver of `kind` and return it (usable as a decorator's body).

    Registering the same function again is harmless; another function for a taken kind is a
    ConflictError, so two solvers never silently share a name.
    """
    if not kind or not isinstance(kind, str):
        raise InvalidInputError("a solver kind is a non-empty string")
    existing = _SOLVERS.get(kind)
    if existing is not None and existing is not fn:
        raise ConflictError(f"a different solver is already registered for kind {kind!r}")
    _SOLVERS[kind] = fn
    return fn


def solver(kind: str) -> Callable[[Solver], Solver]:
    """Decorator form of `register`: `@solver("intrinsics")`."""
    return lambda fn: register(kind, fn)


def get_solver(kind: str) -> Solver | None:
    """The solver registered for `kind`, None if there is none."""
    return _SOLVERS.get(kind)


def kinds() -> list[str]:
    """The registered kinds, sorted."""
    return sorted(_SOLVERS)
