"""Worker endpoints (worker tokens), the worker list, bundle downloads and tokens."""

from __future__ import annotations

import tempfile
import time
from typing import Annotated

from fastapi import APIRouter, Depends, File, Form, Query, Request, Response, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse
from pydantic import ValidationError

from tessera.farm.errors import JobSpecError, PayloadTooLargeError
from tessera.farm.job.spec import FRAME_MAX, FRAME_MIN
from tessera.farm.manager import dispatch, host_stats
from tessera.farm.state_machine.worker_control import disable_worker as disable_worker_now
from tessera.farm.state_machine.workers import set_worker_enabled
from tessera.farm.store import queries
from tessera.farm.store.db import Token
from tessera.farm.store.tokens import Role, create_token, revoke_token, rotate_token
from tessera.service import auth
from tessera.service.models import (
    CompleteIn,
    CompleteOut,
    ErrorOut,
    FailIn,
    HeartbeatIn,
    HeartbeatOut,
    LeaseIn,
    LeaseOut,
    RegisterIn,
    RegisterOut,
    ReleaseIn,
    ReportIn,
    RotateIn,
    SharedOutputIn,
    TaskOut,
    TileCostsIn,
    TileCostsOut,
    TokenIn,
    TokenOut,
    WorkerOut,
    errors,
)

router = APIRouter(responses=errors(401, 403, 404, 413, 422))
WorkerToken = Annotated[Token, Depends(auth.worker)]
LEASE_LOST = {409: {"model": ErrorOut, "description": "the lease is lost: stop the task"}}


@router.post("/workers/register", response_model=RegisterOut, tags=["workers"])
def register(request: Request, body: RegisterIn, token: WorkerToken) -> RegisterOut:
    worker_id = dispatch.register(request.app.state.store, token_id=token.id, name=body.name,
                                  hostname=body.hostname, pools=body.pools, tags=body.tags)
    config = request.app.state.config
    return RegisterOut(worker_id=worker_id, heartbeat_interval=config.heartbeat_interval,
                       lease_seconds=config.lease_seconds)


@router.post("/workers/{worker_id}/lease", response_model=LeaseOut, tags=["workers"],
             responses={204: {"description": "nothing to do now"}})
async def lease(request: Request, worker_id: str, body: LeaseIn, token: WorkerToken,
                wait: Annotated[float, Query(ge=0, le=60, description="long-poll: seconds to wait for work")] = 0,
                ) -> LeaseOut | Response:
    """The next task for this worker, or 204. With `wait`, an idle worker's request is held
    until work appears (or the time is up) instead of the worker polling."""
    work = request.app.state.work
    deadline = time.monotonic() + wait
    if body.host is not None:
        await run_in_threadpool(host_stats.record, request.app.state.store, worker_id=worker_id,
                                token_id=token.id, host=body.host.model_dump())
    while True:
        event = work.current()  # before looking: a notification during the look still wakes us
        offer = await run_in_threadpool(dispatch.lease, request.app.state.store, request.app.state.config,
                                        worker_id=worker_id, token_id=token.id, warm_job_id=body.warm_job_id)
        if offer is not None:
            return LeaseOut(**offer.__dict__)
        # Wait for a notification, re-looking every 2 s; in 0.5 s slices so that a worker
        # that went away (or a server shutting down) does not keep the request open.
        recheck = time.monotonic() + 2.0
        while not (event is not None and event.is_set()) and time.monotonic() < min(recheck, deadline):
            if await request.is_disconnected():
                return Response(status_code=204)
            await work.wait(event, max(0.0, min(0.5, deadline - time.monotonic())))
        if time.monotonic() >= deadline:
            return Response(status_code=204)


@router.post("/workers/{worker_id}/tasks/{task_id}/heartbeat", response_model=HeartbeatOut, tags=["workers"],
             responses=LEASE_LOST)
