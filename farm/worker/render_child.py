"""The render subprocess a worker runs (see farm/worker/render_runner.py for the protocol).

It keeps one `renderer.session.RenderSession` open per (stage, overrides), so the stage
and the core scene stay loaded between tasks of a job. Outputs are written into the
worker's scratch folder under names chosen here, never where the stage's RenderProducts
point: a stage cannot make a worker write outside its job folder.

SIGTERM asks the render in progress to stop at its next progress callback; the worker
kills the process if that takes longer than the grace period.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, TextIO

_SAFE = re.compile(r"[^A-Za-z0-9_.\-$<>%]+")

_stop_requested = False
PROGRESS_INTERVAL = 0.02  # seconds


def _on_sigterm(_signum: int, _frame: object) -> None:
    global _stop_requested
    _stop_requested = True


def _emit(out: TextIO, **message: Any) -> None:
    out.write(json.dumps(message) + "\n")
    out.flush()


_confined_to: list[str] | None = None  # the roots this process is confined to (one job per process)


def _enter_sandbox(roots: list[str], workdir: Path) -> str:
    """Both walls for the job's `roots` (docs/security.md): the renderer's asset sandbox
    (renderer/sandbox.py) and, where the kernel has it, Landlock (farm/worker/confine.py)
    with writes to `workdir` and a private TMPDIR only. Irreversible: a process serves
    the job it was confined for, and refuses another's roots."""
    global _confined_to
    from tessera.renderer import sandbox

    if _confined_to is not None:
        if sorted(roots) != _confined_to:
            raise RuntimeError("this render process is confined to another job's asset roots")
        return ""
    from tessera.farm.worker.confine import confine

    private_tmp = tempfile.mkdtemp(prefix="tessera-render-")
    os.environ["TMPDIR"] = tempfile.tempdir = private_tmp
    writable = [str(workdir), private_tmp]
    # The renderer's own cache of prepared textures (the worker points it into its
    # cache folder): written and read by the renderer, never named by a stage.
    texture_cache = os.environ.get("TESSERA_TEXTURE_CACHE")
    if texture_cache:
        os.makedirs(texture_cache, exist_ok=True)
        writable.append(texture_cache)
    sandbox.configure(roots)
    _confined_to = sorted(roots)
    return confine(read=roots, write=writable).describe()


