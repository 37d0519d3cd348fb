from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/frame_cases.py

from farmtest import create_database, postgres_server

from tessera.farm.store.db import Store, sqlite_url


@pytest.fixture(scope="session")
def pg_server() -> Iterator[str]:
    with postgres_server() as url:
        yield url


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request: pytest.FixtureRequest, tmp_path) -> Iterator[Store]:  # type: ignore[no-untyped-def]
    """The farm store on a fresh SQLite file and on a fresh PostgreSQL database."""
    if request.param == "sqlite":
        url = sqlite_url(tmp_path / "farm.db")
    else:
        url = create_database(request.getfixturevalue("pg_server"))
    s = Store(url)
    s.upgrade()
    yield s
    s.dispose()
