"""What workers do through the API: register, lease, heartbeat, upload, complete, fail.

Each operation is one transaction that goes through farm/state_machine; the HTTP handlers
in service/ only parse and serialise.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from tessera.farm.errors import ForbiddenError, LeaseLostError, NotFoundError, PayloadTooLargeError
from tessera.farm.job.outputs import inside, product_output_name
from tessera.farm.manager import hot_statements as sql
from tessera.farm.manager import scheduler, tile_costs
from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.outputs import register_output, shared_output_dir
from tessera.farm.state_machine import persistence
from tessera.farm.state_machine.settle import settle_job
from tessera.farm.state_machine.states import JobState, TaskState, WorkerState
from tessera.farm.state_machine.tasks import (
    complete_task,
    fail_task,
    held_task,
    release_task,
    renew_lease,
    renew_lease_quickly,
)
from tessera.farm.state_machine.workers import register_worker, worker_offline, worker_seen
from tessera.farm.store.db import Bundle, Job, LogChunk, Output, Store, Task, Worker

MAX_LOG_CHUNK = 64 * 1024  # per request
MAX_TASK_LOG = 8 * 1024 * 1024  # per task
_HINT_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-$<>%]+")


@dataclass
class LeaseOffer:
    task_id: str
    lease_id: str
    job_id: str
    job_name: str
    frames: list[int]
    payload: dict[str, Any]
    stage: str
    bundle: dict[str, Any] | None
    overrides: dict[str, Any]
    lease_seconds: float
    heartbeat_interval: float
    task_timeout: float | None
    stall_timeout: float | None
    output_dir: str | None  # write finished frames here (shared storage) instead of uploading
    output_names: list[str] | None
    probe_tile_costs: bool = False  # probe the frame's tile costs and send them (farm/manager/tile_costs.py)
    # No other task of the job is queued: the worker's next task is likely another job's,
    # so it may start its spare render subprocess now (farm/worker/agent.py).
    last_queued: bool = False
    # With the job's bundle, the only folders its render may read (renderer/sandbox.py).
    shared_roots: list[str] = field(default_factory=list)


def _worker(session: Session, worker_id: str, token_id: str) -> Worker:
    worker = session.get(Worker, worker_id)
    if worker is None:
        raise NotFoundError(f"no worker {worker_id!r}; register again")
    if worker.token_id != token_id:
        raise ForbiddenError(f"worker {worker_id} was registered with another token")
    return worker


def register(store: Store, *, token_id: str, name: str, hostname: str, pools: list[str], tags: list[str]) -> str:
    """A worker (re)joins; returns its id. A new name, or a known one that holds no task,
    takes three statements (find the worker by name: ix_workers_name_token; write its
    row; its event); a worker that restarted while holding tasks takes the state
    machine's register_worker, which requeues them."""
    now = time.time()
    values = {"b_hostname": hostname, "b_pools": sorted(set(pools)) or ["default"], "b_tags": sorted(set(tags)),
              "b_now": now}
    with store.session() as session:
        # Through the session: SQLite's one writer is taken at this locked read.
        known = session.execute(sql.FIND_WORKER, {"b_name": name, "b_token": token_id}).scalar()
        conn = session.connection()
        if known is None:
            worker_id = persistence.new_id()
            conn.execute(sql.INSERT_WORKER, {
                "id": worker_id, "name": name, "token_id": token_id, "registered_at": now, "hostname": hostname,
                "pools": values["b_pools"], "tags": values["b_tags"], "state": WorkerState.idle, "warm_job_id": None,
                "last_seen_at": now})
        elif conn.execute(sql.HOLDS_ACTIVE, {"b_worker": known}).scalar():
            return register_worker(session, name=name, hostname=hostname, pools=pools, tags=tags,
                                   token_id=token_id, now=now).id
        else:
            worker_id = known
            conn.execute(sql.REREGISTER_WORKER, {"b_worker": known, **values})
        scheduler.emit_now(session, "worker", None, worker_id=worker_id, state=WorkerState.idle, name=name)
        return worker_id


