"""One replica at a time runs a background duty (farm/store/locks.py), and another takes
it over when the leader's database session dies."""

from __future__ import annotations

from farmtest import create_database
from sqlalchemy import text

from tessera.farm.store.db import Store
from tessera.farm.store.locks import Leadership


def test_one_replica_leads_and_another_takes_over_when_its_session_dies(pg_server: str) -> None:
    url = create_database(pg_server)
    first, second = Store(url), Store(url)  # two replicas: two engines, two pools
    try:
        a, b = Leadership(first.engine, "sweeper"), Leadership(second.engine, "sweeper")
        other_duty = Leadership(second.engine, "assembler")
        assert a.held() and a.held()  # taken, then kept
        assert not b.held()
        assert other_duty.held()  # duties are led independently
        assert a.connection_pid() is not None
        # The leader's process dies: PostgreSQL ends its session (as it does when a killed
        # process's socket closes), and the lock goes with it.
        with second.engine.connect() as conn:
            conn.execute(text("SELECT pg_terminate_backend(:pid)"), {"pid": a.connection_pid()})
        assert b.held()
        assert not a.held()  # the old leader finds out at its next round, and stays out
        b.release()
        assert a.held()  # a clean stop hands the lead on at once
    finally:
        first.dispose()
        second.dispose()


def test_on_sqlite_every_duty_is_led(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from tessera.farm.store.db import sqlite_url

    store = Store(sqlite_url(tmp_path / "farm.db"))
    assert Leadership(store.engine, "sweeper").held() and Leadership(store.engine, "sweeper").held()
    store.dispose()
