"""Heartbeats written in batches by one thread: a group commit.

1,000 workers at a 5 s heartbeat send 200 heartbeats a second. Written one transaction
each, every heartbeat paid for a thread hop, a session, a connection checkout and a
commit of its own around its two UPDATEs (farm/state_machine/tasks.py
`renew_lease_quickly`). Here the service hands each well-formed heartbeat to one writer
thread, which renews the heartbeats that came in within BATCH_WINDOW of the first in one
transaction (two executemany UPDATEs and a SELECT), commits, and only then answers them
all: a renewal is acknowledged once it is durable, so the sweeper never judges a lease by
an expiry older than one the worker was told (there is no coalescing window to account
for). Under load the batches also grow while the previous one is being written.

The common heartbeat only (an online worker renewing a lease it holds, log lines
appended): one executemany renews those whose progress stays in the same whole percent,
a second those whose progress moved to another, with the progress event the full path's
renew_lease emits (one executemany INSERT): a rendering worker's heartbeats mostly carry
a new percent, and took the full path (14-19 ms of service CPU each, docs/farm.md) until
they were batched too. A heartbeat the batch does not settle comes back unanswered
(None) and takes the full path (dispatch.heartbeat), which decides and says why; so
does every heartbeat of a batch whose transaction failed (a PostgreSQL deadlock victim,
a lost connection). A heartbeat that comes back unanswered
may have touched its worker's `last_seen_at`: the worker did talk to the service.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Float, and_, bindparam, case, func, insert, or_, select, update
from sqlalchemy.orm import Session

from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.dispatch import append_task_log
from tessera.farm.state_machine.states import TaskState, WorkerState
from tessera.farm.store.db import Event, Store, Task, Worker

log = logging.getLogger("tessera.service")

MAX_BATCH = 1000  # heartbeats per transaction (a PostgreSQL transaction's row locks stay few)
# How long the first heartbeat of a batch waits for others: at 200 heartbeats a second a
# batch holds about four, and each waits at most this long plus the write.
BATCH_WINDOW = 0.02


@dataclass
class Beat:
    worker_id: str
    token_id: str
    task_id: str
    lease_id: str
    progress: float | None
    log: list[str] = field(default_factory=list)
    waiter: Any = None  # the caller's, handed back with the answer
    expires: float | None = None  # the new lease expiry once written; None: take the full path


Deliver = Callable[[list[Beat]], None]


class HeartbeatWriter:
    """The one thread that writes heartbeats; `deliver` gets each batch once committed
    (or failed), from the writer thread."""

    def __init__(self, store: Store, config: FarmConfig, deliver: Deliver) -> None:
        self.store = store
        self.config = config
        self.deliver = deliver
        self._queue: list[Beat] = []
        self._wake = threading.Condition()
        self._first_at = 0.0  # when the oldest queued heartbeat came
        self._stop = False
        self._thread: threading.Thread | None = None
        # For /metrics: batches written, the heartbeats in them, the writer's CPU seconds.
        self.batches = 0
        self.beats = 0
        self.cpu_seconds = 0.0

    @property
    def running(self) -> bool:
        return self._thread is not None and not self._stop

    def start(self) -> None:
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="tessera-heartbeats", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None

    def submit(self, beat: Beat) -> None:
        with self._wake:
            self._queue.append(beat)
            if len(self._queue) == 1:
                self._first_at = time.monotonic()
                self._wake.notify()

    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._queue and not self._stop:
                    self._wake.wait()
                if not self._queue:  # stopping, nothing left to answer
                    return
                while not self._stop and (wait := self._first_at + BATCH_WINDOW - time.monotonic()) > 0:
                    self._wake.wait(wait)
                batch, self._queue = self._queue[:MAX_BATCH], self._queue[MAX_BATCH:]
            started = time.thread_time()
            self.write(batch)
            self.deliver(batch)
            self.cpu_seconds += time.thread_time() - started

    def write(self, batch: list[Beat]) -> None:
        """Renew the batch's leases in one transaction; each beat's `expires` says how
        it went (None: not settled here)."""
        now = time.time()
        expires = now + self.config.lease_seconds
        try:
            with self.store.session() as session:
                renewed = renew_leases(session, batch, now=now, expires_at=expires)
                for beat in batch:
                    beat.expires = expires if (beat.task_id, beat.lease_id) in renewed else None
                    if beat.expires is not None and beat.log:
                        append_task_log(session, beat.task_id, beat.worker_id, beat.log)
        except Exception:  # the full path retries each heartbeat on its own, and reports
            log.warning("a batch of %d heartbeats failed; each takes the full path", len(batch), exc_info=True)
            for beat in batch:
                beat.expires = None
        self.batches += 1
        self.beats += len(batch)


_workers, _tasks = Worker.__table__.c, Task.__table__.c
# The quick renewal of farm/state_machine/tasks.py `renew_lease_quickly`, for many
# heartbeats in one executemany each: the worker's row first, then the task's (the lock
# order of every transition); the task only if its worker, with the beat's token, is online.
_TOUCH_WORKERS = update(Worker.__table__).where(
    _workers.id == bindparam("b_w_id"), _workers.token_id == bindparam("b_token_id"),
    _workers.state != WorkerState.offline,
).values(last_seen_at=bindparam("b_now"))
_worker_ok = select(_workers.id).where(
    _workers.id == bindparam("b_w_id"), _workers.token_id == bindparam("b_token_id"),
    _workers.state != WorkerState.offline,
).exists()
_EXTEND_LEASES = update(Task.__table__).where(
    _tasks.id == bindparam("b_t_id"), _tasks.worker_id == bindparam("b_w_id"), _tasks.lease_id == bindparam("b_l_id"),
    _tasks.state == TaskState.active, _worker_ok,
    # A progress in another whole percent is an event: _MOVE_PROGRESS, below.
    or_(bindparam("b_has_progress") == 0,
        and_(_tasks.progress >= bindparam("b_low"), _tasks.progress < bindparam("b_high"))),
).values(
    lease_expires_at=bindparam("b_expires"),
    progress=func.coalesce(bindparam("b_progress", type_=Float), _tasks.progress),
    updated_at=case((bindparam("b_has_progress") == 0, _tasks.updated_at), else_=bindparam("b_now")),
)

# The same for a heartbeat whose progress moved to another whole percent (an event).
_MOVE_PROGRESS = update(Task.__table__).where(
    _tasks.id == bindparam("b_t_id"), _tasks.worker_id == bindparam("b_w_id"), _tasks.lease_id == bindparam("b_l_id"),
    _tasks.state == TaskState.active, _worker_ok,
).values(lease_expires_at=bindparam("b_expires"), progress=bindparam("b_progress", type_=Float),
         updated_at=bindparam("b_now"))
_RENEWED_JOBS = select(_tasks.id, _tasks.lease_id, _tasks.job_id, _tasks.progress).where(
    _tasks.id.in_(bindparam("b_ids", expanding=True)), _tasks.lease_expires_at == bindparam("b_expires"))

# Each renewed row now holds the batch's expiry, which no other write gives it.
_RENEWED = select(_tasks.id, _tasks.lease_id).where(
    _tasks.id.in_(bindparam("b_ids", expanding=True)), _tasks.lease_expires_at == bindparam("b_expires"))


def renew_leases(session: Session, beats: list[Beat], *, now: float, expires_at: float) -> set[tuple[str, str]]:
    """Renew the leases of many heartbeats at once (the common heartbeat only, as
    `renew_lease_quickly`); returns the (task id, lease id) pairs renewed."""
    connection = session.connection()
    rows = []
    for beat in beats:
        percent = None if beat.progress is None else int(beat.progress * 100)
        rows.append({"b_w_id": beat.worker_id, "b_token_id": beat.token_id, "b_t_id": beat.task_id,
                     "b_l_id": beat.lease_id, "b_now": now, "b_expires": expires_at, "b_progress": beat.progress,
                     "b_has_progress": 0 if percent is None else 1,
                     "b_low": 0.0 if percent is None else percent / 100,
                     "b_high": 0.0 if percent is None else (percent + 1) / 100})
    connection.execute(_TOUCH_WORKERS, [{k: r[k] for k in ("b_w_id", "b_token_id", "b_now")} for r in rows])
    connection.execute(_EXTEND_LEASES, rows)
    renewed_rows = connection.execute(_RENEWED, {"b_ids": list({beat.task_id for beat in beats}),
                                                 "b_expires": expires_at})
    renewed = {(task_id, lease_id) for task_id, lease_id in renewed_rows}
    # A progress in another whole percent (what a rendering worker sends at most
    # heartbeats): renewed too, with the progress event renew_lease would emit.
    moved = [row for row, beat in zip(rows, beats, strict=True)
             if beat.progress is not None and (beat.task_id, beat.lease_id) not in renewed]
    if moved:
        connection.execute(_MOVE_PROGRESS, moved)
        now_renewed = connection.execute(_RENEWED_JOBS, {"b_ids": list({row["b_t_id"] for row in moved}),
                                                         "b_expires": expires_at}).all()
        if now_renewed:
            at = time.time()
            connection.execute(insert(Event.__table__), [
                {"at": at, "kind": "progress", "job_id": job_id, "task_id": task_id, "data": {"progress": progress}}
                for task_id, _lease_id, job_id, progress in now_renewed])
            renewed |= {(task_id, lease_id) for task_id, lease_id, _job_id, _progress in now_renewed}
    return renewed
