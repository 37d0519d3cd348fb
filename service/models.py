"""Pydantic models of the API's requests and responses (the OpenAPI document is built
from these and checked in as schemas/openapi.json)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from tessera.farm.job.spec import FRAME_MAX, FRAME_MIN, refuse_nul
from tessera.farm.manager.error_summary import user_message
from tessera.farm.manager.progress import JobProgress
from tessera.farm.store.db import Job, Task, Worker
from tessera.farm.store.overview import JobLink

INT64_MAX = 2**63 - 1  # ids and offsets: what the database's BIGINT holds
FrameNumber = Annotated[int, Field(ge=FRAME_MIN, le=FRAME_MAX)]
JobStateName = Literal["submitting", "waiting", "queued", "active", "paused", "completed", "failed", "cancelled"]
TaskStateName = Literal["queued", "active", "completed", "failed", "cancelled"]


class Strict(BaseModel):
    """A request body: unknown fields, infinities and NaNs (no JSON can carry them back)
    and NUL characters (no text column stores one) are refused. Log lines and messages
    are exempt from the NUL check: a render's output is kept, with the NULs replaced
    (farm/manager/dispatch.py)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_nul(cls, data: object) -> object:
        if isinstance(data, dict):
            refuse_nul({k: v for k, v in data.items() if k not in ("log", "message")})
        return data


class ErrorOut(BaseModel):
    """Every error the service answers has this body (service/errors.py)."""

    error: str = Field(description="the kind of failure, e.g. NotFoundError, ValidationError, LeaseLostError")
    message: str
    detail: Any | None = Field(None, description="ValidationError: a list of {field, message}; "
                               "LimitExceededError: {limit, value, max}; else kind-specific or absent")


_ERROR_WHEN = {
    401: "no token, or an unknown or revoked one",
    403: "the token's role may not do this, or a worker speaks for another worker",
    404: "no such job, task, output, bundle or worker",
    409: "not allowed from the current state, or the worker's lease is lost",
    413: "the request body is over the limit",
    422: "malformed input: bad JSON, unknown fields, out-of-range values, a job over this farm's limits",
}