def serve(inp: TextIO, out: TextIO) -> int:
    from tessera.renderer.session import RenderOverrides, RenderSession

    session: Any = None
    for line in inp:
        request = json.loads(line)
        op = request.get("op")
        try:
            if op == "open":
                started = time.perf_counter()
                if session is not None:
                    session.close()
                overrides = dict(request.get("overrides") or {})
                workdir = Path(request["workdir"])
                workdir.mkdir(parents=True, exist_ok=True)
                # A farm job names its asset roots; without them (a plain client of the
                # protocol) nothing is confined.
                confinement = (_enter_sandbox([str(r) for r in request["roots"]], workdir)
                               if request.get("roots") is not None else "")
                resolution = overrides.get("resolution")
                session = RenderSession(request["stage"], RenderOverrides(
                    settings_prim=overrides.get("settings_prim"), camera=overrides.get("camera"),
                    resolution=tuple(resolution) if resolution else None, samples=overrides.get("samples"),
                    seed=overrides.get("seed"), threads=overrides.get("threads"), output_paths=None,
                ))
                # The products' own names are kept only as names; the files go to one
                # scratch path per product, which the worker uploads under job output names.
                products = [_SAFE.sub("_", os.path.basename(name)) or f"product{i}.exr"
                            for i, name in enumerate(session.product_names())]
                session.set_overrides(output_paths=[str(workdir / f"p{i}.$F4.exr") for i in range(len(products))])
                _emit(out, event="opened", seconds=time.perf_counter() - started, products=products,
                      **({"confinement": confinement} if confinement else {}))
            elif op == "render":
                if session is None:
                    raise RuntimeError("render before open")
                started = time.perf_counter()
                last = [-1.0, 0.0]  # fraction and time of the last progress event

                def progress(fraction: float, last: list[float] = last) -> bool:
                    # Whole percents, at most every PROGRESS_INTERVAL: the worker's heartbeat
                    # and stall clock need no more, and each event costs both processes.
                    now = time.perf_counter()
                    if (fraction >= 1.0 > last[0]) or (fraction - last[0] >= 0.01
                                                       and now - last[1] >= PROGRESS_INTERVAL):
                        last[0], last[1] = fraction, now
                        _emit(out, event="progress", fraction=fraction)
                    return not _stop_requested

                # Sample passes of one job differ only in samples and seed: they change the
                # render settings, not the scene, so the warm session is reused.
                if request.get("samples") is not None or request.get("seed") is not None:
                    session.set_overrides(samples=request.get("samples", session.overrides.samples),
                                          seed=request.get("seed", session.overrides.seed))
                tile = tuple(request["tile"]) if request.get("tile") else None
                if tile is not None and request.get("probe_tile_costs"):
                    _probe_tile_costs(session, float(request["frame"]), (tile[0], tile[1]), out)
                result = session.render_frame(float(request["frame"]), tile=tile, progress=progress)
                if _stop_requested:
                    _emit(out, event="error", kind="cancelled", message="stopped on SIGTERM")
                    return 0
                stats = dataclasses.asdict(result.stats) if dataclasses.is_dataclass(result.stats) else {}
                _emit(out, event="done", outputs=[str(p) for p in result.outputs],
                      seconds=time.perf_counter() - started, stats=_jsonable(stats))
            else:
                raise ValueError(f"unknown op {op!r}")
        except Exception as exc:  # reported to the worker, which fails the task
            if _stop_requested:
                _emit(out, event="error", kind="cancelled", message="stopped on SIGTERM")
                return 0
            # The traceback is for the worker's own log, not the task's: it names the
            # render node's folders and is no use to the job's owner (docs/security.md).
            _emit(out, event="debug", text=traceback.format_exc())
            _emit(out, event="error", kind=type(exc).__name__, message=str(exc), exit_code=_exit_code(exc))
    if session is not None:
        session.close()
    return 0


def _exit_code(exc: BaseException) -> int:
    """The `tessera render` exit code of the failure (renderer/errors.py): the worker tells
    the stage's own errors, which no retry mends, from the rest by it."""
    from tessera.renderer.errors import exit_code_for

    return int(exit_code_for(exc))


def _probe_tile_costs(session: Any, frame: float, tiles: tuple[int, int], out: TextIO) -> None:
    """Estimate the cost of every tile of the frame before rendering the first one of
    it: the scene is loaded already, so the probe costs only its ~20-30 ms of CPU (its
    `seconds`; the scene's sync to the frame is the tile's). Optional: a failure is
    logged and the tile renders anyway."""
    from tessera.renderer.tile_costs import probe_tile_costs

    try:
        probe = probe_tile_costs(session, frame, tiles)
    except Exception as exc:
        print(f"tile cost probe failed (tiles stay in index order): {exc!r}", file=sys.stderr)
        return
    _emit(out, event="tile_costs", frame=frame, costs=probe.costs, seconds=probe.seconds)


def _jsonable(value: Any) -> Any:
    try:
        json.dumps(value)
        return value
    except TypeError:
        return json.loads(json.dumps(value, default=str))


def main() -> int:
    signal.signal(signal.SIGTERM, _on_sigterm)
    # The protocol owns the original stdout; anything the renderer prints goes to stderr
    # (the task log) instead of corrupting the protocol stream.
    protocol = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    if os.environ.get("TESSERA_RENDER_WARM_UP") == "1":
        _warm_up()
    return serve(sys.stdin, protocol)


def _warm_up() -> None:
    """A spare subprocess, started while its worker is idle: pay the renderer's first-use
    costs now rather than in the next job's first task (renderer/warm_up.py). One thread,
    so that it does not slow the renders of other workers on the machine. Optional: a
    failure is logged and the child serves as usual."""
    from tessera.renderer.warm_up import warm_up

    try:
        warm_up(threads=1)
    except Exception as exc:
        print(f"render warm-up failed (the first task pays the first-use costs): {exc!r}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
