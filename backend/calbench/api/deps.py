"""Annotated dependencies of the routes (STYLE.md): the app state and a database session."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Path, Request
from sqlmodel import Session

from calbench.api.security import Principal, current
from calbench.api.state import AppState


def get_state(request: Request) -> AppState:
    return request.app.state.calbench


def get_db(request: Request) -> Iterator[Session]:
    with Session(request.app.state.calbench.engine) as db:
        yield db


StateDep = Annotated[AppState, Depends(get_state)]
DbDep = Annotated[Session, Depends(get_db)]
UserDep = Annotated[Principal, Depends(current)]

# ids in paths: positive and within the 64-bit integers the databases hold
SessionId = Annotated[int, Path(ge=1, le=2**62, description="a session's id")]
RowId = Annotated[int, Path(ge=1, le=2**62)]
