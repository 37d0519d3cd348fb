"""Read side of the farm: listing and filtering jobs, tasks, logs, outputs, events."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from tessera.farm.errors import NotFoundError
from tessera.farm.store.db import Event, Job, LogChunk, Output, Task, TaskFailure, Worker


@dataclass(frozen=True)
class JobFilter:
    state: list[str] | None = None
    pool: str | None = None
    name: str | None = None  # substring
    submitted_by: str | None = None
    limit: int = 100
    offset: int = 0
    archived: bool | None = False  # False: not archived (the default lists), True: only archived, None: all


def list_jobs(session: Session, f: JobFilter) -> tuple[list[Job], int]:
    query = select(Job)
    if f.state:
        query = query.where(Job.state.in_(f.state))
    if f.pool:
        query = query.where(Job.pool == f.pool)
    if f.name:
        query = query.where(Job.name.contains(f.name, autoescape=True))
    if f.submitted_by:
        query = query.where(Job.submitted_by == f.submitted_by)
    if f.archived is not None:
        query = query.where(Job.archived_at.is_not(None) if f.archived else Job.archived_at.is_(None))
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(Job.created_at.desc()).limit(f.limit).offset(f.offset)).all()
    return list(rows), int(total)


def get_job(session: Session, job_id: str) -> Job:
    job = session.get(Job, job_id)
    if job is None:
        raise NotFoundError(f"no job {job_id!r}")
    return job


def get_task(session: Session, task_id: str) -> Task:
    task = session.get(Task, task_id)
    if task is None:
        raise NotFoundError(f"no task {task_id!r}")
    return task


def job_tasks(session: Session, job_id: str, state: list[str] | None = None, *,
              limit: int | None = None, offset: int = 0) -> list[Task]:
    """A job's tasks in index order; `limit` and `offset` page through a big job."""
    get_job(session, job_id)
    query = select(Task).where(Task.job_id == job_id)
    if state:
        query = query.where(Task.state.in_(state))
    query = query.order_by(Task.index).offset(offset)
    if limit is not None:
        query = query.limit(limit)
    return list(session.scalars(query))


def count_job_tasks(session: Session, job_id: str, state: list[str] | None = None) -> int:
    query = select(func.count()).select_from(Task).where(Task.job_id == job_id)
    if state:
        query = query.where(Task.state.in_(state))
    return int(session.scalar(query) or 0)


def task_log(session: Session, task_id: str, after_id: int = 0) -> list[LogChunk]:
    get_task(session, task_id)
    return list(session.scalars(
        select(LogChunk).where(LogChunk.task_id == task_id, LogChunk.id > after_id).order_by(LogChunk.id)
    ))


def task_failures(session: Session, task_id: str) -> list[TaskFailure]:
    return list(session.scalars(select(TaskFailure).where(TaskFailure.task_id == task_id).order_by(TaskFailure.id)))


def job_outputs(session: Session, job_id: str, kind: str | None = "frame") -> list[Output]:
    get_job(session, job_id)
    query = select(Output).where(Output.job_id == job_id)
    if kind:
        query = query.where(Output.kind == kind)
    return list(session.scalars(query.order_by(Output.frame, Output.name)))


def get_output(session: Session, job_id: str, output_id: int) -> Output:
    row = session.get(Output, output_id)
    if row is None or row.job_id != job_id:
        raise NotFoundError(f"job {job_id} has no output {output_id}")
    return row


def events_after(session: Session, after_id: int, job_id: str | None = None, limit: int = 500) -> list[Event]:
    query = select(Event).where(Event.id > after_id)
    if job_id:
        query = query.where(Event.job_id == job_id)
    return list(session.scalars(query.order_by(Event.id).limit(limit)))


def last_event_id(session: Session) -> int:
    return int(session.scalar(select(func.max(Event.id))) or 0)


def workers(session: Session) -> list[Worker]:
    return list(session.scalars(select(Worker).order_by(Worker.registered_at)))
