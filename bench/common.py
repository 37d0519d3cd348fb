"""Helpers shared by the benchmarks: image error metrics and table printing."""

from __future__ import annotations

import itertools
import math
import os
import time
from functools import partial
from pathlib import Path

import numpy as np

# Debian's LLVM for Mitsuba's llvm_* variants (DESIGN.md).
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")


def relative_mse(image: np.ndarray, reference: np.ndarray, epsilon: float = 1e-2) -> float:
    """Mean over pixels and channels of (x - ref)^2 / (ref^2 + eps): the usual relMSE."""
    diff = image[..., :3].astype(np.float64) - reference[..., :3]
    return float(np.mean(diff**2 / (reference[..., :3].astype(np.float64) ** 2 + epsilon)))


def time_to_reach(errors: list[tuple[float, float]], target: float) -> float:
    """Interpolated (log-log) time at which a renderer's error reaches `target`, from its
    (seconds, relMSE) measurements at increasing sample counts; extrapolated as 1/N beyond."""
    pts = sorted(errors)
    for (t0, e0), (t1, e1) in itertools.pairwise(pts):
        if e0 >= target >= e1:
            if e0 == e1:
                return t0
            f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))
    t_last, e_last = pts[-1] if target < pts[-1][1] else pts[0]
    return t_last * e_last / target


def best_of(repeat: int, render, *args, **kwargs) -> tuple[np.ndarray, float]:
    """`render(*args, **kwargs)` (which returns an image and its seconds) run `repeat`
    times with the same seed, so the same image: that image and the fastest time. On a
    shared machine the slower runs measure the neighbours; both renderers are timed so."""
    return best_of_each(repeat, lambda: render(*args, **kwargs))[0]


def best_of_each(repeat: int, *renders) -> list[tuple[np.ndarray, float]]:
    """best_of for several renders at once, run in turn (A B A B ...): a slow spell of a
    shared machine then falls on all of them, not on whichever ran at the time, so their
    ratios hold better than their seconds. Each one's first image and fastest time."""
    runs = [[] for _ in renders]
    for _ in range(max(1, repeat)):
        for out, render in zip(runs, renders):
            out.append(render())
    return [(r[0][0], min(seconds for _, seconds in r)) for r in runs]


