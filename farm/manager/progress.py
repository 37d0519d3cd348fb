"""Progress roll-up: task fractions to frame and job percentages, and an ETA.

The ETA divides the work left (sum of 1 - progress over unfinished tasks) by the rate
observed so far: the mean render time of completed tasks, spread over the tasks running
at once. With nothing completed yet it extrapolates from running tasks' progress.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from sqlalchemy import case, func, select
from sqlalchemy.orm import Session
from sqlalchemy.sql import ColumnElement

from tessera.farm.job.spec import job_frames
from tessera.farm.state_machine.states import FrameState, TaskState
from tessera.farm.store.db import FrameAssembly, Job, Task


@dataclass
class JobProgress:
    percent: float
    tasks: dict[str, int]
    frames_total: int
    frames_done: int
    eta_seconds: float | None
    frames: dict[int, float] = field(default_factory=dict)  # frame -> percent
    assembly: dict[int, str] = field(default_factory=dict)  # frame -> assembly state (tiles, passes)


def job_progress(session: Session, job: Job, now: float | None = None) -> JobProgress:
    now = time.time() if now is None else now
    # Only the columns the roll-up reads: whole Task rows would decode every payload
    # (measured: 10,000 tasks in 260 ms as rows, 70-90 ms as columns).
    tasks = session.execute(
        select(Task.state, Task.progress, Task.frames, Task.started_at, Task.finished_at).where(Task.job_id == job.id)
    ).all()
    counts = {state: 0 for state in TaskState.all}
    frame_work: dict[int, list[float]] = {}
    durations: list[float] = []
    remaining = 0.0
    running_rates: list[float] = []
    for task in tasks:
        counts[task.state] = counts.get(task.state, 0) + 1
        done = 1.0 if task.state == TaskState.completed else task.progress
        for frame in task.frames:
            frame_work.setdefault(frame, []).append(done)
        if task.state == TaskState.completed and task.started_at is not None and task.finished_at is not None:
            durations.append(task.finished_at - task.started_at)
        if task.state in (TaskState.queued, TaskState.active):
            remaining += 1.0 - task.progress
        if task.state == TaskState.active and task.started_at is not None and task.progress > 0:
            running_rates.append(task.progress / max(now - task.started_at, 1e-3))
    assembled = {
        row.frame: row.state for row in session.scalars(select(FrameAssembly).where(FrameAssembly.job_id == job.id))
    }
    frames = {f: 100.0 * sum(w) / len(w) for f, w in frame_work.items()}
    if assembled:
        frames = {f: (p if assembled.get(f) == FrameState.done else min(p, 99.9)) for f, p in frames.items()}
        frames_done = sum(1 for s in assembled.values() if s == FrameState.done)
    else:
        frames_done = sum(1 for p in frames.values() if p >= 100.0)
    total = len(tasks) or 1
    percent = 100.0 * sum(1.0 if t.state == TaskState.completed else t.progress for t in tasks) / total
    concurrency = max(counts[TaskState.active], 1)
    eta: float | None
    if remaining <= 0:
        eta = 0.0
    elif durations:
        eta = remaining * (sum(durations) / len(durations)) / concurrency
    elif running_rates:
        eta = remaining / (sum(running_rates) / len(running_rates)) / concurrency
    else:
        eta = None
    return JobProgress(percent=round(percent, 2), tasks=counts, frames_total=len(frame_work),
                       frames_done=frames_done, eta_seconds=eta, frames=frames, assembly=assembled)


def jobs_progress(session: Session, jobs: list[Job], now: float | None = None) -> dict[str, JobProgress]:
    """The summary of `job_progress` (no per-frame detail) for many jobs at once, from
    grouped queries: listing a page of big jobs must not load every task row."""
    now = time.time() if now is None else now
    ids = [j.id for j in jobs]
    if not ids:
        return {}
    counts: dict[str, dict[str, int]] = {i: {s: 0 for s in TaskState.all} for i in ids}
    for job_id, state, n in session.execute(
        select(Task.job_id, Task.state, func.count()).where(Task.job_id.in_(ids)).group_by(Task.job_id, Task.state)
    ):
        counts[job_id][state] = int(n)
    active = Task.state == TaskState.active
    unfinished = Task.state.in_([TaskState.queued, TaskState.active])
    completed = Task.state == TaskState.completed
    rows = session.execute(
        select(
            Task.job_id,
            func.sum(case((unfinished, 1.0 - Task.progress), else_=0.0)),
            func.sum(case((active, Task.progress), else_=0.0)),
            func.avg(case((completed & Task.started_at.is_not(None) & Task.finished_at.is_not(None),
                           Task.finished_at - Task.started_at), else_=None)),
            func.avg(case((active & (Task.progress > 0) & Task.started_at.is_not(None),
                           Task.progress / _at_least(now - Task.started_at, 1e-3)), else_=None)),
            func.max(Task.index),
            func.sum(case((completed, 1), else_=0)),
            func.max(case((completed, Task.index), else_=-1)),
        ).where(Task.job_id.in_(ids)).group_by(Task.job_id)
    ).all()
    assembled: dict[str, int] = dict(session.execute(
        select(FrameAssembly.job_id, func.count())
        .where(FrameAssembly.job_id.in_(ids), FrameAssembly.state == FrameState.done)
        .group_by(FrameAssembly.job_id)
    ).all())
    stats = {r[0]: r[1:] for r in rows}
    result: dict[str, JobProgress] = {}
    for job in jobs:
        c = counts[job.id]
        total_tasks = sum(c.values()) or 1
        remaining, active_progress, mean_duration, mean_rate, last_index, done_count, last_done = \
            stats.get(job.id, (0.0, 0.0, None, None, -1, 0, -1))
        remaining, active_progress = float(remaining or 0.0), float(active_progress or 0.0)
        frames = _frame_count(job)
        split = job.spec.get("split") or {}
        if split.get("mode", "frames") != "frames":
            frames_done = int(assembled.get(job.id, 0))
        else:
            chunk = int(split.get("chunk_size") or 1)
            done = int(done_count or 0)
            last_chunk = frames - chunk * int(last_index or 0)
            frames_done = (done - 1) * chunk + last_chunk if last_done == last_index and done else done * chunk
        concurrency = max(c[TaskState.active], 1)
        if remaining <= 0:
            eta: float | None = 0.0
        elif mean_duration is not None:
            eta = remaining * float(mean_duration) / concurrency
        elif mean_rate:
            eta = remaining / float(mean_rate) / concurrency
        else:
            eta = None
        percent = 100.0 * (c[TaskState.completed] + active_progress) / total_tasks
        result[job.id] = JobProgress(percent=round(percent, 2), tasks=c, frames_total=frames,
                                     frames_done=min(frames_done, frames), eta_seconds=eta)
    return result


def _at_least(expression: ColumnElement[float], floor: float) -> ColumnElement[float]:
    """max(expression, floor) in SQL that SQLite and PostgreSQL both speak."""
    return case((expression > floor, expression), else_=floor)


def _frame_count(job: Job) -> int:
    return len(job_frames(job.spec.get("frames", "1")))
