"""Texture files and textured scenes for the core's tests: images written with the pip
OpenImageIO wheel as tiled MIP-mapped .tx (ImageBufAlgo.make_texture), and a quad seen
straight down by an orthographic camera so that pixel (row j, column i) looks up the
texture at st = ((i + 0.5) / W, 1 - (j + 0.5) / H) (scaled by the quad's uv range)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from tessera.renderer import _core as core

from . import scenes


def write_texture(path: Path, pixels: np.ndarray, tile: int = 64, fmt: str = "float") -> Path:
    """pixels (H, W, C), row 0 the image's top, as a tiled, MIP-mapped texture stored as
    `fmt` (float, half, uint8 or uint16)."""
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    buf = oiio.ImageBuf(pixels)
    config = oiio.ImageSpec()
    config.tile_width = config.tile_height = tile
    config.attribute("maketx:filtername", "box")
    config.attribute("maketx:wrap", "black")
    config.attribute("tiff:half", 1)  # TIFF keeps half texels half (else: float), as the delegate writes
    config.set_format({"float": oiio.FLOAT, "uint8": oiio.UINT8, "uint16": oiio.UINT16, "half": oiio.HALF}[fmt])
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, str(path), config):
        raise RuntimeError(oiio.geterror())
    return path


def emissive_black() -> core.PreviewSurface:
    """Black and non-reflective: a pixel shows exactly the emission a program binds."""
    return core.PreviewSurface(diffuse_color=(0, 0, 0), use_specular_workflow=True, specular_color=(0, 0, 0))


def uv_quad(s_range=(0.0, 1.0), t_range=(0.0, 1.0), mirrored_halves: bool = False):
    """scenes.quad(2) (XZ plane facing +Y) with per-corner uvs: s along +X, t along -Z
    (up in the image of a looking-down camera). Four triangles when mirrored_halves: the
    left half's s runs backwards (s = 1 - s), as mirrored UV shells do."""
    s0, s1 = s_range
    t0, t1 = t_range
    if not mirrored_halves:
        points, tris = scenes.quad(2.0)

        def uv(p):
            return (s0 + (p[0] + 1) / 2 * (s1 - s0), t0 + (1 - (p[2] + 1) / 2) * (t1 - t0))

        uvs = np.array([[uv(points[i]) for i in tri] for tri in tris], np.float32)
        return points, tris, uvs
    # Two halves, x in [-1, 0] and [0, 1], each with s over [0, 1]; the left one mirrored.
    points = np.array([[-1, 0, -1], [0, 0, -1], [0, 0, 1], [-1, 0, 1], [1, 0, -1], [1, 0, 1]], np.float32)
    tris = np.array([[0, 2, 1], [0, 3, 2], [1, 5, 4], [1, 2, 5]], np.uint32)

    uvs = np.zeros((4, 3, 2), np.float32)
    for k, tri in enumerate(tris):
        for c, i in enumerate(tri):
            x, z = points[i][0], points[i][2]
            # The right half's s is x; the left half's is -x, its mirror image.
            uvs[k, c] = (x if k >= 2 else -x, 1 - (z + 1) / 2)
    return points, tris, uvs


def looking_down(scene: core.Scene) -> None:
    scene.set_camera(scenes.looking_down_camera(1.0, 20.0))


def point_settings(size: int, samples: int = 1, **kw) -> core.RenderSettings:
    """Nearly a point sample at each pixel's centre (a box filter a thousandth wide)."""
    return core.RenderSettings(width=size, height=size, samples=samples, filter="box", filter_width=1e-3,
                               max_depth=kw.pop("max_depth", 1), **kw)


def textured_quad_scene(program: core.ShadingProgram | None, surface: core.PreviewSurface | None = None,
                        s_range=(0.0, 1.0), t_range=(0.0, 1.0), primvars=None, **mesh_kw) -> core.Scene:
    scene = core.Scene()
    points, tris, uvs = uv_quad(s_range, t_range)
    material = scene.add_material(surface or emissive_black(), program)
    pv = {"st": uvs} if primvars is None else primvars
    mesh = scene.add_mesh(points, tris, np.full(len(tris), material, np.uint32), uvs=uvs, primvars=pv, **mesh_kw)
    scene.add_instance(mesh, np.eye(4))
    looking_down(scene)
    scene.commit()
    return scene


def st_texture_program(path: Path, wrap_s: str = "black", wrap_t: str = "black", scale=(1, 1, 1, 1),
                       bias=(0, 0, 0, 0), fallback=(0, 0, 0, 1), input_name: str = "emissiveColor",
                       transform=None) -> core.ShadingProgram:
    """primvar st -> (transform2d) -> texture -> `input_name`."""
    prog = core.ShadingProgram()
    tex = prog.add_texture(str(path), wrap_s, wrap_t)
    prog.primvar(0, "st", (0, 0, 0, 0))
    st = 0
    if transform is not None:
        prog.transform2d(1, 0, *transform)
        st = 1
    prog.texture(2, st, tex, scale, bias, fallback)
    prog.bind(input_name, 2, 0)
    return prog


def render_color(scene: core.Scene, s: core.RenderSettings) -> np.ndarray:
    return np.asarray(scenes.render(scene, s).aovs["color"])
