"""Logging in and out, who am I, and the admin's tokens. A person logs in with a name and a
password (argon2) and gets an HttpOnly session cookie; attempts are rate-limited per client
address and name. Tokens are shown once at creation and stored only as their sha256."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel, Field

from calbench import __version__
from calbench.api.deps import DbDep, RowId, StateDep, UserDep
from calbench.api.security import COOKIE, SESSION_HOURS, role, sign_session
from calbench.errors import NotFoundError
from calbench.store import users as user_repo

router = APIRouter(prefix="/api/v1", tags=["auth"])



class Login(BaseModel):
    name: str = Field(..., min_length=1, max_length=64)
    password: str = Field(..., min_length=1, max_length=256)


@router.get("/health", **role("none"))
def health(state: StateDep) -> dict[str, Any]:
    """The server is up: its version, its modules and where its 3D view serves."""
    viewer = state.viewer
    return {"status": "ok", "version": __version__, "modules": sorted(state.rigs),
            "viser_port": None if viewer is None else viewer.get_port()}


@router.post("/auth/login", **role("none"), responses={401: {}, 429: {}})
def login(body: Login, request: Request, response: Response, db: DbDep,
          state: StateDep) -> dict[str, Any]:
    """Log in: sets the session cookie."""
    client = request.client.host if request.client else "unknown"
    if not state.limiter.allow(client, body.name):
        response.status_code = 429
        return {"detail": "too many log-in attempts; wait a minute"}
    user = user_repo.authenticate(db, name=body.name, password=body.password)
    if user is None:
        response.status_code = 401
        return {"detail": "wrong name or password"}
    response.set_cookie(COOKIE, sign_session(state.secret, user.name, user.role),
                        max_age=int(SESSION_HOURS * 3600), httponly=True, samesite="lax")
    return {"name": user.name, "role": user.role}


@router.post("/auth/logout", **role("read"))
def logout(response: Response) -> dict[str, Any]:
    """Log out: the session cookie is cleared."""
    response.delete_cookie(COOKIE)
    return {"logged_out": True}


@router.get("/auth/me", **role("read"))
def me(user: UserDep) -> dict[str, Any]:
    """Who the caller is and their role."""
    return {"name": user.name, "role": user.role}


class TokenCreate(BaseModel):
    role: Literal["scheduler", "technician"]
    label: str = Field("", max_length=64)


@router.get("/tokens", **role("admin"))
def list_tokens(db: DbDep) -> list[dict[str, Any]]:
    """Every token (never the token itself): id, role, label, created, revoked."""
    return [{"id": t.id, "role": t.role, "label": t.label,
             "created_at": t.created_at.isoformat(),
             "revoked_at": None if t.revoked_at is None else t.revoked_at.isoformat()}
            for t in user_repo.list_tokens(db)]


@router.post("/tokens", status_code=201, **role("admin"))
def create_token(body: TokenCreate, db: DbDep) -> dict[str, Any]:
    """A new token, shown this once."""
    token, row = user_repo.create_token(db, role=body.role, label=body.label)
    return {"id": row.id, "role": row.role, "token": token}


@router.delete("/tokens/{token_id}", **role("admin"))
def revoke_token(token_id: RowId, db: DbDep, state: StateDep) -> dict[str, Any]:
    """Revoke a token; it stops working at once."""
    row = user_repo.revoke_token(db, token_id=token_id)
    if row is None:
        raise NotFoundError(f"token {token_id} does not exist")
    state.tokens.clear()
    return {"id": row.id, "revoked": True}
