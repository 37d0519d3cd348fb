"""`kill -9` of `tessera serve` leaves no local worker behind (service/local_pool.py).

Before, the pool's workers lived on under PID 1 (still rendering, with a live token),
the next start added a second pool beside them (duplicate `local-N` workers) and a later
stop did not stop them.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

from farmtest import FarmServer, write_fake_stage
from test_faults import alive, pids


def _children(pid: int, marker: bytes) -> set[int]:
    """Processes whose parent is `pid` and whose command line contains `marker`."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid and marker in cmdline:
            found.add(int(entry.name))
    return found


def _wait_dead(processes: set[int], timeout: float) -> set[int]:
    deadline = time.time() + timeout
    while time.time() < deadline and any(alive(p) for p in processes):
        time.sleep(0.1)
    return {p for p in processes if alive(p)}


def test_kill_9_of_serve_leaves_no_local_worker_and_a_restart_has_no_duplicates(tmp_path: Path) -> None:
    piddir = tmp_path / "pids"
    farm = FarmServer(data_dir=tmp_path / "data", local_workers=2).start()
    try:
        stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=1.0, pid_dir=str(piddir))
        job = farm.upload({"name": "orphans", "frames": "1-8"}, stage).json()
        farm.wait_task(job["id"], lambda t: t["state"] == "active" and t["progress"] > 0.1, timeout=60)
        assert farm.proc is not None
        workers = _children(farm.proc.pid, b"tessera.farm.cli.worker")
        renders = pids(piddir)
        assert len(workers) == 2 and renders
        farm.stop(signal.SIGKILL)
        # Each worker gets SIGTERM from the kernel and end of file on its pipe; it cannot
        # hand its task back (nobody answers) and exits: within its grace, not never.
        survivors = _wait_dead(workers | renders, timeout=40)
        assert not survivors, f"outlived their serve: {survivors}"

        farm.start()  # same data dir, database and port
        done = farm.wait_job(job["id"], timeout=120)
        assert done["state"] == "completed", done
        with farm.api() as api:
            listed = api.get("/api/v1/workers").json()
            tokens = api.get("/api/v1/tokens").json()
        assert sorted(w["name"] for w in listed) == ["local-0", "local-1"]  # the same two, not four
        pool_tokens = [t for t in tokens if t["name"].startswith("local-pool")]
        assert len(pool_tokens) == 1, pool_tokens  # one row, its secret new at this start
        new_workers = _children(farm.proc.pid, b"tessera.farm.cli.worker")
        assert len(new_workers) == 2 and not new_workers & workers
    finally:
        farm.close()
    assert not _wait_dead(new_workers, timeout=30), "a clean stop left local workers"
