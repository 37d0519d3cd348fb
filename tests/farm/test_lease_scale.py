"""Leasing at scale (issue 16): a lease costs the same whatever the depth of the queue,
and concurrent leases (threads, as the service's threadpool runs them) neither wait on
an in-process lock nor hand one task out twice, on SQLite and PostgreSQL."""

from __future__ import annotations

import statistics
import threading
import time
from pathlib import Path

from test_states import make_worker

from tessera.farm.job.spec import JobSpec
from tessera.farm.manager import scheduler, submit
from tessera.farm.manager.config import FarmConfig
from tessera.farm.store.db import Store, Worker


def queue(store: Store, tmp_path: Path, tasks: int, **spec: object) -> str:
    config = FarmConfig(data_dir=tmp_path, max_tasks_per_job=1_000_000, max_queued_tasks=10_000_000,
                        submit_batch_rows=5000)
    return submit._create(store, JobSpec(name="q", stage="/s.usda", frames=f"1-{tasks}", **spec), "/s.usda",
                          "me", config).id


def lease_times(store: Store, worker_id: str, count: int) -> list[float]:
    times = []
    for _ in range(count):
        start = time.perf_counter()
        with store.session() as s:
            assert scheduler.lease_next(s, s.get(Worker, worker_id), lease_seconds=30) is not None
        times.append(time.perf_counter() - start)
    return times


def test_a_lease_costs_the_same_at_any_queue_depth(store: Store, tmp_path: Path) -> None:
    queue(store, tmp_path, 500)
    shallow = statistics.median(lease_times(store, make_worker(store, "a"), 30))
    queue(store, tmp_path, 50_000)  # older job first: the 500 are still leased before these
    queue(store, tmp_path, 20_000, split={"mode": "tiles", "tiles_x": 2, "tiles_y": 1})
    deep = statistics.median(lease_times(store, make_worker(store, "b"), 30))
    print(f"\nmedian lease: {shallow * 1e3:.2f} ms with 500 queued, {deep * 1e3:.2f} ms with 90,000 queued")
    # Linear in the queue this was 180 times slower; allow the machine's noise.
    assert deep < 3 * shallow + 0.005, (shallow, deep)


def test_concurrent_leases_never_share_a_task(store: Store, tmp_path: Path) -> None:
    queue(store, tmp_path, 400, split={"mode": "tiles", "tiles_x": 1, "tiles_y": 2})
    workers = [make_worker(store, f"w{i}") for i in range(8)]
    leased: list[str] = []
    failures: list[BaseException] = []

    def run(worker_id: str) -> None:
        try:
            for _ in range(25):
                with store.session() as s:
                    got = scheduler.lease_next(s, s.get(Worker, worker_id), lease_seconds=30)
                    assert got is not None
                    leased.append(got.task.id)
        except BaseException as exc:  # noqa: BLE001 - reported below
            failures.append(exc)

    threads = [threading.Thread(target=run, args=(w,)) for w in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not failures, failures
    assert len(leased) == 200 and len(set(leased)) == 200
