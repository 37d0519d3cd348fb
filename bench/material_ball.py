"""Material balls: OpenPBR coat, metal and glass in Tessera against Mitsuba 3 (llvm_ad_rgb,
`principled`) and Blender Cycles (Principled BSDF) in one run (issue 17).

bench/material_ball_scene.py describes the scene and how each OpenPBR parameter is
matched in the peers. At each sample count the renderers take turns (best of --repeat
each). Prints samples per second, each renderer's relative MSE against its own
high-sample reference, the references' mean radiance side by side (whole image and per
material region), and the time Tessera needs to reach each peer's error at the measured
sample count, as ratios against the issue's targets (at most 0.5x Mitsuba llvm's time, at
most Cycles'). Asserts nothing: the figures are for docs/materials.md and the issue.

    .venv/bin/python -m bench.material_ball [--quick] [--repeat N] [--no-cycles]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

from bench.common import (
    CyclesRenderer,
    MitsubaRenderer,
    measure_in_turns,
    print_peer_comparison,
    print_table,
    relative_mse,
    render_tessera,
)
from bench.material_ball_scene import (
    RenderConfig,
    material_ball_scene,
    mitsuba_scene_dict,
    region_masks,
    write_cycles_json,
    write_usd,
)

TARGETS = {"mitsuba llvm_ad_rgb": 0.5, "cycles": 1.0}  # Tessera's time / the peer's, at equal error


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="smaller references, fewer points")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per point; the fastest counts")
    parser.add_argument("--no-cycles", action="store_true", help="leave Blender Cycles out")
    args = parser.parse_args()
    # OpenPBR paths are one at a time in Tessera and Cycles takes ~0.25 s per sample here on
    # a loaded machine: the full run (references of 2048 samples) takes ~40 minutes.
    ref_spp, ref_passes = (256, 2) if args.quick else (1024, 2)
    ladder = [16, 32, 64] if args.quick else [16, 32, 64, 128]
    measure_spp = 64

    work = Path(tempfile.mkdtemp(prefix="tessera-bench-material-ball-"))
    objects = material_ball_scene()
    config = RenderConfig(samples=measure_spp)
    usd = write_usd(work / "material_ball.usda", objects, config)
    pixels = config.width * config.height

    renderers = {"tessera": partial(render_tessera, usd, work / "tessera.exr")}
    llvm = MitsubaRenderer("llvm_ad_rgb", lambda: mitsuba_scene_dict(work, objects, config))
    renderers["mitsuba llvm_ad_rgb"] = llvm.render
    cycles = None
    if not args.no_cycles:
        cycles = CyclesRenderer(write_cycles_json(work / "cycles.json", work, objects, config), work)
        renderers["cycles"] = cycles.render
    try:
        refs, curves, rows, measured = measure_in_turns(renderers, work, ref_spp, ref_passes, ladder, measure_spp,
                                       args.repeat, pixels)
    finally:
        if cycles:
            cycles.close()

    load = os.getloadavg()
    print(f"Material balls {config.width}x{config.height}, max depth {config.max_depth}, box filter, 2 cores; "
          f"references {ref_passes} x {ref_spp} spp; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print_table("Throughput and error at equal samples",
                ["renderer", "spp", "seconds", "Msamples/s", "relMSE", "reference mean"], rows)
    print_regions(refs, measured, region_masks(objects, config), measure_spp)
    np.savez(work / "images.npz", **{f"reference_{n.split()[0]}": r for n, r in refs.items()},
             **{f"{n.split()[0]}_{measure_spp}spp": m for n, m in measured.items()})
    print_peer_comparison(rows, curves, refs, ladder, measure_spp, TARGETS)
    print(f"images in {work}")


def print_regions(refs: dict[str, np.ndarray], measured: dict[str, np.ndarray], masks: dict[str, np.ndarray],
                  spp: int) -> None:
    """Each reference's mean radiance (R, G, B averaged) over each material region,
    Tessera's over each peer's, and each renderer's relMSE there at `spp` samples."""
    names = [n.split()[0] for n in refs]
    header = ["region", "pixels", *(f"{n} mean" for n in names), *(f"tessera/{n}" for n in names[1:]),
              *(f"{n} relMSE" for n in names)]
    rows = []
    for region, mask in masks.items():
        means = [float(r[mask].mean()) for r in refs.values()]
        errors = [relative_mse(measured[n][mask], refs[n][mask]) for n in refs]
        rows.append([region, int(mask.sum()), *means, *(means[0] / m if m else float("nan") for m in means[1:]),
                     *errors])
    print_table(f"Per material region (primary-hit pixels): reference means, relMSE at {spp} spp", header, rows)


if __name__ == "__main__":
    main()
