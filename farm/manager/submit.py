"""Submitting a job: validate the spec, place the stage (uploaded bundle or shared
storage), check its dependencies stay inside the allowed roots, then create the job.

Nothing is written to the database until every check passed; an upload that fails a
check leaves no job and no bundle row (the bundle's files are removed unless another job
already uses the same content).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path, PurePosixPath

from sqlalchemy import select

from tessera.farm.errors import AssetOutsideRootsError, JobSpecError
from tessera.farm.job.bundles import BundleInfo, BundleLimits, find_stage, install_bundle
from tessera.farm.job.spec import JobSpec
from tessera.farm.job.split import plan_tasks
from tessera.farm.manager import limits
from tessera.farm.manager.assets import check_stage
from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.outputs import shared_output_dir
from tessera.farm.state_machine import dependencies, persistence
from tessera.farm.state_machine.jobs import add_frames, add_tasks, finish_submission, frame_keys, open_submission
from tessera.farm.store.db import Bundle, Job, Store


def bundle_limits(config: FarmConfig) -> BundleLimits:
    return BundleLimits(config.max_bundle_bytes, config.max_bundle_files, config.max_compression_ratio)


def submit_job(store: Store, config: FarmConfig, spec: JobSpec, *, submitted_by: str) -> Job:
    """A job whose stage is on shared storage."""
    limits.check_spec(spec, config)
    _check_dependencies(store, spec)
    shared_output_dir(spec.model_dump(), config.shared_roots)  # OutputPathError if outside the roots
    if spec.bundle is not None:
        # The hash of an earlier upload: the same content may be rendered again.
        with store.session() as session:
            row = session.get(Bundle, spec.bundle)
        if row is None:
            raise JobSpecError(f"no uploaded bundle {spec.bundle}")
        tree = config.bundles_dir / row.hash / "tree"
        stage_rel = find_stage(tree, spec.stage)
        check_stage(tree / stage_rel, [tree] + config.shared_roots, config.asset_check_timeout)
        return _create(store, spec.model_copy(update={"stage": stage_rel}), stage_rel, submitted_by, config)
    stage = PurePosixPath(spec.stage)
    if not stage.is_absolute():
        raise JobSpecError(f"stage {spec.stage!r} must be an absolute path on shared storage (or upload it)")
    if not config.shared_roots:
        raise AssetOutsideRootsError("this server has no shared roots configured: upload the stage as a bundle")
    path = Path(spec.stage)
    if not any(Path(path).resolve().is_relative_to(r) for r in config.shared_roots):
        raise AssetOutsideRootsError(f"stage {spec.stage} is outside the shared roots",
                                     detail={"outside": [spec.stage]})
    if not path.is_file():
        raise JobSpecError(f"stage {spec.stage} does not exist")
    check_stage(path, config.shared_roots, config.asset_check_timeout)
    return _create(store, spec, str(path.resolve()), submitted_by, config)


def submit_upload(store: Store, config: FarmConfig, spec: JobSpec, upload: Path, filename: str, *,
                  submitted_by: str) -> Job:
    """A job whose stage arrived as an uploaded file (already size-limited on receipt)."""
    limits.check_spec(spec, config)  # the caller removes the upload
    _check_dependencies(store, spec)
    shared_output_dir(spec.model_dump(), config.shared_roots)  # before anything is stored
    config.bundles_dir.mkdir(parents=True, exist_ok=True)
    with store.session() as session:
        known = {row.hash for row in session.scalars(select(Bundle))}
    info: BundleInfo | None = None
    try:
        info = install_bundle(upload, filename, config.bundles_dir, bundle_limits(config))
        stage_rel = find_stage(info.tree, spec.stage if _looks_inside(spec.stage) else None)
        check_stage(info.tree / stage_rel, [info.tree] + config.shared_roots, config.asset_check_timeout)
    except BaseException:
        if info is not None and info.hash not in known:
            shutil.rmtree(config.bundles_dir / info.hash, ignore_errors=True)
        upload.unlink(missing_ok=True)
        raise
    spec = spec.model_copy(update={"bundle": info.hash, "stage": stage_rel})
    with store.session() as session:
        if session.get(Bundle, info.hash) is None:
            session.add(Bundle(hash=info.hash, filename=info.filename, kind=info.kind, size=info.size,
                               created_at=time.time()))
    return _create(store, spec, stage_rel, submitted_by, config)


def _check_dependencies(store: Store, spec: JobSpec) -> None:
    """Refuse unknown, failed or cancelled dependencies before anything is stored
    (open_submission checks again in the transaction that records them)."""
    if spec.depends_on:
        with store.session() as session:
            dependencies.check(session, None, spec.depends_on)


def _looks_inside(stage: str) -> bool:
    """`stage` in an upload's spec names the file inside the bundle; a placeholder such as
    the upload's own name or `-` means "find it"."""
    return bool(stage) and stage not in ("-", ".") and not PurePosixPath(stage).is_absolute()


def _create(store: Store, spec: JobSpec, stage_path: str, submitted_by: str, config: FarmConfig) -> Job:
    """Write the job in bounded transactions: the job's row (`submitting`, invisible to
    the scheduler), its tasks and frames `config.submit_batch_rows` at a time, then the
    switch to `queued`. One transaction for a whole big job held SQLite's only write lock
    for most of a minute (256,000 tasks: 51 s), so heartbeats failed and leases were lost
    farm-wide; a batch holds it for milliseconds, and the rows of the next batch are built
    with the lock free, so waiting writers get in between."""
    JobSpec.model_validate(spec.model_dump())  # re-check after the server's own updates
    tasks = limits.check_spec(spec, config)
    with store.session() as session:
        limits.check_queue(session, tasks, config)
    plans = plan_tasks(spec)
    with store.session() as session:
        job = open_submission(session, spec, stage_path=stage_path, submitted_by=submitted_by,
                              task_count=len(plans))
    size = max(1, config.submit_batch_rows)
    try:
        for start in range(0, len(plans), size):
            with store.session() as session:
                add_tasks(session, job.id, plans[start : start + size], time.time())
        frames = frame_keys(plans)
        for start in range(0, len(frames), size):
            with store.session() as session:
                add_frames(session, job.id, frames[start : start + size], time.time())
        with store.session() as session:
            return finish_submission(session, job.id)
    except BaseException:
        abandon_submission(store, job.id, batch=size)
        raise


def abandon_submission(store: Store, job_id: str, *, batch: int = 1000) -> None:
    """Remove a job that never finished being submitted, in bounded transactions."""
    while True:
        with store.session() as session:
            if persistence.delete_some_tasks(session, job_id, batch) < batch:
                break
    with store.session() as session:
        job = session.get(Job, job_id)
        if job is not None:
            persistence.delete_job_rows(session, job)


def abandon_stale_submissions(store: Store, *, older_than: float = 120.0) -> int:
    """Jobs left `submitting` by a submission that died half-way (a batch is written every
    few milliseconds while one is alive); the sweeper calls this."""
    with store.session() as session:
        stale = persistence.stale_submissions(session, time.time() - older_than)
    for job_id in stale:
        abandon_submission(store, job_id)
    return len(stale)