def print_table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n{title}")
    widths = [max(len(str(h)), *(len(_fmt(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(str(h).ljust(w) for h, w in zip(header, widths)))
    for r in rows:
        print("  ".join(_fmt(v).ljust(w) for v, w in zip(r, widths)))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def save_png(path, rgb: np.ndarray) -> None:
    import OpenImageIO as oiio

    h, w = rgb.shape[:2]
    srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(np.clip(rgb, 0, None), 1 / 2.4) - 0.055)
    out = oiio.ImageBuf(oiio.ImageSpec(w, h, 3, "uint8"))
    out.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 3), (np.clip(srgb[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))
    out.write(str(path))


def render_tessera(usd: Path, out: Path, samples: int, seed: int = 0) -> tuple[np.ndarray, float]:
    """RGB of a Tessera render of `usd` through the render entry point, and the core's
    render seconds (stage loading and EXR writing excluded)."""
    from tessera.renderer.output import read_exr
    from tessera.renderer.session import RenderOverrides, RenderSession

    with RenderSession(str(usd), RenderOverrides(samples=samples, seed=seed,
                                                 output_paths=[str(out)])) as session:
        result = session.render_frame(1.0)
    if result.stats.errors or result.stats.warnings:
        print("tessera:", *result.stats.errors, *result.stats.warnings, sep="\n  ")
    _, pixels = read_exr(result.outputs[0])
    return pixels[..., :3], result.stats.seconds


class MitsubaRenderer:
    """A Mitsuba 3 scene loaded once; renders time only the render itself."""

    def __init__(self, variant: str, scene_dict_factory):
        import mitsuba as mi

        mi.set_variant(variant)
        self.mi = mi
        self.variant = variant
        self.scene = mi.load_dict(scene_dict_factory())
        self.warm: set[int] = set()

    def render(self, samples: int, seed: int = 0) -> tuple[np.ndarray, float]:
        if samples not in self.warm and self.variant.startswith("llvm"):
            # The first call at a sample count compiles the kernel, and the second still
            # runs at about half its steady speed (measured: 0.39 s, then 0.19-0.20 s for
            # every later call, at 128x128 and 64 spp): warm up twice, time the third.
            for extra in (1000, 2000):
                np.array(self.mi.render(self.scene, spp=samples, seed=seed + extra))
            self.warm.add(samples)
        start = time.perf_counter()
        image = self.mi.render(self.scene, spp=samples, seed=seed)
        pixels = np.array(image)  # forces evaluation
        return pixels[..., :3], time.perf_counter() - start


def print_equal_error(curves: dict[str, list[tuple[float, float]]], peer: str, ladder: list[int],
                      measure_spp: int, agreement: float, mean_ratio: float) -> None:
    """The issue's figures from error curves: the time Tessera needs to reach the peer's
    error at `measure_spp`, the references' agreement, and the curves themselves."""
    peer_seconds, target = curves[peer][ladder.index(measure_spp)]
    tessera_seconds = time_to_reach(curves["tessera"], target)
    print(f"\nequal error (relMSE {target:.4g}, {peer} at {measure_spp} spp): Tessera {tessera_seconds:.3f} s "
          f"vs {peer_seconds:.3f} s -> time ratio {tessera_seconds / peer_seconds:.2f} (target <= 0.5)")
    print(f"references agree: relMSE(tessera_ref, peer_ref) = {agreement:.2e}, mean ratio {mean_ratio:.4f}")
    print("error curves (seconds, relMSE):")
    for name, curve in curves.items():
        print(f"  {name}: " + ", ".join(f"({t:.3f}, {e:.3g})" for t, e in curve))



def measure_in_turns(renderers: dict, work: Path, ref_spp: int, ref_passes: int, ladder: list[int],
                     measure_spp: int, repeat: int, pixels: int) -> tuple[dict, dict, list[list], dict]:
    """Each renderer's reference (`ref_passes` x `ref_spp`), then at each sample count of the
    ladder the renderers in turns (best of `repeat`): error curves against their own
    reference, and at `measure_spp` a row [name, spp, seconds, Msamples/s, relMSE, reference
    mean] and the image (saved as PNGs in `work`). Returns refs, curves, rows, images."""
    refs = {}
    for name, render in renderers.items():
        refs[name] = np.mean([render(ref_spp, seed=100 + i)[0] for i in range(ref_passes)], axis=0)
        save_png(work / f"reference_{name.split()[0]}.png", refs[name])
    curves: dict[str, list[tuple[float, float]]] = {name: [] for name in renderers}
    rows, measured = [], {}
    for spp in ladder:
        timed = best_of_each(repeat, *(partial(r, spp, seed=1) for r in renderers.values()))
        for name, (img, secs) in zip(renderers, timed):
            curves[name].append((secs, relative_mse(img, refs[name])))
            if spp == measure_spp:
                save_png(work / f"{name.split()[0]}_{spp}spp.png", img)
                measured[name] = img
                rows.append([name, spp, secs, pixels * spp / secs / 1e6, curves[name][-1][1],
                             float(refs[name].mean())])
    return refs, curves, rows, measured

def print_peer_comparison(rows: list[list], curves: dict[str, list[tuple[float, float]]],
                          refs: dict[str, np.ndarray], ladder: list[int], measure_spp: int,
                          targets: dict[str, float]) -> None:
    """Tessera (rows[0], curves' first key) against each peer after it: samples/s ratio
    (target >= 1), the time Tessera needs to reach the peer's error at `measure_spp` over
    the peer's time (target `targets[peer]`), the references' agreement, and the curves.
    A row is [name, spp, seconds, Msamples/s, ...]."""
    t_rate = rows[0][3]
    for r in rows[1:]:
        print(f"samples/s ratio tessera / {r[0]}: {t_rate / r[3]:.2f}x (target >= 1)")
    peers = list(curves)[1:]
    for peer in peers:
        peer_seconds, target = curves[peer][ladder.index(measure_spp)]
        t = time_to_reach(curves["tessera"], target)
        print(f"equal error with {peer} (relMSE {target:.4g} at {measure_spp} spp): Tessera {t:.3f} s vs "
              f"{peer_seconds:.3f} s -> time ratio {t / peer_seconds:.2f} (target <= {targets[peer]})")
    for peer in peers:
        print(f"references: relMSE(tessera, {peer}) = {relative_mse(refs['tessera'], refs[peer]):.3g}, "
              f"mean ratio {refs['tessera'].mean() / refs[peer].mean():.4f}")
    print("error curves (seconds, relMSE):")
    for name, curve in curves.items():
        print(f"  {name}: " + ", ".join(f"({t:.3f}, {e:.3g})" for t, e in curve))

CYCLES_PYTHON = Path(__file__).resolve().parents[1] / "build" / "venv-cycles" / "bin" / "python"


class CyclesRenderer:
    """Blender Cycles in a long-lived interpreter of its own (bench/cycles_peer.py), so that
    its renders can take turns with the others'; each render times Cycles alone."""

    def __init__(self, description: Path, work: Path):
        import subprocess

        if not CYCLES_PYTHON.exists():
            raise FileNotFoundError(f"{CYCLES_PYTHON} is missing: `make bench` installs bpy there")
        self.work = work
        self.process = subprocess.Popen(
            [str(CYCLES_PYTHON), str(Path(__file__).with_name("cycles_peer.py")), str(description)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self._reply()  # {"ready": true} once the scene is built
        self.warm = False

    def _reply(self) -> dict:
        import json

        for line in self.process.stdout:
            if line.startswith("{"):
                return json.loads(line)
        raise RuntimeError("the Cycles peer exited")

    def render(self, samples: int, seed: int = 0) -> tuple[np.ndarray, float]:
        import OpenImageIO as oiio

        if not self.warm:  # the first render loads kernels and builds the BVH
            self._render(1, seed + 1000)
            self.warm = True
        seconds, out = self._render(samples, seed)
        buf = oiio.ImageBuf(str(out))
        return buf.get_pixels(oiio.FLOAT)[..., :3], seconds

    def _render(self, samples: int, seed: int) -> tuple[float, Path]:
        out = self.work / f"cycles_{samples}_{seed}.exr"
        self.process.stdin.write(f"render {samples} {seed} {out}\n")
        self.process.stdin.flush()
        return float(self._reply()["seconds"]), out

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.stdin.write("quit\n")
            self.process.stdin.flush()
            self.process.wait(timeout=60)


def look_at_matrix(origin, target) -> np.ndarray:
    """USD camera-to-world (row vectors) looking from `origin` at `target`, +Y up."""
    o, t = np.asarray(origin, float), np.asarray(target, float)
    back = (o - t) / np.linalg.norm(o - t)  # USD cameras look along -Z
    right = np.cross((0, 1, 0), back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3], m[3, :3] = right, up, back, o
    return m


def write_usd_camera_and_settings(stage, camera_to_world: np.ndarray, fov_degrees: float, config) -> None:
    """The benches' camera (horizontal field of view) and RenderSettings (box filter,
    linear Rec.709, `config`'s resolution, samples, depth and seed), saved with the stage."""
    from pxr import Gf, Sdf, UsdGeom, UsdRender

    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    aperture = 20.955
    cam.CreateHorizontalApertureAttr(aperture)
    cam.CreateVerticalApertureAttr(aperture * config.height / config.width)
    cam.CreateFocalLengthAttr(aperture / (2 * math.tan(math.radians(fov_degrees) / 2)))
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 100))
    cam.AddTransformOp().Set(Gf.Matrix4d(*camera_to_world.reshape(-1).tolist()))
    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(config.width, config.height))
    settings.CreateCameraRel().SetTargets([cam.GetPath()])
    settings.CreateRenderingColorSpaceAttr("lin_rec709_scene")
    prim = settings.GetPrim()
    prim.CreateAttribute("tessera:samples", Sdf.ValueTypeNames.Int).Set(config.samples)
    prim.CreateAttribute("tessera:maxDepth", Sdf.ValueTypeNames.Int).Set(config.max_depth)
    prim.CreateAttribute("tessera:seed", Sdf.ValueTypeNames.Int).Set(config.seed)
    prim.CreateAttribute("tessera:pixelFilter", Sdf.ValueTypeNames.Token).Set("box")
    prim.CreateAttribute("tessera:pixelFilterWidth", Sdf.ValueTypeNames.Float).Set(1.0)
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    stage.GetRootLayer().Save()


def mitsuba_sensor(origin, target, fov_degrees: float, config, sampler: str = "independent") -> dict:
    """Mitsuba's perspective sensor matching write_usd_camera_and_settings (box filter, RGB)."""
    import mitsuba as mi

    return {
        "type": "perspective", "fov": fov_degrees, "fov_axis": "x", "near_clip": 0.01, "far_clip": 100.0,
        "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=target, up=(0, 1, 0)),
        "sampler": {"type": sampler, "sample_count": config.samples, "seed": config.seed},
        "film": {"type": "hdrfilm", "width": config.width, "height": config.height,
                 "rfilter": {"type": "box"}, "pixel_format": "rgb"},
    }


def wait_for_service(url: str, token_file: Path, seconds: float) -> None:
    """Until a starting `tessera serve` answers /healthz and has written its token file."""
    import httpx

    deadline = time.time() + seconds
    while time.time() < deadline:
        try:
            if token_file.exists() and httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"tessera serve at {url} did not come up in {seconds:.0f} s")
