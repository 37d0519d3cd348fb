"""Job, task, output and event endpoints (submitters and admins)."""

from __future__ import annotations

import asyncio
import json
import shutil
import tempfile
from collections.abc import AsyncIterator, Callable
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, File, Form, Header, Path, Query, Request, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, Response, StreamingResponse
from pydantic import ValidationError
from sqlalchemy.orm import Session

from tessera.farm.errors import JobSpecError, NotFoundError, PayloadTooLargeError
from tessera.farm.job import openjd
from tessera.farm.job.outputs import inside
from tessera.farm.job.spec import JobSpec
from tessera.farm.manager.assembly import write_preview
from tessera.farm.manager.progress import job_progress, jobs_progress
from tessera.farm.manager.submit import submit_job, submit_upload
from tessera.farm.state_machine import tasks as task_transitions
from tessera.farm.state_machine.dependencies import add_dependencies, remove_dependency
from tessera.farm.state_machine.jobs import (
    cancel_job,
    delete_job,
    pause_job,
    resume_job,
    retry_job,
    set_pool,
    set_priority,
)
from tessera.farm.store import overview, queries
from tessera.farm.store.db import Job, Task, Token
from tessera.farm.store.tokens import require_job_owner
from tessera.service import auth
from tessera.service.models import (
    INT64_MAX,
    DependenciesIn,
    FrameOut,
    JobOut,
    JobPage,
    JobPatch,
    JobStateName,
    LogLine,
    OutputOut,
    TaskLog,
    TaskOut,
    TaskStateName,
    errors,
)

router = APIRouter(tags=["jobs"], responses=errors(401, 403, 404, 413, 422))
# Reading is open to every submitter; changing a job (pause, resume, cancel, retry,
# priority, delete, a task's retry) is for its owner, a wrangler or an admin
# (farm/store/tokens.py require_job_owner).
Submitter = Annotated[Token, Depends(auth.submitter)]


def _job_out(request: Request, job_id: str, *, new_work: bool = False) -> JobOut:
    if new_work:
        request.app.state.work.notify()  # wake idle workers waiting in a lease request
    with request.app.state.store.session() as session:
        job = queries.get_job(session, job_id)
        # The summary from grouped queries: a 100,000-task job is not read row by row
        # (that took 3 s); per-frame detail is GET /jobs/{id}/frames.
        return JobOut.of(job, jobs_progress(session, [job])[job.id], overview.job_links(session, [job.id])[job.id])


@router.post("/jobs", status_code=201, response_model=JobOut)
def submit(request: Request, spec: JobSpec, token: Submitter) -> JobOut:
    """Submit a job whose stage is on shared storage (or an earlier upload, by `bundle`)."""
    job = submit_job(request.app.state.store, request.app.state.config, spec, submitted_by=token.name)
    return _job_out(request, job.id, new_work=True)


@router.post("/jobs/upload", status_code=201, response_model=JobOut)
def submit_with_upload(
    request: Request,
    token: Submitter,
    spec: Annotated[str, Form(description="the JobSpec as JSON; `stage` names the stage inside the bundle")],
    file: Annotated[UploadFile, File(description=".usd, .usda, .usdc, .usdz or a .zip bundle")],
) -> JobOut:
    """Submit a job with its stage uploaded (multipart/form-data)."""
    try:
        data = json.loads(spec)
    except json.JSONDecodeError as exc:
        raise JobSpecError(f"spec is not valid JSON: {exc}") from None
    if isinstance(data, dict):
        data.setdefault("stage", "-")  # "-": the bundle's only top-level USD file
    try:
        job_spec = JobSpec.model_validate(data)
    except ValidationError as exc:
        raise JobSpecError(_pydantic_message(exc), detail=json.loads(exc.json(include_url=False))) from None
    config = request.app.state.config
    config.data_dir.mkdir(parents=True, exist_ok=True)
    incoming = FsPath(tempfile.mkdtemp(prefix="upload-", dir=config.data_dir))
    try:
        target = incoming / "upload"
        size = 0
        with open(target, "wb") as out:
            while chunk := file.file.read(1 << 20):
                size += len(chunk)
                if size > config.max_upload_bytes:
                    raise PayloadTooLargeError(f"upload larger than {config.max_upload_bytes} bytes")
                out.write(chunk)
        job = submit_upload(request.app.state.store, config, job_spec, target, file.filename or "",
                            submitted_by=token.name)
    finally:
        shutil.rmtree(incoming, ignore_errors=True)
    return _job_out(request, job.id, new_work=True)


