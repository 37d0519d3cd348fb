"""A job's state, derived from its tasks and frames after every change to them."""

from __future__ import annotations

from sqlalchemy.orm import Session

from tessera.farm.state_machine import dependencies, persistence
from tessera.farm.state_machine.states import FrameState, JobState, TaskState
from tessera.farm.store.db import Job


def set_job_state(session: Session, job: Job, state: str, now: float, message: str | None = None) -> None:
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
    persistence.emit(session, "job", job.id, state=state, message=job.message)
    if state in JobState.terminal:
        dependencies.dependency_ended(session, job, now)  # in this transaction: no waiting for a sweep


def settle_job(session: Session, job: Job, now: float) -> None:
    """Derive a job's state from its tasks (and frame assemblies). Runs at every task
    change, so it asks whether a task in a state exists (one index probe) rather than
    counting the job's tasks: counting made each completion cost O(tasks), 2 ms at
    10,000 tasks."""
    if job.state in (JobState.cancelled, JobState.waiting):
        return  # the wrangler's decision; its dependencies' (dependencies.py)
    persistence.flush(session)
    active = persistence.job_has_task_in(session, job.id, TaskState.active)
    queued = not active and persistence.job_has_task_in(session, job.id, TaskState.queued)
    if job.state == JobState.paused and (active or queued):
        return  # a paused job stays paused while anything is left to run
    if active:
        set_job_state(session, job, JobState.active, now)
        return
    if queued:
        set_job_state(session, job, JobState.active if job.started_at is not None else JobState.queued, now)
        return
    frames = persistence.frame_state_counts(session, job.id)  # only once no task is left to run
    failed = persistence.count_tasks_in(session, job.id, TaskState.failed)
    if frames.get(FrameState.pending, 0):
        set_job_state(session, job, JobState.active, now)
    elif failed or frames.get(FrameState.failed, 0):
        message = f"{failed} task(s) failed after their retries" if failed else "frame assembly failed"
        set_job_state(session, job, JobState.failed, now, message)
    else:
        set_job_state(session, job, JobState.completed, now)
