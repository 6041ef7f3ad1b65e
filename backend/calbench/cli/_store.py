"""What the store's commands (`user`, `token`, `worker`) share: the settings with the
`--data-dir` override, and the store opened and brought to the current schema."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the store (SQLAlchemy) and the settings (pydantic) load when first used
    from sqlalchemy import Engine

    from calbench.settings import Settings

DATA_DIR_HELP = "data directory (default: $CALBENCH_DATA_DIR or ./storage)"


def settings_for(data_dir: Path | None) -> Settings:
    """Settings from the CALBENCH_* environment, with `data_dir` in place when given."""
    from calbench.settings import Settings

    settings = Settings()
    if data_dir is not None:
        settings = settings.model_copy(update={"data_dir": data_dir})
    return settings


def open_store(settings: Settings) -> Engine:
    """The settings' database, migrated to the current schema (a fresh one is created)."""
    from calbench.store import init_db, make_engine

    engine = make_engine(settings.db_url)
    init_db(engine)
    return engine