def heartbeat(request: Request, worker_id: str, task_id: str, body: HeartbeatIn, token: WorkerToken) -> HeartbeatOut:
    expires = dispatch.heartbeat(request.app.state.store, request.app.state.config, worker_id=worker_id,
                                 token_id=token.id, task_id=task_id, lease_id=body.lease_id,
                                 progress=body.progress, log=body.log)
    if body.host is not None:  # after the renewal: a lost lease answers 409 without it
        host_stats.record(request.app.state.store, worker_id=worker_id, token_id=token.id,
                          host=body.host.model_dump())
    return HeartbeatOut(lease_expires_at=expires)


@router.put("/workers/{worker_id}/tasks/{task_id}/outputs", tags=["workers"], status_code=201,
            responses=LEASE_LOST)
async def upload_output(
    request: Request, worker_id: str, task_id: str, token: WorkerToken,
    lease_id: str, frame: Annotated[int, Query(ge=FRAME_MIN, le=FRAME_MAX)],
    product: Annotated[int, Query(ge=0, lt=64)] = 0, name: str | None = None,
) -> dict[str, object]:
    """Upload one EXR of the task (raw body)."""
    config = request.app.state.config
    spool = tempfile.SpooledTemporaryFile(max_size=8 << 20, dir=config.data_dir)
    try:
        size = 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > config.max_upload_bytes:
                raise PayloadTooLargeError(f"output larger than {config.max_upload_bytes} bytes")
            spool.write(chunk)
        spool.seek(0)
        row = await run_in_threadpool(
            dispatch.receive_output, request.app.state.store, config, worker_id=worker_id, token_id=token.id,
            task_id=task_id, lease_id=lease_id, frame=frame, product=product, name_hint=name, body=spool,
            max_bytes=config.max_upload_bytes)
    finally:
        spool.close()
    return {"id": row.id, "name": row.name, "size": row.size, "sha256": row.sha256}


@router.post("/workers/{worker_id}/tasks/{task_id}/shared-outputs", tags=["workers"], status_code=201,
             responses=LEASE_LOST)
def shared_output(request: Request, worker_id: str, task_id: str, body: SharedOutputIn,
                  token: WorkerToken) -> dict[str, object]:
    """Report a frame the worker wrote into the job's `output_dir` on shared storage."""
    row = dispatch.record_shared_output(request.app.state.store, request.app.state.config, worker_id=worker_id,
                                        token_id=token.id, task_id=task_id, lease_id=body.lease_id,
                                        frame=body.frame, product=body.product, name_hint=body.name,
                                        size=body.size, sha256=body.sha256)
    return {"id": row.id, "name": row.name, "size": row.size, "sha256": row.sha256}


@router.post("/workers/{worker_id}/tasks/{task_id}/tile-costs", response_model=TileCostsOut, tags=["workers"],
             responses=LEASE_LOST)
def tile_costs(request: Request, worker_id: str, task_id: str, body: TileCostsIn, token: WorkerToken) -> TileCostsOut:
    """The relative cost of each tile of the held tile's frame, from the worker's probe
    (asked for by `probe_tile_costs` in the lease): the frame's queued tiles are then
    leased costliest first."""
    updated = dispatch.record_tile_costs(request.app.state.store, worker_id=worker_id, token_id=token.id,
                                         task_id=task_id, lease_id=body.lease_id, frame=body.frame,
                                         costs=body.costs)
    return TileCostsOut(updated=updated)


@router.post("/workers/{worker_id}/tasks/{task_id}/complete", response_model=CompleteOut, tags=["workers"],
             responses=LEASE_LOST)
