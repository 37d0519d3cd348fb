"""The state machine's narrow interface to the store: every query and bulk update a
transition makes, and nothing else.

The transitions (jobs, tasks, workers, frames, blocklist) decide; this module reads and
writes rows for them, as Flamenco's task state machine calls its PersistenceService
rather than writing SQL. Reads of rows a transition changes take a row lock (FOR UPDATE
on PostgreSQL), so two service replicas never apply two transitions to one row at once.

Lock order, so that two transactions never wait on each other (PostgreSQL's
DeadlockDetected): a worker, then tasks, then their job, then the job's frames. Row locks
are FOR NO KEY UPDATE (`key_share=True`): inserting a row that references a job (an
output, a log line) takes a KEY SHARE lock on the job, which FOR UPDATE waits for, so
two reports of one job each held one and waited for the other's; no transition changes a
key, and NO KEY UPDATE still excludes every other transition. A
transition that finds a row it needs out of order takes it only if it is free
(`worker_if_free`), or locks the later rows first (cancel and pause lock the job's tasks
before the job).
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Iterable
from typing import Any

from sqlalchemy import delete, exists, func, insert, select, update
from sqlalchemy.orm import Session

from tessera.farm.errors import NotFoundError
from tessera.farm.state_machine.states import WorkerState
from tessera.farm.store.db import (
    Blocklist,
    Event,
    FrameAssembly,
    Job,
    JobDependency,
    LogChunk,
    Output,
    Task,
    TaskFailure,
    Worker,
)


def new_id() -> str:
    return secrets.token_hex(8)


def emit(session: Session, kind: str, job_id: str | None, task_id: str | None = None, **data: Any) -> None:
    """Append to the change feed, in the transaction of the change it reports."""
    session.add(Event(at=time.time(), kind=kind, job_id=job_id, task_id=task_id, data=data))


def job(session: Session, job_id: str, *, lock: bool = False) -> Job:
    if lock:
        row = session.scalars(select(Job).where(Job.id == job_id).with_for_update(key_share=True)
                              .execution_options(populate_existing=True)).one_or_none()
    else:
        row = session.get(Job, job_id)  # no SQL when this session already loaded the job
    if row is None:
        raise NotFoundError(f"no job {job_id!r}")
    return row


def task(session: Session, task_id: str) -> Task:
    """The task, row-locked."""
    row = session.scalars(select(Task).where(Task.id == task_id).with_for_update(key_share=True)).one_or_none()
    if row is None:
        raise NotFoundError(f"no task {task_id!r}")
    return row


def task_job_id(session: Session, task_id: str) -> str:
    """The task's job, read without a lock (to lock the job's tasks in order first)."""
    job_id = session.scalar(select(Task.job_id).where(Task.id == task_id))
    if job_id is None:
        raise NotFoundError(f"no task {task_id!r}")
    return job_id


def worker(session: Session, worker_id: str, *, lock: bool = False) -> Worker | None:
    return session.get(Worker, worker_id, with_for_update={"key_share": True} if lock else None)


def touch_worker(session: Session, worker_id: str, token_id: str, now: float) -> bool:
    """last_seen_at = now for an online worker registered with this token, in one UPDATE;
    False if there is no such worker (the caller takes the full path and its errors)."""
    # Core, on the session's connection: the ORM's bulk UPDATE would first compile an
    # evaluator of the WHERE clause for objects in the session (there are none here), a
    # good part of a heartbeat's CPU.
    workers = Worker.__table__.c
    result = session.connection().execute(update(Worker.__table__).where(
        workers.id == worker_id, workers.token_id == token_id, workers.state != WorkerState.offline,
    ).values(last_seen_at=now))
    return (result.rowcount or 0) == 1


def extend_held_lease(session: Session, task_id: str, worker_id: str, lease_id: str, *, expires_at: float,
                      progress: float | None, now: float) -> bool:
    """Extend a lease this worker still holds, in one UPDATE, if the heartbeat changes
    nothing else worth an event (its progress stays within the same whole percent);
    False otherwise, and the caller takes the full path."""
    tasks = Task.__table__.c  # Core, as in touch_worker
    where = [tasks.id == task_id, tasks.worker_id == worker_id, tasks.lease_id == lease_id, tasks.state == "active"]
    values: dict[str, Any] = {"lease_expires_at": expires_at}
    if progress is not None:
        percent = int(progress * 100)
        where += [tasks.progress >= percent / 100, tasks.progress < (percent + 1) / 100]
        values.update(progress=progress, updated_at=now)
    return (session.connection().execute(update(Task.__table__).where(*where).values(**values)).rowcount or 0) == 1


def worker_if_free(session: Session, worker_id: str) -> Worker | None:
    """The worker, row-locked, or None if another transaction holds it (SKIP LOCKED)."""
    return session.scalars(
        select(Worker).where(Worker.id == worker_id).with_for_update(skip_locked=True, key_share=True)
    ).one_or_none()


def worker_named(session: Session, name: str, token_id: str) -> Worker | None:
    """The worker registered under this name with this token, row-locked."""
    return session.scalars(
        select(Worker).where(Worker.name == name, Worker.token_id == token_id).with_for_update(key_share=True)
    ).first()


def add(session: Session, *rows: Any) -> None:
    session.add_all(rows)


def insert_rows(session: Session, table: type[Any], rows: list[dict[str, Any]]) -> None:
    """Many new rows in one executemany, below the ORM's unit of work (a submission's
    tasks: as ORM objects, 256,000 of them took most of a minute)."""
    if rows:
        session.connection().execute(insert(table.__table__), rows)


def touch_job(session: Session, job_id: str, now: float) -> None:
    session.execute(update(Job).where(Job.id == job_id).values(updated_at=now))


def flush(session: Session) -> None:
    """Write pending rows now: inserts that later rows reference, or changes a following
    query must see."""
    session.flush()


def job_has_task_in(session: Session, job_id: str, state: str) -> bool:
    """One index probe on ix_tasks_state_job, however many tasks the job has."""
    return bool(session.scalar(select(exists().where(Task.job_id == job_id, Task.state == state))))


def count_tasks_in(session: Session, job_id: str, state: str) -> int:
    return session.scalar(select(func.count()).select_from(Task)
                          .where(Task.job_id == job_id, Task.state == state)) or 0


def job_tasks_in(session: Session, job_id: str, states: Iterable[str]) -> list[Task]:
    """The job's tasks in these states, row-locked."""
    return list(session.scalars(
        select(Task).where(Task.job_id == job_id, Task.state.in_(list(states))).order_by(Task.index)
        .with_for_update(key_share=True)
    ))


