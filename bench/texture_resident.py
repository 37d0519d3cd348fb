"""Resident textures against OpenImageIO's TextureSystem on the textured scene with
production-size maps: `tessera render` of bench/textured_scene.py's stage, as separate
processes taking turns, once with maps resident (the default) and once with every map in
the TextureSystem (TESSERA_TEXTURE_RESIDENT=0).

What it prints, per mode: the render loop's CPU time (the process's CPU time at --samples
minus at a quarter of them, so stage loading, texture reading and writing drop out; best
of --turns), its ratio, and with --perf the share of the render that texture lookups take
(`perf record` of one render at --samples: samples in ResidentTexture, TextureRef and
OpenImageIO's libraries over all samples of the process's render threads).

    .venv/bin/python -m bench.texture_resident [--texture-size 4096] [--samples 64]
        [--turns 3] [--texture-cache-mb MB] [--perf]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.textured_scene import RenderConfig, texture_folder, textured_scene, write_textures, write_usd

TESSERA = [str(Path(sys.executable).parent / "tessera")]
MODES = {"resident": {}, "TextureSystem": {"TESSERA_TEXTURE_RESIDENT": "0"}}


def _render(usd: Path, out: Path, samples: int, env: dict, prefix: list[str] | None = None) -> tuple[float, str]:
    """CPU seconds of one `tessera render` process and its stderr (-v)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = subprocess.run([*(prefix or []), *TESSERA, "render", str(usd), "-o", str(out), "--samples", str(samples),
                        "-v"], capture_output=True, text=True, env={**os.environ, **env})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise RuntimeError(f"tessera render failed:\n{r.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, r.stderr + r.stdout


def _texture_share(report: str) -> tuple[float, float]:
    """(texture lookups, OpenImageIO alone) as shares of all samples in a `perf report
    --no-children --sort dso,symbol` listing."""
    texture = oiio = total = 0.0
    for line in report.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\S+)\s+\[.\]\s+(.*)", line)
        if not m:
            continue
        share, dso, symbol = float(m.group(1)), m.group(2), m.group(3)
        total += share
        if "OpenImageIO" in dso and ("TextureSystem" in symbol or "ImageCache" in symbol):
            # Lookups and tile-cache queries (reading files, libtiff and zlib, is not counted).
            oiio += share
            texture += share
        elif "ResidentTexture" in symbol or "TextureRef" in symbol:
            texture += share
    return texture / max(total, 1e-9), oiio / max(total, 1e-9)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--texture-size", type=int, default=4096)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--turns", type=int, default=3)
    parser.add_argument("--texture-cache-mb", type=float, default=None)
    parser.add_argument("--perf", action="store_true", help="profile one render per mode with perf")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="tessera-bench-resident-"))
    files = write_textures(texture_folder(args.texture_size), args.texture_size)
    config = RenderConfig(samples=args.samples, texture_cache_mb=args.texture_cache_mb)
    usd = write_usd(work / "textured.usda", textured_scene(files), files["sky"], config)
    low = max(1, args.samples // 4)
    # Once each first: the maps are prepared (.tx) into the texture cache directory.
    for name, env in MODES.items():
        _, log = _render(usd, work / f"{name}.exr", low, env)
        stats = [line for line in log.splitlines() if "textures:" in line]
        print(f"{name}: {stats[-1].strip() if stats else '(no texture statistics)'}")
    best: dict[str, float] = {}
    for turn in range(args.turns):
        for name, env in MODES.items():
            full, _ = _render(usd, work / f"{name}.exr", args.samples, env)
            quarter, _ = _render(usd, work / f"{name}_low.exr", low, env)
            loop = full - quarter
            best[name] = min(best.get(name, loop), loop)
            print(f"turn {turn}: {name}: process CPU {full:.2f} s at {args.samples} spp, {quarter:.2f} s at {low}: "
                  f"render loop {loop:.2f} s")
    print(f"\n{args.texture_size}^2 maps, {config.width}x{config.height}, {args.samples - low} spp of render loop, "
          f"load average {os.getloadavg()[0]:.1f}")
    for name, cpu in best.items():
        print(f"  {name:14s} render-loop CPU {cpu:7.2f} s  ({cpu / best['resident']:.2f}x resident)")
    if args.perf:
        for name, env in MODES.items():
            data = work / f"{name}.perf"
            _render(usd, work / f"{name}_perf.exr", args.samples, env,
                    ["perf", "record", "-F", "499", "-g", "-o", str(data), "--"])
            report = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--sort", "dso,symbol",
                                     "--stdio", "-g", "none"], capture_output=True, text=True).stdout
            texture, oiio = _texture_share(report)
            print(f"  {name:14s} texture lookups {100 * texture:.1f}% of the process's samples "
                  f"(OpenImageIO {100 * oiio:.1f}%)")
    print(f"files in {work}")


if __name__ == "__main__":
    main()
