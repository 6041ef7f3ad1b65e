"""Who is asking: a bearer token (scheduler and technician programs) or a logged-in person
(an HMAC-signed session cookie), and the role each route declares.

Roles form levels: viewer and scheduler read, technician also drives sessions and moves
robots, admin also manages users and tokens. `role("technician")` gives a route's decorator
keywords: the dependency that answers 401 (no or a bad credential) or 403 (too low a role)
before anything else runs, and an `x-role` mark in the OpenAPI that the tests read to check
every route. Tokens are checked by their sha256 (store/users.py); a verified token is cached
for a second so the scheduler's hot path is one dictionary look-up, and a revoked token stops
working within that second.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import Depends, HTTPException, Request

LEVELS = {"none": 0, "viewer": 1, "scheduler": 1, "read": 1, "technician": 2, "admin": 3}
COOKIE = "calbench_session"
SESSION_HOURS = 12.0
TOKEN_CACHE_S = 1.0


@dataclass(frozen=True)
class Principal:
    """The caller: a user or a token's label, and its role."""

    name: str
    role: str

    @property
    def level(self) -> int:
        return LEVELS.get(self.role, 0)


def load_secret(data_dir: Path) -> bytes:
    """The data directory's signing key for session cookies, made on first use (0600)."""
    path = data_dir / "session.key"
    if not path.exists():
        data_dir.mkdir(parents=True, exist_ok=True)
        path.write_bytes(secrets.token_bytes(32))
        path.chmod(0o600)
    return path.read_bytes()


def sign_session(secret: bytes, name: str, role: str, now: float | None = None) -> str:
    """A cookie value `name|role|expiry|mac` (base64), valid SESSION_HOURS."""
    expiry = int((now or time.time()) + SESSION_HOURS * 3600)
    body = f"{name}|{role}|{expiry}"
    mac = hmac.new(secret, body.encode(), hashlib.sha256).hexdigest()
    return base64.urlsafe_b64encode(f"{body}|{mac}".encode()).decode()


def read_session(secret: bytes, value: str) -> Principal | None:
    """The principal of a session cookie, None when it is forged, garbled or expired."""
    try:
        name, role, expiry, mac = base64.urlsafe_b64decode(value.encode()).decode().split("|")
    except (ValueError, UnicodeDecodeError):
        return None
    body = f"{name}|{role}|{expiry}"
    good = hmac.new(secret, body.encode(), hashlib.sha256).hexdigest()
    if not hmac.compare_digest(good, mac) or int(expiry) < time.time():
        return None
    return Principal(name, role)


class TokenCache:
    """Verified tokens by sha256 for TOKEN_CACHE_S seconds (see the module docstring)."""

    def __init__(self) -> None:
        self._entries: dict[str, tuple[float, Principal | None]] = {}
        self._lock = threading.Lock()

    def get(self, key: str) -> tuple[bool, Principal | None]:
        entry = self._entries.get(key)
        if entry is None or entry[0] < time.monotonic():
            return False, None
        return True, entry[1]

    def put(self, key: str, principal: Principal | None) -> None:
        with self._lock:
            if len(self._entries) > 10_000:
                self._entries.clear()
            self._entries[key] = (time.monotonic() + TOKEN_CACHE_S, principal)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


class LoginLimiter:
    """At most `per_minute` log-in attempts per client address and name in a sliding minute."""

    def __init__(self, per_minute: int) -> None:
        self.per_minute = per_minute
        self._tries: dict[tuple[str, str], deque[float]] = {}
        self._lock = threading.Lock()

    def allow(self, client: str, name: str) -> bool:
        now = time.monotonic()
        with self._lock:
            tries = self._tries.setdefault((client, name), deque())
            while tries and tries[0] < now - 60.0:
                tries.popleft()
            if len(tries) >= self.per_minute:
                return False
            tries.append(now)
            return True


def principal_of(request: Request) -> Principal | None:
    """The caller of a request, or None (no credential, or a bad one)."""
    state: Any = request.app.state.calbench
    auth = request.headers.get("authorization")
    if auth:
        scheme, _, token = auth.partition(" ")
        if scheme.lower() != "bearer" or not token:
            return None
        return state.token_principal(token.strip())
    cookie = request.cookies.get(COOKIE)
    if cookie:
        return read_session(state.secret, cookie)
    return None


def role(level: str) -> dict[str, Any]:
    """Decorator keywords for a route that needs `level` (module docstring)."""
    needed = LEVELS[level]

    async def check(request: Request) -> Principal | None:
        # async: a sync dependency would cost a thread-pool hop on every request
        if needed == 0:
            return None
        who = principal_of(request)
        if who is None:
            raise HTTPException(401, "log in or send Authorization: Bearer TOKEN",
                                headers={"WWW-Authenticate": "Bearer"})
        if who.level < needed:
            raise HTTPException(403, f"this needs the {level} role; you are {who.role}")
        request.state.principal = who
        return who

    return {"dependencies": [Depends(check)], "openapi_extra": {"x-role": level}}


def current(request: Request) -> Principal:
    """The principal a role check stored on the request."""
    who = getattr(request.state, "principal", None)
    return who if who is not None else Principal("anonymous", "none")