def lock_job_tasks_in(session: Session, job_id: str, states: Iterable[str]) -> None:
    """Row-lock the job's tasks in these states, in index order, without loading them."""
    session.execute(select(Task.id).where(Task.job_id == job_id, Task.state.in_(list(states)))
                    .order_by(Task.index).with_for_update(key_share=True)).all()


def cancel_queued_tasks(session: Session, job_id: str, now: float) -> int:
    """The job's queued tasks → cancelled in one UPDATE (tasks that never ran: no lease to
    drop, no attempt to count); returns how many."""
    result = session.execute(update(Task).where(Task.job_id == job_id, Task.state == "queued")
                             .values(state="cancelled", finished_at=now, updated_at=now)
                             .execution_options(synchronize_session=False))
    return result.rowcount or 0


def frame_tasks_in(session: Session, job_id: str, frame: int, state: str) -> list[Task]:
    """The tasks (tiles or passes) of one frame in this state, row-locked."""
    return list(session.scalars(
        select(Task).where(Task.job_id == job_id, Task.frame_key == frame, Task.state == state)
        .order_by(Task.index).with_for_update(key_share=True)
    ))


def worker_tasks_in(session: Session, worker_id: str, state: str) -> list[Task]:
    """The tasks this worker holds in this state, row-locked."""
    return list(session.scalars(
        select(Task).where(Task.worker_id == worker_id, Task.state == state).with_for_update(key_share=True)
    ))


