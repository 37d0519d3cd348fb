"""Frame-assembly transitions: a tile or sample-pass frame is pending until the
manager has assembled its parts, then done or failed (states.FrameState)."""

from __future__ import annotations

import time

from sqlalchemy.orm import Session

from tessera.farm.errors import InvalidTransitionError, NotFoundError
from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.settle import settle_job
from tessera.farm.state_machine.states import FrameState


def frame_assembled(session: Session, job_id: str, frame: int, *, ok: bool, message: str = "",
                    now: float | None = None) -> None:
    """pending → done|failed for one frame of a tile or sample-pass job."""
    now = time.time() if now is None else now
    job = persistence.job(session, job_id, lock=True)  # the job before its frame (persistence.py: lock order)
    row = persistence.frame(session, job_id, frame)
    if row is None:
        raise NotFoundError(f"job {job_id} has no frame {frame} to assemble")
    if row.state != FrameState.pending:
        raise InvalidTransitionError(f"frame {frame} of job {job_id} is {row.state}, not pending")
    row.state = FrameState.done if ok else FrameState.failed
    row.message = message
    row.updated_at = now
    persistence.emit(session, "frame", job_id, frame=frame, state=row.state, message=message)
    settle_job(session, job, now)


def fail_frame(session: Session, job_id: str, frame: int, message: str, now: float) -> None:
    """→ failed: a part's task ran out of retries, so the frame cannot be assembled."""
    persistence.set_frame_states(session, job_id, frame=frame, to=FrameState.failed, message=message, now=now)


def cancel_frames(session: Session, job_id: str, now: float) -> None:
    """pending → cancelled, with the job."""
    persistence.set_frame_states(session, job_id, among=[FrameState.pending], to=FrameState.cancelled, now=now)


def reopen_frames(session: Session, job_id: str, now: float) -> None:
    """failed|cancelled → pending: their tasks were requeued."""
    persistence.set_frame_states(session, job_id, among=[FrameState.failed, FrameState.cancelled],
                           to=FrameState.pending, message="", now=now)


def reopen_frame(session: Session, job_id: str, frame: int, now: float) -> None:
    """any → pending: a part of the frame is rendered again, so it is assembled anew."""
    persistence.set_frame_states(session, job_id, frame=frame, to=FrameState.pending, message="", now=now)