def complete(request: Request, worker_id: str, task_id: str, body: CompleteIn, token: WorkerToken) -> CompleteOut:
    """Complete a task; with `lease_next`, the next task comes back in the same round trip
    (one request less per task: the farm's overhead is per request)."""
    store, config = request.app.state.store, request.app.state.config
    task = dispatch.complete(store, worker_id=worker_id, token_id=token.id, task_id=task_id,
                             lease_id=body.lease_id, render_seconds=body.render_seconds, log=body.log)
    request.app.state.work.notify()  # a max_workers slot may have freed
    if task.frame_key is not None:
        request.app.state.background.poke_assembler()
    offer = None
    if body.lease_next:
        offer = dispatch.lease(store, config, worker_id=worker_id, token_id=token.id, warm_job_id=body.warm_job_id)
    return CompleteOut(task=TaskOut.of(task), next=LeaseOut(**offer.__dict__) if offer else None)


@router.post("/workers/{worker_id}/tasks/{task_id}/report", response_model=TaskOut, tags=["workers"],
             responses=LEASE_LOST)
def report(
    request: Request, worker_id: str, task_id: str, token: WorkerToken,
    report: Annotated[str, Form(description="ReportIn as JSON: the completion and what each output part is")],
    output: Annotated[list[UploadFile] | None, File(description="the task's EXRs, in the order of `outputs`")] = None,
) -> TaskOut:
    """Store a task's outputs and complete it in one request (multipart/form-data): what
    `PUT .../outputs` for each output and then `POST .../complete` do, one round trip
    instead of one per output plus one."""
    try:
        body = ReportIn.model_validate_json(report)
    except ValidationError as exc:
        raise JobSpecError(f"invalid report: {exc.errors()[0].get('msg', 'invalid')}") from None
    files = output or []
    if len(files) != len(body.outputs):
        raise JobSpecError(f"the report lists {len(body.outputs)} outputs but carries {len(files)} files")
    store, config = request.app.state.store, request.app.state.config
    parts = [(o.frame, o.product, o.name, f.file) for o, f in zip(body.outputs, files, strict=True)]
    task = dispatch.report(store, config, worker_id=worker_id, token_id=token.id, task_id=task_id,
                           lease_id=body.lease_id, render_seconds=body.render_seconds, log=body.log,
                           outputs=parts, max_bytes=config.max_upload_bytes)
    request.app.state.work.notify()  # a max_workers slot may have freed
    if task.frame_key is not None:
        request.app.state.background.poke_assembler()
    return TaskOut.of(task)


@router.post("/workers/{worker_id}/tasks/{task_id}/fail", response_model=TaskOut, tags=["workers"],
             responses=LEASE_LOST)
def fail(request: Request, worker_id: str, task_id: str, body: FailIn, token: WorkerToken) -> TaskOut:
    task = dispatch.fail(request.app.state.store, request.app.state.config, worker_id=worker_id,
                         token_id=token.id, task_id=task_id, lease_id=body.lease_id,
                         reason=body.reason, message=body.message, log=body.log)
    request.app.state.work.notify()  # requeued for another worker
    return TaskOut.of(task)


@router.post("/workers/{worker_id}/tasks/{task_id}/release", response_model=TaskOut, tags=["workers"],
             responses=LEASE_LOST)
def release(request: Request, worker_id: str, task_id: str, body: ReleaseIn, token: WorkerToken) -> TaskOut:
    """Hand a task back without spending a retry (the worker is shutting down)."""
    task = dispatch.release(request.app.state.store, worker_id=worker_id, token_id=token.id,
                            task_id=task_id, lease_id=body.lease_id, log=body.log)
    request.app.state.work.notify()
    return TaskOut.of(task)


@router.post("/workers/{worker_id}/sign-off", status_code=204, tags=["workers"])
def sign_off(request: Request, worker_id: str, token: WorkerToken) -> Response:
    dispatch.sign_off(request.app.state.store, worker_id=worker_id, token_id=token.id)
    return Response(status_code=204)


@router.get("/workers", response_model=list[WorkerOut], tags=["workers"])
def list_workers(request: Request, _token: Annotated[Token, Depends(auth.submitter)]) -> list[WorkerOut]:
    with request.app.state.store.session() as session:
        return [WorkerOut.of(w) for w in queries.workers(session)]


