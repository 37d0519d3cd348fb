"""The job and task state machine: the only module that changes a state.

One function per transition (Flamenco's rule). The API, the scheduler, the sweeper and
the workers call these; none of them writes `state` itself. Every transition appends an
`Event` (the SSE feed) in the same transaction as the change, so the feed never shows a
state the database does not have.

Task states
    queued ──assign_task──► active ──complete_task──► completed
      ▲                       │
      └──── fail_task / expire_lease (attempts <= max_retries) ──┘
                              └──► failed (attempts > max_retries)
    any non-terminal ──cancel_job──► cancelled;  failed|cancelled ──retry_*──► queued

Job states: queued → active → completed | failed; paused (no new leases; running tasks
finish), cancelled. A job's state follows from its tasks (`_settle_job`) except for
paused and cancelled, which are the wrangler's decisions.

A lease is fenced by `lease_id`: a worker must present the lease id it was given, so a
worker that lost its lease (expired, cancelled, re-assigned) gets LeaseLostError and
stops its copy; there is never a second live copy of a task.
"""

from __future__ import annotations

import secrets
import time
from typing import Any

from sqlalchemy import delete, exists, func, select, update
from sqlalchemy.orm import Session

from farm.errors import InvalidTransitionError, LeaseLostError, NotFoundError
from farm.job.spec import JobSpec
from farm.job.split import plan_tasks
from farm.store.db import (
    Blocklist,
    Event,
    FrameAssembly,
    Job,
    LogChunk,
    Output,
    Task,
    TaskFailure,
    Worker,
)


class JobState:
    queued = "queued"
    active = "active"
    paused = "paused"
    completed = "completed"
    failed = "failed"
    cancelled = "cancelled"
    terminal = frozenset({"completed", "failed", "cancelled"})
    all = ("queued", "active", "paused", "completed", "failed", "cancelled")


class TaskState:
    queued = "queued"
    active = "active"
    completed = "completed"
    failed = "failed"
    cancelled = "cancelled"
    terminal = frozenset({"completed", "failed", "cancelled"})
    all = ("queued", "active", "completed", "failed", "cancelled")


class WorkerState:
    idle = "idle"
    busy = "busy"
    offline = "offline"


# A worker that fails this many different tasks of one job is blocklisted from that job
# (Flamenco's default is 3): one bad machine must not burn every task's retries.
BLOCKLIST_THRESHOLD = 3


def new_id() -> str:
    return secrets.token_hex(8)


def _emit(session: Session, kind: str, job_id: str | None, task_id: str | None = None, **data: Any) -> None:
    session.add(Event(at=time.time(), kind=kind, job_id=job_id, task_id=task_id, data=data))


def _job(session: Session, job_id: str, *, lock: bool = False) -> Job:
    if lock:
        job = session.scalars(select(Job).where(Job.id == job_id).with_for_update()).one_or_none()
    else:
        job = session.get(Job, job_id)  # no SQL when this session already loaded the job
    if job is None:
        raise NotFoundError(f"no job {job_id!r}")
    return job


def _task(session: Session, task_id: str) -> Task:
    task = session.scalars(select(Task).where(Task.id == task_id).with_for_update()).one_or_none()
    if task is None:
        raise NotFoundError(f"no task {task_id!r}")
    return task


def held_task(session: Session, task_id: str, worker_id: str, lease_id: str) -> Task:
    """The task (row-locked), if this worker still holds this lease; else LeaseLostError.
    Every worker report about a task goes through this one check."""
    task = _task(session, task_id)
    if task.state != TaskState.active or task.worker_id != worker_id or task.lease_id != lease_id:
        why = {
            TaskState.cancelled: "the task was cancelled",
            TaskState.queued: "the task was requeued (its lease expired, or its job was paused)",
        }.get(task.state, f"the task is {task.state} and leased elsewhere")
        raise LeaseLostError(f"worker {worker_id} no longer holds task {task_id}: {why}")
    return task


def _task_changed(session: Session, task: Task, now: float, **extra: Any) -> None:
    task.updated_at = now
    _emit(session, "task", task.job_id, task.id, state=task.state, attempts=task.attempts,
          worker_id=task.worker_id, progress=task.progress, **extra)


