"""The task/job state machine on SQLite and PostgreSQL."""

import time
from pathlib import Path

import pytest
from sqlalchemy import select

from tessera.farm.errors import InvalidTransitionError, LeaseLostError
from tessera.farm.job.spec import JobSpec
from tessera.farm.manager import scheduler
from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.blocklist import BLOCKLIST_THRESHOLD
from tessera.farm.state_machine.frames import frame_assembled
from tessera.farm.state_machine.jobs import (
    cancel_job,
    create_job,
    delete_job,
    pause_job,
    resume_job,
    retry_job,
    set_priority,
)
from tessera.farm.state_machine.tasks import complete_task, fail_task, release_task, renew_lease, retry_task
from tessera.farm.state_machine.workers import register_worker, set_worker_enabled
from tessera.farm.store.db import Blocklist, Event, Job, Store, Task, Worker


def make_job(store: Store, **spec) -> str:  # type: ignore[no-untyped-def]
    with store.session() as s:
        job = create_job(s, JobSpec(name=spec.pop("name", "job"), stage="/s.usda", **spec),
                         stage_path="/s.usda", submitted_by="test")
        return job.id


def make_worker(store: Store, name: str = "w", **kw) -> str:  # type: ignore[no-untyped-def]
    with store.session() as s:
        return register_worker(s, name=name, hostname="h", pools=kw.get("pools", []),
                               tags=kw.get("tags", []), token_id="t").id


def lease(store: Store, worker_id: str, seconds: float = 30.0, now: float | None = None):  # type: ignore[no-untyped-def]
    with store.session() as s:
        got = scheduler.lease_next(s, s.get(Worker, worker_id), lease_seconds=seconds, now=now)
        return None if got is None else (got.task.id, got.lease_id, got.task.name)


def job_state(store: Store, job_id: str) -> str:
    with store.session() as s:
        return s.get(Job, job_id).state


def task_states(store: Store, job_id: str) -> list[str]:
    with store.session() as s:
        return [t.state for t in s.scalars(select(Task).where(Task.job_id == job_id).order_by(Task.index))]


def test_job_completes_when_every_task_completes(store: Store) -> None:
    job = make_job(store, frames="1-3")
    w = make_worker(store)
    assert job_state(store, job) == "queued"
    for _ in range(3):
        task_id, lease_id, _ = lease(store, w)
        assert job_state(store, job) == "active"
        with store.session() as s:
            renew_lease(s, task_id, w, lease_id, progress=0.5, lease_seconds=30)
            complete_task(s, task_id, w, lease_id, render_seconds=1.0)
    assert lease(store, w) is None
    assert job_state(store, job) == "completed"
    with store.session() as s:
        kinds = [e.kind for e in s.scalars(select(Event).where(Event.job_id == job).order_by(Event.id))]
    assert kinds.count("task") == 6 and kinds[0] == "job" and kinds[-1] == "job"  # 3 leases, 3 completions


def test_a_stale_lease_cannot_touch_the_task(store: Store) -> None:
    job = make_job(store)
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w, seconds=1.0)
    with store.session() as s:
        assert scheduler.sweep(s, offline_after=60, now=time.time() + 5).expired == 1
    with store.session() as s, pytest.raises(LeaseLostError, match="requeued"):
        renew_lease(s, task_id, w, lease_id, progress=0.1, lease_seconds=30)
    again = lease(store, w)
    assert again is not None and again[0] == task_id and again[1] != lease_id
    with store.session() as s, pytest.raises(LeaseLostError):
        complete_task(s, task_id, w, lease_id, render_seconds=1.0)
    assert task_states(store, job) == ["active"]


def test_a_task_that_keeps_failing_ends_failed_after_its_retries(store: Store) -> None:
    job = make_job(store, frames="1-2", max_retries=2)
    w = make_worker(store)
    failures = 0
    while (got := lease(store, w)) is not None:
        task_id, lease_id, name = got
        with store.session() as s:
            if name == "frame 1":
                fail_task(s, task_id, w, lease_id, reason="crash", message="segfault")
                failures += 1
            else:
                complete_task(s, task_id, w, lease_id, render_seconds=1.0)
    assert failures == 3  # the first try and two retries
    assert task_states(store, job) == ["failed", "completed"]
    assert job_state(store, job) == "failed"
    with store.session() as s:
        j = s.get(Job, job)
        assert "1 task(s) failed" in j.message


