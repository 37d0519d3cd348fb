"""The blocklist policy: when a worker stops getting a job's tasks."""

from __future__ import annotations

from sqlalchemy.orm import Session

from tessera.farm.state_machine import persistence
from tessera.farm.store.db import Blocklist, Job

# A worker that fails this many different tasks of one job is blocklisted from that job
# (Flamenco's default is 3): one bad machine must not burn every task's retries.
BLOCKLIST_THRESHOLD = 3


def maybe_blocklist(session: Session, job: Job, worker_id: str, now: float) -> None:
    """Blocklist a worker from a job once it failed BLOCKLIST_THRESHOLD *different* tasks
    of it: one task that always crashes is the task's fault, not the machine's. The last
    worker able to take the job is never blocklisted (that would stall the job silently);
    its tasks then run out of retries and fail, which the wrangler sees."""
    # A dead machine is not a bad machine: expired leases do not count, nor a stage's own
    # errors (any machine fails those).
    failed_tasks = persistence.tasks_failed_by(session, job.id, worker_id, excluding=("lease-expired", "scene"))
    if failed_tasks < BLOCKLIST_THRESHOLD or persistence.is_blocklisted(session, job.id, worker_id):
        return
    if not persistence.other_available_workers(session, job.id, worker_id):
        persistence.emit(session, "blocklist", job.id, worker_id=worker_id, failures=failed_tasks,
                         skipped="last worker")
        return
    persistence.add(session, Blocklist(job_id=job.id, worker_id=worker_id, failures=failed_tasks, at=now))
    persistence.emit(session, "blocklist", job.id, worker_id=worker_id, failures=failed_tasks)