def _set_job_state(session: Session, job: Job, state: str, now: float, message: str | None = None) -> None:
    if job.state == state and message is None:
        return
    job.state = state
    job.updated_at = now
    if message is not None:
        job.message = message
    if state == JobState.active and job.started_at is None:
        job.started_at = now
    if state in JobState.terminal:
        job.finished_at = now
    elif job.finished_at is not None:
        job.finished_at = None
    _emit(session, "job", job.id, state=state, message=job.message)


def _any_task(session: Session, job: Job, state: str) -> bool:
    return bool(session.scalar(select(exists().where(Task.job_id == job.id, Task.state == state))))


def _settle_job(session: Session, job: Job, now: float) -> None:
    """Derive a job's state from its tasks (and frame assemblies). Runs at every task
    change, so it asks whether a task in a state exists (one index probe on
    ix_tasks_state_job) rather than counting the job's tasks: counting made each
    completion cost O(tasks), 2 ms at 10,000 tasks."""
    if job.state == JobState.cancelled:
        return
    session.flush()
    active = _any_task(session, job, TaskState.active)
    queued = not active and _any_task(session, job, TaskState.queued)
    if job.state == JobState.paused and (active or queued):
        return  # a paused job stays paused while anything is left to run
    if active:
        _set_job_state(session, job, JobState.active, now)
        return
    if queued:
        _set_job_state(session, job, JobState.active if job.started_at is not None else JobState.queued, now)
        return
    assemblies = dict(  # only once no task is left to run
        session.execute(
            select(FrameAssembly.state, func.count()).where(FrameAssembly.job_id == job.id)
            .group_by(FrameAssembly.state)
        ).all()
    )
    pending_assembly = assemblies.get("pending", 0)
    failed_assembly = assemblies.get("failed", 0)
    failed = session.scalar(select(func.count()).select_from(Task)
                            .where(Task.job_id == job.id, Task.state == TaskState.failed)) or 0
    if pending_assembly:
        state = JobState.active
    elif failed or failed_assembly:
        message = f"{failed} task(s) failed after their retries" if failed else "frame assembly failed"
        _set_job_state(session, job, JobState.failed, now, message)
        return
    else:
        state = JobState.completed
    _set_job_state(session, job, state, now)


# --- jobs -----------------------------------------------------------------------------


def create_job(
    session: Session,
    spec: JobSpec,
    *,
    stage_path: str,
    submitted_by: str,
    now: float | None = None,
) -> Job:
    """A new job with all its tasks queued."""
    now = time.time() if now is None else now
    plans = plan_tasks(spec)
    job = Job(
        id=new_id(), name=spec.name, state=JobState.queued, priority=spec.priority,
        pool=spec.pool, tags=sorted(set(spec.tags)), spec=spec.model_dump(mode="json"),
        stage_path=stage_path, bundle_hash=spec.bundle, submitted_by=submitted_by,
        message="", task_count=len(plans), created_at=now, updated_at=now,
    )
    session.add(job)
    session.flush()  # no ORM relationships: insert the job before rows that reference it
    for plan in plans:
        session.add(Task(
            id=new_id(), job_id=job.id, index=plan.index, name=plan.name, frames=plan.frames,
            payload=plan.payload, frame_key=plan.frame_key, state=TaskState.queued,
            attempts=0, progress=0.0, last_error="", updated_at=now,
        ))
    for frame in sorted({p.frame_key for p in plans if p.frame_key is not None}):
        session.add(FrameAssembly(job_id=job.id, frame=frame, state="pending", message="", updated_at=now))
    _emit(session, "job", job.id, state=job.state, message="submitted", name=job.name)
    session.flush()
    return job


def pause_job(session: Session, job_id: str, now: float | None = None, *, stop_running: bool = False) -> Job:
    """Stop leasing the job's tasks. Tasks already running finish, or with `stop_running`
    go back to the queue without spending a retry (their workers stop the render at the
    next heartbeat: the machines are wanted elsewhere now)."""
    now = time.time() if now is None else now
    job = _job(session, job_id, lock=True)
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; only a live job can be paused")
    _set_job_state(session, job, JobState.paused, now)
    if stop_running:
        running = session.scalars(
            select(Task).where(Task.job_id == job_id, Task.state == TaskState.active).with_for_update()
        ).all()
        for task in running:
            task.state = TaskState.queued
            _drop_lease(task)
            _task_changed(session, task, now, message="requeued by pause")
    return job


