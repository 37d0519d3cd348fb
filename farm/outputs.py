"""Where a job's files live, and how outputs are named; nothing here can leave the job
folder.

    <data>/jobs/<job>/outputs/<name>           a finished frame (per RenderProduct)
    <data>/jobs/<job>/parts/<task>/p<i>.<F>.exr a tile or sample pass waiting for assembly
    <data>/jobs/<job>/previews/<name>.png       the dashboard's preview of a frame
"""

from __future__ import annotations

import hashlib
import re
import time
from pathlib import Path

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from farm.db import Output
from farm.errors import OutputPathError
from farm.spec import check_output_name, expand_frame_tokens

_TOKEN = re.compile(r"\$F\d?|<F\d?>|%0?\d*d")
_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-$<>%]+")


def product_output_name(spec_outputs: list[str] | None, product: int, hint: str | None, frame: int) -> str:
    """Final name of product `product` of `frame`: the spec's `outputs[i]` if given, else
    the product's own file name (from the worker), with frame tokens expanded; a name
    without a frame token gets `.####` before `.exr` so frames never overwrite each other.
    The server and workers writing to shared storage both name files with this."""
    names = spec_outputs or []
    if product < len(names):
        name = names[product]
    else:
        name = _UNSAFE.sub("_", (hint or "").rsplit("/", 1)[-1]).lstrip(".") or f"product{product}.exr"
        if not name.lower().endswith(".exr"):
            name += ".exr"
    if not _TOKEN.search(name):
        name = name[: -len(".exr")] + ".$F4.exr"
    name = expand_frame_tokens(name, frame)
    return check_output_name(name)


def inside(root: Path, relative: str) -> Path:
    """root/relative, refusing anything that resolves outside root."""
    root = root.resolve()
    path = (root / relative).resolve()
    if not path.is_relative_to(root) or path == root:
        raise OutputPathError(f"{relative!r} escapes {root}")
    return path


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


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
        size, sha256 = path.stat().st_size, file_sha256(path)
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
