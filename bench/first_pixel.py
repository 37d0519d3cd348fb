"""Time from `tessera render` start to first pixel on a generated stage of about a million
triangles in a few thousand prims, and where that time goes.

The stage (written once per run to a temporary .usdc) holds PRIMS meshes of an icosphere
(320 triangles each, its own points per prim, not instanced), each with its own xform
ops, bound to one of a dozen UsdPreviewSurface materials, lit by a dome and a distant
light. A child process, started fresh like the CLI, imports the renderer, opens the stage,
syncs it into the core (delegate + BVH build) and renders one pixel; it reports the clock
at each step.

    .venv/bin/python -m bench.first_pixel [--prims 3200]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import json, sys, time
t0 = float(sys.argv[2])
marks = {"python started": time.time() - t0}
from tessera.renderer.session import RenderOverrides, RenderSession
marks["renderer imported"] = time.time() - t0
session = RenderSession(sys.argv[1], RenderOverrides(samples=1, output_paths=[sys.argv[3]]))
marks["stage opened"] = time.time() - t0
w, h = 320, 240
result = session.render_frame(1.0, tile=(w, h, (h // 2) * w + w // 2))
marks["first pixel"] = time.time() - t0
marks["  sync: USD read into core arrays"] = result.stats.delegate_seconds
marks["  sync: BVH builds (core commit)"] = result.stats.commit_seconds
marks["  render of the pixel"] = result.stats.seconds
marks["  EXR write"] = result.stats.write_seconds
session.close()
print(json.dumps(marks))
"""


def icosphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5**0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
         (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(subdivisions):
        cache: dict = {}

        def mid(a, b, cache=cache):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        f = [tri for a, b, c in f for tri in ((a, mid(a, b), mid(a, c)), (b, mid(b, c), mid(a, b)),
                                              (c, mid(a, c), mid(b, c)), (mid(a, b), mid(b, c), mid(a, c)))]
    return np.array(verts, np.float32), np.array(f, np.int32)


def write_stage(path: Path, prims: int) -> int:
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

    rng = np.random.default_rng(0)
    points, faces = icosphere(2)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    materials = []
    for i in range(12):
        mat = UsdShade.Material.Define(stage, f"/World/Looks/M{i}")
        sh = UsdShade.Shader.Define(stage, f"/World/Looks/M{i}/S")
        sh.CreateIdAttr("UsdPreviewSurface")
        sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*rng.uniform(0.1, 0.9, 3)))
        sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(rng.uniform(0.2, 0.8)))
        sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(float(i % 3 == 0))
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        materials.append(mat)
    counts = Vt.IntArray([3] * len(faces))
    indices = Vt.IntArray.FromNumpy(faces.reshape(-1))
    side = int(np.ceil(prims ** (1 / 2)))
    for i in range(prims):
        mesh = UsdGeom.Mesh.Define(stage, f"/World/Geo/G{i // 100}/M{i}")
        jitter = rng.normal(scale=0.02, size=points.shape).astype(np.float32)
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points + jitter))
        mesh.CreateFaceVertexCountsAttr(counts)
        mesh.CreateFaceVertexIndicesAttr(indices)
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        x = mesh.AddTranslateOp()
        x.Set(Gf.Vec3d((i % side) * 2.5 - side * 1.25, float(rng.uniform(0, 2)), (i // side) * -2.5))
        mesh.AddRotateXYZOp().Set(Gf.Vec3f(*rng.uniform(0, 360, 3)))
        mesh.AddScaleOp().Set(Gf.Vec3f(*rng.uniform(0.5, 1.2, 3)))
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(materials[i % len(materials)])
    UsdLux.DomeLight.Define(stage, "/World/Sky").CreateIntensityAttr(0.5)
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(3.0)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-50, 30, 0))
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 12, 20))
    cam.AddRotateXOp().Set(-25.0)
    stage.GetRootLayer().Save()
    return prims * len(faces)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--prims", type=int, default=3200)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="tessera-firstpixel-"))
    stage = work / "million.usdc"
    start = time.perf_counter()
    triangles = write_stage(stage, args.prims)
    print(f"stage: {args.prims} meshes, {triangles:,} triangles ({stage.stat().st_size / 1e6:.0f} MB usdc), "
          f"written in {time.perf_counter() - start:.1f} s")
    runs = []
    for _ in range(3):
        t0 = time.time()
        out = subprocess.run([sys.executable, "-c", CHILD, str(stage), repr(t0), str(work / "px.exr")],
                             capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    best = min(runs, key=lambda r: r["first pixel"])
    print("from process start (best of 3), seconds:")
    for key, value in best.items():
        print(f"  {key:<32} {value:7.3f}")
    print(f"start to first pixel: {best['first pixel']:.2f} s (target < 2 s)")


if __name__ == "__main__":
    main()
