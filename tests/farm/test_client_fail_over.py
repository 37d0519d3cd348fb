"""The farm client's move from one replica to the next (`--server A,B`): every caller that
finds an outage (a lease, a heartbeat, a report) moves the client on, and the switch is
logged once, so a wrangler reading a worker's log sees where it went."""

from __future__ import annotations

import logging
import threading

import pytest

from tessera.farm.client import FarmClient


def test_a_fail_over_moves_to_the_next_replica_and_says_so_once(caplog: pytest.LogCaptureFixture) -> None:
    client = FarmClient("http://127.0.0.1:1,http://127.0.0.1:2", "token")
    try:
        with caplog.at_level(logging.WARNING, logger="tessera.farm.client"):
            barrier = threading.Barrier(4)

            def fail() -> None:
                barrier.wait()
                client.fail_over("http://127.0.0.1:1", "connection refused")

            threads = [threading.Thread(target=fail) for _ in range(4)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
        assert client.server == "http://127.0.0.1:2"
        assert str(client.http.base_url).rstrip("/") == "http://127.0.0.1:2"
        switches = [r.getMessage() for r in caplog.records if "trying" in r.getMessage()]
        assert switches == ["server http://127.0.0.1:1 unavailable (connection refused); trying http://127.0.0.1:2"]
        assert client.fail_over("http://127.0.0.1:2", "timed out") == "http://127.0.0.1:1"  # and round again
    finally:
        client.close()


def test_a_single_server_has_nowhere_to_go() -> None:
    client = FarmClient("http://127.0.0.1:1", "token")
    try:
        assert client.fail_over("http://127.0.0.1:1", "connection refused") is None
        assert client.server == "http://127.0.0.1:1"
    finally:
        client.close()
