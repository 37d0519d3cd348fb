"""Leasing at scale (issue 16): a lease costs the same whatever the depth of the queue,
and concurrent leases (threads, as the service's threadpool runs them) neither wait on
an in-process lock nor hand one task out twice, on SQLite and PostgreSQL."""

from __future__ import annotations

import re
import statistics
import threading
import time
from pathlib import Path

from sqlalchemy import event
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


def lease_statements(store: Store, worker_id: str) -> list[tuple[str, object]]:
    """The SQL statements (with their parameters) that one lease runs."""
    seen: list[tuple[str, object]] = []

    def capture(_conn, _cursor, statement, parameters, _context, _many):  # type: ignore[no-untyped-def]
        seen.append((statement, parameters))

    event.listen(store.engine, "before_cursor_execute", capture)
    try:
        with store.session() as s:
            assert scheduler.lease_next(s, s.get(Worker, worker_id), lease_seconds=30) is not None
    finally:
        event.remove(store.engine, "before_cursor_execute", capture)
    return seen


def task_plans(store: Store, statements: list[tuple[str, object]]) -> list[tuple[str, str]]:
    """(the outer query's table, the database's query plan) of every SELECT among
    `statements` that reads tasks."""
    sqlite = store.engine.dialect.name == "sqlite"
    plans = []
    with store.engine.connect() as conn:
        if not sqlite:
            conn.exec_driver_sql("ANALYZE tasks")  # what autovacuum does after a big insert
        for statement, parameters in statements:
            if not statement.lstrip().upper().startswith("SELECT") or "tasks" not in statement:
                continue
            prefix = "EXPLAIN QUERY PLAN " if sqlite else "EXPLAIN "
            rows = conn.exec_driver_sql(prefix + statement, parameters).fetchall()
            main_table = re.search(r"\bFROM (\w+)", statement).group(1)
            plans.append((main_table, "\n".join(str(row[-1]) for row in rows)))
        conn.rollback()
    return plans


def test_a_lease_reads_the_queue_by_index_not_by_sorting_it(store: Store, tmp_path: Path) -> None:
    """With 90,000 tasks queued, no statement of a lease scans or sorts the task table: the
    planner walks ix_tasks_lease_order (a plan, not a stopwatch: the machine's load does not
    change it). Timings are printed for the notes."""
    queue(store, tmp_path, 500)
    shallow = statistics.median(lease_times(store, make_worker(store, "a"), 15))
    queue(store, tmp_path, 50_000)  # older job first: the 500 are still leased before these
    queue(store, tmp_path, 20_000, split={"mode": "tiles", "tiles_x": 2, "tiles_y": 1})
    worker = make_worker(store, "b")
    deep = statistics.median(lease_times(store, worker, 15))
    print(f"\nmedian lease: {shallow * 1e3:.2f} ms with 500 queued, {deep * 1e3:.2f} ms with 90,000 queued")
    plans = task_plans(store, lease_statements(store, worker))
    assert plans, "a lease reads no tasks?"
    for table, plan in plans:
        # Sorting the few candidate jobs is fine; scanning or sorting the tasks is not.
        if store.engine.dialect.name == "sqlite":
            assert not re.search(r"SCAN tasks(?! USING)", plan), plan
            assert table != "tasks" or "TEMP B-TREE" not in plan, plan
        else:
            assert "Seq Scan on tasks" not in plan, plan
            assert table != "tasks" or "Sort" not in plan, plan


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
