"""Submissions are written in bounded batches (issue 16): a job is `submitting`, and
invisible to the scheduler, until its last batch is in; one that dies half-way leaves no
rows behind."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from tessera.farm.errors import InvalidTransitionError
from tessera.farm.job.spec import JobSpec
from tessera.farm.manager import scheduler, submit
from tessera.farm.manager.config import FarmConfig
from tessera.farm.state_machine import jobs
from tessera.farm.state_machine.jobs import add_tasks, open_submission, pause_job
from tessera.farm.state_machine.workers import register_worker
from tessera.farm.store.db import FrameAssembly, Job, Store, Task

STAGE = "/s.usda"


def count(store: Store, table: type, job_id: str) -> int:
    with store.session() as s:
        return s.scalar(select(func.count()).select_from(table).where(table.job_id == job_id)) or 0


def test_a_job_written_in_batches_has_every_task_and_frame(store: Store, tmp_path: Path) -> None:
    config = FarmConfig(data_dir=tmp_path, submit_batch_rows=7)
    spec = JobSpec(name="tiles", stage=STAGE, frames="1-9", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 3})
    job = submit._create(store, spec, STAGE, "me", config)
    assert job.state == "queued" and job.task_count == 54
    assert count(store, Task, job.id) == 54 and count(store, FrameAssembly, job.id) == 9
    with store.session() as s:
        assert sorted(s.scalars(select(Task.index).where(Task.job_id == job.id))) == list(range(54))


def test_a_submission_that_fails_half_way_leaves_nothing(store: Store, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    config = FarmConfig(data_dir=tmp_path, submit_batch_rows=5)

    def broken(*_args: object) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr(submit, "add_frames", broken)
    with pytest.raises(RuntimeError):
        submit._create(store, JobSpec(name="t", stage=STAGE, frames="1-6", split={"mode": "tiles", "tiles_x": 2}),
                       STAGE, "me", config)
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(Job)) == 0
        assert s.scalar(select(func.count()).select_from(Task)) == 0


def test_a_job_being_submitted_is_not_leased_and_a_stale_one_is_removed(store: Store) -> None:
    spec = JobSpec(name="half", stage=STAGE, frames="1-20")
    plans = jobs.plan_tasks(spec)
    with store.session() as s:
        job = open_submission(s, spec, stage_path=STAGE, submitted_by="me", task_count=len(plans),
                              now=time.time() - 600)
        add_tasks(s, job.id, plans[:10], time.time() - 600)
        worker = register_worker(s, name="w", hostname="h", pools=[], tags=[], token_id="t")
    with store.session() as s:
        assert scheduler.lease_next(s, s.get(type(worker), worker.id), lease_seconds=30) is None
        with pytest.raises(InvalidTransitionError, match="still being submitted"):
            pause_job(s, job.id)
    assert submit.abandon_stale_submissions(store, older_than=120) == 1
    assert count(store, Task, job.id) == 0
    with store.session() as s:
        assert s.get(Job, job.id) is None
