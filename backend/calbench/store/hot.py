"""The scheduler's hot path into the store: a module's current publication as (version, body)
in one indexed select on a DB-API connection kept open for the event loop's thread.

An ORM session or even a SQLAlchemy Core select costs 0.15-0.45 ms a call here (statement
building, compilation cache, pool checkout), more than the whole request of a minimal
endpoint; the raw select on a kept connection costs a few microseconds. The connection is in
autocommit mode, so each select sees the latest committed publication (SQLite in WAL mode
reads without waiting for a writer; PostgreSQL reads committed data per statement).
"""

from __future__ import annotations

import threading
from typing import Any

from sqlalchemy import Engine

_PLACEHOLDER = {"qmark": "?", "format": "%s", "pyformat": "%s", "numeric": ":1",
                "named": ":module_id"}


class PublicationReader:
    """(version, body) of a module's newest publication, None when none is published; one
    kept connection per thread that calls it (in the server: the event loop's)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        mark = _PLACEHOLDER[engine.dialect.paramstyle]
        self._sql = ("SELECT version, body FROM publication WHERE module_id = " + mark +
                     " ORDER BY version DESC LIMIT 1")
        self._named = engine.dialect.paramstyle == "named"
        self._local = threading.local()

    def _connection(self) -> Any:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = self.engine.raw_connection()
            driver = conn.driver_connection
            if hasattr(driver, "autocommit"):
                driver.autocommit = True
            self._local.conn = conn
        return conn

    def current(self, module_id: str) -> tuple[int, str] | None:
        conn = self._connection()
        cursor = conn.cursor()
        try:
            cursor.execute(self._sql, {"module_id": module_id} if self._named else (module_id,))
            row = cursor.fetchone()
        except Exception:
            self._local.conn = None  # a broken connection is dropped; the next call reopens
            conn.invalidate()
            raise
        finally:
            cursor.close()
        return None if row is None else (int(row[0]), str(row[1]))