def resume_job(session: Session, job_id: str, now: float | None = None) -> Job:
    now = time.time() if now is None else now
    job = _job(session, job_id, lock=True)
    if job.state != JobState.paused:
        raise InvalidTransitionError(f"job {job_id} is {job.state}, not paused")
    job.state = JobState.queued if job.started_at is None else JobState.active
    _settle_job(session, job, now)
    _emit(session, "job", job.id, state=job.state, message="resumed")
    return job


def cancel_job(session: Session, job_id: str, now: float | None = None) -> Job:
    """Cancel every unfinished task. Workers running one learn it at their next heartbeat
    (LeaseLostError) and stop the render: SIGTERM, a grace period, then SIGKILL."""
    now = time.time() if now is None else now
    job = _job(session, job_id, lock=True)
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is already {job.state}")
    tasks = session.scalars(
        select(Task).where(Task.job_id == job_id, Task.state.in_([TaskState.queued, TaskState.active]))
        .with_for_update()
    ).all()
    for task in tasks:
        task.state = TaskState.cancelled
        task.lease_id = None
        task.lease_expires_at = None
        task.finished_at = now
        _task_changed(session, task, now)
    session.execute(
        update(FrameAssembly).where(FrameAssembly.job_id == job_id, FrameAssembly.state == "pending")
        .values(state="cancelled", updated_at=now)
    )
    _set_job_state(session, job, JobState.cancelled, now, "cancelled")
    return job


def retry_job(session: Session, job_id: str, now: float | None = None) -> Job:
    """Requeue every failed or cancelled task with fresh retries (the wrangler's
    "requeue failed"); clears the job's blocklist since the cause may be fixed."""
    now = time.time() if now is None else now
    job = _job(session, job_id, lock=True)
    if job.state not in (JobState.failed, JobState.cancelled, JobState.active, JobState.paused, JobState.queued):
        raise InvalidTransitionError(f"job {job_id} is {job.state}; nothing to retry")
    tasks = session.scalars(
        select(Task).where(Task.job_id == job_id, Task.state.in_([TaskState.failed, TaskState.cancelled]))
        .with_for_update()
    ).all()
    if not tasks:
        raise InvalidTransitionError(f"job {job_id} has no failed or cancelled tasks")
    for task in tasks:
        _requeue_fresh(session, task, now)
    session.execute(
        update(FrameAssembly).where(FrameAssembly.job_id == job_id, FrameAssembly.state.in_(["failed", "cancelled"]))
        .values(state="pending", message="", updated_at=now)
    )
    session.query(Blocklist).filter(Blocklist.job_id == job_id).delete()
    if job.state != JobState.paused:  # a paused job stays paused with its tasks requeued
        job.state = JobState.active if job.started_at else JobState.queued
    job.message = ""
    _emit(session, "job", job.id, state=job.state, message=f"requeued {len(tasks)} task(s)")
    _settle_job(session, job, now)
    return job


def retry_task(session: Session, task_id: str, now: float | None = None) -> Task:
    """Requeue one task with fresh retries: a failed or cancelled one, or a completed one
    to render it again. A completed tile or pass brings the rest of its frame with it:
    the parts of an assembled frame are gone, so the frame is rendered and assembled anew."""
    now = time.time() if now is None else now
    task = _task(session, task_id)
    if task.state not in (TaskState.failed, TaskState.cancelled, TaskState.completed):
        raise InvalidTransitionError(f"task {task_id} is {task.state}; it is already queued or running")
    job = _job(session, task.job_id, lock=True)
    again = [task]
    if task.frame_key is not None and task.state == TaskState.completed:
        again = list(session.scalars(
            select(Task).where(Task.job_id == job.id, Task.frame_key == task.frame_key,
                               Task.state == TaskState.completed).with_for_update()
        ))
    for one in again:
        _requeue_fresh(session, one, now)
    if task.frame_key is not None:
        session.execute(
            update(FrameAssembly).where(FrameAssembly.job_id == job.id, FrameAssembly.frame == task.frame_key)
            .values(state="pending", message="", updated_at=now)
        )
    if job.state in JobState.terminal:
        job.state = JobState.active if job.started_at else JobState.queued
        job.message = ""
        job.finished_at = None
        _emit(session, "job", job.id, state=job.state, message=f"requeued {len(again)} task(s)")
    _settle_job(session, job, now)
    return task


