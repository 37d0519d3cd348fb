from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "farm"))  # farmtest helpers

from farmtest import FarmServer, postgres_server


@pytest.fixture(scope="session")
def pg_server() -> Iterator[str]:
    with postgres_server() as url:
        yield url


@pytest.fixture
def farm(tmp_path: Path) -> Iterator[FarmServer]:
    """A real `tessera serve` (SQLite, no local workers); tests start workers themselves."""
    shared = tmp_path / "shared"
    shared.mkdir()
    server = FarmServer(data_dir=tmp_path / "data", shared_roots=[shared])
    server.start()
    yield server
    server.close()
