"""The statements of a lease, a completion and a registration, built once.

Built at each call, SQLAlchemy's expression construction (coercing each comparison,
building the bind parameters) and the cache key it derives to find the compiled form were
half of a lean lease's CPU, more than the database's work. Built here once with bind
parameters (`b_*`: a name of its own, as an UPDATE's SET reserves the column names), a
statement's compiled form and cache key are computed at its first use and reused; the
callers pass values only. Dialect differences stay SQLAlchemy's: `FOR NO KEY UPDATE
... SKIP LOCKED` on PostgreSQL, nothing on SQLite (whose one writer the service takes,
farm/store/db.py).
"""

from __future__ import annotations

from sqlalchemy import bindparam, exists, func, insert, select, update

from tessera.farm.state_machine.states import JobState, TaskState, WorkerState
from tessera.farm.store.db import Blocklist, Event, Job, Task, TaskFailure, Worker

MAX_JOBS = 200  # jobs examined per lease call, in scheduling order

_jobs, _tasks, _workers = Job.__table__.c, Task.__table__.c, Worker.__table__.c
_failures, _blocklist = TaskFailure.__table__.c, Blocklist.__table__.c

# The worker's row, locked: the first lock of a lease (the lock order).
LOCK_WORKER = select(_workers.id, _workers.token_id, _workers.state, _workers.enabled, _workers.pools,
                     _workers.tags, _workers.warm_job_id).where(_workers.id == bindparam("b_worker")
                                                                ).with_for_update(key_share=True)
UPDATE_WORKER = update(Worker.__table__).where(_workers.id == bindparam("b_worker"))  # .values(...) per use
WORKER_SEEN = UPDATE_WORKER.values(last_seen_at=bindparam("b_now"), warm_job_id=bindparam("b_warm"))
WORKER_SEEN_STATE = UPDATE_WORKER.values(last_seen_at=bindparam("b_now"), warm_job_id=bindparam("b_warm"),
                                         state=bindparam("b_state"))
WORKER_IDLE = UPDATE_WORKER.values(last_seen_at=bindparam("b_now"), state=WorkerState.idle)
WORKER_TOUCH = UPDATE_WORKER.values(last_seen_at=bindparam("b_now"))
WORKER_BUSY = UPDATE_WORKER.values(state=WorkerState.busy, warm_job_id=bindparam("b_job"),
                                   last_seen_at=bindparam("b_now"))
# persistence.touch_worker's UPDATE: an online worker registered with this token.
TOUCH_ONLINE_WORKER = update(Worker.__table__).where(
    _workers.id == bindparam("b_worker"), _workers.token_id == bindparam("b_token"),
    _workers.state != WorkerState.offline).values(last_seen_at=bindparam("b_now"))

# Jobs with queued tasks that the worker may take, in scheduling order (scheduler.py).
CANDIDATE_JOBS = (
    select(_jobs.id, _jobs.state)
    .where(_jobs.state.in_([JobState.queued, JobState.active]), _jobs.pool.in_(bindparam("b_pools", expanding=True)),
           _jobs.id.not_in(select(_blocklist.job_id).where(_blocklist.worker_id == bindparam("b_worker"))),
           select(_tasks.id).where(_tasks.job_id == _jobs.id, _tasks.state == TaskState.queued).exists())
    .order_by(_jobs.priority.desc(), (_jobs.id == bindparam("b_warm")).desc(), _jobs.created_at.asc())
    .limit(MAX_JOBS)
)
COUNT_ACTIVE = select(func.count()).select_from(Task.__table__).where(
    _tasks.job_id == bindparam("b_job"), _tasks.state == TaskState.active)
HAS_QUEUED = select(exists().where(_tasks.job_id == bindparam("b_job"), _tasks.state == TaskState.queued))
HAS_WORK = select(exists().where(_tasks.job_id == bindparam("b_job"),
                                 _tasks.state.in_([TaskState.active, TaskState.queued])))

# The columns a lease hands on or decides by (plain rows: no ORM object is loaded).
TASK_COLUMNS = (_tasks.id, _tasks.job_id, _tasks.name, _tasks.frames, _tasks.payload, _tasks.frame_key,
                _tasks.cost_estimate, _tasks.attempts,
                exists().where(_failures.task_id == _tasks.id).label("has_failed"))


