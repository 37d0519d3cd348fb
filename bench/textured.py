"""Textured scene: Tessera against Mitsuba 3 (llvm_ad_rgb) and Blender Cycles in one run.

Diffuse, roughness and normal maps, a cut-out card and an HDR sky with a small sun
(bench/textured_scene.py describes the scene and how the three are matched). At each
sample count the renderers take turns (best of --repeat each). Prints samples per second,
each renderer's relative MSE against its own high-sample reference, the references' mean
radiance side by side, and the time Tessera needs to reach each peer's error at the
measured sample count. Asserts nothing: the figures are for the issue notes.

    .venv/bin/python -m bench.textured [--quick] [--repeat N] [--no-cycles]
"""

from __future__ import annotations

import argparse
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
    textured_scene,
    write_cycles_json,
    write_textures,
    write_usd,
)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="smaller references, fewer points")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per point; the fastest counts")
    parser.add_argument("--no-cycles", action="store_true", help="leave Blender Cycles out")
    args = parser.parse_args()
    ref_spp, ref_passes = (256, 2) if args.quick else (1024, 4)
    ladder = [16, 32, 64] if args.quick else [16, 32, 64, 128, 256]
    measure_spp = 64

    work = Path(tempfile.mkdtemp(prefix="tessera-bench-textured-"))
    files = write_textures(work / "textures")
    meshes = textured_scene(files)
    config = RenderConfig(samples=measure_spp)
    usd = write_usd(work / "textured.usda", meshes, files["sky"], config)
    pixels = config.width * config.height

    renderers = {"tessera": partial(render_tessera, usd, work / "tessera.exr")}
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

    print(f"Textured scene {config.width}x{config.height}, max depth {config.max_depth}, box filter, 2 cores")
    print_table("Throughput and error at equal samples",
                ["renderer", "spp", "seconds", "Msamples/s", "relMSE", "reference mean"], rows)
    print_peer_comparison(rows, curves, refs, ladder, measure_spp, dict.fromkeys(list(renderers)[1:], 0.5))
    print(f"images in {work}")


if __name__ == "__main__":
    main()
