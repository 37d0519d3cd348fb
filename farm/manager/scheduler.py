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

from sqlalchemy import Select, delete, func, select
from sqlalchemy.orm import Session

from tessera.farm.state_machine.states import JobState, TaskState, WorkerState
from tessera.farm.state_machine.tasks import assign_task, expire_lease, time_out_task
from tessera.farm.state_machine.workers import worker_offline
from tessera.farm.store.db import Blocklist, Event, Job, Task, TaskFailure, Worker

# Tasks examined per job and lease call: a few first (the filters rarely reject the first
# queued task, and loading rows is most of a lease's cost), then up to the last batch's size.
CANDIDATE_BATCHES = (4, 64)
# Jobs examined per lease call, in scheduling order.
MAX_JOBS = 200


@dataclass(frozen=True)
class Lease:
    task: Task
    job: Job
    lease_id: str
    expires_at: float


def lease_next(session: Session, worker: Worker, *, lease_seconds: float, now: float | None = None) -> Lease | None:
    """The worker's next task, in two steps that each read what an index hands over in
    order, so a lease costs the same at 1,000 queued tasks and at 1,000,000: the jobs with
    queued tasks in job order (few rows: jobs, not tasks), then, job by job, the first
    queued tasks of the job in task order (ix_tasks_lease_order). One query ordering the
    join of every queued task with its job made the database sort the whole queue at each
    lease (13 ms at 1,000 queued tasks, 145 ms at 100,000)."""
    now = time.time() if now is None else now
    worker_tags = set(worker.tags or [])
    running: dict[str, int] = {}
    for job in _candidate_jobs(session, worker):
        if not set(job.tags or []) <= worker_tags:
            continue
        limit = job.spec.get("max_workers")
        if limit:
            running[job.id] = session.scalar(
                select(func.count()).select_from(Task).where(Task.job_id == job.id, Task.state == TaskState.active)
            ) or 0
            if running[job.id] >= limit:
                continue
        for batch in CANDIDATE_BATCHES:
            lease, examined = _lease_among(session, worker, job, limit=batch, lease_seconds=lease_seconds, now=now)
            if lease is not None:
                return lease
            if examined < batch:
                break
    return None


def _candidate_jobs(session: Session, worker: Worker) -> list[Job]:
    """Jobs this worker may take a task of, in scheduling order: priority (high first),
    affinity (the job its render subprocess has loaded), age."""
    blocked = select(Blocklist.job_id).where(Blocklist.worker_id == worker.id)
    has_queued = select(Task.id).where(Task.job_id == Job.id, Task.state == TaskState.queued).exists()
    return list(session.scalars(
        select(Job)
        .where(Job.state.in_([JobState.queued, JobState.active]), Job.pool.in_(worker.pools or ["default"]),
               Job.id.not_in(blocked), has_queued)
        .order_by(Job.priority.desc(), (Job.id == (worker.warm_job_id or "")).desc(), Job.created_at.asc())
        .limit(MAX_JOBS)
    ))


def _task_order(job: Job, query: Select[tuple[Task]]) -> Select[tuple[Task]]:
    """A job's queued tasks in lease order, as ix_tasks_lease_order (job_id, state,
    frame_key, index) yields them: a frame job's by index (frame_key is NULL), a tile or
    pass job's frame by frame, the tiles of a frame costliest first once probed (the
    database sorts one frame's tiles, not the job's)."""
    if (job.spec.get("split") or {}).get("mode", "frames") == "frames":
        return query.where(Task.frame_key.is_(None)).order_by(Task.index.asc())
    return query.order_by(Task.frame_key.asc(), Task.cost_estimate.desc().nulls_last(), Task.index.asc())


def _lease_among(session: Session, worker: Worker, job: Job, *, limit: int, lease_seconds: float,
                 now: float) -> tuple[Lease | None, int]:
    """Lease the first acceptable task among the job's first `limit` queued tasks; also
    returns how many there were."""
    query = _task_order(job, select(Task).where(Task.job_id == job.id, Task.state == TaskState.queued))
    # PostgreSQL: concurrent leases (threads or service replicas) skip each other's rows
    # instead of queueing on them; SQLite takes its one writer here (farm/store/db.py).
    tasks = list(session.scalars(query.limit(limit).with_for_update(skip_locked=True, key_share=True)))
    if not tasks:
        return None, 0
    failed_on: dict[str, set[str]] = {}
    for task_id, worker_id in session.execute(
        select(TaskFailure.task_id, TaskFailure.worker_id).where(TaskFailure.task_id.in_([t.id for t in tasks]))
    ):
        failed_on.setdefault(task_id, set()).add(worker_id)
    live_workers: set[str] | None = None  # other workers able to take the job's tasks
    for task in tasks:
        failed = failed_on.get(task.id, set())
        if worker.id in failed:
            if live_workers is None:
                blocklisted = select(Blocklist.worker_id).where(Blocklist.job_id == job.id)
                live_workers = set(session.scalars(
                    select(Worker.id).where(Worker.state != WorkerState.offline, Worker.id != worker.id,
                                            Worker.id.not_in(blocklisted))
                ))
            if live_workers - failed:
                continue  # someone who has not failed it yet can take it
        lease_id = assign_task(session, task, worker, lease_seconds=lease_seconds, now=now)
        return Lease(task=task, job=job, lease_id=lease_id, expires_at=task.lease_expires_at or now), len(tasks)
    return None, len(tasks)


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