def test_a_worker_failing_repeatedly_on_a_job_is_blocklisted(store: Store) -> None:
    job = make_job(store, frames="1-5", max_retries=10)
    bad, good = make_worker(store, "bad"), make_worker(store, "good")
    for _ in range(BLOCKLIST_THRESHOLD):
        task_id, lease_id, _ = lease(store, bad)
        with store.session() as s:
            fail_task(s, task_id, bad, lease_id, reason="error", message="no GPU driver")
    with store.session() as s:
        assert s.get(Blocklist, (job, bad)) is not None
    assert lease(store, bad) is None
    assert lease(store, good) is not None


def test_a_stages_own_error_fails_the_task_at_once_and_blocklists_no_worker(store: Store) -> None:
    job = make_job(store, frames="1-5", max_retries=10)
    unlucky, other = make_worker(store, "unlucky"), make_worker(store, "other")
    for _ in range(BLOCKLIST_THRESHOLD):
        task_id, lease_id, _ = lease(store, unlucky)
        with store.session() as s:
            fail_task(s, task_id, unlucky, lease_id, reason="scene", message="/Cam: camera prim not found")
        with store.session() as s:
            task = s.get(Task, task_id)
            assert task.state == "failed" and task.attempts == 1  # no retry, whatever max_retries says
            assert task.last_error == "scene: /Cam: camera prim not found"
    with store.session() as s:
        assert s.get(Blocklist, (job, unlucky)) is None  # any machine fails such a stage
    assert lease(store, unlucky) is not None and lease(store, other) is not None
    assert task_states(store, job).count("failed") == BLOCKLIST_THRESHOLD


def test_a_stage_error_for_every_task_fails_the_whole_job_at_once(store: Store) -> None:
    job = make_job(store, frames="1-6", max_retries=3)
    w1, w2 = make_worker(store, "w1"), make_worker(store, "w2")
    first, second = lease(store, w1), lease(store, w2)
    with store.session() as s:
        fail_task(s, first[0], w1, first[1], reason="stage", message="/s.usda: cannot open as a USD stage")
    assert job_state(store, job) == "failed"
    with store.session() as s:
        row = s.get(Job, job)
        assert row.message == "every task would fail the same way: /s.usda: cannot open as a USD stage"
        tasks = {t.id: t for t in s.scalars(select(Task).where(Task.job_id == job))}
    assert tasks[first[0]].state == "failed" and tasks[first[0]].attempts == 1
    assert sorted(t.state for t in tasks.values()) == ["cancelled"] * 5 + ["failed"]
    assert all(t.attempts == 0 for i, t in tasks.items() if i != first[0])  # never run: not failed attempts
    with pytest.raises(LeaseLostError):  # the other worker's copy stops at its next report
        with store.session() as s:
            fail_task(s, second[0], w2, second[1], reason="stage", message="/s.usda: cannot open as a USD stage")
    assert lease(store, w1) is None
    with store.session() as s:
        retry_job(s, job)  # the stage is mended: everything runs again
    assert task_states(store, job) == ["queued"] * 6 and job_state(store, job) in ("queued", "active")


