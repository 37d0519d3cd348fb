"""What a lease needs to know of a job that never changes once it is submitted, cached.

A lease read every candidate job's row with its spec (JSON, parsed at each lease) and, for
a bundled job, the bundle's row: with 1,000 workers that is most of the jobs table parsed
a few hundred times a second for the same answer. The job's name, tags, stage, bundle and
the spec fields a lease or the scheduler reads (overrides, timeouts, output folder and
names, max_workers, split mode) are fixed at submission (farm/state_machine/jobs.py
changes only the priority, the pool and the dependencies of a live job, which the lease
query reads from the row), and job ids are never reused, so the cache is never stale;
another replica keeps its own. Jobs are read once per process, then from memory, up to
MAX_JOBS of them (the least recently used go first).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from tessera.farm.store.db import Bundle, Job

MAX_JOBS = 20_000


@dataclass(frozen=True)
class JobFacts:
    id: str
    name: str
    tags: frozenset[str]
    stage_path: str
    bundle: dict[str, Any] | None  # hash, filename, kind, size
    overrides: dict[str, Any]
    task_timeout: float | None
    stall_timeout: float | None
    output_dir: str | None
    outputs: list[str] | None
    max_workers: int | None
    frames_mode: bool  # split mode "frames" (tasks have no frame_key)


_jobs, _bundles = Job.__table__.c, Bundle.__table__.c
_cache: OrderedDict[str, JobFacts] = OrderedDict()
_lock = threading.Lock()


def facts(session: Session, job_ids: Iterable[str]) -> dict[str, JobFacts]:
    """The facts of these jobs (those that exist), read from the database only for jobs
    this process has not seen yet."""
    ids = list(job_ids)
    found: dict[str, JobFacts] = {}
    with _lock:
        for job_id in ids:
            if (got := _cache.get(job_id)) is not None:
                _cache.move_to_end(job_id)
                found[job_id] = got
    missing = [job_id for job_id in ids if job_id not in found]
    if not missing:
        return found
    conn = session.connection()
    rows = conn.execute(select(_jobs.id, _jobs.name, _jobs.tags, _jobs.stage_path, _jobs.bundle_hash, _jobs.spec)
                        .where(_jobs.id.in_(missing))).all()
    hashes = {row.bundle_hash for row in rows if row.bundle_hash}
    bundles = {b.hash: {"hash": b.hash, "filename": b.filename, "kind": b.kind, "size": b.size}
               for b in conn.execute(select(_bundles.hash, _bundles.filename, _bundles.kind, _bundles.size)
                                     .where(_bundles.hash.in_(hashes)))} if hashes else {}
    for row in rows:
        spec = row.spec or {}
        one = JobFacts(
            id=row.id, name=row.name, tags=frozenset(row.tags or []), stage_path=row.stage_path,
            bundle=bundles.get(row.bundle_hash) if row.bundle_hash else None,
            overrides=dict(spec.get("overrides") or {}), task_timeout=spec.get("task_timeout"),
            stall_timeout=spec.get("stall_timeout"), output_dir=spec.get("output_dir"),
            outputs=spec.get("outputs"), max_workers=spec.get("max_workers"),
            frames_mode=(spec.get("split") or {}).get("mode", "frames") == "frames",
        )
        found[row.id] = one
    with _lock:
        for job_id in missing:
            if job_id in found:
                _cache[job_id] = found[job_id]
        while len(_cache) > MAX_JOBS:
            _cache.popitem(last=False)
    return found
