"""Cornell box: Tessera against Mitsuba 3 (llvm_ad_rgb and scalar_rgb) in the same run.

Same geometry, materials, light, camera, resolution, box pixel filter and path depth
(Mitsuba's max_depth counts the emitter vertex: it is Tessera's + 1). Russian roulette
starts at the same vertex (Mitsuba's rr_depth 3); each renderer keeps its own survival
rule (Tessera sqrt(max throughput) as Cycles, Mitsuba min(max throughput, 0.95)), so a
Tessera sample is a little longer on average. Prints samples per
second of each and their ratio, the relative MSE of each against its own high-sample
reference, the two references' agreement, and the time each needs to reach the same
relative MSE. At each sample count Tessera and Mitsuba llvm take turns (best of
--repeat each), so that a slow spell of a shared machine falls on both. Asserts nothing:
the figures are for the issue notes.

    .venv/bin/python -m bench.cornell_box [--quick] [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

from bench.common import (
    MitsubaRenderer,
    best_of,
    best_of_each,
    print_equal_error,
    print_table,
    relative_mse,
    render_tessera,
    save_png,
)
from bench.cornell_scene import RenderConfig, cornell_box, mitsuba_scene_dict, write_usd


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="smaller references, fewer points")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per point; the fastest counts")
    args = parser.parse_args()
    res = args.resolution
    ref_passes = 4 if args.quick else 16
    ladder = [16, 32, 64] if args.quick else [16, 32, 64, 128, 256]
    measure_spp = 64

    work = Path(tempfile.mkdtemp(prefix="tessera-bench-"))
    config = RenderConfig(width=res, height=res, samples=measure_spp, max_depth=8)
    usd = write_usd(work / "cornell_box.usda", cornell_box(), config)
    pixels = res * res

    # References: Tessera 256 spp x passes with distinct seeds; Mitsuba likewise.
    tess_ref = np.mean([render_tessera(usd, work / f"ref{i}.exr", 256, seed=100 + i)[0]
                        for i in range(ref_passes)], axis=0)
    llvm = MitsubaRenderer("llvm_ad_rgb", lambda: mitsuba_scene_dict(work, cornell_box(), config))
    mi_ref = np.mean([llvm.render(256, seed=100 + i)[0] for i in range(ref_passes)], axis=0)
    save_png(work / "reference_tessera.png", tess_ref)
    save_png(work / "reference_mitsuba.png", mi_ref)
    agreement = relative_mse(tess_ref, mi_ref)
    mean_ratio = float(tess_ref.mean() / mi_ref.mean())

    # Tessera and Mitsuba llvm take turns at each sample count (best_of_each).
    rows, curves = [], {"tessera": [], "mitsuba llvm_ad_rgb": []}
    for spp in ladder:
        timed = best_of_each(args.repeat, partial(render_tessera, usd, work / f"t{spp}.exr", spp, seed=1),
                             partial(llvm.render, spp, seed=1))
        for (name, ref), (img, secs) in zip([("tessera", tess_ref), ("mitsuba llvm_ad_rgb", mi_ref)], timed):
            curves[name].append((secs, relative_mse(img, ref)))
            if spp == measure_spp:
                rows.append([name, spp, secs, pixels * spp / secs / 1e6, curves[name][-1][1]])
    scalar = MitsubaRenderer("scalar_rgb", lambda: mitsuba_scene_dict(work, cornell_box(), config))
    img, secs = best_of(args.repeat, scalar.render, measure_spp, seed=1)
    rows.append(["mitsuba scalar_rgb", measure_spp, secs, pixels * measure_spp / secs / 1e6, relative_mse(img, mi_ref)])

    print(f"Cornell box {res}x{res}, max depth 8 bounces (Mitsuba max_depth 9), box filter, 2 cores")
    print_table("Throughput and error at equal samples", ["renderer", "spp", "seconds", "Msamples/s", "relMSE"], rows)
    t_rate = rows[0][3]
    for r in rows[1:]:
        print(f"samples/s ratio tessera / {r[0]}: {t_rate / r[3]:.2f}x")
    print_equal_error(curves, "mitsuba llvm_ad_rgb", ladder, measure_spp, agreement, mean_ratio)
    print(f"images in {work}")


if __name__ == "__main__":
    main()
