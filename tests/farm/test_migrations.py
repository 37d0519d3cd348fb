"""The Alembic migrations build exactly the schema the models describe."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from farm.db import Base, Store


def test_migrations_match_the_models_and_are_idempotent(store: Store) -> None:
    store.upgrade()  # a second upgrade is a no-op
    with store.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        assert diff == [], f"models and migrations differ: {diff}"
        assert MigrationContext.configure(conn).get_current_revision() is not None
    assert set(inspect(store.engine).get_table_names()) >= set(Base.metadata.tables)
