"""Server-side assembly of tile and sample-pass frames, as soon as a frame's parts are in.

Runs in the service (a background thread pokes `assemble_ready` after each completed
task and at start, so frames whose last part arrived just before a restart are not
forgotten). Assembly failures are recorded against the frame; the job then fails with a
message instead of hanging.
"""

from __future__ import annotations

import logging
import re
import shutil
from pathlib import Path

from sqlalchemy import case, delete, func, select

from tessera.farm.errors import AssemblyError, FarmError
from tessera.farm.job.outputs import inside, product_output_name
from tessera.farm.manager.assembly import assemble_tiles, merge_passes
from tessera.farm.manager.config import FarmConfig
from tessera.farm.manager.outputs import parts_of, register_output, shared_output_dir
from tessera.farm.manager.redact import redact
from tessera.farm.state_machine.frames import frame_assembled
from tessera.farm.state_machine.states import FrameState, TaskState
from tessera.farm.store.db import FrameAssembly, Job, Output, Store, Task

log = logging.getLogger("tessera.assembler")

_PART = re.compile(r"/p(?P<product>\d+)\.(?P<frame>-?\d+)--(?P<hint>[^/]+)$")


def ready_frames(store: Store) -> list[tuple[str, int]]:
    """Pending frames whose every part is completed: one grouped query, however many
    frames are waiting."""
    not_done = func.sum(case((Task.state != TaskState.completed, 1), else_=0))
    with store.session() as session:
        rows = session.execute(
            select(FrameAssembly.job_id, FrameAssembly.frame)
            .join(Task, (Task.job_id == FrameAssembly.job_id) & (Task.frame_key == FrameAssembly.frame))
            .where(FrameAssembly.state == FrameState.pending)
            .group_by(FrameAssembly.job_id, FrameAssembly.frame)
            .having(not_done == 0)
            .order_by(FrameAssembly.job_id, FrameAssembly.frame)
        ).all()
        return [(job_id, int(frame)) for job_id, frame in rows]


def assemble_frame(store: Store, config: FarmConfig, job_id: str, frame: int) -> list[Path]:
    job_dir = config.job_dir(job_id)
    with store.session() as session:
        job = session.get(Job, job_id)
        assert job is not None
        tasks = list(session.scalars(
            select(Task).where(Task.job_id == job_id, Task.frame_key == frame).order_by(Task.index)
        ))
        parts = parts_of(session, job_id, [t.id for t in tasks])
        mode = job.spec["split"]["mode"]
        by_product: dict[int, dict[str, tuple[Path, str]]] = {}
        for part in parts:
            match = _PART.search(part.name)
            if not match or int(match["frame"]) != frame:
                continue
            by_product.setdefault(int(match["product"]), {})[part.task_id or ""] = (job_dir / part.name, match["hint"])
        weights = [float(t.payload.get("weight", 1.0)) for t in tasks]
        names = {p: product_output_name(job.spec.get("outputs"), p, next(iter(v.values()))[1], frame)
                 for p, v in by_product.items()}
        shared = shared_output_dir(job.spec, config.shared_roots)
    written: list[Path] = []
    try:
        if not by_product:
            raise AssemblyError(f"frame {frame}: no parts were uploaded")
        for product, by_task in sorted(by_product.items()):
            missing = [t.name for t in tasks if t.id not in by_task]
            if missing:
                raise AssemblyError(f"frame {frame} product {product}: missing parts from {', '.join(missing)}")
            paths = [by_task[t.id][0] for t in tasks]
            target = inside(shared or job_dir / "outputs", names[product])
            if mode == "tiles":
                assemble_tiles(paths, target)
            else:
                merge_passes(paths, weights, target)
            written.append(target)
    except FarmError as exc:
        log.warning("job %s frame %s: assembly failed: %s", job_id, frame, exc.message)
        with store.session() as session:
            frame_assembled(session, job_id, frame, ok=False, message=redact(exc.message, config))
        return []
    with store.session() as session:
        for target in written:
            register_output(session, job_dir, job_id=job_id, task_id=None, frame=frame, kind="frame", path=target,
                            shared=shared is not None)
        session.execute(delete(Output).where(Output.job_id == job_id, Output.kind == "part",
                                             Output.task_id.in_([t.id for t in tasks])))
        frame_assembled(session, job_id, frame, ok=True,
                        message=f"{len(tasks)} {'tiles' if mode == 'tiles' else 'passes'} assembled")
    for task in tasks:
        shutil.rmtree(job_dir / "parts" / task.id, ignore_errors=True)
    return written


def assemble_ready(store: Store, config: FarmConfig) -> int:
    count = 0
    for job_id, frame in ready_frames(store):
        try:
            if assemble_frame(store, config, job_id, frame):
                count += 1
        except FarmError as exc:  # e.g. the frame was cancelled meanwhile
            log.info("job %s frame %s not assembled: %s", job_id, frame, exc.message)
    return count