def test_the_last_worker_able_to_take_a_job_is_never_blocklisted(store: Store) -> None:
    # Each failure spends the task's only try, so the worker's failures are all on
    # different tasks and count towards the blocklist.
    job = make_job(store, frames="1-7", max_retries=0)
    bad, last, gone = make_worker(store, "bad"), make_worker(store, "last"), make_worker(store, "gone")
    with store.session() as s:
        s.get(Worker, gone).state = "offline"  # an offline worker cannot take the job
    for worker in (bad, last):
        for _ in range(BLOCKLIST_THRESHOLD):
            task_id, lease_id, _ = lease(store, worker)
            with store.session() as s:
                fail_task(s, task_id, worker, lease_id, reason="error", message="no GPU driver")
    with store.session() as s:
        assert s.get(Blocklist, (job, bad)) is not None  # `last` could still take the job then
        assert s.get(Blocklist, (job, last)) is None  # nobody else can: the job must not stall
        skipped = [e.data for e in s.scalars(select(Event).where(Event.job_id == job, Event.kind == "blocklist"))]
    assert {"worker_id": last, "failures": BLOCKLIST_THRESHOLD, "skipped": "last worker"} in skipped
    assert lease(store, last) is not None


def test_a_failed_task_is_retried_on_another_worker_first(store: Store) -> None:
    make_job(store, frames="1-2")
    a, b = make_worker(store, "a"), make_worker(store, "b")
    task_id, lease_id, _ = lease(store, a)
    with store.session() as s:
        fail_task(s, task_id, a, lease_id, reason="error", message="boom")
    got_a = lease(store, a)
    assert got_a is not None and got_a[0] != task_id  # a gets the other task
    got_b = lease(store, b)
    assert got_b is not None and got_b[0] == task_id  # b takes the one a failed


def test_pause_stops_leasing_and_resume_restarts(store: Store) -> None:
    job = make_job(store, frames="1-3")
    w = make_worker(store)
    running = lease(store, w)
    with store.session() as s:
        pause_job(s, job)
    assert lease(store, w) is None
    with store.session() as s:  # the running task may still finish
        complete_task(s, running[0], w, running[1], render_seconds=1.0)
    assert job_state(store, job) == "paused"
    with store.session() as s:
        resume_job(s, job)
    assert job_state(store, job) == "active"
    assert lease(store, w) is not None
    with store.session() as s, pytest.raises(InvalidTransitionError):
        resume_job(s, job)


def test_cancel_revokes_running_leases_and_retry_requeues(store: Store) -> None:
    job = make_job(store, frames="1-3")
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w)
    with store.session() as s:
        cancel_job(s, job)
    assert job_state(store, job) == "cancelled"
    assert task_states(store, job) == ["cancelled"] * 3
    with store.session() as s, pytest.raises(LeaseLostError, match="cancelled"):
        renew_lease(s, task_id, w, lease_id, progress=0.5, lease_seconds=30)
    with store.session() as s, pytest.raises(InvalidTransitionError):
        cancel_job(s, job)
    with store.session() as s:
        retry_job(s, job)
    assert task_states(store, job) == ["queued"] * 3
    assert job_state(store, job) == "active"  # it had started: a lease was taken


def test_timed_out_task_is_failed_and_requeued(store: Store) -> None:
    job = make_job(store, task_timeout=5.0, max_retries=0)
    w = make_worker(store)
    lease(store, w, seconds=3600)
    with store.session() as s:
        assert scheduler.sweep(s, offline_after=3600, now=time.time() + 10).timed_out == 1
    assert task_states(store, job) == ["failed"]
    with store.session() as s:
        assert "timeout" in s.scalars(select(Task).where(Task.job_id == job)).one().last_error


def test_release_requeues_without_spending_a_retry(store: Store) -> None:
    job = make_job(store, max_retries=0)
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w)
    with store.session() as s:
        release_task(s, task_id, w, lease_id)
    with store.session() as s:
        task = s.get(Task, task_id)
        assert (task.state, task.attempts) == ("queued", 0)
    assert job_state(store, job) == "active"


def test_silent_workers_are_marked_offline(store: Store) -> None:
    w = make_worker(store)
    with store.session() as s:
        assert scheduler.sweep(s, offline_after=30, now=time.time() + 60).offline == 1
        assert s.get(Worker, w).state == "offline"


