"""How a job's outputs are named, on the manager and on workers writing to shared
storage alike; a name can never leave the folder it is meant for."""

from __future__ import annotations

import re
from pathlib import Path

from tessera.farm.errors import OutputPathError
from tessera.farm.job.spec import check_output_name
from tessera.renderer.frames import expand_frame_tokens, has_frame_token

_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-${}<>%]+")  # what check_output_name would refuse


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
    if not has_frame_token(name):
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
