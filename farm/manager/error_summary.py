"""A job's failures as a wrangler reads them: one line per distinct problem, with how
many attempts it failed, on which workers, and when last.

The messages are what the renderer and the worker said to the user; this is a second
wall for what should never reach a dashboard: a Python traceback keeps only its last
line (the exception's message), and a bundle's folder in a worker's cache or on the
server is written `<bundle>` (farm/manager/redact.py does the server's own folders).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from sqlalchemy import select
from sqlalchemy.orm import Session

from tessera.farm.store.db import TaskFailure, Worker

_TRACEBACK = "Traceback (most recent call last):"
# <anything>/<sha256 of a bundle>[/tree]: a bundle's folder, wherever it is cached.
_BUNDLE_DIR = re.compile(r"(?:/[^\s'\"():]+)*/[0-9a-f]{64}(?:/tree)?")


def user_message(text: str) -> str:
    """The user-facing part of a failure message (see the module docstring)."""
    if _TRACEBACK in text:
        head, _, tail = text.partition(_TRACEBACK)
        last = [line.strip() for line in tail.splitlines() if line.strip() and not line.startswith(" ")]
        text = (head.strip() + " " + (last[-1] if last else "")).strip()
    text = _BUNDLE_DIR.sub("<bundle>", text)
    return " ".join(text.split())[:1000]


@dataclass
class ErrorGroup:
    reason: str
    message: str
    count: int = 0
    tasks: set[str] = field(default_factory=set)
    workers: set[str] = field(default_factory=set)
    last_at: float = 0.0
    last_task_id: str = ""


def job_errors(session: Session, job_id: str, limit: int = 50) -> list[ErrorGroup]:
    """The job's failed attempts grouped by (reason, message), most frequent first."""
    rows = session.execute(
        select(TaskFailure.task_id, TaskFailure.worker_id, TaskFailure.reason, TaskFailure.message, TaskFailure.at)
        .where(TaskFailure.job_id == job_id).order_by(TaskFailure.id)).all()
    ids = {r.worker_id for r in rows if r.worker_id}
    names = dict(session.execute(select(Worker.id, Worker.name).where(Worker.id.in_(ids))).all()) if ids else {}
    groups: dict[tuple[str, str], ErrorGroup] = {}
    for r in rows:
        message = user_message(r.message)
        group = groups.setdefault((r.reason, message), ErrorGroup(r.reason, message))
        group.count += 1
        group.tasks.add(r.task_id)
        if r.worker_id:
            group.workers.add(names.get(r.worker_id, r.worker_id))
        if r.at >= group.last_at:
            group.last_at, group.last_task_id = r.at, r.task_id
    return sorted(groups.values(), key=lambda g: (-g.count, -g.last_at))[:limit]