def frame(session: Session, job_id: str, frame: int) -> FrameAssembly | None:
    """The frame's assembly record, row-locked."""
    return session.get(FrameAssembly, (job_id, frame), with_for_update={"key_share": True})


def frame_state_counts(session: Session, job_id: str) -> dict[str, int]:
    rows = session.execute(
        select(FrameAssembly.state, func.count()).where(FrameAssembly.job_id == job_id)
        .group_by(FrameAssembly.state)
    )
    return {state: count for state, count in rows}


def set_frame_states(session: Session, job_id: str, *, to: str, now: float, among: Iterable[str] | None = None,
                     frame: int | None = None, message: str | None = None) -> None:
    """Move the job's frames (or one frame) that are in `among` (default: any state) to `to`."""
    query = update(FrameAssembly).where(FrameAssembly.job_id == job_id)
    if among is not None:
        query = query.where(FrameAssembly.state.in_(list(among)))
    if frame is not None:
        query = query.where(FrameAssembly.frame == frame)
    values: dict[str, Any] = {"state": to, "updated_at": now}
    if message is not None:
        values["message"] = message
    session.execute(query.values(**values))


def tasks_failed_by(session: Session, job_id: str, worker_id: str, *, excluding: tuple[str, ...]) -> int:
    """How many different tasks of the job failed on this worker."""
    return session.scalar(
        select(func.count(func.distinct(TaskFailure.task_id))).where(
            TaskFailure.job_id == job_id, TaskFailure.worker_id == worker_id,
            TaskFailure.reason.not_in(excluding),
        )
    ) or 0


def is_blocklisted(session: Session, job_id: str, worker_id: str) -> bool:
    return session.get(Blocklist, (job_id, worker_id)) is not None


def other_available_workers(session: Session, job_id: str, worker_id: str) -> int:
    """Workers other than this one that are online and not blocklisted from the job."""
    return session.scalar(
        select(func.count()).select_from(Worker).where(
            Worker.id != worker_id, Worker.state != WorkerState.offline,
            Worker.id.not_in(select(Blocklist.worker_id).where(Blocklist.job_id == job_id)),
        )
    ) or 0


def clear_blocklist(session: Session, job_id: str) -> None:
    session.execute(delete(Blocklist).where(Blocklist.job_id == job_id))


def delete_some_tasks(session: Session, job_id: str, limit: int) -> int:
    """Delete up to `limit` of the job's tasks with their logs and failures; returns how
    many went (a big job is removed in bounded transactions, like it was written)."""
    ids = list(session.scalars(select(Task.id).where(Task.job_id == job_id).limit(limit)))
    if ids:
        for table in (LogChunk, TaskFailure):
            session.execute(delete(table).where(table.task_id.in_(ids)))
        session.execute(delete(Task).where(Task.id.in_(ids)))
    return len(ids)


def stale_submissions(session: Session, before: float) -> list[str]:
    """Jobs still `submitting` whose last batch was written before `before`: their
    submitter died (or the service was killed) half-way."""
    return list(session.scalars(select(Job.id).where(Job.state == "submitting", Job.updated_at < before)))


def delete_job_rows(session: Session, row: Job) -> None:
    """The job and every row recorded about it."""
    task_ids = select(Task.id).where(Task.job_id == row.id)
    for table in (LogChunk, TaskFailure):
        session.execute(delete(table).where(table.task_id.in_(task_ids)))
    for table in (Task, Output, FrameAssembly, Blocklist):
        session.execute(delete(table).where(table.job_id == row.id))
    session.execute(delete(JobDependency).where((JobDependency.job_id == row.id)
                                                | (JobDependency.depends_on == row.id)))
    session.delete(row)