def _pydantic_message(exc: ValidationError) -> str:
    parts = [f"{'.'.join(str(p) for p in e['loc']) or 'spec'}: {e['msg']}" for e in exc.errors()[:5]]
    return "invalid job spec: " + "; ".join(parts)


@router.post("/jobs/openjd", status_code=201, response_model=JobOut)
def submit_openjd(
    request: Request, token: Submitter, template: dict[str, Any],
    parameters: Annotated[
        str | None, Query(description="job parameters as JSON, e.g. {\"Stage\": \"/x.usda\"}")] = None,
    priority: Annotated[int | None, Query(ge=0, le=100)] = None,
    pool: Annotated[str | None, Query(pattern=r"^[A-Za-z0-9_.\-]{1,64}$")] = None,
) -> JobOut:
    """Submit an Open Job Description template of the shape Tessera exports."""
    try:
        values = json.loads(parameters) if parameters else {}
    except json.JSONDecodeError as exc:
        raise JobSpecError(f"parameters is not valid JSON: {exc}") from None
    spec = openjd.import_template(template, values)
    update: dict[str, Any] = {}
    if priority is not None:
        update["priority"] = priority
    if pool is not None:
        update["pool"] = pool
    if update:
        try:
            spec = JobSpec.model_validate({**spec.model_dump(), **update})
        except ValidationError as exc:
            raise JobSpecError(_pydantic_message(exc)) from None
    job = submit_job(request.app.state.store, request.app.state.config, spec, submitted_by=token.name)
    return _job_out(request, job.id, new_work=True)


@router.get("/jobs", response_model=JobPage)
def list_jobs(
    request: Request, _token: Submitter,
    state: Annotated[list[JobStateName] | None, Query()] = None, pool: str | None = None, name: str | None = None,
    submitted_by: str | None = None, limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=INT64_MAX)] = 0,
    archived: Annotated[Literal["false", "true", "all"], Query(description="archived jobs: left out (false, the "
                                                                          "default), only them, or all")] = "false",
) -> JobPage:
    only = {"false": False, "true": True, "all": None}[archived]
    with request.app.state.store.session() as session:
        rows, total = queries.list_jobs(session, queries.JobFilter(state, pool, name, submitted_by, limit, offset,
                                                                   only))
        progress = jobs_progress(session, rows)
        links = overview.job_links(session, [j.id for j in rows])
        return JobPage(jobs=[JobOut.of(j, progress[j.id], links[j.id]) for j in rows], total=total)


@router.get("/jobs/{job_id}", response_model=JobOut)
def get_job(request: Request, job_id: str, _token: Submitter) -> JobOut:
    return _job_out(request, job_id)


@router.get("/jobs/{job_id}/frames", response_model=list[FrameOut])
def job_frames(request: Request, job_id: str, _token: Submitter) -> list[FrameOut]:
    """Per-frame progress (and assembly state for tile and sample-pass jobs)."""
    with request.app.state.store.session() as session:
        p = job_progress(session, queries.get_job(session, job_id))
    return [FrameOut(frame=f, percent=round(v, 2), assembly=p.assembly.get(f)) for f, v in sorted(p.frames.items())]


TASK_PAGE = 1000


@router.get("/jobs/{job_id}/tasks", response_model=list[TaskOut],
            responses={200: {"headers": {"X-Total-Count": {"description": "tasks of the job in the asked states, "
                                                           "over all pages", "schema": {"type": "integer"}}}}})
def job_tasks(request: Request, response: Response, job_id: str, _token: Submitter,
              state: Annotated[list[TaskStateName] | None, Query()] = None,
              limit: Annotated[int, Query(ge=1, le=10000, description="at most this many")] = TASK_PAGE,
              offset: Annotated[int, Query(ge=0, le=INT64_MAX, description="skip this many, in index order")] = 0,
              ) -> list[TaskOut]:
    """A page of the job's tasks in index order (`X-Total-Count` says how many there are)."""
    with request.app.state.store.session() as session:
        tasks = queries.job_tasks(session, job_id, state, limit=limit, offset=offset)
        response.headers["X-Total-Count"] = str(queries.count_job_tasks(session, job_id, state))
        return _tasks_out(session, tasks)


def _tasks_out(session: Session, tasks: list[Task]) -> list[TaskOut]:
    """Tasks with their worker's name and how many times each ran (farm/store/overview.py)."""
    names = overview.task_workers(session, tasks)
    runs = overview.task_runs(session, tasks)
    return [TaskOut.of(t, worker_name=names.get(t.id), runs=runs[t.id]) for t in tasks]