def lease(store: Store, config: FarmConfig, *, worker_id: str, token_id: str,
          warm_job_id: str | None) -> LeaseOffer | None:
    """The worker's next task, or None: prebuilt Core statements on plain rows throughout
    (farm/manager/hot_statements.py: the worker's row, the candidate jobs and tasks, the
    assignment, its event); the job's unchanging parts come from job_facts.py's cache."""
    with store.session() as session:
        row = scheduler.lock_worker(session, worker_id)
        if row is None or row.token_id != token_id:
            _worker(session, worker_id, token_id)  # raises the right error
        conn = session.connection()
        # The worker reports what it really has loaded (its subprocess may have died).
        seen = {"b_worker": worker_id, "b_now": time.time(), "b_warm": warm_job_id}
        if row.state == WorkerState.offline:  # worker_seen: back online
            conn.execute(sql.WORKER_SEEN_STATE, {**seen, "b_state": WorkerState.idle})
            scheduler.emit_now(session, "worker", None, worker_id=worker_id, state=WorkerState.idle)
        else:
            conn.execute(sql.WORKER_SEEN, seen)
        state = WorkerState.idle if row.state == WorkerState.offline else row.state
        me = _WorkerView(id=worker_id, pools=row.pools, tags=row.tags, warm_job_id=warm_job_id)
        got = None
        if row.enabled:
            got = scheduler.lease_next(session, me, lease_seconds=config.lease_seconds, worker_locked=True)
        if got is None:
            if state != WorkerState.idle:  # worker_idle
                conn.execute(sql.WORKER_IDLE, {"b_worker": worker_id, "b_now": time.time()})
                scheduler.emit_now(session, "worker", None, worker_id=worker_id, state=WorkerState.idle)
            return None
        job, task = got.job, got.task
        return LeaseOffer(
            task_id=task.id, lease_id=got.lease_id, job_id=job.id, job_name=job.name,
            frames=list(task.frames), payload=dict(task.payload), stage=job.stage_path,
            bundle=dict(job.bundle) if job.bundle else None, overrides=dict(job.overrides),
            lease_seconds=config.lease_seconds, heartbeat_interval=config.heartbeat_interval,
            task_timeout=job.task_timeout, stall_timeout=job.stall_timeout,
            output_dir=job.output_dir if task.frame_key is None else None, output_names=job.outputs,
            probe_tile_costs=tile_costs.wants_probe(session, task), last_queued=got.last_queued,
            shared_roots=[str(r) for r in config.shared_roots],
        )


@dataclass(frozen=True)
class _WorkerView:
    """What the scheduler reads of a worker (scheduler.WorkerLike), without its ORM row."""

    id: str
    pools: Any
    tags: Any
    warm_job_id: str | None


def append_task_log(session: Session, task_id: str, worker_id: str, lines: Iterable[str]) -> None:
    """Keep a task's log, up to MAX_TASK_LOG characters over all its attempts: a render
    printing a warning per pixel must not fill the database."""
    text = "\n".join(lines).replace("\x00", "\ufffd")  # no text column stores a NUL
    if not text:
        return
    stored = session.scalar(select(func.coalesce(func.sum(func.length(LogChunk.text)), 0))
                            .where(LogChunk.task_id == task_id)) or 0
    if stored >= MAX_TASK_LOG:
        return
    text = text[-MAX_LOG_CHUNK:]
    if stored + len(text) >= MAX_TASK_LOG:
        text = text[: max(MAX_TASK_LOG - stored, 0)] + f"\n[log truncated at {MAX_TASK_LOG} characters]"
    session.add(LogChunk(task_id=task_id, worker_id=worker_id, at=time.time(), text=text))


