"""Task transitions: leasing, heartbeats, completion, failure and retries.

A lease is fenced by `lease_id`: a worker must present the lease id it was given, so a
worker that lost its lease (expired, cancelled, re-assigned) gets LeaseLostError and
stops its copy; there is never a second live copy of a task.
"""

from __future__ import annotations

import secrets
import time
from typing import Any

from sqlalchemy.orm import Session

from tessera.farm.errors import InvalidTransitionError, LeaseLostError
from tessera.farm.state_machine import dependencies, persistence
from tessera.farm.state_machine.blocklist import maybe_blocklist
from tessera.farm.state_machine.frames import cancel_frames, fail_frame, reopen_frame
from tessera.farm.state_machine.settle import set_job_state, settle_job
from tessera.farm.state_machine.states import JobState, TaskState, WorkerState
from tessera.farm.store.db import Job, Task, TaskFailure, Worker


def held_task(session: Session, task_id: str, worker_id: str, lease_id: str) -> Task:
    """The task (row-locked), if this worker still holds this lease; else LeaseLostError.
    Every worker report about a task goes through this one check."""
    task = persistence.task(session, task_id)
    if task.state != TaskState.active or task.worker_id != worker_id or task.lease_id != lease_id:
        why = {
            TaskState.cancelled: "the task was cancelled",
            TaskState.queued: "the task was requeued (its lease expired, or its job was paused)",
        }.get(task.state, f"the task is {task.state} and leased elsewhere")
        raise LeaseLostError(f"worker {worker_id} no longer holds task {task_id}: {why}")
    return task


def task_changed(session: Session, task: Task, now: float, **extra: Any) -> None:
    task.updated_at = now
    persistence.emit(session, "task", task.job_id, task.id, state=task.state, attempts=task.attempts,
               worker_id=task.worker_id, progress=task.progress, **extra)


def drop_lease(task: Task) -> None:
    """Forget the task's worker and lease, and its progress under that lease."""
    task.worker_id = None
    task.lease_id = None
    task.lease_expires_at = None
    task.progress = 0.0


def requeue_fresh(session: Session, task: Task, now: float) -> None:
    """→ queued with its retries restored (the wrangler's retry)."""
    task.state = TaskState.queued
    task.attempts = 0
    drop_lease(task)
    task.finished_at = None
    task.last_error = ""
    task_changed(session, task, now, message="requeued")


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
    task_changed(session, task, now)
    job = persistence.job(session, task.job_id)
    if job.state != JobState.active:  # only the first lease of a job changes its state
        settle_job(session, job, now)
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
            persistence.emit(session, "progress", task.job_id, task.id, progress=progress)
    return task


def renew_lease_quickly(session: Session, task_id: str, worker_id: str, token_id: str, lease_id: str, *,
                        progress: float | None, lease_seconds: float, now: float | None = None) -> float | None:
    """The common heartbeat in two UPDATEs and no row loaded (the worker's row, then the
    task's: the lock order): an online worker renewing a lease it holds, its progress in
    the same whole percent. Returns the new expiry, or None when anything else applies
    (the caller then runs `renew_lease`, which decides and raises)."""
    now = time.time() if now is None else now
    if progress is not None:
        progress = min(max(float(progress), 0.0), 1.0)
    expires = now + lease_seconds
    if not persistence.touch_worker(session, worker_id, token_id, now):
        return None
    if not persistence.extend_held_lease(session, task_id, worker_id, lease_id, expires_at=expires,
                                         progress=progress, now=now):
        return None
    return expires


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
    task_changed(session, task, now)
    settle_job(session, persistence.job(session, task.job_id, lock=True), now)
    return task


def fail_task(
    session: Session, task_id: str, worker_id: str, lease_id: str, *,
    reason: str, message: str, now: float | None = None,
) -> Task:
    """active → queued (to be retried, preferably elsewhere) or failed (retries spent)."""
    now = time.time() if now is None else now
    if reason in JOB_REASONS:  # the job's other tasks are ended too: lock them first, in index order
        persistence.lock_job_tasks_in(session, persistence.task_job_id(session, task_id),
                                      [TaskState.queued, TaskState.active])
    task = held_task(session, task_id, worker_id, lease_id)
    record_failure(session, task, worker_id, reason, message, now)
    return task


def release_task(session: Session, task_id: str, worker_id: str, lease_id: str, now: float | None = None) -> Task:
    """active → queued without spending a retry: the worker is shutting down cleanly."""
    now = time.time() if now is None else now
    task = held_task(session, task_id, worker_id, lease_id)
    task.state = TaskState.queued
    drop_lease(task)
    task_changed(session, task, now, message="released by a worker shutting down")
    settle_job(session, persistence.job(session, task.job_id, lock=True), now)
    return task


def expire_lease(session: Session, task: Task, now: float | None = None) -> None:
    """active → queued|failed: the worker went silent past its lease."""
    now = time.time() if now is None else now
    if task.state != TaskState.active:
        raise InvalidTransitionError(f"task {task.id} is {task.state}, not active")
    worker_id = task.worker_id
    record_failure(session, task, worker_id, "lease-expired",
                   f"worker {worker_id} stopped heartbeating; lease expired", now)


