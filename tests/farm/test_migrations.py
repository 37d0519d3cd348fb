"""The Alembic migrations build exactly the schema the models describe."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from tessera.farm.store.db import Base, Store


def test_migrations_match_the_models_and_are_idempotent(store: Store) -> None:
    store.upgrade()  # a second upgrade is a no-op
    with store.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        assert diff == [], f"models and migrations differ: {diff}"
        assert MigrationContext.configure(conn).get_current_revision() is not None
    assert set(inspect(store.engine).get_table_names()) >= set(Base.metadata.tables)


def test_upgrading_a_0001_database_keeps_its_rows(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from sqlalchemy import text

    from tessera.farm.store.db import sqlite_url
    from tessera.farm.store.migrations.run import upgrade

    store = Store(sqlite_url(tmp_path / "old.db"))
    upgrade(store.engine, "0001")
    with store.engine.begin() as conn:
        conn.execute(text("INSERT INTO jobs (id, name, state, priority, pool, tags, spec, stage_path, submitted_by, "
                          "message, task_count, created_at, updated_at) VALUES ('j', 'old', 'completed', 50, "
                          "'default', '[]', '{}', '/s.usda', 'me', '', 0, 0, 0)"))
        conn.execute(text("INSERT INTO outputs (job_id, frame, kind, name, size, sha256, created_at) "
                          "VALUES ('j', 1, 'frame', 'outputs/a.0001.exr', 1, 'x', 0)"))
    store.upgrade()
    with store.engine.connect() as conn:
        assert conn.execute(text("SELECT location FROM outputs")).scalar_one() == "job"
    store.dispose()


def test_replicas_migrating_one_postgresql_at_once_all_succeed(pg_server: str) -> None:
    """Several `tessera serve` replicas start together on one new database: each runs the
    migrations, one at a time (an advisory lock); before, the second crashed on a table
    the first had just made."""
    import subprocess
    import sys

    from farmtest import create_database

    url = create_database(pg_server)
    runs = [subprocess.Popen([sys.executable, "-m", "tessera.farm.store.migrations.run", url],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(4)]
    outputs = [(run.wait(120), run.stdout.read() if run.stdout else "") for run in runs]
    assert all(code == 0 for code, _ in outputs), outputs
    store = Store(url)
    with store.engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    store.dispose()
