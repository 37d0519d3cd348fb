"""Worker transitions: registration, liveness, draining."""

from __future__ import annotations

import time

from sqlalchemy.orm import Session

from tessera.farm.errors import NotFoundError
from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.states import TaskState, WorkerState
from tessera.farm.state_machine.tasks import record_failure
from tessera.farm.store.db import Worker


def register_worker(session: Session, *, name: str, hostname: str, pools: list[str], tags: list[str],
                    token_id: str, now: float | None = None) -> Worker:
    """A worker (re)joins. The same name with the same token is the same worker, so its
    blocklists and history follow it across restarts; whatever its previous process held
    is requeued now rather than when the old leases expire."""
    now = time.time() if now is None else now
    worker = persistence.worker_named(session, name, token_id)
    if worker is None:
        worker = Worker(id=persistence.new_id(), name=name, token_id=token_id, registered_at=now)
        persistence.add(session, worker)
    else:
        for task in persistence.worker_tasks_in(session, worker.id, TaskState.active):
            record_failure(session, task, worker.id, "lease-expired",
                           f"worker {name} restarted while holding the task", now)
    worker.hostname = hostname
    worker.pools = sorted(set(pools)) or ["default"]
    worker.tags = sorted(set(tags))
    worker.state = WorkerState.idle
    worker.warm_job_id = None
    worker.last_seen_at = now
    persistence.flush(session)
    persistence.emit(session, "worker", None, worker_id=worker.id, state=worker.state, name=name)
    return worker


def worker_seen(session: Session, worker: Worker, now: float | None = None) -> None:
    now = time.time() if now is None else now
    worker.last_seen_at = now
    if worker.state == WorkerState.offline:
        worker.state = WorkerState.idle
        persistence.emit(session, "worker", None, worker_id=worker.id, state=worker.state)


def worker_idle(session: Session, worker: Worker, now: float | None = None) -> None:
    now = time.time() if now is None else now
    worker.last_seen_at = now
    if worker.state != WorkerState.idle:
        worker.state = WorkerState.idle
        persistence.emit(session, "worker", None, worker_id=worker.id, state=worker.state)


def set_worker_enabled(session: Session, worker_id: str, enabled: bool) -> Worker:
    """Disable (drain) or enable a worker: a disabled worker finishes its task and then
    gets no more until it is enabled again."""
    worker = persistence.worker(session, worker_id, lock=True)
    if worker is None:
        raise NotFoundError(f"no worker {worker_id!r}")
    worker.enabled = enabled
    persistence.emit(session, "worker", None, worker_id=worker.id, state=worker.state, enabled=enabled)
    return worker


def worker_offline(session: Session, worker: Worker, now: float | None = None) -> None:
    if worker.state != WorkerState.offline:
        worker.state = WorkerState.offline
        worker.warm_job_id = None
        persistence.emit(session, "worker", None, worker_id=worker.id, state=worker.state)