def test_a_restarted_worker_keeps_its_identity_and_its_old_lease_is_requeued(store: Store) -> None:
    job = make_job(store, frames="1-4", max_retries=5)
    w = make_worker(store, "node7")
    held = lease(store, w)
    with store.session() as s:
        again = register_worker(s, name="node7", hostname="h2", pools=[], tags=["x"], token_id="t").id
    assert again == w
    with store.session() as s:
        task = s.get(Task, held[0])
        assert (task.state, task.attempts) == ("queued", 1) and "restarted" in task.last_error
        assert s.get(Worker, w).hostname == "h2"
    with store.session() as s:
        other = register_worker(s, name="node7", hostname="h", pools=[], tags=[], token_id="other").id
    assert other != w  # the same name under another token is another worker
    assert job_state(store, job) == "active"


def test_only_finished_jobs_are_deleted_and_nothing_of_them_remains(store: Store) -> None:
    job = make_job(store, frames="1-2")
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w)
    with store.session() as s:
        fail_task(s, task_id, w, lease_id, reason="error", message="x")
    with store.session() as s, pytest.raises(InvalidTransitionError, match="cancel it"):
        delete_job(s, job)
    with store.session() as s:
        cancel_job(s, job)
    with store.session() as s:
        delete_job(s, job)
    with store.session() as s:
        from tessera.farm.store.db import TaskFailure

        assert s.get(Job, job) is None
        assert s.scalars(select(Task).where(Task.job_id == job)).all() == []
        assert s.scalars(select(TaskFailure).where(TaskFailure.job_id == job)).all() == []


def test_old_events_are_pruned(store: Store) -> None:
    make_job(store)
    with store.session() as s:
        result = scheduler.sweep(s, offline_after=60, event_retention=3600, now=time.time() + 7200)
        assert result.events_pruned >= 1
        assert s.scalars(select(Event)).all() == []


def test_a_completed_tile_is_rerendered_with_the_rest_of_its_frame(store: Store) -> None:
    job = make_job(store, frames="1-2", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 1})
    w = make_worker(store)
    while (got := lease(store, w)) is not None:
        with store.session() as s:
            complete_task(s, got[0], w, got[1], render_seconds=1.0)
    for frame in (1, 2):
        with store.session() as s:
            frame_assembled(s, job, frame, ok=True)
    assert job_state(store, job) == "completed"
    with store.session() as s:
        first_tile = s.scalars(select(Task).where(Task.job_id == job).order_by(Task.index)).first()
        retry_task(s, first_tile.id)
    assert task_states(store, job) == ["queued", "queued", "completed", "completed"]
    assert job_state(store, job) == "active"


def test_priority_changes_and_drained_workers(store: Store) -> None:
    make_job(store, name="older", frames="1-2")
    time.sleep(0.01)
    low = make_job(store, name="low", frames="1-2")  # younger: without its bump, "older" goes first
    with store.session() as s:
        set_priority(s, low, 99)
        with pytest.raises(InvalidTransitionError):
            set_priority(s, low, 101)
    w = make_worker(store)
    got = lease(store, w)
    with store.session() as s:
        assert persistence.task(s, got[0]).job_id == low
        set_worker_enabled(s, w, False)
    from tessera.farm.manager.config import FarmConfig
    from tessera.farm.manager.dispatch import lease as dispatch_lease

    config = FarmConfig(data_dir=Path("/tmp/unused"))
    assert dispatch_lease(store, config, worker_id=w, token_id="t", warm_job_id=None) is None
    with store.session() as s:
        set_worker_enabled(s, w, True)
    offer = dispatch_lease(store, config, worker_id=w, token_id="t", warm_job_id=None)
    assert offer is not None and offer.job_id == low  # the bumped job still goes first


def test_pause_with_stop_running_requeues_running_tasks_without_spending_retries(store: Store) -> None:
    job = make_job(store, frames="1-2", max_retries=0)
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w)
    with store.session() as s:
        pause_job(s, job, stop_running=True)
    with store.session() as s, pytest.raises(LeaseLostError):
        renew_lease(s, task_id, w, lease_id, progress=0.5, lease_seconds=30)
    with store.session() as s:
        task = s.get(Task, task_id)
        assert (task.state, task.attempts) == ("queued", 0)
    assert job_state(store, job) == "paused" and lease(store, w) is None
