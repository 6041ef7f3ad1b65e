"""Fixtures of the store tests: a migrated engine on SQLite (a temporary data directory) and,
where it answers, on PostgreSQL (a schema of its own)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from argon2 import PasswordHasher
from sqlalchemy import Engine
from sqlmodel import Session

from calbench.store import auth, init_db, make_engine
from db_services import postgres_schema_url, truncate_all


@pytest.fixture(scope="session")
def postgres_engine() -> Iterator[Engine]:
    """One migrated PostgreSQL schema for the session's tests (emptied after each)."""
    with postgres_schema_url() as url:
        eng = make_engine(url)
        init_db(eng)
        yield eng
        eng.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def engine(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Engine]:
    if request.param == "postgresql":
        eng = request.getfixturevalue("postgres_engine")
        yield eng
        truncate_all(eng)
        return
    eng = make_engine(f"sqlite:///{tmp_path / 'calbench.db'}")
    init_db(eng)
    yield eng
    eng.dispose()


@pytest.fixture
def db(engine: Engine) -> Iterator[Session]:
    with Session(engine, expire_on_commit=False) as session:
        yield session


@pytest.fixture(autouse=True)
def cheap_argon2(monkeypatch: pytest.MonkeyPatch) -> None:
    """argon2 with its smallest cost: the tests check the logic, not the cost (the round-trip
    test uses the real parameters through a hasher of its own)."""
    cheap = PasswordHasher(time_cost=1, memory_cost=8, parallelism=1)
    monkeypatch.setattr(auth, "_hasher", cheap)
    monkeypatch.setattr(auth, "DUMMY_HASH", cheap.hash("dummy"))
