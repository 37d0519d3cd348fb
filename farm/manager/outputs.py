"""Where a job's files live on the manager, and the records of them; naming is
farm/job/outputs.py's.

    <data>/jobs/<job>/outputs/<name>           a finished frame (per RenderProduct)
    <data>/jobs/<job>/parts/<task>/p<i>.<F>.exr a tile or sample pass waiting for assembly
    <data>/jobs/<job>/previews/<name>.png       the dashboard's preview of a frame
"""

from __future__ import annotations

import time
from pathlib import Path

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from tessera.farm.errors import OutputPathError
from tessera.farm.job.bundles import sha256_file
from tessera.farm.store.db import Output


def register_output(session: Session, job_dir: Path, *, job_id: str, task_id: str | None,
                    frame: int, kind: str, path: Path, shared: bool = False,
                    size: int | None = None, sha256: str | None = None) -> Output:
    """Record a file of the job (replacing an earlier record of the same file). Files in
    the job folder are recorded relative to it; files on shared storage by absolute path
    (`location` "shared"), with the size and hash the worker measured when the server
    cannot see the mount."""
    if shared:
        name = str(path)
    else:
        name = path.resolve().relative_to(job_dir.resolve()).as_posix()
    if size is None or sha256 is None:
        size, sha256 = path.stat().st_size, sha256_file(path)
    session.execute(delete(Output).where(Output.job_id == job_id, Output.name == name))
    row = Output(job_id=job_id, task_id=task_id, frame=frame, kind=kind, name=name, size=size, sha256=sha256,
                 location="shared" if shared else "job", created_at=time.time())
    session.add(row)
    return row


def shared_output_dir(spec: dict, shared_roots: list[Path]) -> Path | None:
    """The job's `output_dir`, which must lie inside a shared root."""
    folder = spec.get("output_dir")
    if not folder:
        return None
    path = Path(folder).resolve()
    if not any(path.is_relative_to(r.resolve()) for r in shared_roots):
        raise OutputPathError(f"output_dir {folder} is outside the shared roots")
    return path


def parts_of(session: Session, job_id: str, task_ids: list[str]) -> list[Output]:
    return list(session.scalars(
        select(Output).where(Output.job_id == job_id, Output.kind == "part", Output.task_id.in_(task_ids))
        .order_by(Output.name)
    ))