def set_priority(session: Session, job_id: str, priority: int, now: float | None = None) -> Job:
    """Change a live job's priority (takes effect at the next lease)."""
    now = time.time() if now is None else now
    job = _job(session, job_id, lock=True)
    if not 0 <= priority <= 100:
        raise InvalidTransitionError(f"priority {priority} is outside 0-100")
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; its priority no longer matters")
    job.priority = priority
    job.spec = {**job.spec, "priority": priority}
    job.updated_at = now
    _emit(session, "job", job.id, state=job.state, message=f"priority {priority}", priority=priority)
    return job


def _drop_lease(task: Task) -> None:
    """Forget the task's worker and lease, and its progress under that lease."""
    task.worker_id = None
    task.lease_id = None
    task.lease_expires_at = None
    task.progress = 0.0


def _requeue_fresh(session: Session, task: Task, now: float) -> None:
    task.state = TaskState.queued
    task.attempts = 0
    _drop_lease(task)
    task.finished_at = None
    task.last_error = ""
    _task_changed(session, task, now, message="requeued")


# --- tasks ----------------------------------------------------------------------------


def assign_task(session: Session, task: Task, worker: Worker, *, lease_seconds: float, now: float | None = None) -> str:
    """queued → active: lease the task to a worker; returns the lease id (the fence)."""
    now = time.time() if now is None else now
    if task.state != TaskState.queued:
        raise InvalidTransitionError(f"task {task.id} is {task.state}, not queued")
    task.state = TaskState.active
    task.worker_id = worker.id
    task.lease_id = secrets.token_hex(8)
    task.lease_expires_at = now + lease_seconds
    task.started_at = now
    task.finished_at = None
    task.progress = 0.0
    worker.state = WorkerState.busy
    worker.warm_job_id = task.job_id
    worker.last_seen_at = now
    _task_changed(session, task, now)
    job = _job(session, task.job_id)
    if job.state != JobState.active:  # only the first lease of a job changes its state
        _settle_job(session, job, now)
    return task.lease_id


def renew_lease(
    session: Session, task_id: str, worker_id: str, lease_id: str, *,
    progress: float | None, lease_seconds: float, now: float | None = None,
) -> Task:
    """A heartbeat: extend the lease and record progress. Raises LeaseLostError when the
    worker must stop (cancelled, expired, timed out, reassigned)."""
    now = time.time() if now is None else now
    task = held_task(session, task_id, worker_id, lease_id)
    task.lease_expires_at = now + lease_seconds
    if progress is not None:
        progress = min(max(float(progress), 0.0), 1.0)
        # Progress events are throttled to whole percents to keep the feed small.
        changed = int(progress * 100) != int(task.progress * 100)
        task.progress = progress
        task.updated_at = now
        if changed:
            _emit(session, "progress", task.job_id, task.id, progress=progress)
    return task


def complete_task(
    session: Session, task_id: str, worker_id: str, lease_id: str, *,
    render_seconds: float | None, now: float | None = None,
) -> Task:
    """active → completed (its outputs are registered by the caller in the same
    transaction)."""
    now = time.time() if now is None else now
    task = held_task(session, task_id, worker_id, lease_id)
    task.state = TaskState.completed
    task.progress = 1.0
    task.lease_id = None
    task.lease_expires_at = None
    task.finished_at = now
    task.render_seconds = render_seconds
    task.last_error = ""
    _task_changed(session, task, now)
    _settle_job(session, _job(session, task.job_id, lock=True), now)
    return task


def fail_task(
    session: Session, task_id: str, worker_id: str, lease_id: str, *,
    reason: str, message: str, now: float | None = None,
) -> Task:
    """active → queued (to be retried, preferably elsewhere) or failed (retries spent)."""
    now = time.time() if now is None else now
    task = held_task(session, task_id, worker_id, lease_id)
    _record_failure(session, task, worker_id, reason, message, now)
    return task


