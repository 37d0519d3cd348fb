"""A wrangler's controls of a render node: drain it (finish the task, take no more), or
disable it now (its running tasks go back to the queue without spending a retry)."""

from __future__ import annotations

import time

from sqlalchemy.orm import Session

from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.states import TaskState
from tessera.farm.state_machine.tasks import drop_lease, task_changed
from tessera.farm.state_machine.workers import set_worker_enabled
from tessera.farm.store.db import Worker


def disable_worker(session: Session, worker_id: str, *, stop_running: bool = False,
                   now: float | None = None) -> Worker:
    """Disable a worker. Without `stop_running` it drains (set_worker_enabled); with it, the
    tasks it runs are requeued at once, as a pause with stop_running does: the worker
    learns it at its next heartbeat (409) and kills the render."""
    now = time.time() if now is None else now
    worker = set_worker_enabled(session, worker_id, False)  # the worker's row first: the lock order
    if stop_running:
        for task in persistence.worker_tasks_in(session, worker_id, TaskState.active):
            task.state = TaskState.queued
            drop_lease(task)
            task_changed(session, task, now, message="requeued: its worker was disabled")
    return worker
