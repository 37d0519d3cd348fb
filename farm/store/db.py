"""The farm's persistent store: SQLAlchemy 2 tables, engine and sessions.

The database is the source of truth (DESIGN.md principle 5): every job, task, lease,
log line, output and event lives here, so a restart of the service loses nothing.
SQLite (a file, nothing to start) is the default; PostgreSQL is chosen by URL. The
schema is created and upgraded by Alembic (farm/migrations), never by `create_all`, so a
farm's database can follow the code across versions.

Times are UNIX seconds (float): leases are compared against `time.time()` on the
server only, so no time zone or clock of a worker ever enters a comparison.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
    create_engine,
    event,
    true,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, sessionmaker

# BIGSERIAL on PostgreSQL, INTEGER PRIMARY KEY (rowid) on SQLite.
AutoId = BigInteger().with_variant(Integer(), "sqlite")


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Job(Base):
    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    state: Mapped[str] = mapped_column(String(16), index=True)
    priority: Mapped[int] = mapped_column(Integer)
    pool: Mapped[str] = mapped_column(String(64))
    tags: Mapped[list[Any]] = mapped_column(JSON)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    stage_path: Mapped[str] = mapped_column(Text)  # as the worker opens it (bundle-relative or shared)
    bundle_hash: Mapped[str | None] = mapped_column(String(64), ForeignKey("bundles.hash"))
    submitted_by: Mapped[str] = mapped_column(String(200))
    message: Mapped[str] = mapped_column(Text, default="")
    task_count: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[float] = mapped_column(Float, index=True)
    updated_at: Mapped[float] = mapped_column(Float)
    started_at: Mapped[float | None] = mapped_column(Float)
    finished_at: Mapped[float | None] = mapped_column(Float)
    archived_at: Mapped[float | None] = mapped_column(Float, nullable=True)  # hidden from lists unless asked


class JobDependency(Base):
    """`job_id` waits (state `waiting`) until `depends_on` completes (farm/state_machine/dependencies.py)."""

    __tablename__ = "job_dependencies"

    job_id: Mapped[str] = mapped_column(String(32), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    depends_on: Mapped[str] = mapped_column(String(32), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True,
                                            index=True)  # the index finds a job's dependents
    created_at: Mapped[float] = mapped_column(Float)


class Task(Base):
    __tablename__ = "tasks"
    __table_args__ = (
        UniqueConstraint("job_id", "index"),
        Index("ix_tasks_state_job", "state", "job_id"),
        # The scheduler's task order within a job (farm/manager/scheduler.py).
        Index("ix_tasks_lease_order", "job_id", "state", "frame_key", "index"),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    job_id: Mapped[str] = mapped_column(String(32), ForeignKey("jobs.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(200))
    frames: Mapped[list[Any]] = mapped_column(JSON)
    payload: Mapped[dict[str, Any]] = mapped_column(JSON)
    frame_key: Mapped[int | None] = mapped_column(Integer)
    state: Mapped[str] = mapped_column(String(16))
    attempts: Mapped[int] = mapped_column(Integer, default=0)  # failed attempts so far
    worker_id: Mapped[str | None] = mapped_column(String(32))
    lease_id: Mapped[str | None] = mapped_column(String(32))
    lease_expires_at: Mapped[float | None] = mapped_column(Float, index=True)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    started_at: Mapped[float | None] = mapped_column(Float)
    finished_at: Mapped[float | None] = mapped_column(Float)
    render_seconds: Mapped[float | None] = mapped_column(Float)
    # Relative cost of a tile among its frame's, from a worker's probe (farm/manager/tile_costs.py).
    cost_estimate: Mapped[float | None] = mapped_column(Float)
    last_error: Mapped[str] = mapped_column(Text, default="")
    updated_at: Mapped[float] = mapped_column(Float)


class Worker(Base):
    __tablename__ = "workers"
    # A registration finds the worker by name and token (farm/manager/dispatch.py register).
    __table_args__ = (Index("ix_workers_name_token", "name", "token_id"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    hostname: Mapped[str] = mapped_column(String(200))
    pools: Mapped[list[Any]] = mapped_column(JSON)
    tags: Mapped[list[Any]] = mapped_column(JSON)
    state: Mapped[str] = mapped_column(String(16))
    warm_job_id: Mapped[str | None] = mapped_column(String(32))
    enabled: Mapped[bool] = mapped_column(Boolean, server_default=true())  # False: drained by a wrangler
    host: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)  # CPU and memory, last reported
    token_id: Mapped[str] = mapped_column(String(32))
    registered_at: Mapped[float] = mapped_column(Float)
    last_seen_at: Mapped[float] = mapped_column(Float)


class TaskFailure(Base):
    """One failed attempt: what the retry policy and the blocklist are computed from."""

    __tablename__ = "task_failures"

    id: Mapped[int] = mapped_column(AutoId, primary_key=True, autoincrement=True)
    task_id: Mapped[str] = mapped_column(String(32), ForeignKey("tasks.id", ondelete="CASCADE"), index=True)
    job_id: Mapped[str] = mapped_column(String(32), index=True)
    worker_id: Mapped[str | None] = mapped_column(String(32))
    reason: Mapped[str] = mapped_column(String(32))  # error | crash | timeout | lease-expired
    message: Mapped[str] = mapped_column(Text)
    at: Mapped[float] = mapped_column(Float)


class Blocklist(Base):
    __tablename__ = "blocklist"

    job_id: Mapped[str] = mapped_column(String(32), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    worker_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    failures: Mapped[int] = mapped_column(Integer)
    at: Mapped[float] = mapped_column(Float)


class LogChunk(Base):
    __tablename__ = "task_logs"

    id: Mapped[int] = mapped_column(AutoId, primary_key=True, autoincrement=True)
    task_id: Mapped[str] = mapped_column(String(32), ForeignKey("tasks.id", ondelete="CASCADE"), index=True)
    worker_id: Mapped[str | None] = mapped_column(String(32))
    at: Mapped[float] = mapped_column(Float)
    text: Mapped[str] = mapped_column(Text)


class Output(Base):
    __tablename__ = "outputs"

    id: Mapped[int] = mapped_column(AutoId, primary_key=True, autoincrement=True)
    job_id: Mapped[str] = mapped_column(String(32), ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    task_id: Mapped[str | None] = mapped_column(String(32))
    frame: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))  # part | frame | preview
    name: Mapped[str] = mapped_column(Text)  # relative to the job folder, or absolute when shared
    location: Mapped[str] = mapped_column(String(8), server_default="job")  # job | shared
    size: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[float] = mapped_column(Float)


class FrameAssembly(Base):
    """Per frame of a tile or sample-pass job: whether its parts were assembled."""

    __tablename__ = "frame_assemblies"

    job_id: Mapped[str] = mapped_column(String(32), ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    frame: Mapped[int] = mapped_column(Integer, primary_key=True)
    state: Mapped[str] = mapped_column(String(16))  # pending | done | failed
    message: Mapped[str] = mapped_column(Text, default="")
    updated_at: Mapped[float] = mapped_column(Float)


class Event(Base):
    """Change feed of jobs and tasks; the SSE stream reads it by id, so clients resume
    with Last-Event-ID across service restarts."""

    __tablename__ = "events"

    id: Mapped[int] = mapped_column(AutoId, primary_key=True, autoincrement=True)
    at: Mapped[float] = mapped_column(Float)
    kind: Mapped[str] = mapped_column(String(32))
    job_id: Mapped[str | None] = mapped_column(String(32), index=True)
    task_id: Mapped[str | None] = mapped_column(String(32))
    data: Mapped[dict[str, Any]] = mapped_column(JSON)


class Token(Base):
    __tablename__ = "tokens"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    role: Mapped[str] = mapped_column(String(16))
    digest: Mapped[str] = mapped_column(String(64), unique=True)  # sha256 of the secret
    created_at: Mapped[float] = mapped_column(Float)
    revoked_at: Mapped[float | None] = mapped_column(Float)
    expires_at: Mapped[float | None] = mapped_column(Float)  # None: never
    rotated_at: Mapped[float | None] = mapped_column(Float)  # the secret's last rotation

    def live(self, now: float) -> bool:
        """Not revoked and not expired at `now`."""
        return self.revoked_at is None and (self.expires_at is None or self.expires_at > now)


class Bundle(Base):
    __tablename__ = "bundles"

    hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    filename: Mapped[str] = mapped_column(String(255))
    kind: Mapped[str] = mapped_column(String(8))  # usd | usdz | zip
    size: Mapped[int] = mapped_column(BigInteger)
    created_at: Mapped[float] = mapped_column(Float)


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    # WAL lets the SSE reader and the dashboards read while a lease is being written.
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.close()


class SqliteWriter:
    """SQLite's one writer, taken in this process rather than by SQLite's busy handler.

    SQLite lets one connection write at a time and makes the others retry, sleeping up to
    100 ms between tries: under a farm's load (hundreds of heartbeats a second) the lock
    sat free while every waiter slept, and the service ran at a quarter of a core with
    heartbeats waiting tens of seconds. Here a connection takes a process-wide lock at its
    first row-locking read (`with_for_update`, which SQLite itself ignores) or its first
    write, and gives it back when its transaction ends: waiters are woken at once, and a
    transaction's locked reads stay true until it commits, as PostgreSQL's row locks make
    them. Only the service process writes the farm's database, so the lock is the whole
    story; another process (a migration, a probe) still meets SQLite's own lock.
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()

    def acquire(self, connection: Any) -> None:
        if not connection.info.get("tessera_writer"):
            self._lock.acquire()
            connection.info["tessera_writer"] = True

    def install(self, engine: Engine, sessions: sessionmaker[Session]) -> None:
        @event.listens_for(engine, "before_cursor_execute")
        def _before(conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
            if statement.lstrip()[:6].upper() in ("INSERT", "UPDATE", "DELETE", "REPLAC"):
                self.acquire(conn)

        # Given back when the connection goes back to the pool: after the commit or the
        # rollback has run (the engine's "commit" event comes before it, too early: the
        # next writer would read what this one has not committed yet).
        @event.listens_for(engine.pool, "checkin")
        def _checkin(_dbapi: Any, record: Any) -> None:
            if record is not None and record.info.pop("tessera_writer", False):
                self._lock.release()

        @event.listens_for(engine.pool, "invalidate")
        def _invalidate(_dbapi: Any, record: Any, _exc: Any) -> None:  # a connection that broke mid-transaction
            _checkin(_dbapi, record)

        @event.listens_for(sessions, "do_orm_execute")
        def _locking_read(state: Any) -> None:
            if state.is_select and getattr(state.statement, "_for_update_arg", None) is not None:
                self.acquire(state.session.connection())


def sqlite_url(path: Path) -> str:
    return f"sqlite:///{Path(path).resolve()}"


class Store:
    """Engine + session factory for one database URL."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.is_sqlite = url.startswith("sqlite")
        kwargs: dict[str, Any] = {"future": True}
        if self.is_sqlite:
            kwargs["connect_args"] = {"timeout": 30, "check_same_thread": False}
        else:
            kwargs["pool_pre_ping"] = True
        self.engine: Engine = create_engine(url, **kwargs)
        if self.is_sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)
        # Concurrent transitions (two leases, a heartbeat and the sweeper) are kept apart
        # by row locks on PostgreSQL (FOR UPDATE, SKIP LOCKED for leases) and by the one
        # writer on SQLite; there is no lock of the farm's own around leasing.
        if self.is_sqlite:
            SqliteWriter().install(self.engine, self._sessions)

    @contextmanager
    def session(self) -> Iterator[Session]:
        session = self._sessions()
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise
        finally:
            session.close()

    def upgrade(self) -> None:
        """Create or upgrade the schema to the newest Alembic revision."""
        from tessera.farm.store.migrations.run import upgrade

        upgrade(self.engine)

    def dispose(self) -> None:
        self.engine.dispose()