def release_task(session: Session, task_id: str, worker_id: str, lease_id: str, now: float | None = None) -> Task:
    """active → queued without spending a retry: the worker is shutting down cleanly."""
    now = time.time() if now is None else now
    task = held_task(session, task_id, worker_id, lease_id)
    task.state = TaskState.queued
    _drop_lease(task)
    _task_changed(session, task, now, message="released by a worker shutting down")
    _settle_job(session, _job(session, task.job_id, lock=True), now)
    return task


def expire_lease(session: Session, task: Task, now: float | None = None) -> None:
    """active → queued|failed: the worker went silent past its lease."""
    now = time.time() if now is None else now
    if task.state != TaskState.active:
        raise InvalidTransitionError(f"task {task.id} is {task.state}, not active")
    worker_id = task.worker_id
    _record_failure(session, task, worker_id, "lease-expired",
                    f"worker {worker_id} stopped heartbeating; lease expired", now)


def time_out_task(session: Session, task: Task, now: float | None = None) -> None:
    """active → queued|failed: ran longer than the job's task_timeout. The worker learns
    it at its next heartbeat and kills the render."""
    now = time.time() if now is None else now
    if task.state != TaskState.active:
        raise InvalidTransitionError(f"task {task.id} is {task.state}, not active")
    limit = _job(session, task.job_id).spec.get("task_timeout")
    _record_failure(session, task, task.worker_id, "timeout", f"task ran longer than {limit} s", now)


def _record_failure(session: Session, task: Task, worker_id: str | None, reason: str, message: str, now: float) -> None:
    job = _job(session, task.job_id, lock=True)
    session.add(TaskFailure(task_id=task.id, job_id=task.job_id, worker_id=worker_id,
                            reason=reason, message=message[-4000:], at=now))
    task.attempts += 1
    task.last_error = f"{reason}: {message}"[-4000:]
    _drop_lease(task)
    max_retries = int(job.spec.get("max_retries", 3))
    task.state = TaskState.failed if task.attempts > max_retries else TaskState.queued
    if task.state == TaskState.failed:
        task.finished_at = now
        if task.frame_key is not None:
            session.execute(
                update(FrameAssembly).where(FrameAssembly.job_id == job.id, FrameAssembly.frame == task.frame_key)
                .values(state="failed", message=f"task {task.id} failed", updated_at=now)
            )
    _task_changed(session, task, now, reason=reason, message=message[-500:])
    if worker_id is not None:
        _maybe_blocklist(session, job, worker_id, now)
        worker = session.get(Worker, worker_id)
        if worker is not None and worker.state == WorkerState.busy:
            worker.state = WorkerState.idle
    _settle_job(session, job, now)


def _maybe_blocklist(session: Session, job: Job, worker_id: str, now: float) -> None:
    """Blocklist a worker from a job once it failed BLOCKLIST_THRESHOLD *different* tasks
    of it: one task that always crashes is the task's fault, not the machine's. The last
    worker able to take the job is never blocklisted (that would stall the job silently);
    its tasks then run out of retries and fail, which the wrangler sees."""
    failed_tasks = session.scalar(
        select(func.count(func.distinct(TaskFailure.task_id))).where(
            TaskFailure.job_id == job.id, TaskFailure.worker_id == worker_id,
            TaskFailure.reason != "lease-expired",  # a dead machine is not a bad machine
        )
    ) or 0
    if failed_tasks < BLOCKLIST_THRESHOLD or session.get(Blocklist, (job.id, worker_id)) is not None:
        return
    others = session.scalar(
        select(func.count()).select_from(Worker).where(
            Worker.id != worker_id, Worker.state != WorkerState.offline,
            Worker.id.not_in(select(Blocklist.worker_id).where(Blocklist.job_id == job.id)),
        )
    ) or 0
    if not others:
        _emit(session, "blocklist", job.id, worker_id=worker_id, failures=failed_tasks, skipped="last worker")
        return
    session.add(Blocklist(job_id=job.id, worker_id=worker_id, failures=failed_tasks, at=now))
    _emit(session, "blocklist", job.id, worker_id=worker_id, failures=failed_tasks)