def heartbeat(store: Store, config: FarmConfig, *, worker_id: str, token_id: str, task_id: str, lease_id: str,
              progress: float | None, log: list[str]) -> float:
    """Renew the lease; returns its new expiry. LeaseLostError tells the worker to stop."""
    if not log:  # most heartbeats: two UPDATEs, no rows loaded (1,000 workers send 200 a second)
        with store.session() as session:
            expires = renew_lease_quickly(session, task_id, worker_id, token_id, lease_id, progress=progress,
                                          lease_seconds=config.lease_seconds)
            if expires is None:
                session.rollback()  # the full path below decides, and says why
        if expires is not None:
            return expires
    with store.session() as session:
        worker = _worker(session, worker_id, token_id)
        worker_seen(session, worker)
        try:
            task = renew_lease(session, task_id, worker_id, lease_id, progress=progress,
                               lease_seconds=config.lease_seconds)
        except LeaseLostError:
            append_task_log(session, task_id, worker_id, log)  # keep what the lost copy said
            raise
        append_task_log(session, task_id, worker_id, log)
        return float(task.lease_expires_at or 0.0)


def _held_task_rendering(session: Session, worker_id: str, token_id: str, task_id: str, lease_id: str,
                         frame: int) -> tuple[Task, Job]:
    """The task this worker holds under `lease_id`, and its job, checking that the task
    renders `frame`: what every output a worker sends must pass."""
    _worker(session, worker_id, token_id)
    task = held_task(session, task_id, worker_id, lease_id)
    if frame not in task.frames:
        raise ForbiddenError(f"task {task_id} does not render frame {frame}")
    job = session.get(Job, task.job_id)
    assert job is not None
    return task, job


@dataclass
class _Upload:
    """One output of a task on its way in: where it goes, and its bytes spooled beside it."""

    frame: int
    kind: str  # "frame" (a final frame, mode frames) or "part" (to be assembled)
    target: Path
    tmp: Path
    size: int = 0
    sha256: str = ""


def _plan_upload(task: Task, job: Job, config: FarmConfig, *, lease_id: str, frame: int, product: int,
                 name_hint: str | None) -> _Upload:
    job_dir = config.job_dir(job.id)
    if task.frame_key is None:
        name = product_output_name(job.spec.get("outputs"), product, name_hint, frame)
        target, kind = inside(job_dir / "outputs", name), "frame"
    else:
        # The product's own name rides along in the part's file name for the assembler.
        hint = _HINT_UNSAFE.sub("_", (name_hint or "").rsplit("/", 1)[-1]) or "product.exr"
        target, kind = inside(job_dir / "parts", f"{task.id}/p{product}.{frame:04d}--{hint}"), "part"
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{lease_id}.{product}.upload")
    return _Upload(frame=frame, kind=kind, target=target, tmp=tmp)


def _spool(upload: _Upload, body: BinaryIO, max_bytes: int) -> None:
    """Copy the bytes beside their target, hashing them on the way in (a 200 MB EXR is
    not read twice); outside any transaction, so a slow upload holds no lock."""
    upload.target.parent.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256()
    with open(upload.tmp, "wb") as out:
        while chunk := body.read(1 << 20):
            upload.size += len(chunk)
            if upload.size > max_bytes:
                raise PayloadTooLargeError(f"output upload larger than {max_bytes} bytes")
            digest.update(chunk)
            out.write(chunk)
    upload.sha256 = digest.hexdigest()


def _still_held(session: Session, worker_id: str, task_id: str, lease_id: str) -> Task:
    """The lease may have been lost while the bytes were in flight."""
    task = session.get(Task, task_id, with_for_update={"key_share": True})
    if task is None or task.state != TaskState.active or task.lease_id != lease_id:
        raise LeaseLostError(f"worker {worker_id} lost task {task_id} during the upload")
    return task


def _register_uploads(session: Session, config: FarmConfig, task: Task, uploads: list[_Upload]) -> list[Output]:
    job_dir = config.job_dir(task.job_id)
    rows = []
    for upload in uploads:
        os.replace(upload.tmp, upload.target)
        rows.append(register_output(session, job_dir, job_id=task.job_id, task_id=task.id, frame=upload.frame,
                                    kind=upload.kind, path=upload.target, size=upload.size, sha256=upload.sha256))
    return rows


