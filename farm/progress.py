"""Progress roll-up: task fractions to frame and job percentages, and an ETA.

The ETA divides the work left (sum of 1 - progress over unfinished tasks) by the rate
observed so far: the mean render time of completed tasks, spread over the tasks running
at once. With nothing completed yet it extrapolates from running tasks' progress.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from sqlalchemy import select
from sqlalchemy.orm import Session

from farm.db import FrameAssembly, Job, Task
from farm.states import TaskState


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
    tasks = session.scalars(select(Task).where(Task.job_id == job.id)).all()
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
        frames = {f: (p if assembled.get(f) == "done" else min(p, 99.9)) for f, p in frames.items()}
        frames_done = sum(1 for s in assembled.values() if s == "done")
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
