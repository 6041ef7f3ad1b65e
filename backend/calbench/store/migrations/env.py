"""Alembic environment: migrations run on the connection `calbench.store.db.init_db` passes in.

SQLite gets batch mode (it cannot alter most columns in place, so Alembic copies the table);
PostgreSQL alters in place. The target metadata is the models', for autogenerate and for the
test that the migrated schema equals the models.
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import Connection
from sqlmodel import SQLModel

import calbench.store.models  # noqa: F401  (registers the tables on SQLModel.metadata)

config = context.config


def _run(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=SQLModel.metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
    )
    with context.begin_transaction():
        context.run_migrations()


connection = config.attributes.get("connection")
if connection is not None:
    _run(connection)
else:
    engine = config.attributes["engine"]
    with engine.begin() as conn:
        _run(conn)
