"""A stand-in render subprocess for scheduling tests only (leases, retries, kill -9).

It speaks farm/worker/render_runner.py's protocol and writes small deterministic EXRs (half RGBA
and a float Z, full display window, the tile's data window), so the farm's plumbing and
tile assembly can be exercised before, and independently of, the real renderer. Its
behaviour comes from the stage's customLayerData:
    fake_seconds    seconds each render takes (progress reported along the way)
    crash_frames    frames on which the process dies of SIGSEGV
    fail_frames     frames on which it reports an error
    ignore_sigterm  keep rendering after SIGTERM (to test the kill after the grace period)
    pid_dir         write <pid_dir>/<pid>.pid while alive (tests find and kill it)
    allocate_mb     allocate this much memory while rendering (out-of-memory tests)
    stall_frames    frames on which it hangs without reporting progress
    tile_costs      what a tile cost probe reports, one per tile (asked by probe_tile_costs)
The end-to-end tests render with the real renderer, not with this.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

stop = False


def on_term(_s: int, _f: object) -> None:
    global stop
    stop = True


def image(width: int, height: int, frame: float, seed: int) -> np.ndarray:
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    rgba = np.stack([
        (x + 0.5) / width, (y + 0.5) / height,
        0.5 + 0.5 * np.sin(0.37 * x * y + frame + seed), np.ones_like(x),
        10.0 + np.cos(x * 0.11 + y * 0.07 + frame + seed),  # Z differs between sample passes too
    ], axis=-1)
    return rgba


def tile_window(width: int, height: int, tile: list[int] | None) -> tuple[int, int, int, int]:
    if not tile:
        return 0, 0, width, height
    tx, ty, index = tile
    ix, iy = index % tx, index // tx
    return ix * width // tx, iy * height // ty, (ix + 1) * width // tx, (iy + 1) * height // ty


def write_exr(
    path: Path, width: int, height: int, window: tuple[int, int, int, int], pixels: np.ndarray, meta: dict,
) -> None:
    x0, y0, x1, y1 = window
    spec = oiio.ImageSpec(x1 - x0, y1 - y0, 5, "half")
    spec.x, spec.y = x0, y0
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, width, height
    spec.channelnames = ("R", "G", "B", "A", "Z")
    spec.channelformats = (oiio.TypeDesc("half"),) * 4 + (oiio.TypeDesc("float"),)
    for key, value in meta.items():
        spec.attribute(key, value)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(pixels[y0:y1, x0:x1])
    out.close()


def main() -> int:
    signal.signal(signal.SIGTERM, on_term)
    protocol = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)

    def emit(**m: object) -> None:
        protocol.write(json.dumps(m) + "\n")
        protocol.flush()

    behaviour: dict = {}
    overrides: dict = {}
    workdir = Path(".")
    for line in sys.stdin:
        req = json.loads(line)
        if req["op"] == "open":
            from pxr import Sdf

            layer = Sdf.Layer.FindOrOpen(req["stage"])
            if layer is None:
                emit(event="error", kind="StageError", message=f"cannot open {req['stage']}")
                continue
            behaviour = dict(layer.customLayerData)
            overrides = req.get("overrides") or {}
            workdir = Path(req["workdir"])
            workdir.mkdir(parents=True, exist_ok=True)
            if behaviour.get("ignore_sigterm"):
                signal.signal(signal.SIGTERM, signal.SIG_IGN)
            if behaviour.get("pid_dir"):
                Path(behaviour["pid_dir"]).mkdir(parents=True, exist_ok=True)
                (Path(behaviour["pid_dir"]) / f"{os.getpid()}.pid").write_text(str(os.getpid()))
            print(f"fake renderer opened {req['stage']}", file=sys.stderr, flush=True)
            emit(event="opened", seconds=0.0, products=["beauty.exr"])
        elif req["op"] == "render":
            frame = float(req["frame"])
            for key in ("samples", "seed"):  # a sample pass: the same scene, other settings
                if req.get(key) is not None:
                    overrides[key] = req[key]
            started = time.perf_counter()
            if req.get("probe_tile_costs") and req.get("tile") and behaviour.get("tile_costs"):
                emit(event="tile_costs", frame=frame, costs=[float(c) for c in behaviour["tile_costs"]], seconds=0.0)
            ballast = bytearray(int(behaviour.get("allocate_mb", 0)) * 1024 * 1024)  # noqa: F841
            seconds = float(behaviour.get("fake_seconds", 0.0))
            steps = max(1, int(seconds / 0.05))
            if int(frame) in list(behaviour.get("stall_frames", [])):
                while not stop:  # hung: no progress, until SIGTERM
                    time.sleep(0.05)
            for i in range(steps):
                if stop:
                    emit(event="error", kind="cancelled", message="SIGTERM")
                    return 0
                if int(frame) in list(behaviour.get("crash_frames", [])) and i == steps // 2:
                    os.kill(os.getpid(), signal.SIGSEGV)
                time.sleep(seconds / steps)
                emit(event="progress", fraction=(i + 1) / steps)
            if int(frame) in list(behaviour.get("fail_frames", [])):
                emit(event="error", kind="SceneError", message=f"frame {frame}: prim </bad> is broken", exit_code=4)
                continue
            width, height = overrides.get("resolution") or (32, 24)
            seed = int(overrides.get("seed") or 0)
            pixels = image(width, height, frame, seed)
            out = workdir / f"p0.{int(frame):04d}.exr"
            write_exr(out, width, height, tile_window(width, height, req.get("tile")), pixels,
                      {"tessera:frame": frame, "tessera:samples": int(overrides.get("samples") or 1)})
            emit(event="done", outputs=[str(out)], seconds=time.perf_counter() - started, stats={"fake": True})
    if behaviour.get("pid_dir"):
        (Path(behaviour["pid_dir"]) / f"{os.getpid()}.pid").unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