def receive_output(store: Store, config: FarmConfig, *, worker_id: str, token_id: str, task_id: str,
                   lease_id: str, frame: int, product: int, name_hint: str | None, body: BinaryIO,
                   max_bytes: int) -> Output:
    """Store one EXR a task produced: a final frame (mode frames) or a part to assemble."""
    with store.session() as session:
        task, job = _held_task_rendering(session, worker_id, token_id, task_id, lease_id, frame)
        upload = _plan_upload(task, job, config, lease_id=lease_id, frame=frame, product=product,
                              name_hint=name_hint)
    try:
        _spool(upload, body, max_bytes)
        with store.session() as session:
            return _register_uploads(session, config, _still_held(session, worker_id, task_id, lease_id),
                                     [upload])[0]
    finally:
        upload.tmp.unlink(missing_ok=True)


def record_shared_output(store: Store, config: FarmConfig, *, worker_id: str, token_id: str, task_id: str,
                         lease_id: str, frame: int, product: int, name_hint: str | None, size: int,
                         sha256: str) -> Output:
    """A worker wrote a finished frame into the job's output_dir on shared storage."""
    with store.session() as session:
        task, job = _held_task_rendering(session, worker_id, token_id, task_id, lease_id, frame)
        folder = shared_output_dir(job.spec, config.shared_roots)
        if folder is None or task.frame_key is not None:
            raise ForbiddenError(f"job {job.id} does not write frames to shared storage from workers")
        target = inside(folder, product_output_name(job.spec.get("outputs"), product, name_hint, frame))
        if target.is_file() and target.stat().st_size != size:  # the server sees the mount: check it
            raise ForbiddenError(f"{target} is {target.stat().st_size} bytes, the worker reported {size}")
        return register_output(session, config.job_dir(job.id), job_id=job.id, task_id=task_id, frame=frame,
                               kind="frame", path=target, shared=True, size=size, sha256=sha256)


def record_tile_costs(store: Store, *, worker_id: str, token_id: str, task_id: str, lease_id: str, frame: int,
                      costs: list[float]) -> int:
    """A worker's probe of the tile costs of the frame its held tile belongs to; returns
    how many tasks of the frame got an estimate."""
    with store.session() as session:
        task, _job = _held_task_rendering(session, worker_id, token_id, task_id, lease_id, frame)
        return tile_costs.record(session, task, frame, costs)


def complete(store: Store, *, worker_id: str, token_id: str, task_id: str, lease_id: str,
             render_seconds: float | None, log: list[str]) -> Any:
    """active → completed; returns the task (a row with TaskOut's fields). The common
    completion (an online worker, the lease held, a job that stays active) takes five
    prebuilt statements and loads no ORM object: the worker's row, the task's, the event,
    the job's row locked and one index probe (the lock order of farm/state_machine);
    whatever else applies (a job to settle, an offline worker, a lost lease) takes the
    state machine's full path, which decides and says why."""
    with store.session() as session:
        now = time.time()
        conn = session.connection()
        task = None
        if conn.execute(sql.TOUCH_ONLINE_WORKER, {"b_worker": worker_id, "b_token": token_id, "b_now": now}).rowcount:
            task = conn.execute(sql.COMPLETE, {"b_task": task_id, "b_worker": worker_id, "b_lease": lease_id,
                                               "b_now": now, "b_seconds": render_seconds}).one_or_none()
        if task is not None:
            scheduler.emit_now(session, "task", task.job_id, task.id, state=task.state, attempts=task.attempts,
                               worker_id=task.worker_id, progress=task.progress)
            job_state = conn.execute(sql.LOCK_JOB_STATE, {"b_job": task.job_id}).scalar()
            # settle_job's answer when the job is active with a task left to run: no change.
            if not (job_state == JobState.active and conn.execute(sql.HAS_WORK, {"b_job": task.job_id}).scalar()):
                settle_job(session, persistence.job(session, task.job_id, lock=True), now)
            append_task_log(session, task_id, worker_id, log)
            return task
        session.rollback()
    return _complete_fully(store, worker_id=worker_id, token_id=token_id, task_id=task_id, lease_id=lease_id,
                           render_seconds=render_seconds, log=log)


