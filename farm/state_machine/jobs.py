"""Job transitions: submission, pause and resume, cancel, retry, priority, deletion.

Every transition appends an `Event` (the SSE feed) in the same transaction as the
change, so the feed never shows a state the database does not have.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from sqlalchemy.orm import Session

from tessera.farm.errors import InvalidTransitionError
from tessera.farm.job.spec import JobSpec
from tessera.farm.job.split import TaskPlan, plan_tasks
from tessera.farm.state_machine import dependencies, persistence
from tessera.farm.state_machine.frames import cancel_frames, reopen_frames
from tessera.farm.state_machine.settle import set_job_state, settle_job
from tessera.farm.state_machine.states import FrameState, JobState, TaskState
from tessera.farm.state_machine.tasks import drop_lease, requeue_fresh, task_changed
from tessera.farm.store.db import FrameAssembly, Job, Task


def create_job(
    session: Session,
    spec: JobSpec,
    *,
    stage_path: str,
    submitted_by: str,
    now: float | None = None,
) -> Job:
    """A new job with all its tasks queued, in one transaction (small jobs, tests; the
    service writes big ones in batches through the three steps below)."""
    now = time.time() if now is None else now
    plans = plan_tasks(spec)
    job = open_submission(session, spec, stage_path=stage_path, submitted_by=submitted_by,
                          task_count=len(plans), now=now)
    add_tasks(session, job.id, plans, now)
    add_frames(session, job.id, frame_keys(plans), now)
    return finish_submission(session, job.id, now)


def open_submission(session: Session, spec: JobSpec, *, stage_path: str, submitted_by: str, task_count: int,
                    now: float | None = None) -> Job:
    """→ submitting: the job's row, before its tasks; no worker sees it yet. Its
    dependencies are checked (DependencyError) and recorded with it."""
    now = time.time() if now is None else now
    depends_on = dependencies.check(session, None, spec.depends_on)
    job = Job(
        id=persistence.new_id(), name=spec.name, state=JobState.submitting, priority=spec.priority,
        pool=spec.pool, tags=sorted(set(spec.tags)), spec=spec.model_dump(mode="json"),
        stage_path=stage_path, bundle_hash=spec.bundle, submitted_by=submitted_by,
        message="", task_count=task_count, created_at=now, updated_at=now,
    )
    persistence.add(session, job)
    persistence.flush(session)  # no ORM relationships: insert the job before rows that reference it
    dependencies.insert(session, job.id, depends_on, now)
    return job


def add_tasks(session: Session, job_id: str, plans: Sequence[TaskPlan], now: float) -> None:
    """Queued tasks of a submitting job (one batch of them)."""
    persistence.insert_rows(session, Task, [
        {"id": persistence.new_id(), "job_id": job_id, "index": plan.index, "name": plan.name,
         "frames": plan.frames, "payload": plan.payload, "frame_key": plan.frame_key, "state": TaskState.queued,
         "attempts": 0, "progress": 0.0, "last_error": "", "updated_at": now}
        for plan in plans
    ])
    persistence.touch_job(session, job_id, now)  # a submission that stops here is found stale by the sweep


def frame_keys(plans: Sequence[TaskPlan]) -> list[int]:
    """The frames a tile or sample-pass job assembles."""
    return sorted({p.frame_key for p in plans if p.frame_key is not None})


def add_frames(session: Session, job_id: str, frames: Sequence[int], now: float) -> None:
    """Pending frame assemblies of a submitting job (one batch of them)."""
    persistence.insert_rows(session, FrameAssembly, [
        {"job_id": job_id, "frame": frame, "state": FrameState.pending, "message": "", "updated_at": now}
        for frame in frames
    ])


def finish_submission(session: Session, job_id: str, now: float | None = None) -> Job:
    """submitting → queued (workers may lease its tasks now), or waiting while a job it
    depends on is unfinished. InvalidTransitionError if one failed meanwhile."""
    now = time.time() if now is None else now
    deps = dependencies.lock_for_gate(session, job_id)
    job = persistence.job(session, job_id, lock=True)
    if job.state != JobState.submitting:
        raise InvalidTransitionError(f"job {job_id} is {job.state}, not being submitted")
    job.state = dependencies.gate(session, job, deps)
    job.updated_at = now
    persistence.emit(session, "job", job.id, state=job.state, message="submitted", name=job.name)
    persistence.flush(session)
    return job


def _refuse_while_submitting(job: Job) -> None:
    if job.state == JobState.submitting:
        raise InvalidTransitionError(f"job {job.id} is still being submitted")


def pause_job(session: Session, job_id: str, now: float | None = None, *, stop_running: bool = False) -> Job:
    """Stop leasing the job's tasks. Tasks already running finish, or with `stop_running`
    go back to the queue without spending a retry (their workers stop the render at the
    next heartbeat: the machines are wanted elsewhere now)."""
    now = time.time() if now is None else now
    running = persistence.job_tasks_in(session, job_id, [TaskState.active]) if stop_running else []  # lock order
    job = persistence.job(session, job_id, lock=True)
    _refuse_while_submitting(job)
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; only a live job can be paused")
    set_job_state(session, job, JobState.paused, now)
    if stop_running:
        for task in running:
            task.state = TaskState.queued
            drop_lease(task)
            task_changed(session, task, now, message="requeued by pause")
    return job


def resume_job(session: Session, job_id: str, now: float | None = None) -> Job:
    now = time.time() if now is None else now
    deps = dependencies.lock_for_gate(session, job_id)
    job = persistence.job(session, job_id, lock=True)
    if job.state != JobState.paused:
        raise InvalidTransitionError(f"job {job_id} is {job.state}, not paused")
    job.state = dependencies.gate(session, job, deps) if job.started_at is None else JobState.active
    settle_job(session, job, now)
    persistence.emit(session, "job", job.id, state=job.state, message="resumed")
    return job


def cancel_job(session: Session, job_id: str, now: float | None = None) -> Job:
    """Cancel every unfinished task. Workers running one learn it at their next heartbeat
    (LeaseLostError) and stop the render: SIGTERM, a grace period, then SIGKILL."""
    now = time.time() if now is None else now
    unfinished = persistence.job_tasks_in(session, job_id, [TaskState.queued, TaskState.active])  # lock order
    job = persistence.job(session, job_id, lock=True)
    _refuse_while_submitting(job)
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is already {job.state}")
    for task in unfinished:
        task.state = TaskState.cancelled
        task.lease_id = None
        task.lease_expires_at = None
        task.finished_at = now
        task_changed(session, task, now)
    cancel_frames(session, job_id, now)
    set_job_state(session, job, JobState.cancelled, now, "cancelled")
    return job


def retry_job(session: Session, job_id: str, now: float | None = None) -> Job:
    """Requeue every failed or cancelled task with fresh retries (the wrangler's
    "requeue failed"); clears the job's blocklist since the cause may be fixed. A job that
    never started waits again for its unfinished dependencies; one of them failed or
    cancelled refuses the retry (InvalidTransitionError)."""
    now = time.time() if now is None else now
    deps = dependencies.lock_for_gate(session, job_id)
    job = persistence.job(session, job_id, lock=True)
    if job.state not in (JobState.failed, JobState.cancelled, JobState.active, JobState.paused, JobState.queued,
                         JobState.waiting):
        raise InvalidTransitionError(f"job {job_id} is {job.state}; nothing to retry")
    tasks = persistence.job_tasks_in(session, job_id, [TaskState.failed, TaskState.cancelled])
    if not tasks:
        raise InvalidTransitionError(f"job {job_id} has no failed or cancelled tasks")
    for task in tasks:
        requeue_fresh(session, task, now)
    reopen_frames(session, job_id, now)
    persistence.clear_blocklist(session, job_id)
    if job.state != JobState.paused:  # a paused job stays paused with its tasks requeued
        job.state = JobState.active if job.started_at else dependencies.gate(session, job, deps)
    job.message = ""
    persistence.emit(session, "job", job.id, state=job.state, message=f"requeued {len(tasks)} task(s)")
    settle_job(session, job, now)
    return job


def set_priority(session: Session, job_id: str, priority: int, now: float | None = None) -> Job:
    """Change a live job's priority (takes effect at the next lease)."""
    now = time.time() if now is None else now
    job = persistence.job(session, job_id, lock=True)
    _refuse_while_submitting(job)
    if not 0 <= priority <= 100:
        raise InvalidTransitionError(f"priority {priority} is outside 0-100")
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; its priority no longer matters")
    job.priority = priority
    job.spec = {**job.spec, "priority": priority}
    job.updated_at = now
    persistence.emit(session, "job", job.id, state=job.state, message=f"priority {priority}", priority=priority)
    return job