@router.post("/workers/{worker_id}/disable", response_model=WorkerOut, tags=["workers"])
def disable_worker(request: Request, worker_id: str, _token: Annotated[Token, Depends(auth.wrangler)],
                   stop_running: Annotated[bool, Query(description="also requeue the tasks it runs now (without "
                                                                   "spending a retry); else it drains")] = False,
                   ) -> WorkerOut:
    """Drain a worker: it finishes its task and takes no more until enabled. With
    `stop_running` its running tasks go back to the queue at once."""
    with request.app.state.store.session() as session:
        worker = WorkerOut.of(disable_worker_now(session, worker_id, stop_running=stop_running))
    if stop_running:
        request.app.state.work.notify()  # the requeued tasks wake idle workers
    return worker


@router.post("/workers/{worker_id}/enable", response_model=WorkerOut, tags=["workers"])
def enable_worker(request: Request, worker_id: str, _token: Annotated[Token, Depends(auth.wrangler)]) -> WorkerOut:
    with request.app.state.store.session() as session:
        worker = WorkerOut.of(set_worker_enabled(session, worker_id, True))
    request.app.state.work.notify()
    return worker


@router.get("/bundles/{bundle_hash}", response_class=FileResponse, tags=["workers"])
def download_bundle(request: Request, bundle_hash: str, _token: WorkerToken) -> FileResponse:
    """An uploaded bundle, as uploaded; workers check the sha256 against `bundle_hash`."""
    path, filename = dispatch.bundle_archive(request.app.state.store, request.app.state.config, bundle_hash)
    return FileResponse(path, media_type="application/octet-stream", filename=filename)


@router.post("/tokens", response_model=TokenOut, status_code=201, tags=["admin"])
def new_token(request: Request, body: TokenIn, _token: Annotated[Token, Depends(auth.admin)]) -> TokenOut:
    with request.app.state.store.session() as session:
        token, secret = create_token(session, body.name, Role(body.role), expires_in=body.expires_in)
        return TokenOut.of(token, secret)


@router.get("/tokens", response_model=list[TokenOut], tags=["admin"])
def list_tokens(request: Request, _token: Annotated[Token, Depends(auth.admin)]) -> list[TokenOut]:
    """Live tokens (neither revoked nor expired), without their secrets."""
    from sqlalchemy import select

    now = time.time()
    with request.app.state.store.session() as session:
        return [TokenOut.of(t) for t in session.scalars(select(Token)) if t.live(now)]


@router.post("/tokens/{token_id}/rotate", response_model=TokenOut, tags=["admin"],
             responses={404: {"model": ErrorOut}, 409: {"model": ErrorOut}})
def rotate(request: Request, token_id: str, token: Annotated[Token, Depends(auth.any_token)],
           body: RotateIn | None = None) -> TokenOut:
    """A new secret for the token (shown once); the old secret stops working now. An admin
    may rotate any token, any other token itself (`GET /tokens/self` gives its id)."""
    with request.app.state.store.session() as session:
        rotated, secret = rotate_token(session, token_id, by=token, expires_in=body.expires_in if body else None)
        return TokenOut.of(rotated, secret)


@router.get("/tokens/self", response_model=TokenOut, tags=["admin"])
def own_token(token: Annotated[Token, Depends(auth.any_token)]) -> TokenOut:
    """The caller's own token (id, name, role, expiry): any role."""
    return TokenOut.of(token)


@router.delete("/tokens/{token_id}", status_code=204, tags=["admin"],
               responses={404: {"model": ErrorOut}, 409: {"model": ErrorOut}})
def delete_token(request: Request, token_id: str, _token: Annotated[Token, Depends(auth.admin)]) -> Response:
    """Revoke a token; 409 for the farm's last live admin token."""
    with request.app.state.store.session() as session:
        revoke_token(session, token_id)
    return Response(status_code=204)