@router.get("/jobs/{job_id}/openjd")
def export_openjd(request: Request, job_id: str, _token: Submitter) -> dict[str, Any]:
    """The job as an Open Job Description template (validated with openjd-model)."""
    with request.app.state.store.session() as session:
        job = queries.get_job(session, job_id)
        spec = JobSpec.model_validate(job.spec)
    return openjd.export_template(spec, stage=job.stage_path)


def _control(request: Request, token: Token, job_id: str, transition: Callable[[Session, str], Job]) -> JobOut:
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        transition(session, job_id)
    return _job_out(request, job_id, new_work=transition in (resume_job, retry_job))


@router.post("/jobs/{job_id}/pause", response_model=JobOut, responses=errors(409))
def pause(request: Request, job_id: str, token: Submitter,
          stop_running: Annotated[bool, Query(description="also stop running tasks and requeue them "
                                                          "without spending a retry")] = False) -> JobOut:
    """Stop leasing the job's tasks; running tasks finish (or stop, with stop_running)."""
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        pause_job(session, job_id, stop_running=stop_running)
    return _job_out(request, job_id)


@router.post("/jobs/{job_id}/resume", response_model=JobOut, responses=errors(409))
def resume(request: Request, job_id: str, token: Submitter) -> JobOut:
    return _control(request, token, job_id, resume_job)


@router.post("/jobs/{job_id}/cancel", response_model=JobOut, responses=errors(409))
def cancel(request: Request, job_id: str, token: Submitter) -> JobOut:
    """Cancel unfinished tasks; running renders get SIGTERM, then SIGKILL after the grace."""
    return _control(request, token, job_id, cancel_job)


@router.post("/jobs/{job_id}/retry", response_model=JobOut, responses=errors(409))
def retry(request: Request, job_id: str, token: Submitter) -> JobOut:
    """Requeue the job's failed and cancelled tasks with fresh retries."""
    return _control(request, token, job_id, retry_job)


@router.patch("/jobs/{job_id}", response_model=JobOut, responses=errors(409))
def patch_job(request: Request, job_id: str, body: JobPatch, token: Submitter) -> JobOut:
    """Change a live job's priority and/or pool."""
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        if body.priority is not None:
            set_priority(session, job_id, body.priority)
        if body.pool is not None:
            set_pool(session, job_id, body.pool)
    return _job_out(request, job_id, new_work=True)


@router.post("/jobs/{job_id}/dependencies", response_model=JobOut, responses=errors(409))
def add_job_dependencies(request: Request, job_id: str, body: DependenciesIn, token: Submitter) -> JobOut:
    """Make a job that has not started wait for more jobs (a queued one goes back to
    `waiting`). 422 for an unknown job, the job itself, a failed or cancelled one, or a
    cycle; 409 once the job has started."""
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        add_dependencies(session, job_id, body.depends_on)
    return _job_out(request, job_id)


@router.delete("/jobs/{job_id}/dependencies/{depends_on}", response_model=JobOut)
def remove_job_dependency(request: Request, job_id: str, depends_on: str, token: Submitter) -> JobOut:
    """Stop waiting for one job; a job left waiting for nothing is queued at once."""
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        remove_dependency(session, job_id, depends_on)
    return _job_out(request, job_id, new_work=True)


@router.delete("/jobs/{job_id}", status_code=204, responses=errors(409))
def delete(request: Request, job_id: str, token: Submitter) -> Response:
    """Delete a finished (completed, failed or cancelled) job with its tasks, logs and files
    in the job folder. Frames written to shared storage stay."""
    with request.app.state.store.session() as session:
        require_job_owner(session, token, job_id)
        delete_job(session, job_id)
    shutil.rmtree(request.app.state.config.job_dir(job_id), ignore_errors=True)
    return Response(status_code=204)


@router.get("/tasks/{task_id}", response_model=TaskOut)
def get_task(request: Request, task_id: str, _token: Submitter) -> TaskOut:
    with request.app.state.store.session() as session:
        return _tasks_out(session, [queries.get_task(session, task_id)])[0]


@router.post("/tasks/{task_id}/retry", response_model=TaskOut, responses=errors(409))
def retry_task(request: Request, task_id: str, token: Submitter) -> TaskOut:
    with request.app.state.store.session() as session:
        require_job_owner(session, token, queries.get_task(session, task_id).job_id)
        task = TaskOut.of(task_transitions.retry_task(session, task_id))
    request.app.state.work.notify()
    return task