def set_pool(session: Session, job_id: str, pool: str, now: float | None = None) -> Job:
    """Move a live job to another pool (its queued tasks go to that pool's workers from the
    next lease; running ones finish where they are)."""
    now = time.time() if now is None else now
    job = persistence.job(session, job_id, lock=True)
    _refuse_while_submitting(job)
    if job.state in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; its pool no longer matters")
    job.pool = pool
    job.spec = {**job.spec, "pool": pool}
    job.updated_at = now
    persistence.emit(session, "job", job.id, state=job.state, message=f"pool {pool}", pool=pool)
    return job


def archive_job(session: Session, job_id: str, archived: bool = True, now: float | None = None) -> Job:
    """Archive (or bring back) a finished job: it keeps everything, tasks, logs and frames,
    and leaves the job lists unless they ask for archived jobs."""
    now = time.time() if now is None else now
    job = persistence.job(session, job_id, lock=True)
    if job.state not in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; only a finished job can be archived")
    job.archived_at = now if archived else None
    job.updated_at = now
    persistence.emit(session, "job", job.id, state=job.state, message="archived" if archived else "unarchived")
    return job


def delete_job(session: Session, job_id: str) -> None:
    """Remove a finished job and everything recorded about it (the caller removes its
    folder). Live jobs must be cancelled first, so no worker is left holding a lease."""
    job = persistence.job(session, job_id, lock=True)
    if job.state not in JobState.terminal:
        raise InvalidTransitionError(f"job {job_id} is {job.state}; cancel it before deleting it")
    persistence.delete_job_rows(session, job)
    persistence.emit(session, "job", job_id, state="deleted", message="deleted")