def _complete_fully(store: Store, *, worker_id: str, token_id: str, task_id: str, lease_id: str,
                    render_seconds: float | None, log: list[str]) -> Task:
    with store.session() as session:
        worker = _worker(session, worker_id, token_id)
        worker_seen(session, worker)
        task = complete_task(session, task_id, worker_id, lease_id, render_seconds=render_seconds)
        append_task_log(session, task_id, worker_id, log)  # after the lease check: the task exists
        return task


def report(store: Store, config: FarmConfig, *, worker_id: str, token_id: str, task_id: str, lease_id: str,
           outputs: list[tuple[int, int, str | None, BinaryIO]], render_seconds: float | None, log: list[str],
           max_bytes: int) -> Task:
    """Store every output of a task and complete it: a worker's whole report in one
    request, and two transactions. The first checks the lease and each output's frame;
    the bytes are then spooled with no transaction open; the second checks the lease
    again and registers the outputs and completes the task together, so a lease lost on
    the way leaves neither (LeaseLostError)."""
    with store.session() as session:
        uploads = []
        for frame, product, name_hint, _body in outputs:
            task, job = _held_task_rendering(session, worker_id, token_id, task_id, lease_id, frame)
            uploads.append(_plan_upload(task, job, config, lease_id=lease_id, frame=frame, product=product,
                                        name_hint=name_hint))
    try:
        for upload, (*_, body) in zip(uploads, outputs, strict=True):
            _spool(upload, body, max_bytes)
        with store.session() as session:
            worker = _worker(session, worker_id, token_id)
            worker_seen(session, worker)  # the worker's row first: the lock order of every transition
            _register_uploads(session, config, _still_held(session, worker_id, task_id, lease_id), uploads)
            append_task_log(session, task_id, worker_id, log)
            return complete_task(session, task_id, worker_id, lease_id, render_seconds=render_seconds)
    finally:
        for upload in uploads:
            upload.tmp.unlink(missing_ok=True)


def fail(store: Store, config: FarmConfig, *, worker_id: str, token_id: str, task_id: str, lease_id: str, reason: str,
         message: str, log: list[str]) -> Task:
    with store.session() as session:
        worker = _worker(session, worker_id, token_id)
        worker_seen(session, worker)
        task = fail_task(session, task_id, worker_id, lease_id, reason=reason,
                         message=message.replace("\x00", "\ufffd"))
        append_task_log(session, task_id, worker_id, log)
        # Parts of a failed attempt must not be assembled with the next attempt's.
        session.execute(delete(Output).where(Output.task_id == task_id, Output.kind == "part"))
    shutil.rmtree(config.job_dir(task.job_id) / "parts" / task_id, ignore_errors=True)
    return task


def release(store: Store, *, worker_id: str, token_id: str, task_id: str, lease_id: str, log: list[str]) -> Task:
    """A worker shutting down hands its task back without spending a retry."""
    with store.session() as session:
        _worker(session, worker_id, token_id)
        task = release_task(session, task_id, worker_id, lease_id)
        append_task_log(session, task_id, worker_id, log)
        return task


def sign_off(store: Store, *, worker_id: str, token_id: str) -> None:
    with store.session() as session:
        worker_offline(session, _worker(session, worker_id, token_id))


def bundle_archive(store: Store, config: FarmConfig, bundle_hash: str) -> tuple[Path, str]:
    with store.session() as session:
        row = session.get(Bundle, bundle_hash)
        if row is None:
            raise NotFoundError(f"no bundle {bundle_hash}")
        path = config.bundles_dir / row.hash / row.filename
    if not path.is_file():
        raise NotFoundError(f"bundle {bundle_hash} is missing from {config.bundles_dir}")
    return path, row.filename