@router.get("/tasks/{task_id}/log", response_model=TaskLog)
def task_log(request: Request, task_id: str, _token: Submitter,
             after: Annotated[int, Query(ge=0, le=INT64_MAX, description="log chunks after this id")] = 0,
             ) -> TaskLog:
    with request.app.state.store.session() as session:
        chunks = queries.task_log(session, task_id, after)
        failures = queries.task_failures(session, task_id)
        lines = [LogLine(at=c.at, worker_id=c.worker_id, text=c.text) for c in chunks]
        lines += [LogLine(at=f.at, worker_id=f.worker_id, text=f"[attempt failed: {f.reason}] {f.message}")
                  for f in failures]
        lines.sort(key=lambda line: line.at)
        return TaskLog(task_id=task_id, chunks=lines)


@router.get("/jobs/{job_id}/outputs", response_model=list[OutputOut])
def outputs(request: Request, job_id: str, _token: Submitter) -> list[OutputOut]:
    with request.app.state.store.session() as session:
        return [OutputOut(id=o.id, frame=o.frame, kind=o.kind, location=o.location, name=o.name, size=o.size,
                          sha256=o.sha256) for o in queries.job_outputs(session, job_id)]


OutputId = Annotated[int, Path(ge=0, le=INT64_MAX)]


def _output_path(request: Request, job_id: str, output_id: int) -> FsPath:
    config = request.app.state.config
    with request.app.state.store.session() as session:
        row = queries.get_output(session, job_id, output_id)
    if row.location == "shared":
        path = FsPath(row.name).resolve()
        if not any(path.is_relative_to(r) for r in config.shared_roots):  # roots may have changed since
            raise NotFoundError(f"output {row.name} is no longer inside a shared root")
    else:
        path = inside(config.job_dir(job_id), row.name)
    if not path.is_file():
        raise NotFoundError(f"output {row.name} of job {job_id} is missing on disk")
    return path


@router.get("/jobs/{job_id}/outputs/{output_id}", response_class=FileResponse)
def download_output(request: Request, job_id: str, output_id: OutputId, _token: Submitter) -> FileResponse:
    path = _output_path(request, job_id, output_id)
    return FileResponse(path, media_type="image/x-exr", filename=path.name)


@router.get("/jobs/{job_id}/outputs/{output_id}/preview", response_class=FileResponse)
def preview(request: Request, job_id: str, output_id: OutputId, _token: Submitter) -> FileResponse:
    """An sRGB PNG of the output, made on first request and kept."""
    path = _output_path(request, job_id, output_id)
    job_dir = request.app.state.config.job_dir(job_id)
    png = inside(job_dir / "previews", f"{output_id}.png")
    if not png.is_file() or png.stat().st_mtime < path.stat().st_mtime:
        write_preview(path, png)
    return FileResponse(png, media_type="image/png")


@router.get("/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}, "description": "server-sent events"}})
async def events(
    request: Request, _token: Submitter, job_id: str | None = None,
    last_event_id: Annotated[str | None, Header()] = None,
    after: Annotated[int | None, Query(ge=0, le=INT64_MAX)] = None,
) -> StreamingResponse:
    """Server-sent events of job, task, frame and worker changes. Resume with
    `Last-Event-ID` (or `?after=`); events are read from the database, so a client
    resumes across service restarts without missing one."""
    store = request.app.state.store
    resume = last_event_id or ""
    start = after if after is not None else (
        int(resume) if resume.isascii() and resume.isdigit() and int(resume) <= INT64_MAX else None)
    if start is None:
        def newest() -> int:
            with store.session() as session:
                return queries.last_event_id(session)
        start = await run_in_threadpool(newest)

    async def stream() -> AsyncIterator[str]:
        cursor = start
        idle = 0.0
        yield "retry: 2000\n\n"
        while not await request.is_disconnected():
            def fetch(after: int) -> list[dict[str, Any]]:
                with store.session() as session:
                    return [{"id": e.id, "kind": e.kind, "at": e.at, "job_id": e.job_id, "task_id": e.task_id,
                             "data": e.data} for e in queries.events_after(session, after, job_id)]
            batch = await run_in_threadpool(fetch, cursor)
            for event in batch:
                cursor = event["id"]
                yield f"id: {event['id']}\nevent: {event['kind']}\ndata: {json.dumps(event)}\n\n"
            if batch:
                idle = 0.0
            else:
                await asyncio.sleep(0.5)
                idle += 0.5
                if idle >= 15.0:  # keeps proxies from closing an idle stream
                    idle = 0.0
                    yield ": keep-alive\n\n"

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