def time_out_task(session: Session, task: Task, now: float | None = None) -> None:
    """active → queued|failed: ran longer than the job's task_timeout. The worker learns
    it at its next heartbeat and kills the render."""
    now = time.time() if now is None else now
    if task.state != TaskState.active:
        raise InvalidTransitionError(f"task {task.id} is {task.state}, not active")
    limit = persistence.job(session, task.job_id).spec.get("task_timeout")
    record_failure(session, task, task.worker_id, "timeout", f"task ran longer than {limit} s", now)


# A failure of the stage itself (it does not open, a camera is missing, a render setting
# is invalid): every attempt anywhere would fail the same way, so the task fails at once.
# `stage`: the worker saw it while opening the stage for rendering, before any frame was
# asked for (farm/worker/render_runner.py), so it holds for every task of the job, and
# the whole job fails at once; `scene` is a frame's own (a setting refused at that time).
FINAL_REASONS = frozenset({"scene", "stage"})
JOB_REASONS = frozenset({"stage"})


def record_failure(session: Session, task: Task, worker_id: str | None, reason: str, message: str, now: float) -> None:
    """active → queued|failed: one failed attempt, counted against the task's retries and
    towards its worker's blocklisting; a FINAL_REASONS failure fails the task at once and
    counts against no worker."""
    job = persistence.job(session, task.job_id, lock=True)
    persistence.add(session, TaskFailure(task_id=task.id, job_id=task.job_id, worker_id=worker_id,
                                   reason=reason, message=message[-4000:], at=now))
    task.attempts += 1
    task.last_error = f"{reason}: {message}"[-4000:]
    drop_lease(task)
    max_retries = int(job.spec.get("max_retries", 3))
    final = reason in FINAL_REASONS
    task.state = TaskState.failed if final or task.attempts > max_retries else TaskState.queued
    if task.state == TaskState.failed:
        task.finished_at = now
        if task.frame_key is not None:
            fail_frame(session, job.id, task.frame_key, f"task {task.id} failed", now)
    task_changed(session, task, now, reason=reason, message=message[-500:])
    if worker_id is not None:
        if not final:
            maybe_blocklist(session, job, worker_id, now)
        # The worker's row comes before the task's in the lock order, and this transaction
        # holds the task: take the worker only if nobody holds it (its next request
        # sets its state anyway), never wait for it.
        worker = persistence.worker_if_free(session, worker_id)
        if worker is not None and worker.state == WorkerState.busy:
            worker.state = WorkerState.idle
    if reason in JOB_REASONS and job.state not in JobState.terminal:
        fail_job_at_once(session, job, message, now)
    else:
        settle_job(session, job, now)


def fail_job_at_once(session: Session, job: Job, error: str, now: float) -> None:
    """→ failed: the job's other unfinished tasks are cancelled without running (their
    workers stop at the next heartbeat), its pending frames too; the job's message is the
    error. The caller holds those tasks' locks (fail_task). A retry requeues them all."""
    for other in persistence.job_tasks_in(session, job.id, [TaskState.active]):  # a few, one per worker
        other.state = TaskState.cancelled
        drop_lease(other)
        other.finished_at = now
        task_changed(session, other, now, message="not run: the job failed")
    persistence.cancel_queued_tasks(session, job.id, now)  # maybe thousands: one UPDATE
    cancel_frames(session, job.id, now)
    set_job_state(session, job, JobState.failed, now, f"every task would fail the same way: {error}"[-4000:])


def retry_task(session: Session, task_id: str, now: float | None = None) -> Task:
    """Requeue one task with fresh retries: a failed or cancelled one, or a completed one
    to render it again. A completed tile or pass brings the rest of its frame with it:
    the parts of an assembled frame are gone, so the frame is rendered and assembled anew."""
    now = time.time() if now is None else now
    task = persistence.task(session, task_id)
    if task.state not in (TaskState.failed, TaskState.cancelled, TaskState.completed):
        raise InvalidTransitionError(f"task {task_id} is {task.state}; it is already queued or running")
    deps = dependencies.lock_for_gate(session, task.job_id)
    job = persistence.job(session, task.job_id, lock=True)
    again = [task]
    if task.frame_key is not None and task.state == TaskState.completed:
        again = persistence.frame_tasks_in(session, job.id, task.frame_key, TaskState.completed)
    for one in again:
        requeue_fresh(session, one, now)
    if task.frame_key is not None:
        reopen_frame(session, job.id, task.frame_key, now)
    if job.state in JobState.terminal:
        job.state = JobState.active if job.started_at else dependencies.gate(session, job, deps)
        job.message = ""
        job.finished_at = None
        persistence.emit(session, "job", job.id, state=job.state, message=f"requeued {len(again)} task(s)")
    settle_job(session, job, now)
    return task