def frame_assembled(session: Session, job_id: str, frame: int, *, ok: bool, message: str = "",
                    now: float | None = None) -> None:
    """pending → done|failed for one frame of a tile or sample-pass job."""
    now = time.time() if now is None else now
    row = session.get(FrameAssembly, (job_id, frame), with_for_update=True)
    if row is None:
        raise NotFoundError(f"job {job_id} has no frame {frame} to assemble")
    if row.state != "pending":
        raise InvalidTransitionError(f"frame {frame} of job {job_id} is {row.state}, not pending")
    row.state = "done" if ok else "failed"
    row.message = message
    row.updated_at = now
    _emit(session, "frame", job_id, frame=frame, state=row.state, message=message)
    _settle_job(session, _job(session, job_id, lock=True), now)


# --- workers --------------------------------------------------------------------------


def register_worker(session: Session, *, name: str, hostname: str, pools: list[str], tags: list[str],
                    token_id: str, now: float | None = None) -> Worker:
    """A worker (re)joins. The same name with the same token is the same worker, so its
    blocklists and history follow it across restarts; whatever its previous process held
    is requeued now rather than when the old leases expire."""
    now = time.time() if now is None else now
    worker = session.scalars(
        select(Worker).where(Worker.name == name, Worker.token_id == token_id).with_for_update()
    ).first()
    if worker is None:
        worker = Worker(id=new_id(), name=name, token_id=token_id, registered_at=now)
        session.add(worker)
    else:
        held = session.scalars(
            select(Task).where(Task.worker_id == worker.id, Task.state == TaskState.active).with_for_update()
        ).all()
        for task in held:
            _record_failure(session, task, worker.id, "lease-expired",
                            f"worker {name} restarted while holding the task", now)
    worker.hostname = hostname
    worker.pools = sorted(set(pools)) or ["default"]
    worker.tags = sorted(set(tags))
    worker.state = WorkerState.idle
    worker.warm_job_id = None
    worker.last_seen_at = now
    session.flush()
    _emit(session, "worker", None, worker_id=worker.id, state=worker.state, name=name)
    return worker


def delete_job(session: Session, job_id: str) -> None:
    """Remove a finished job and everything recorded about it (the caller removes its
    folder). Live jobs must be cancelled first, so no worker is left holding a lease."""
    job = _job(session, job_id, lock=True)
    if job.state not in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; cancel it before deleting it")
    task_ids = select(Task.id).where(Task.job_id == job_id)
    for table in (LogChunk, TaskFailure):
        session.execute(delete(table).where(table.task_id.in_(task_ids)))
    for table in (Task, Output, FrameAssembly, Blocklist):
        session.execute(delete(table).where(table.job_id == job_id))
    session.delete(job)
    _emit(session, "job", job_id, state="deleted", message="deleted")


def worker_seen(session: Session, worker: Worker, now: float | None = None) -> None:
    now = time.time() if now is None else now
    worker.last_seen_at = now
    if worker.state == WorkerState.offline:
        worker.state = WorkerState.idle
        _emit(session, "worker", None, worker_id=worker.id, state=worker.state)


def worker_idle(session: Session, worker: Worker, now: float | None = None) -> None:
    now = time.time() if now is None else now
    worker.last_seen_at = now
    if worker.state != WorkerState.idle:
        worker.state = WorkerState.idle
        _emit(session, "worker", None, worker_id=worker.id, state=worker.state)


def set_worker_enabled(session: Session, worker_id: str, enabled: bool) -> Worker:
    """Disable (drain) or enable a worker: a disabled worker finishes its task and then
    gets no more until it is enabled again."""
    worker = session.get(Worker, worker_id, with_for_update=True)
    if worker is None:
        raise NotFoundError(f"no worker {worker_id!r}")
    worker.enabled = enabled
    _emit(session, "worker", None, worker_id=worker.id, state=worker.state, enabled=enabled)
    return worker


def worker_offline(session: Session, worker: Worker, now: float | None = None) -> None:
    if worker.state != WorkerState.offline:
        worker.state = WorkerState.offline
        worker.warm_job_id = None
        _emit(session, "worker", None, worker_id=worker.id, state=worker.state)
