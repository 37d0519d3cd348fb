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

import time
from dataclasses import dataclass

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from tessera.farm.state_machine.states import JobState, TaskState, WorkerState
from tessera.farm.state_machine.tasks import assign_task, expire_lease, time_out_task
from tessera.farm.state_machine.workers import worker_offline
from tessera.farm.store.db import Blocklist, Event, Job, Task, TaskFailure, Worker

# Rows examined per lease call: a few first (the filters rarely reject the first queued
# task, and loading rows is most of a lease's cost), then up to the last batch's size.
CANDIDATE_BATCHES = (4, 64)


@dataclass(frozen=True)
class Lease:
    task: Task
    job: Job
    lease_id: str
    expires_at: float


def lease_next(session: Session, worker: Worker, *, lease_seconds: float, now: float | None = None) -> Lease | None:
    now = time.time() if now is None else now
    for limit in CANDIDATE_BATCHES:
        lease, examined = _lease_among(session, worker, limit=limit, lease_seconds=lease_seconds, now=now)
        if lease is not None or examined < limit:
            return lease
    return None


def _lease_among(session: Session, worker: Worker, *, limit: int, lease_seconds: float,
                 now: float) -> tuple[Lease | None, int]:
    """Lease the first acceptable task among the first `limit` candidates in scheduling
    order; also returns how many candidates there were."""
    blocked = select(Blocklist.job_id).where(Blocklist.worker_id == worker.id)
    query = (
        select(Task, Job)
        .join(Job, Job.id == Task.job_id)
        .where(
            Task.state == TaskState.queued,
            Job.state.in_([JobState.queued, JobState.active]),
            Job.pool.in_(worker.pools or ["default"]),
            Job.id.not_in(blocked),
        )
        .order_by(
            Job.priority.desc(),
            (Job.id == (worker.warm_job_id or "")).desc(),
            Job.created_at.asc(),
            Task.frame_key.asc(),  # NULL for every task of a frame job: index order
            Task.cost_estimate.desc().nulls_last(),
            Task.index.asc(),
        )
        .limit(limit)
        # PostgreSQL: two service replicas never hand out the same row; SQLite ignores it
        # (the store's lease lock serialises there).
        .with_for_update(skip_locked=True, of=Task)
    )
    rows = session.execute(query).all()
    if not rows:
        return None, 0
    worker_tags = set(worker.tags or [])
    task_ids = [task.id for task, _ in rows]
    failed_on: dict[str, set[str]] = {}
    for task_id, worker_id in session.execute(
        select(TaskFailure.task_id, TaskFailure.worker_id).where(TaskFailure.task_id.in_(task_ids))
    ):
        failed_on.setdefault(task_id, set()).add(worker_id)
    live_workers: dict[str, set[str]] = {}  # job -> other workers able to take its tasks
    running: dict[str, int] = {}  # job -> tasks active now, for jobs with max_workers
    for task, job in rows:
        if not set(job.tags or []) <= worker_tags:
            continue
        limit = job.spec.get("max_workers")
        if limit:
            if job.id not in running:
                running[job.id] = session.scalar(
                    select(func.count()).select_from(Task).where(Task.job_id == job.id, Task.state == TaskState.active)
                ) or 0
            if running[job.id] >= limit:
                continue
        failed = failed_on.get(task.id, set())
        if worker.id in failed:
            if job.id not in live_workers:
                blocklisted = select(Blocklist.worker_id).where(Blocklist.job_id == job.id)
                live_workers[job.id] = set(session.scalars(
                    select(Worker.id).where(Worker.state != WorkerState.offline, Worker.id != worker.id,
                                            Worker.id.not_in(blocklisted))
                ))
            if live_workers[job.id] - failed:
                continue  # someone who has not failed it yet can take it
        lease_id = assign_task(session, task, worker, lease_seconds=lease_seconds, now=now)
        return Lease(task=task, job=job, lease_id=lease_id, expires_at=task.lease_expires_at or now), len(rows)
    return None, len(rows)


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
        .with_for_update(skip_locked=True)
    ).all()
    for task in expired:
        expire_lease(session, task, now)
        result.expired += 1
    running = session.execute(
        select(Task, Job).join(Job, Job.id == Task.job_id).where(Task.state == TaskState.active)
    ).all()
    for task, job in running:
        timeout = job.spec.get("task_timeout")
        if timeout and task.started_at is not None and now - task.started_at > float(timeout):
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