def errors(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` for these error statuses, all with the ErrorOut body."""
    return {status: {"model": ErrorOut, "description": _ERROR_WHEN[status]} for status in statuses}


class ProgressOut(BaseModel):
    percent: float
    tasks: dict[str, int]
    frames_total: int
    frames_done: int
    eta_seconds: float | None


class JobLinkOut(BaseModel):
    id: str
    name: str
    state: str


class DependenciesIn(Strict):
    depends_on: list[Annotated[str, Field(pattern=r"^[A-Za-z0-9]{1,32}$")]] = Field(
        min_length=1, max_length=100, description="ids of jobs this job waits for as well")


class JobOut(BaseModel):
    id: str
    name: str
    state: str = Field(description="submitting | waiting (for its dependencies) | queued | active | paused | "
                       "completed | failed | cancelled")
    priority: int
    pool: str
    tags: list[str]
    message: str
    submitted_by: str
    task_count: int
    created_at: float
    started_at: float | None
    finished_at: float | None
    spec: dict[str, Any]
    progress: ProgressOut | None = None
    archived_at: float | None = Field(None, description="when it was archived (then left out of job lists "
                                      "unless `archived` asks for it)")
    depends_on: list[JobLinkOut] = Field(default_factory=list, description="the jobs it waits for (it is "
                                         "`waiting` until all of them completed)")
    dependents: list[JobLinkOut] = Field(default_factory=list, description="the jobs that wait for it")

    @classmethod
    def of(cls, job: Job, progress: JobProgress | None = None,
           links: tuple[list[JobLink], list[JobLink]] | None = None) -> JobOut:
        deps, dependents = links or ([], [])
        return cls(
            id=job.id, name=job.name, state=job.state, priority=job.priority, pool=job.pool, tags=job.tags,
            depends_on=[JobLinkOut(id=d.id, name=d.name, state=d.state) for d in deps],
            dependents=[JobLinkOut(id=d.id, name=d.name, state=d.state) for d in dependents],
            message=user_message(job.message), submitted_by=job.submitted_by, task_count=job.task_count,
            created_at=job.created_at, started_at=job.started_at, finished_at=job.finished_at, spec=job.spec,
            archived_at=job.archived_at,
            progress=ProgressOut(percent=progress.percent, tasks=progress.tasks, frames_total=progress.frames_total,
                                 frames_done=progress.frames_done, eta_seconds=progress.eta_seconds)
            if progress else None,
        )


class FrameOut(BaseModel):
    frame: int
    percent: float
    assembly: str | None = Field(None, description="tile and pass jobs: pending | done | failed | cancelled")


class JobPage(BaseModel):
    jobs: list[JobOut]
    total: int


class TaskOut(BaseModel):
    id: str
    job_id: str
    index: int
    name: str
    frames: list[int]
    payload: dict[str, Any]
    state: str
    attempts: int
    worker_id: str | None
    progress: float
    started_at: float | None
    finished_at: float | None
    render_seconds: float | None
    last_error: str
    cost_estimate: float | None = Field(None, description="a tile's relative render cost among its frame's "
                                        "(from a worker's probe); tiles are leased costliest first")
    worker_name: str | None = Field(None, description="the name of the worker running it or that ran it last")
    runs: int | None = Field(None, description="times it was run: every failed attempt on record plus the run "
                             "under way or the one that completed (`attempts` counts the failures that spend "
                             "retries only)")

    @classmethod
    def of(cls, t: Task, *, worker_name: str | None = None, runs: int | None = None) -> TaskOut:
        return cls(id=t.id, job_id=t.job_id, index=t.index, name=t.name, frames=t.frames, payload=t.payload,
                   state=t.state, attempts=t.attempts, worker_id=t.worker_id, progress=t.progress,
                   started_at=t.started_at, finished_at=t.finished_at, render_seconds=t.render_seconds,
                   last_error=user_message(t.last_error), cost_estimate=t.cost_estimate, worker_name=worker_name,
                   runs=runs)


class LogLine(BaseModel):
    at: float
    worker_id: str | None
    text: str


class TaskLog(BaseModel):
    task_id: str
    chunks: list[LogLine]


class OutputOut(BaseModel):
    id: int
    frame: int
    kind: str
    location: str = Field(description="job: in the job's folder on the server (name is relative to it); "
                          "shared: on shared storage (name is the absolute path)")
    name: str
    size: int
    sha256: str


class HostStats(Strict):
    """A render node's load, as its worker reads it from /proc (farm/worker/host_stats.py)."""

    cpu_count: int = Field(ge=0, le=1 << 20)
    cpu_percent: float = Field(ge=0.0, le=100.0, description="busy share of all CPUs since the last report")
    load1: float = Field(ge=0.0, le=1e6)
    memory_total_mb: int = Field(ge=0, le=1 << 40)
    memory_available_mb: int = Field(ge=0, le=1 << 40)


class WorkerOut(BaseModel):
    id: str
    name: str
    hostname: str
    pools: list[str]
    tags: list[str]
    state: str
    warm_job_id: str | None
    enabled: bool
    last_seen_at: float
    host: HostStats | None = Field(None, description="the machine's CPU and memory as the worker last reported "
                                   "them (about every 30 s)")

    @classmethod
    def of(cls, w: Worker) -> WorkerOut:
        host = HostStats.model_validate(w.host) if getattr(w, "host", None) else None
        return cls(id=w.id, name=w.name, hostname=w.hostname, pools=w.pools, tags=w.tags, state=w.state,
                   warm_job_id=w.warm_job_id, enabled=w.enabled, last_seen_at=w.last_seen_at, host=host)


class JobPatch(Strict):
    priority: int | None = Field(None, ge=0, le=100)
    pool: str | None = Field(None, pattern=r"^[A-Za-z0-9_.\-]{1,64}$")


class RegisterIn(Strict):
    name: str = Field(min_length=1, max_length=200)
    hostname: str = Field("", max_length=200)
    pools: list[str] = Field(default_factory=lambda: ["default"], max_length=64)
    tags: list[str] = Field(default_factory=list, max_length=256)


class RegisterOut(BaseModel):
    worker_id: str
    heartbeat_interval: float
    lease_seconds: float


class LeaseIn(Strict):
    warm_job_id: str | None = None
    host: HostStats | None = None


class BundleRef(BaseModel):
    hash: str
    filename: str
    kind: str
    size: int


class LeaseOut(BaseModel):
    task_id: str
    lease_id: str
    job_id: str
    job_name: str
    frames: list[int]
    payload: dict[str, Any]
    stage: str
    bundle: BundleRef | None
    overrides: dict[str, Any]
    lease_seconds: float
    heartbeat_interval: float
    task_timeout: float | None
    stall_timeout: float | None = None
    output_dir: str | None = Field(None, description="write finished frames here (shared storage), then "
                                   "report them with shared-outputs, instead of uploading them")
    output_names: list[str] | None = None
    probe_tile_costs: bool = Field(False, description="this is the first tile of its frame: probe the "
                                   "frame's tile costs and send them with tile-costs")
    last_queued: bool = Field(False, description="no other task of this job is queued now: the worker's next "
                              "task is likely another job's (a worker may prepare a render subprocess for it)")
    shared_roots: list[str] = Field(default_factory=list, description="the farm's shared roots: with the job's "
                                    "bundle, the only folders its render may read (docs/security.md)")


class HeartbeatIn(Strict):
    lease_id: str
    progress: float | None = Field(None, ge=0.0, le=1.0)
    log: list[str] = Field(default_factory=list, max_length=10_000)
    host: HostStats | None = Field(None, description="the machine's CPU and memory, sent about every 30 s")


class HeartbeatOut(BaseModel):
    lease_expires_at: float


class SharedOutputIn(Strict):
    lease_id: str
    frame: FrameNumber
    product: int = Field(0, ge=0, lt=64)
    name: str | None = None
    size: int = Field(ge=0, le=INT64_MAX)
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


class TileCostsIn(Strict):
    lease_id: str
    frame: FrameNumber
    costs: list[float] = Field(max_length=65_536, description="one relative cost per tile of the frame, "
                               "in tile index order")


class TileCostsOut(BaseModel):
    updated: int = Field(description="tasks of the frame that got an estimate")


class CompleteIn(Strict):
    lease_id: str
    render_seconds: float | None = Field(None, ge=0)
    log: list[str] = Field(default_factory=list, max_length=10_000)
    lease_next: bool = Field(False, description="also lease the worker's next task in the same request")
    warm_job_id: str | None = None


class ReportedOutput(Strict):
    frame: FrameNumber
    product: int = Field(0, ge=0, lt=64)
    name: str | None = Field(None, description="the product's file name, only a hint")


class ReportIn(Strict):
    lease_id: str
    render_seconds: float | None = Field(None, ge=0)
    log: list[str] = Field(default_factory=list, max_length=10_000)
    outputs: list[ReportedOutput] = Field(default_factory=list, max_length=4096,
                                          description="one entry per `output` file part, in the same order")


class CompleteOut(BaseModel):
    task: TaskOut
    next: LeaseOut | None = Field(None, description="the next task, when lease_next was asked and one is ready")


class FailIn(Strict):
    lease_id: str
    reason: Literal["error", "scene", "stage", "crash", "timeout", "cancelled"] = Field(
        "error", description="scene: the stage's own error at a frame (a setting refused at that time): the "
        "task fails at once, without a retry; stage: the stage's own error for every task (it does not open, a "
        "camera or settings prim is missing): the whole job fails at once; the others are retried up to "
        "max_retries")
    message: str = Field(max_length=100_000)
    log: list[str] = Field(default_factory=list, max_length=10_000)


class ReleaseIn(Strict):
    lease_id: str
    log: list[str] = Field(default_factory=list, max_length=10_000)


MAX_TOKEN_LIFETIME = 10 * 366 * 24 * 3600.0  # seconds


class TokenIn(Strict):
    name: str = Field(min_length=1, max_length=200, description="who holds it: a submitter's jobs belong to it")
    role: Literal["submitter", "wrangler", "worker", "admin"]
    expires_in: float | None = Field(None, gt=0, le=MAX_TOKEN_LIFETIME,
                                     description="seconds until the token stops working (default: never)")


class RotateIn(Strict):
    expires_in: float | None = Field(None, gt=0, le=MAX_TOKEN_LIFETIME,
                                     description="lifetime of the new secret in seconds (default: as long as the "
                                                 "previous one was given; never, if it never expired)")


class TokenOut(BaseModel):
    id: str
    name: str
    role: str
    token: str | None = Field(None, description="the secret, shown only when the token is created or rotated")
    created_at: float | None = None
    expires_at: float | None = Field(None, description="UNIX seconds when it stops working; null: never")
    rotated_at: float | None = None

    @classmethod
    def of(cls, token: Any, secret: str | None = None) -> TokenOut:
        return cls(id=token.id, name=token.name, role=token.role, token=secret, created_at=token.created_at,
                   expires_at=token.expires_at, rotated_at=token.rotated_at)


class ErrorGroupOut(BaseModel):
    """One distinct problem of a job: its failed attempts with the same reason and message."""

    reason: str = Field(description="error | crash | timeout | lease-expired")
    message: str = Field(description="what the renderer or the worker said (no traceback, no server or cache folder)")
    count: int = Field(description="failed attempts with this message")
    tasks: int = Field(description="distinct tasks that failed so")
    workers: list[str] = Field(description="names of the workers it failed on")
    last_at: float
    last_task_id: str


class RecentOutputOut(BaseModel):
    id: int
    job_id: str
    job_name: str
    frame: int
    name: str
    created_at: float


class SessionIn(Strict):
    token: str = Field(min_length=1, max_length=400)


class SessionOut(BaseModel):
    name: str
    role: str
    expires_at: float | None
    csrf_token: str = Field(description="send it back as the X-CSRF-Token header with every change (it is also "
                            "the tessera_csrf cookie)")
