"""Run the farm's Alembic migrations programmatically (no alembic.ini needed).

`tessera serve` upgrades the database at start; a wrangler can also run
`python -m tessera.farm.store.migrations.run URL` (safe beside running replicas).
"""

from __future__ import annotations

import sys
from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import create_engine
from sqlalchemy.engine import Engine

HERE = Path(__file__).resolve().parent


def alembic_config(engine: Engine | None = None) -> Config:
    config = Config()
    config.set_main_option("script_location", str(HERE))
    if engine is not None:
        config.attributes["connection_engine"] = engine
        config.set_main_option("sqlalchemy.url", engine.url.render_as_string(hide_password=False))
    return config


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Upgrade the schema; replicas starting at once on one PostgreSQL take turns (an
    advisory lock for the transaction: PostgreSQL's DDL is transactional, so the second
    finds the schema at head and does nothing)."""
    from tessera.farm.store.locks import exclusive

    with engine.begin() as connection:
        exclusive(connection, "migrations")
        config = alembic_config(engine)
        config.attributes["connection"] = connection
        command.upgrade(config, revision)


if __name__ == "__main__":
    upgrade(create_engine(sys.argv[1]))
