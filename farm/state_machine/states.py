"""The states of jobs, tasks, workers and frame assemblies, and how they move.

Task states
    queued ──assign_task──► active ──complete_task──► completed
      ▲                       │
      └──── fail_task / expire_lease (attempts <= max_retries) ──┘
                              └──► failed (attempts > max_retries)
    any non-terminal ──cancel_job──► cancelled;  failed|cancelled ──retry_*──► queued

Job states: submitting → [waiting →] queued → active → completed | failed; paused (no new
leases; running tasks finish), cancelled. A job is `submitting` while its tasks are written in
batches (farm/manager/submit.py); the scheduler does not see it and no transition applies
to it until the last batch is in. A job that names dependencies is `waiting` until every one
of them completed (dependencies.py); the scheduler leases only `queued` and `active` jobs, so
it never sees a waiting one either. A dependency that fails (or is cancelled) fails (or
cancels) the jobs still waiting for it. A job's state follows from its tasks and frames
(settle.py) except for waiting, paused and cancelled.

Frame-assembly states (tile and sample-pass jobs, one per frame)
    pending ──frame_assembled──► done | failed
    pending ──a part's task fails for good──► failed;  pending ──cancel_job──► cancelled
    any ──retry_job / retry_task──► pending
"""

from __future__ import annotations


class JobState:
    submitting = "submitting"
    waiting = "waiting"  # for its dependencies to complete
    queued = "queued"
    active = "active"
    paused = "paused"
    completed = "completed"
    failed = "failed"
    cancelled = "cancelled"
    terminal = frozenset({"completed", "failed", "cancelled"})
    all = ("submitting", "waiting", "queued", "active", "paused", "completed", "failed", "cancelled")


class TaskState:
    queued = "queued"
    active = "active"
    completed = "completed"
    failed = "failed"
    cancelled = "cancelled"
    terminal = frozenset({"completed", "failed", "cancelled"})
    all = ("queued", "active", "completed", "failed", "cancelled")


class WorkerState:
    idle = "idle"
    busy = "busy"
    offline = "offline"


class FrameState:
    """Whether a frame's tiles or passes were assembled into the frame."""

    pending = "pending"
    done = "done"
    failed = "failed"
    cancelled = "cancelled"
