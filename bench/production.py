"""The Cornell box as production stages write it (issue 15): Tessera against Mitsuba 3
llvm_ad_rgb, scene by scene, in one run (bench/production_scene.py describes the scenes
and how the two renderers are matched).

For each scene: samples per second of each at the measured sample count (the two take
turns, best of --repeat each), each one's relative MSE against its own high-sample
reference, the references' mean radiance side by side, the time Tessera needs to reach
Mitsuba's error, and each scene's render time against the Lambert box's (the issue's
1.3x target for the default material). Then the whole process: `tessera render` of the
stage (USD read, BVH, EXR) against a Mitsuba process (import, load, JIT, render, EXR).
Asserts nothing: the figures are for the issue notes.

    .venv/bin/python -m bench.production [--quick] [--repeat N] [--scenes a,b,...]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

from bench.common import (
    MitsubaRenderer,
    best_of_each,
    print_table,
    relative_mse,
    render_tessera,
    save_png,
    time_to_reach,
)
from bench.cornell_scene import RenderConfig
from bench.production_scene import VARIANTS, mitsuba_scene_dict, write_usd

TESSERA = Path(sys.executable).with_name("tessera")


def whole_process(command: list[str], repeat: int) -> float:
    best = float("inf")
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="smaller references, fewer points, fewer scenes")
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per point; the fastest counts")
    parser.add_argument("--scenes", default="", help="comma-separated subset of " + ",".join(VARIANTS))
    args = parser.parse_args()
    names = args.scenes.split(",") if args.scenes else list(VARIANTS)
    res = args.resolution
    ref_spp, ref_passes = (256, 1) if args.quick else (256, 8)
    ladder = [16, 64] if args.quick else [16, 32, 64, 128]
    measure_spp = 64
    repeat = min(2, args.repeat) if args.quick else args.repeat
    work = Path(tempfile.mkdtemp(prefix="tessera-bench-production-"))
    config = RenderConfig(width=res, height=res, samples=measure_spp, max_depth=8)
    pixels = res * res

    rows, notes, tessera_seconds = [], [], {}
    for name in names:
        v = VARIANTS[name]
        usd = write_usd(work / f"{name}.usda", v, config)
        llvm = MitsubaRenderer("llvm_ad_rgb", lambda v=v: mitsuba_scene_dict(work, v, config))
        tess = partial(render_tessera, usd, work / f"{name}.exr")
        t_ref = np.mean([tess(ref_spp, seed=100 + i)[0] for i in range(ref_passes)], axis=0)
        m_ref = np.mean([llvm.render(ref_spp, seed=100 + i)[0] for i in range(ref_passes)], axis=0)
        save_png(work / f"{name}_tessera.png", t_ref)
        save_png(work / f"{name}_mitsuba.png", m_ref)
        curves = {"tessera": [], "mitsuba": []}
        at_measure = {}
        for spp in ladder:
            timed = best_of_each(repeat, partial(tess, spp, seed=1), partial(llvm.render, spp, seed=1))
            for key, ref, (img, secs) in zip(curves, (t_ref, m_ref), timed):
                curves[key].append((secs, relative_mse(img, ref)))
                if spp == measure_spp:
                    at_measure[key] = secs
        t_secs, m_secs = at_measure["tessera"], at_measure["mitsuba"]
        tessera_seconds[name] = t_secs
        m_target = curves["mitsuba"][ladder.index(measure_spp)][1]
        t_equal = time_to_reach(curves["tessera"], m_target)
        rows.append([name, t_secs, m_secs, pixels * measure_spp / t_secs / 1e6, pixels * measure_spp / m_secs / 1e6,
                     (m_secs / t_secs), t_equal / m_secs, float(t_ref.mean() / m_ref.mean())])
        notes.append(f"  {name}: tessera {', '.join(f'({t:.3f}, {e:.3g})' for t, e in curves['tessera'])}; "
                     f"mitsuba {', '.join(f'({t:.3f}, {e:.3g})' for t, e in curves['mitsuba'])}")

    print(f"Production Cornell boxes {res}x{res}, {measure_spp} spp, max depth 8, box filter, 2 cores")
    print_table("Render time at equal samples (tessera and mitsuba llvm_ad_rgb taking turns)",
                ["scene", "tessera s", "mitsuba s", "tessera Ms/s", "mitsuba Ms/s", "samples/s ratio",
                 "equal-error time ratio", "mean ratio"], rows)
    print("(samples/s ratio = tessera / mitsuba, target >= 1; equal-error time ratio = tessera's time to "
          "mitsuba's relMSE at 64 spp / mitsuba's, target <= 0.5; mean ratio = the references' mean radiance)")
    if "lambert_quad" in tessera_seconds:
        base = tessera_seconds["lambert_quad"]
        print("render time / the Lambert box's (target for default_quad and default_rect: <= 1.3): " +
              ", ".join(f"{n} {s / base:.2f}x" for n, s in tessera_seconds.items()))
    print("error curves (seconds, relMSE):", *notes, sep="\n")

    whole = []
    for name in names:
        usd = work / f"{name}.usda"
        t = whole_process([str(TESSERA), "render", str(usd), "-o", str(work / f"{name}_whole.exr")], repeat)
        m = whole_process([sys.executable, "-m", "bench.production_scene", name, str(measure_spp), str(res),
                           str(work / f"{name}_whole_mitsuba.exr")], repeat)
        whole.append([name, t, m, m / t])
    print_table("Whole process (tessera render: USD, BVH, render, EXR; mitsuba: import, load, JIT, render, EXR)",
                ["scene", "tessera s", "mitsuba s", "mitsuba / tessera"], whole)
    print(f"images in {work}")


if __name__ == "__main__":
    main()
