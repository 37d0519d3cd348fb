"""No deadlocks on PostgreSQL (issue 16): every transition takes its row locks in one
order (worker, tasks, job, frames: farm/state_machine/persistence.py), so concurrent
reports, heartbeats, leases and frame assembly never wait on each other in a cycle.

Before, one service with two workers on two tiled jobs logged DeadlockDetected dozens of
times (a report holds its task and wants its worker's row, while that worker's heartbeat
holds the worker's row and wants the task)."""

from __future__ import annotations

from pathlib import Path

import pytest
from farmtest import FarmServer, create_database, write_fake_stage


def test_concurrent_reports_and_assembly_find_no_deadlock(tmp_path: Path, request: pytest.FixtureRequest) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", db_url=create_database(request.getfixturevalue("pg_server")),
                      heartbeat=0.05)
    farm.start()
    try:
        stage = write_fake_stage(tmp_path / "tiles.usda", fake_seconds=0.15)
        jobs = [farm.upload({"name": f"tiles-{i}", "frames": "1-4",
                             "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 2},
                             "overrides": {"resolution": [16, 8]}}, stage).json() for i in range(2)]
        farm.start_worker("w1")
        farm.start_worker("w2")
        for job in jobs:
            assert farm.wait_job(job["id"], timeout=240)["state"] == "completed"
    finally:
        farm.close()
    logs = {p.name: p.read_text(errors="replace") for p in (tmp_path / "data").glob("*.log")}
    found = {name: text.count("DeadlockDetected") + text.count("deadlock detected") for name, text in logs.items()}
    print(f"\nDeadlockDetected in the logs: {found}")
    assert not any(found.values()), found