def _queued(frames_mode: bool, limit: int):  # type: ignore[no-untyped-def]
    """A job's first `limit` queued tasks in lease order, as ix_tasks_lease_order (job_id,
    state, frame_key, index) yields them: a frame job's by index (frame_key is NULL), a tile
    or pass job's frame by frame, a frame's tiles costliest first once probed (the database
    sorts one frame's tiles, not the job's). Concurrent leases on PostgreSQL skip each
    other's rows instead of queueing on them."""
    query = select(*TASK_COLUMNS).where(_tasks.job_id == bindparam("b_job"), _tasks.state == TaskState.queued)
    if frames_mode:
        query = query.where(_tasks.frame_key.is_(None)).order_by(_tasks.index.asc())
    else:
        query = query.order_by(_tasks.frame_key.asc(), _tasks.cost_estimate.desc().nulls_last(), _tasks.index.asc())
    return query.limit(limit).with_for_update(skip_locked=True, key_share=True, of=Task.__table__)


QUEUED: dict[tuple[bool, int], object] = {}


def queued(frames_mode: bool, limit: int):  # type: ignore[no-untyped-def]
    key = (frames_mode, limit)
    if key not in QUEUED:
        QUEUED[key] = _queued(frames_mode, limit)
    return QUEUED[key]


FAILED_ON = select(_failures.task_id, _failures.worker_id).where(
    _failures.task_id.in_(bindparam("b_tasks", expanding=True)))
OTHER_LIVE_WORKERS = select(_workers.id).where(
    _workers.state != WorkerState.offline, _workers.id != bindparam("b_worker"),
    _workers.id.not_in(select(_blocklist.worker_id).where(_blocklist.job_id == bindparam("b_job"))))

# queued → active (scheduler.assign).
ASSIGN = update(Task.__table__).where(_tasks.id == bindparam("b_task"), _tasks.state == TaskState.queued).values(
    state=TaskState.active, worker_id=bindparam("b_worker"), lease_id=bindparam("b_lease"),
    lease_expires_at=bindparam("b_expires"), started_at=bindparam("b_now"), finished_at=None, progress=0.0,
    updated_at=bindparam("b_now"))

EVENT = insert(Event.__table__)  # executed with one row of values

# active → completed (dispatch.complete), answering with TaskOut's fields.
COMPLETED_COLUMNS = (_tasks.id, _tasks.job_id, _tasks.index, _tasks.name, _tasks.frames, _tasks.payload,
                     _tasks.frame_key, _tasks.state, _tasks.attempts, _tasks.worker_id, _tasks.progress,
                     _tasks.started_at, _tasks.finished_at, _tasks.render_seconds, _tasks.last_error,
                     _tasks.cost_estimate)
COMPLETE = update(Task.__table__).where(
    _tasks.id == bindparam("b_task"), _tasks.worker_id == bindparam("b_worker"),
    _tasks.lease_id == bindparam("b_lease"), _tasks.state == TaskState.active,
).values(state=TaskState.completed, progress=1.0, lease_id=None, lease_expires_at=None, finished_at=bindparam("b_now"),
         render_seconds=bindparam("b_seconds"), last_error="", updated_at=bindparam("b_now")
         ).returning(*COMPLETED_COLUMNS)
LOCK_JOB_STATE = select(_jobs.state).where(_jobs.id == bindparam("b_job")).with_for_update(key_share=True)

# Registration (dispatch.register).
FIND_WORKER = select(_workers.id).where(_workers.name == bindparam("b_name"), _workers.token_id == bindparam("b_token")
                                        ).limit(1).with_for_update(key_share=True)
HOLDS_ACTIVE = select(exists().where(_tasks.worker_id == bindparam("b_worker"), _tasks.state == TaskState.active))
INSERT_WORKER = insert(Worker.__table__)
REREGISTER_WORKER = UPDATE_WORKER.values(hostname=bindparam("b_hostname"), pools=bindparam("b_pools"),
                                         tags=bindparam("b_tags"), state=WorkerState.idle, warm_job_id=None,
                                         last_seen_at=bindparam("b_now"))
