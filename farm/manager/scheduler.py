"""Which task a worker gets next, and the sweep that reclaims silent workers' leases.

Order: job priority (high first), then affinity (the job whose scene the worker has warm
in its render subprocess), then job age (oldest first), then task order: by index, except
that the tiles of a frame with cost estimates go costliest first (farm/manager/tile_costs.py;
frames stay in order, so each is assembled as early as before). Filters: the
job's pool is one of the worker's pools, the worker carries every tag of the job, the
worker is not blocklisted from the job, the job runs fewer tasks than its `max_workers`,
and a task that already failed on this worker is left for another worker while one that
has not failed it is online ("retry elsewhere").
"""

from __future__ import annotations

import secrets
import time
from dataclasses import dataclass
from typing import Any, Protocol

from sqlalchemy import Row, delete, select
from sqlalchemy.orm import Session

from tessera.farm.manager import hot_statements as sql
from tessera.farm.manager.job_facts import JobFacts, facts
from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.settle import settle_job
from tessera.farm.state_machine.states import JobState, TaskState, WorkerState
from tessera.farm.state_machine.tasks import expire_lease, time_out_task
from tessera.farm.state_machine.workers import worker_offline
from tessera.farm.store.db import Event, Job, Task, Worker

# Tasks examined per job and lease call: a few first (the filters rarely reject the first
# queued task), then up to the last batch's size.
CANDIDATE_BATCHES = (4, 64)
MAX_JOBS = sql.MAX_JOBS  # jobs examined per lease call, in scheduling order


class WorkerLike(Protocol):
    id: str
    pools: Any
    tags: Any
    warm_job_id: str | None


@dataclass(frozen=True)
class Lease:
    task: Row[Any]  # the task's columns (hot_statements.TASK_COLUMNS) as they were when leased (queued)
    job: JobFacts
    lease_id: str
    expires_at: float
    last_queued: bool  # no other task of the job is left queued


def lock_worker(session: Session, worker_id: str) -> Row[Any] | None:
    """The worker's row, locked: the first lock of every transition (the lock order),
    and on SQLite the one writer, taken through the session (farm/store/db.py), so that
    the tasks read next stay queued until this transaction ends."""
    return session.execute(sql.LOCK_WORKER, {"b_worker": worker_id}).one_or_none()


def lease_next(session: Session, worker: WorkerLike, *, lease_seconds: float, now: float | None = None,
               worker_locked: bool = False) -> Lease | None:
    """The worker's next task, in two steps that each read what an index hands over in
    order, so a lease costs the same at 1,000 queued tasks and at 1,000,000: the jobs with
    queued tasks in job order (few rows: jobs, not tasks), then, job by job, the first
    queued tasks of the job in task order (ix_tasks_lease_order). One query ordering the
    join of every queued task with its job made the database sort the whole queue at each
    lease (13 ms at 1,000 queued tasks, 145 ms at 100,000).

    Prebuilt Core statements on plain rows (farm/manager/hot_statements.py), the job's
    unchanging parts from farm/manager/job_facts.py: loading and flushing ORM objects, and
    building the statements at each call, were most of a lease's CPU (docs/farm.md, "Many
    workers"). `worker` is the worker's row or anything with its id, pools, tags and warm
    job; a caller that has not locked the worker's row (`worker_locked`) gets it locked
    here first."""
    now = time.time() if now is None else now
    if session.new or session.dirty or session.deleted:  # ORM changes the statements below must see
        session.flush()
    if not worker_locked:
        lock_worker(session, worker.id)
    conn = session.connection()
    worker_tags = set(worker.tags or [])
    candidates = conn.execute(sql.CANDIDATE_JOBS, {
        "b_pools": list(worker.pools or ["default"]), "b_worker": worker.id, "b_warm": worker.warm_job_id or ""}).all()
    known = facts(session, (job_id for job_id, _state in candidates))
    for job_id, job_state in candidates:
        job = known.get(job_id)
        if job is None or not job.tags <= worker_tags:
            continue
        if job.max_workers and (conn.execute(sql.COUNT_ACTIVE, {"b_job": job.id}).scalar() or 0) >= job.max_workers:
            continue
        for batch in CANDIDATE_BATCHES:
            lease, examined = _lease_among(session, worker, job, job_state, limit=batch,
                                           lease_seconds=lease_seconds, now=now)
            if lease is not None:
                return lease
            if examined < batch:
                break
    return None


