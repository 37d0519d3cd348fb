"""Read side of the dashboard: what a task list shows beside each task (its worker's
name, how many times it ran), the frames rendered last, farm-wide, and the jobs at
either end of a job's dependencies."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from tessera.farm.errors import NotFoundError
from tessera.farm.state_machine.states import TaskState
from tessera.farm.store.db import Job, JobDependency, Output, Task, TaskFailure, Worker


def worker_names(session: Session, worker_ids: set[str]) -> dict[str, str]:
    ids = {w for w in worker_ids if w}
    if not ids:
        return {}
    return dict(session.execute(select(Worker.id, Worker.name).where(Worker.id.in_(ids))).all())


def task_workers(session: Session, tasks: Sequence[Task]) -> dict[str, str]:
    """The name of the worker of each task: the one running it or that completed it, else
    (a failed or requeued task forgets its worker) the one its last failed attempt ran on."""
    ids = {t.id: t.worker_id for t in tasks}
    orphans = [t.id for t in tasks if not t.worker_id]
    for start in range(0, len(orphans), 500):
        for task_id, worker_id in session.execute(
                select(TaskFailure.task_id, TaskFailure.worker_id)
                .where(TaskFailure.task_id.in_(orphans[start:start + 500])).order_by(TaskFailure.id)):
            ids[task_id] = worker_id or ids[task_id]
    names = worker_names(session, {w for w in ids.values() if w})
    return {task_id: names.get(w, w) for task_id, w in ids.items() if w}


def task_runs(session: Session, tasks: Sequence[Task]) -> dict[str, int]:
    """Times each task was run: its failed attempts on record (every one, including those
    before a retry reset `attempts`) plus the run under way or the one that completed.
    `Task.attempts` counts only the failures that spend retries, so a task that rendered
    once shows 0 there."""
    ids = [t.id for t in tasks]
    failed: dict[str, int] = {}
    for start in range(0, len(ids), 500):
        chunk = ids[start:start + 500]
        failed.update(session.execute(select(TaskFailure.task_id, func.count()).where(
            TaskFailure.task_id.in_(chunk)).group_by(TaskFailure.task_id)).all())
    return {t.id: failed.get(t.id, 0) + (1 if t.state in (TaskState.active, TaskState.completed) else 0)
            for t in tasks}


def recent_outputs(session: Session, limit: int) -> list[tuple[Output, str]]:
    """The finished frames stored last over the whole farm, newest first, with their job's name."""
    rows = session.execute(select(Output, Job.name).join(Job, Job.id == Output.job_id)
                           .where(Output.kind == "frame").order_by(Output.id.desc()).limit(limit)).all()
    return [(o, name) for o, name in rows]


def task_of_frame(session: Session, job_id: str, frame: int) -> Task:
    """The task that rendered `frame` of a job: the one its stored frame names, else (an
    assembled tile or pass frame) the first of the frame's tasks."""
    task_id = session.scalar(select(Output.task_id).where(Output.job_id == job_id, Output.frame == frame,
                                                          Output.kind == "frame", Output.task_id.is_not(None))
                             .order_by(Output.id.desc()).limit(1))
    if task_id is None:
        task_id = session.scalar(select(Task.id).where(Task.job_id == job_id, Task.frame_key == frame)
                                 .order_by(Task.index).limit(1))
    task = session.get(Task, task_id) if task_id else None
    if task is None:
        raise NotFoundError(f"job {job_id} has no task that rendered frame {frame}")
    return task


@dataclass(frozen=True)
class JobLink:
    """A job at the other end of a dependency edge, as a job's page lists it."""

    id: str
    name: str
    state: str


def job_links(session: Session, job_ids: Sequence[str]) -> dict[str, tuple[list[JobLink], list[JobLink]]]:
    """Each job's dependencies (the jobs it waits for) and dependents (the jobs waiting for
    it), in two queries for a page of jobs."""
    out: dict[str, tuple[list[JobLink], list[JobLink]]] = {j: ([], []) for j in job_ids}
    if not job_ids:
        return out
    ids = list(job_ids)
    for side, mine, other in ((0, JobDependency.job_id, JobDependency.depends_on),
                              (1, JobDependency.depends_on, JobDependency.job_id)):
        rows = session.execute(select(mine, Job.id, Job.name, Job.state).join(Job, Job.id == other)
                               .where(mine.in_(ids)).order_by(Job.created_at))
        for job_id, link_id, name, state in rows:
            out[job_id][side].append(JobLink(link_id, name, state))
    return out
