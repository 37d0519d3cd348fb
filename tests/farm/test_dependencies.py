"""Job dependencies in the state machine, on SQLite and PostgreSQL: a job waits for the jobs
it names, a failed or cancelled dependency ends it, bad edges are refused."""

import pytest
from test_states import job_state, lease, make_job, make_worker, task_states

from tessera.farm.errors import DependencyError, InvalidTransitionError, NotFoundError
from tessera.farm.state_machine.dependencies import add_dependencies, remove_dependency
from tessera.farm.state_machine.jobs import cancel_job, pause_job, resume_job, retry_job
from tessera.farm.state_machine.tasks import complete_task, fail_task
from tessera.farm.store.db import Job, Store, Task


def run_all(store: Store, worker: str, job: str) -> None:
    """Lease and complete the job's queued tasks; each lease must be one of them."""
    for _ in task_states(store, job):
        if job_state(store, job) == "completed":
            return
        task_id, lease_id, _ = lease(store, worker)
        with store.session() as s:
            assert s.get(Task, task_id).job_id == job
            complete_task(s, task_id, worker, lease_id, render_seconds=0.1)


def message(store: Store, job: str) -> str:
    with store.session() as s:
        return s.get(Job, job).message


def test_a_chain_runs_in_order_and_waiting_jobs_are_never_leased(store: Store) -> None:
    a = make_job(store, name="a", frames="1-2")
    b = make_job(store, name="b", frames="1-2", depends_on=[a])
    c = make_job(store, name="c", frames="1", depends_on=[b])
    w = make_worker(store)
    assert [job_state(store, j) for j in (a, b, c)] == ["queued", "waiting", "waiting"]
    first = lease(store, w)
    assert first is not None
    with store.session() as s:
        complete_task(s, first[0], w, first[1], render_seconds=0.1)
    assert job_state(store, b) == "waiting"  # a has a task left
    run_all(store, w, a)
    assert [job_state(store, j) for j in (a, b, c)] == ["completed", "queued", "waiting"]
    assert "dependencies completed" in message(store, b)
    run_all(store, w, b)
    assert job_state(store, c) == "queued"
    run_all(store, w, c)
    assert job_state(store, c) == "completed"


def test_a_failed_dependency_fails_its_dependents_down_the_chain(store: Store) -> None:
    a = make_job(store, name="a", frames="1", max_retries=0)
    b = make_job(store, name="b", frames="1-3", depends_on=[a])
    c = make_job(store, name="c", depends_on=[b])
    w = make_worker(store)
    task_id, lease_id, _ = lease(store, w)
    with store.session() as s:
        fail_task(s, task_id, w, lease_id, reason="error", message="boom")
    assert [job_state(store, j) for j in (a, b, c)] == ["failed", "failed", "failed"]
    assert message(store, b) == f"dependency {a} (a) failed"
    assert message(store, c) == f"dependency {b} (b) failed"
    assert task_states(store, b) == ["cancelled"] * 3  # never run; a retry requeues them
    with pytest.raises(InvalidTransitionError, match=f"depends on job {a} \\(a\\), which is failed"):
        with store.session() as s:
            retry_job(s, b)
    with store.session() as s:
        retry_job(s, a)
    with store.session() as s:
        retry_job(s, b)  # a is queued again: b waits for it
    assert job_state(store, b) == "waiting" and task_states(store, b) == ["queued"] * 3


def test_a_cancelled_dependency_cancels_its_dependents(store: Store) -> None:
    a = make_job(store, name="a")
    b = make_job(store, name="b", depends_on=[a])
    with store.session() as s:
        cancel_job(s, a)
    assert job_state(store, b) == "cancelled" and message(store, b) == f"dependency {a} (a) was cancelled"


def test_a_job_waits_for_every_dependency(store: Store) -> None:
    a, b = make_job(store, name="a"), make_job(store, name="b")
    c = make_job(store, name="c", depends_on=[a, b])
    w = make_worker(store)
    got = lease(store, w)
    with store.session() as s:
        complete_task(s, got[0], w, got[1], render_seconds=0.1)
    assert job_state(store, c) == "waiting"
    got = lease(store, w)
    with store.session() as s:
        complete_task(s, got[0], w, got[1], render_seconds=0.1)
    assert job_state(store, c) == "queued"


def test_unknown_self_and_cyclic_dependencies_are_refused(store: Store) -> None:
    with pytest.raises(DependencyError, match="names no job 'nosuchjob'"):
        make_job(store, depends_on=["nosuchjob"])
    a = make_job(store, name="a")
    b = make_job(store, name="b", depends_on=[a])
    c = make_job(store, name="c", depends_on=[b])
    with pytest.raises(DependencyError, match="cannot depend on itself"):
        with store.session() as s:
            add_dependencies(s, a, [a])
    with pytest.raises(DependencyError, match=f"cycle: {a} -> {c} -> {b} -> {a}"):
        with store.session() as s:
            add_dependencies(s, a, [c])
    assert job_state(store, a) == "queued"  # nothing changed
    with store.session() as s:
        cancel_job(s, a)  # b and c are cancelled with it
    with pytest.raises(DependencyError, match="is cancelled"):
        make_job(store, depends_on=[a])


def test_adding_and_removing_a_dependency(store: Store) -> None:
    a, b = make_job(store, name="a"), make_job(store, name="b")
    with store.session() as s:
        add_dependencies(s, b, [a])
    assert job_state(store, b) == "waiting"
    with store.session() as s:
        assert s.get(Job, b).spec["depends_on"] == [a]
    with pytest.raises(NotFoundError):
        with store.session() as s:
            remove_dependency(s, b, "nosuchjob")
    with store.session() as s:
        remove_dependency(s, b, a)
    assert job_state(store, b) == "queued"
    with store.session() as s:
        assert "depends_on" not in s.get(Job, b).spec
    w = make_worker(store)
    got = lease(store, w)  # a or b: both run now
    assert got is not None
    started = b if got[2].startswith("b") or job_state(store, b) == "active" else a
    with pytest.raises(InvalidTransitionError, match="has not started"):
        with store.session() as s:
            add_dependencies(s, started, [a if started == b else b])


def test_a_paused_waiting_job_resumes_into_waiting(store: Store) -> None:
    a = make_job(store, name="a")
    b = make_job(store, name="b", depends_on=[a])
    with store.session() as s:
        pause_job(s, b)
    w = make_worker(store)
    run_all(store, w, a)
    assert job_state(store, b) == "paused"  # a completing does not resume it
    with store.session() as s:
        resume_job(s, b)
    assert job_state(store, b) == "queued"
    c = make_job(store, name="c", depends_on=[b])
    with store.session() as s:
        pause_job(s, c)
    with store.session() as s:
        resume_job(s, c)
    assert job_state(store, c) == "waiting"