def _lease_among(session: Session, worker: WorkerLike, job: JobFacts, job_state: str, *, limit: int,
                 lease_seconds: float, now: float) -> tuple[Lease | None, int]:
    """Lease the first acceptable task among the job's first `limit` queued tasks; also
    returns how many there were."""
    conn = session.connection()
    tasks = conn.execute(sql.queued(job.frames_mode, limit), {"b_job": job.id}).all()
    if not tasks:
        return None, 0
    failed_on: dict[str, set[str]] = {}
    if any(t.has_failed for t in tasks):
        for task_id, worker_id in conn.execute(sql.FAILED_ON, {"b_tasks": [t.id for t in tasks]}):
            failed_on.setdefault(task_id, set()).add(worker_id)
    live_workers: set[str] | None = None  # other workers able to take the job's tasks
    for task in tasks:
        failed = failed_on.get(task.id, set())
        if worker.id in failed:
            if live_workers is None:
                live_workers = set(conn.execute(sql.OTHER_LIVE_WORKERS,
                                                {"b_worker": worker.id, "b_job": job.id}).scalars())
            if live_workers - failed:
                continue  # someone who has not failed it yet can take it
        lease_id = assign(session, task, worker.id, job_state, lease_seconds=lease_seconds, now=now)
        # The tasks examined after (or skipped before) this one are still queued; only
        # when it was the one examined may it have been the job's last.
        last = len(tasks) == 1 and not conn.execute(sql.HAS_QUEUED, {"b_job": job.id}).scalar()
        lease = Lease(task=task, job=job, lease_id=lease_id, expires_at=now + lease_seconds, last_queued=last)
        return lease, len(tasks)
    return None, len(tasks)


def emit_now(session: Session, kind: str, job_id: str | None, task_id: str | None = None, **data: Any) -> None:
    """persistence.emit in one INSERT now, not an ORM object flushed later. Events the ORM
    holds back are flushed first, so the feed keeps the order of the changes."""
    if session.new:
        session.flush()
    session.connection().execute(sql.EVENT, {"at": time.time(), "kind": kind, "job_id": job_id, "task_id": task_id,
                                             "data": data})


def assign(session: Session, task: Row[Any], worker_id: str, job_state: str, *, lease_seconds: float,
           now: float) -> str:
    """queued → active: lease the task (row-locked, queued) to the worker (row-locked);
    returns the lease id (the fence). What farm/state_machine/tasks.py `assign_task` does,
    in three statements; the job's state is settled (through the state machine) only by
    its first lease, as there."""
    conn = session.connection()
    lease_id = secrets.token_hex(8)
    done = conn.execute(sql.ASSIGN, {"b_task": task.id, "b_worker": worker_id, "b_lease": lease_id,
                                     "b_expires": now + lease_seconds, "b_now": now}).rowcount
    assert done == 1, f"task {task.id} was read queued under its lock"
    conn.execute(sql.WORKER_BUSY, {"b_worker": worker_id, "b_job": task.job_id, "b_now": now})
    emit_now(session, "task", task.job_id, task.id, state=TaskState.active, attempts=task.attempts,
             worker_id=worker_id, progress=0.0)
    if job_state != JobState.active:  # only the first lease of a job changes its state
        settle_job(session, persistence.job(session, task.job_id), now)
    return lease_id


@dataclass
class SweepResult:
    expired: int = 0
    timed_out: int = 0
    offline: int = 0
    events_pruned: int = 0


def sweep(session: Session, *, offline_after: float, event_retention: float | None = None,
          now: float | None = None) -> SweepResult:
    """Requeue tasks whose lease expired or that ran past their timeout; mark workers
    that stopped talking offline; drop events older than the retention (the feed is for
    live clients and reconnects, the tables keep the history)."""
    now = time.time() if now is None else now
    result = SweepResult()
    expired = session.scalars(
        select(Task).where(Task.state == TaskState.active, Task.lease_expires_at < now)
        .with_for_update(skip_locked=True, key_share=True)
    ).all()
    for task in expired:
        expire_lease(session, task, now)
        result.expired += 1
    # Timeouts job by job (few rows), then only the tasks past their job's limit: loading
    # every running task with its job at each sweep was a quarter of the service's CPU
    # with 200 workers busy (docs/farm.md, "Many workers").
    running_jobs = select(Task.job_id).where(Task.state == TaskState.active)  # ix_tasks_state_job alone
    for job_id, spec in session.execute(select(Job.id, Job.spec).where(Job.id.in_(running_jobs))):
        timeout = (spec or {}).get("task_timeout")
        if not timeout:
            continue
        for task in session.scalars(select(Task).where(Task.job_id == job_id, Task.state == TaskState.active,
                                                       Task.started_at < now - float(timeout))):
            time_out_task(session, task, now)
            result.timed_out += 1
    silent = session.scalars(
        select(Worker).where(Worker.state != WorkerState.offline, Worker.last_seen_at < now - offline_after)
    ).all()
    for worker in silent:
        worker_offline(session, worker, now)
        result.offline += 1
    if event_retention:
        pruned = session.execute(delete(Event).where(Event.at < now - event_retention))
        result.events_pruned = pruned.rowcount or 0
    return result
