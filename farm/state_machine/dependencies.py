"""Job dependencies: a job waits until the jobs it names have completed (Deadline's job
dependencies, OpenCue's depend-on-job).

- A job names its dependencies at submission (`depends_on`), or has some added while it
  has not started. It is `waiting` while any of them is unfinished; the scheduler leases
  only queued and active jobs, so it never sees a waiting one.
- The dependency's own transition decides: the transaction that makes a job completed
  (its last task, or its last frame's assembly) releases the jobs waiting for it (→ queued
  once every dependency of theirs completed); the one that fails or cancels it fails or
  cancels them, naming it. Nothing waits for a sweep, and since every replica's
  transitions run in transactions on the one database, replicas agree without a leader.
- Once a job has started, its dependencies no longer hold it back: a dependency that is
  rendered again and fails later does not touch it.
- Refused with DependencyError (422): unknown jobs, the job itself, a failed or cancelled
  dependency, and an edge that closes a cycle.

Locks (with persistence.py's order: a worker, tasks, their job). A dependency's state and
its dependents' are read in different transactions, so both sides lock the edge rows
between them: a job that becomes terminal holds its row, then locks its edges to its
dependents, then each dependent's tasks and row; a gate (end of submission, resume, retry,
removing an edge) locks the job's edges to its dependencies, then the job's row, and only
reads the dependencies. Adding edges locks the new dependencies' rows first (so a
dependency that is completing now is seen completed or sees the new edge), then the
job's tasks and row. Dependency edges are acyclic, so "a job before the jobs that depend
on it" is an order.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from tessera.farm.errors import DependencyError, InvalidTransitionError, NotFoundError
from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.states import FrameState, JobState, TaskState
from tessera.farm.store.db import Job, JobDependency
from tessera.farm.store.locks import exclusive

MAX_DEPENDENCIES = 100  # per job (JobSpec.depends_on's max_length)
# How a dependency's end ends a job still held by it.
_FOLLOWS = {JobState.failed: JobState.failed, JobState.cancelled: JobState.cancelled}


def check(session: Session, job_id: str | None, depends_on: Sequence[str]) -> list[Job]:
    """The named dependencies (each once, in order); DependencyError for an unknown job,
    the job itself, a failed or cancelled one, or one that depends on the job already."""
    ids = list(dict.fromkeys(depends_on))
    if len(ids) > MAX_DEPENDENCIES:
        raise DependencyError(f"a job may depend on at most {MAX_DEPENDENCIES} jobs, not {len(ids)}")
    if job_id is not None and job_id in ids:
        raise DependencyError(f"job {job_id} cannot depend on itself")
    rows = {j.id: j for j in session.scalars(select(Job).where(Job.id.in_(ids)))} if ids else {}
    unknown = [i for i in ids if i not in rows]
    if unknown:
        raise DependencyError(f"depends_on names no job {', '.join(repr(i) for i in unknown)}",
                              detail={"unknown": unknown})
    for row in rows.values():
        if row.state in _FOLLOWS:
            raise DependencyError(f"job {row.id} ({row.name}) is {row.state}: a job depending on it could never "
                                  f"run; retry it first", detail={row.state: [row.id]})
    if job_id is not None:
        cycle = _path(session, ids, job_id)
        if cycle:
            chain = " -> ".join([job_id, *cycle])
            raise DependencyError(f"depending on {cycle[0]} would make a cycle: {chain} (each depends on the next)",
                                  detail={"cycle": [job_id, *cycle]})
    return [rows[i] for i in ids]


def _path(session: Session, starts: Sequence[str], target: str) -> list[str] | None:
    """A chain of dependencies from one of `starts` to `target` (each depends on the
    next), if there is one: breadth first, one query per level."""
    parent: dict[str, str | None] = {s: None for s in starts}
    level = list(starts)
    while level and target not in parent:
        edges = session.execute(select(JobDependency.job_id, JobDependency.depends_on)
                                .where(JobDependency.job_id.in_(level))).all()
        level = []
        for child, dep in edges:
            if dep not in parent:
                parent[dep] = child
                level.append(dep)
    if target not in parent:
        return None
    chain = [target]
    while (step := parent[chain[-1]]) is not None:
        chain.append(step)
    return chain[::-1]


def insert(session: Session, job_id: str, dependencies: Sequence[Job], now: float) -> None:
    """Edges from the job to each dependency (those it has already are kept)."""
    have = set(session.scalars(select(JobDependency.depends_on).where(JobDependency.job_id == job_id)))
    persistence.insert_rows(session, JobDependency, [
        {"job_id": job_id, "depends_on": d.id, "created_at": now} for d in dependencies if d.id not in have])


def _states(session: Session, ids: Sequence[str]) -> dict[str, tuple[str, str]]:
    """(state, name) of each job."""
    if not ids:
        return {}
    return {i: (s, n) for i, s, n in session.execute(select(Job.id, Job.state, Job.name).where(Job.id.in_(ids)))}


def lock_for_gate(session: Session, job_id: str) -> list[str]:
    """The job's dependencies, their edges row-locked: call it before locking the job's
    row in a transition that may put the job in the queue (the module's lock order)."""
    return list(session.scalars(select(JobDependency.depends_on).where(JobDependency.job_id == job_id)
                                .order_by(JobDependency.depends_on).with_for_update()))


def gate(session: Session, job: Job, deps: Sequence[str]) -> str:
    """The state a job that has not started takes when it may be leased from now on:
    `waiting` while a dependency is unfinished, else `queued`. InvalidTransitionError if a
    dependency failed or was cancelled (it could never run)."""
    states = _states(session, deps)
    for dep_id, (state, name) in sorted(states.items()):
        if state in _FOLLOWS:
            raise InvalidTransitionError(f"job {job.id} depends on job {dep_id} ({name}), which is {state}: "
                                         f"retry that job first, or remove the dependency")
    return JobState.waiting if any(s != JobState.completed for s, _ in states.values()) else JobState.queued


def unfinished(session: Session, job_id: str) -> list[str]:
    deps = session.scalars(select(JobDependency.depends_on).where(JobDependency.job_id == job_id))
    return [i for i, (s, _) in _states(session, list(deps)).items() if s != JobState.completed]


def _held(job: Job) -> bool:
    """Whether the job's dependencies still hold it: it has not started."""
    return job.state == JobState.waiting or (job.state == JobState.paused and job.started_at is None)


def dependency_ended(session: Session, job: Job, now: float) -> None:
    """`job` just became completed, failed or cancelled (settle.set_job_state, the job's
    row locked): release, fail or cancel the jobs its end decides."""
    from tessera.farm.state_machine.settle import set_job_state  # settle calls this module

    dependents = list(session.scalars(select(JobDependency.job_id).where(JobDependency.depends_on == job.id)
                                      .order_by(JobDependency.job_id).with_for_update()))
    if not dependents:
        return
    states = _states(session, dependents)
    for dependent_id in dependents:
        if states.get(dependent_id, ("", ""))[0] not in (JobState.waiting, JobState.paused):
            continue  # running, finished, or still being submitted (finish_submission decides)
        follows = _FOLLOWS.get(job.state)
        if follows is not None:
            _lock_queued_tasks(session, dependent_id)  # tasks before their job
        dependent = persistence.job(session, dependent_id, lock=True)
        if not _held(dependent):
            continue
        if follows is None:
            if dependent.state == JobState.waiting and not unfinished(session, dependent_id):
                set_job_state(session, dependent, JobState.queued, now, f"dependencies completed (the last: {job.id})")
            continue
        verb = "failed" if job.state == JobState.failed else "was cancelled"
        _end_tasks(session, dependent_id, now)
        set_job_state(session, dependent, follows, now, f"dependency {job.id} ({job.name}) {verb}")


def _lock_queued_tasks(session: Session, job_id: str) -> None:
    persistence.lock_job_tasks_in(session, job_id, [TaskState.queued])


def _end_tasks(session: Session, job_id: str, now: float) -> None:
    """A held job's tasks (queued: it never started) → cancelled, in one UPDATE; a retry
    of the job requeues them."""
    persistence.cancel_queued_tasks(session, job_id, now)
    persistence.set_frame_states(session, job_id, among=[FrameState.pending], to=FrameState.cancelled, now=now)


def add_dependencies(session: Session, job_id: str, depends_on: Sequence[str], now: float | None = None) -> Job:
    """Make a job that has not started wait for more jobs as well (a queued one goes back to
    waiting). DependencyError for bad ids and cycles; InvalidTransitionError once started."""
    now = time.time() if now is None else now
    exclusive(session, "job-dependencies")  # two edges added at once could close a cycle unseen
    dependencies = check(session, job_id, depends_on)
    for dep in sorted(dependencies, key=lambda d: d.id):  # the dependencies' rows first (module doc)
        persistence.job(session, dep.id, lock=True)
    dependencies = check(session, job_id, depends_on)  # as of the locks
    _lock_queued_tasks(session, job_id)  # a lease racing this one waits, then finds the job waiting
    job = persistence.job(session, job_id, lock=True)
    if job.started_at is not None or job.state not in (JobState.waiting, JobState.queued, JobState.paused):
        raise InvalidTransitionError(f"job {job_id} is {job.state}; only a job that has not started can wait for "
                                     "another")
    insert(session, job_id, dependencies, now)
    persistence.flush(session)
    _record(session, job)
    if job.state == JobState.queued and unfinished(session, job_id):
        job.state = JobState.waiting
    job.updated_at = now
    persistence.emit(session, "job", job.id, state=job.state,
                     message=f"depends on {', '.join(d.id for d in dependencies)}")
    return job


def remove_dependency(session: Session, job_id: str, depends_on: str, now: float | None = None) -> Job:
    """Drop one dependency (the wrangler's decision); a job left waiting for nothing is
    queued."""
    now = time.time() if now is None else now
    deps = lock_for_gate(session, job_id)
    job = persistence.job(session, job_id, lock=True)
    if depends_on not in deps:
        raise NotFoundError(f"job {job_id} does not depend on {depends_on!r}")
    session.execute(delete(JobDependency).where(JobDependency.job_id == job_id,
                                                JobDependency.depends_on == depends_on))
    persistence.flush(session)
    _record(session, job)
    message = f"no longer depends on {depends_on}"
    if job.state == JobState.waiting and not unfinished(session, job_id):
        job.state = JobState.queued
        message += "; dependencies completed"
    job.updated_at = now
    persistence.emit(session, "job", job.id, state=job.state, message=message)
    return job


def _record(session: Session, job: Job) -> None:
    """The spec shows the dependencies the job has now."""
    now_deps = sorted(session.scalars(select(JobDependency.depends_on).where(JobDependency.job_id == job.id)))
    spec = dict(job.spec)
    if now_deps:
        spec["depends_on"] = now_deps
    else:
        spec.pop("depends_on", None)
    job.spec = spec
