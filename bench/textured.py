"""Textured scene: Tessera against Mitsuba 3 (llvm_ad_rgb) and Blender Cycles in one run.

Diffuse, roughness and normal maps, a cut-out card and an HDR sky with a small sun
(bench/textured_scene.py describes the scene and how the three are matched). At each
sample count the renderers take turns (best of --repeat each). Prints samples per second,
each renderer's relative MSE against its own high-sample reference, the references' mean
radiance side by side, and the time Tessera needs to reach each peer's error at the
measured sample count. Asserts nothing: the figures are for the issue notes.

    .venv/bin/python -m bench.textured [--quick] [--repeat N] [--no-cycles]
        [--texture-size 4096] [--texture-cache-mb MB] [--texture-system]

--texture-size 4096 gives every map 4096^2 texels (production 4K maps, written once into
build/bench-textures/4096); --texture-cache-mb authors tessera:textureCacheMemory (the
resident budget is a quarter of it); --texture-system adds Tessera with every map
sampled by OpenImageIO's TextureSystem (TESSERA_TEXTURE_RESIDENT=0) to the turns.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from functools import partial
from pathlib import Path

from bench.common import (
    CyclesRenderer,
    MitsubaRenderer,
    measure_in_turns,
    print_peer_comparison,
    print_table,
    render_tessera,
)
from bench.textured_scene import (
    RenderConfig,
    mitsuba_scene_dict,
    texture_folder,
    textured_scene,
    write_cycles_json,
    write_textures,
    write_usd,
)


def _without_resident_textures(usd: Path, out: Path, samples: int, seed: int = 0):
    """render_tessera with every map in OpenImageIO's TextureSystem (read when the
    render's materials are made)."""
    os.environ["TESSERA_TEXTURE_RESIDENT"] = "0"
    try:
        return render_tessera(usd, out, samples, seed)
    finally:
        del os.environ["TESSERA_TEXTURE_RESIDENT"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="smaller references, fewer points")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per point; the fastest counts")
    parser.add_argument("--no-cycles", action="store_true", help="leave Blender Cycles out")
    parser.add_argument("--texture-size", type=int, default=512, help="texels across each map (4096: 4K maps)")
    parser.add_argument("--texture-cache-mb", type=float, default=None, help="tessera:textureCacheMemory (MB)")
    parser.add_argument("--texture-system", action="store_true",
                        help="also time Tessera with no resident texture (TESSERA_TEXTURE_RESIDENT=0)")
    args = parser.parse_args()
    ref_spp, ref_passes = (256, 2) if args.quick else (1024, 4)
    ladder = [16, 32, 64] if args.quick else [16, 32, 64, 128, 256]
    measure_spp = 64

    work = Path(tempfile.mkdtemp(prefix="tessera-bench-textured-"))
    size = args.texture_size
    files = write_textures(work / "textures" if size == 512 else texture_folder(size), size)
    meshes = textured_scene(files)
    config = RenderConfig(samples=measure_spp, texture_cache_mb=args.texture_cache_mb)
    usd = write_usd(work / "textured.usda", meshes, files["sky"], config)
    pixels = config.width * config.height

    renderers = {"tessera": partial(render_tessera, usd, work / "tessera.exr")}
    if args.texture_system:
        renderers["tessera TextureSystem"] = partial(_without_resident_textures, usd, work / "tessera_ts.exr")
    llvm = MitsubaRenderer("llvm_ad_rgb", lambda: mitsuba_scene_dict(work, meshes, files["sky"], config))
    renderers["mitsuba llvm_ad_rgb"] = llvm.render
    cycles = None
    if not args.no_cycles:
        cycles = CyclesRenderer(write_cycles_json(work / "cycles.json", work, meshes, files["sky"], config), work)
        renderers["cycles"] = cycles.render
    try:
        refs, curves, rows, _ = measure_in_turns(renderers, work, ref_spp, ref_passes, ladder, measure_spp,
                                args.repeat, pixels)
    finally:
        if cycles:
            cycles.close()

    print(f"Textured scene {config.width}x{config.height}, max depth {config.max_depth}, box filter, 2 cores, "
          f"{size}^2 maps")
    print_table("Throughput and error at equal samples",
                ["renderer", "spp", "seconds", "Msamples/s", "relMSE", "reference mean"], rows)
    print_peer_comparison(rows, curves, refs, ladder, measure_spp, dict.fromkeys(list(renderers)[1:], 0.5))
    print(f"images in {work}")


if __name__ == "__main__":
    main()
