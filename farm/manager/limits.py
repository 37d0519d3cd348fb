"""Bounded work: how big a job this farm takes, checked before anything is written.

The spec's own bounds (farm/job/spec.py) are what any farm could run; these are the
server's settings (FarmConfig, `tessera serve --max-...`), so a typo (`1-100000` frames of
64 tiles each, 10 million samples) is a 422 naming the limit rather than hours of queue
and a database of task rows. The count of queued tasks is checked without a lock, so two
submissions at the same instant may both pass it: it bounds the queue, not to the row.
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from tessera.farm.errors import LimitExceededError
from tessera.farm.job.spec import JobSpec, SplitMode
from tessera.farm.manager.config import FarmConfig
from tessera.farm.state_machine.states import TaskState
from tessera.farm.store.db import Task


def task_count(spec: JobSpec, frames: int) -> int:
    """How many tasks `farm/job/split.py` will cut the job into, without cutting it."""
    split = spec.split
    if split.mode is SplitMode.frames:
        return -(-frames // split.chunk_size)
    if split.mode is SplitMode.tiles:
        return frames * split.tiles_x * split.tiles_y
    return frames * len(split.passes or [])


def check_spec(spec: JobSpec, config: FarmConfig) -> int:
    """LimitExceededError if the job is bigger than this farm takes; else its task count."""
    frames = len(spec.frame_list())
    if frames > config.max_frames_per_job:
        raise LimitExceededError(f"the job has {frames} frames; this farm takes at most {config.max_frames_per_job} "
                                 "per job (tessera serve --max-frames-per-job)",
                                 detail={"limit": "max_frames_per_job", "value": frames,
                                         "max": config.max_frames_per_job})
    tasks = task_count(spec, frames)
    if tasks > config.max_tasks_per_job:
        raise LimitExceededError(f"the job has {tasks} tasks; this farm takes at most {config.max_tasks_per_job} "
                                 "per job (tessera serve --max-tasks-per-job)",
                                 detail={"limit": "max_tasks_per_job", "value": tasks,
                                         "max": config.max_tasks_per_job})
    resolution = spec.overrides.resolution
    if resolution is not None and max(resolution) > config.max_resolution:
        raise LimitExceededError(f"resolution {resolution[0]}x{resolution[1]} is over this farm's limit of "
                                 f"{config.max_resolution} pixels a side (tessera serve --max-resolution)",
                                 detail={"limit": "max_resolution", "value": max(resolution),
                                         "max": config.max_resolution})
    samples = max(spec.overrides.samples or 0, sum(spec.split.passes or []))
    if samples > config.max_samples:
        raise LimitExceededError(f"{samples} samples per pixel is over this farm's limit of {config.max_samples} "
                                 "(tessera serve --max-samples)",
                                 detail={"limit": "max_samples", "value": samples, "max": config.max_samples})
    return tasks


def check_queue(session: Session, tasks: int, config: FarmConfig) -> None:
    """LimitExceededError if `tasks` more would put the farm's queue over its limit."""
    queued = session.scalar(select(func.count()).select_from(Task).where(Task.state == TaskState.queued)) or 0
    if queued + tasks > config.max_queued_tasks:
        raise LimitExceededError(f"{queued} tasks are queued on this farm; {tasks} more would pass its limit of "
                                 f"{config.max_queued_tasks} (tessera serve --max-queued-tasks)",
                                 detail={"limit": "max_queued_tasks", "value": queued + tasks,
                                         "max": config.max_queued_tasks})
