"""The textured benchmark scene as plain arrays and image files, written out three ways:
a USD stage for Tessera (UsdPreviewSurface networks of UsdUVTexture and
UsdPrimvarReader_float2 nodes, a textured DomeLight), a scene dictionary for Mitsuba 3
(`principled`, `normalmap`, `mask`, `bitmap`, `envmap`) and a JSON description that
bench/cycles_peer.py builds in Blender (Principled BSDF, Image Texture, Normal Map,
Environment Texture). One description, three renderers.

What it holds: a floor with diffuse, roughness and normal maps (tiled four times over its
st), a sphere with a diffuse map, a rough gold metal sphere, a cut-out card (its alpha,
opacityThreshold 0.5) and an HDR sky with a small sun, lit by nothing else. Stages are
written as users write them: the default UsdPreviewSurface (metallic workflow, ior 1.5),
st read by a primvar reader, 8-bit sRGB colour maps and 8-bit raw data maps. The maps are
512^2 texels, or production 4K ones (write_textures' size 4096, kept in build/bench-textures).

How the materials are matched: UsdPreviewSurface with ior 1.5 has a Schlick F0 of 0.04;
Mitsuba's `principled` with `specular` 0.5 and Blender's Principled BSDF with IOR 1.5
(specular IOR level 0.5) have the same. All three use GGX with alpha = roughness^2.
The layering of diffuse under specular differs between the three (energy compensation),
so each renderer's error is measured against its own reference and the mean radiances
are printed beside each other.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.common import look_at_matrix, mitsuba_sensor, write_usd_camera_and_settings

CAMERA_ORIGIN = (0.0, 1.5, 5.2)
CAMERA_TARGET = (0.0, 0.7, 0.0)
FOV_DEGREES = 40.0  # horizontal
SUN_ELEVATION = 35.0  # degrees above the horizon
SUN_AZIMUTH = 50.0  # longitude in the OpenEXR lat-long sense (0 = +Z, 90 = +X)
SUN_RADIANCE = 4000.0
ENV_SIZE = (512, 256)


@dataclass
class TexturedMesh:
    name: str
    points: np.ndarray  # (N, 3) float32
    normals: np.ndarray  # (N, 3) float32, per vertex
    uvs: np.ndarray  # (N, 2) float32, per vertex (st)
    triangles: np.ndarray  # (T, 3) int32, counter-clockwise from the front
    material: dict  # base_color (file | rgb), roughness (file | float), metallic, normal, opacity


def _plane(size: float, tiles: float) -> tuple[np.ndarray, ...]:
    h = size / 2
    points = np.array([(-h, 0, h), (h, 0, h), (h, 0, -h), (-h, 0, -h)], np.float32)
    normals = np.tile(np.array([0, 1, 0], np.float32), (4, 1))
    uvs = np.array([(0, 0), (tiles, 0), (tiles, tiles), (0, tiles)], np.float32)
    return points, normals, uvs, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def _card(center, width, height) -> tuple[np.ndarray, ...]:
    cx, cy, cz = center
    w, h = width / 2, height / 2
    points = np.array([(cx - w, cy - h, cz), (cx + w, cy - h, cz), (cx + w, cy + h, cz), (cx - w, cy + h, cz)],
                      np.float32)
    normals = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    uvs = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], np.float32)
    return points, normals, uvs, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def _sphere(center, radius, rings=48, segments=96) -> tuple[np.ndarray, ...]:
    """A UV sphere; the seam column is duplicated so that st is continuous per triangle."""
    theta = np.linspace(0, math.pi, rings + 1)
    phi = np.linspace(0, 2 * math.pi, segments + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], -1).reshape(-1, 3)
    points = (np.asarray(center) + radius * n).astype(np.float32)
    uvs = np.stack([p / (2 * math.pi), 1 - t / math.pi], -1).reshape(-1, 2).astype(np.float32)
    tris = []
    for i in range(rings):
        for j in range(segments):
            a, b = i * (segments + 1) + j, (i + 1) * (segments + 1) + j
            if i > 0:
                tris.append((a, b, a + 1))
            if i < rings - 1:
                tris.append((a + 1, b, b + 1))
    return points, n.astype(np.float32), uvs, np.array(tris, np.int32)


def _write_image(path: Path, pixels: np.ndarray, fmt: str) -> None:
    import OpenImageIO as oiio

    pixels = pixels if pixels.ndim == 3 else pixels[..., None]
    h, w, c = pixels.shape
    out = oiio.ImageBuf(oiio.ImageSpec(w, h, c, fmt))
    out.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, c), pixels)
    if not out.write(str(path)):
        raise RuntimeError(f"cannot write {path}: {out.geterror()}")


def _srgb_encode(linear: np.ndarray) -> np.ndarray:
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(np.clip(linear, 0, None), 1 / 2.4) - 0.055)


TEXTURE_NAMES = ("floor_color.png", "floor_roughness.png", "floor_normal.png", "ball_color.png", "leaf.png",
                 "leaf_alpha.png", "sky.exr")


def texture_folder(size: int) -> Path:
    """Where maps of `size` texels are kept between runs: production sizes (4096: 4K maps)
    take a while to write, so they are written once into the checkout's build/ folder."""
    return Path(__file__).resolve().parent.parent / "build" / "bench-textures" / str(size)


def write_textures(folder: Path, size: int = 512) -> dict[str, Path]:
    """The scene's image files (top row first, as image files store them), `size` texels
    square (the sky keeps ENV_SIZE). A folder holding them at that size already is reused."""
    folder.mkdir(parents=True, exist_ok=True)
    keys = ("floor_color", "floor_roughness", "floor_normal", "ball_color", "leaf_rgba", "leaf_alpha", "sky")
    marker = folder / "size.txt"
    if marker.exists() and marker.read_text() == str(size) and all((folder / n).exists() for n in TEXTURE_NAMES):
        return {k: folder / n for k, n in zip(keys, TEXTURE_NAMES)}
    # Production sizes in single precision (a 4096^2 float64 grid is 128 MB an array).
    y, x = (np.mgrid[0:size, 0:size].astype(np.float32 if size > 1024 else np.float64) + 0.5) / size
    files: dict[str, Path] = {}
    # Floor: square tiles with mortar lines, each tile a slightly different colour.
    tile = np.floor(x * 4) + 4 * np.floor(y * 4)
    mortar = (np.minimum((x * 4) % 1, (y * 4) % 1) < 0.06)
    hue = 0.5 + 0.5 * np.sin(tile * 2.3)
    base = np.stack([0.45 + 0.2 * hue, 0.32 + 0.1 * hue, 0.22 + 0.05 * hue], -1)
    base[mortar] = (0.75, 0.73, 0.7)
    files["floor_color"] = folder / "floor_color.png"
    _write_image(files["floor_color"], (_srgb_encode(base) * 255 + 0.5).astype(np.uint8), "uint8")
    rough = np.where(mortar, 0.9, 0.25 + 0.3 * hue)
    files["floor_roughness"] = folder / "floor_roughness.png"
    _write_image(files["floor_roughness"], (rough * 255 + 0.5).astype(np.uint8), "uint8")
    # Normal map: each tile a pillow (a raised cosine bump), mortar flat.
    fx, fy = (x * 4) % 1 - 0.5, (y * 4) % 1 - 0.5
    slope = 0.6
    nx = slope * np.sin(2 * math.pi * fx) * np.cos(math.pi * fy)
    ny = slope * np.sin(2 * math.pi * fy) * np.cos(math.pi * fx)
    nx[mortar], ny[mortar] = 0, 0
    # Image rows go down while t goes up: the map's green channel is +t (OpenGL convention).
    normal = np.stack([-nx, ny, np.ones_like(nx)], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    files["floor_normal"] = folder / "floor_normal.png"
    _write_image(files["floor_normal"], ((normal * 0.5 + 0.5) * 255 + 0.5).astype(np.uint8), "uint8")
    # Sphere: stripes.
    stripes = (np.floor(x * 12) % 2)[..., None] * np.array([0.7, 0.1, 0.08]) + \
        (1 - np.floor(x * 12) % 2)[..., None] * np.array([0.85, 0.8, 0.7])
    files["ball_color"] = folder / "ball_color.png"
    _write_image(files["ball_color"], (_srgb_encode(stripes) * 255 + 0.5).astype(np.uint8), "uint8")
    # Cut-out card: a leaf shape in the alpha of an RGBA image, and alone for Mitsuba's mask.
    u, v = x * 2 - 1, (1 - y) * 2 - 1
    leaf = ((u / (0.55 * np.clip(1 - v * v, 0, 1) ** 0.7 + 1e-6)) ** 2 < 1) & (np.abs(v) < 0.95)
    leaf |= (np.abs(u) < 0.03) & (v < -0.5)
    green = np.stack([0.12 + 0.1 * (1 + v) / 2, 0.45 + 0.1 * u, 0.1 + 0 * u], -1)
    rgba = np.concatenate([_srgb_encode(green), leaf[..., None].astype(float)], -1)
    files["leaf_rgba"] = folder / "leaf.png"
    _write_image(files["leaf_rgba"], (rgba * 255 + 0.5).astype(np.uint8), "uint8")
    files["leaf_alpha"] = folder / "leaf_alpha.png"
    _write_image(files["leaf_alpha"], (leaf * 255).astype(np.uint8), "uint8")
    files["sky"] = folder / "sky.exr"
    _write_image(files["sky"], sky_pixels(), "float")
    assert [p.name for p in files.values()] == list(TEXTURE_NAMES)
    marker.write_text(str(size))
    return files


def sky_pixels() -> np.ndarray:
    """A lat-long HDR sky in the OpenEXR convention UsdLux uses: column 0 is longitude +pi,
    row 0 latitude +pi/2; longitude 0 is +Z, pi/2 is +X. A gradient sky, a dim ground, and a
    sun of a few texels whose radiance dominates the lighting."""
    w, h = ENV_SIZE
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    lat = math.pi / 2 - yy / h * math.pi
    lon = math.pi - xx / w * 2 * math.pi
    up = np.clip(np.sin(lat), 0, 1)[..., None]
    sky = (1 - up) * np.array([0.9, 0.95, 1.0]) + up * np.array([0.25, 0.45, 0.9])
    ground = np.array([0.3, 0.25, 0.2]) * np.ones_like(sky)
    env = np.where(lat[..., None] > 0, sky, ground)
    sun = np.array([math.cos(math.radians(SUN_ELEVATION)) * math.sin(math.radians(SUN_AZIMUTH)),
                    math.sin(math.radians(SUN_ELEVATION)),
                    math.cos(math.radians(SUN_ELEVATION)) * math.cos(math.radians(SUN_AZIMUTH))])
    d = np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)], -1)
    disc = (d @ sun) > math.cos(math.radians(1.5))
    env[disc] = SUN_RADIANCE * np.array([1.0, 0.9, 0.75])
    return env.astype(np.float32)


def textured_scene(files: dict[str, Path]) -> list[TexturedMesh]:
    f = {k: str(v) for k, v in files.items()}
    return [
        TexturedMesh("floor", *_plane(10, 5), {"base_color": f["floor_color"], "roughness": f["floor_roughness"],
                                                "normal": f["floor_normal"]}),
        TexturedMesh("ball", *_sphere((-1.1, 0.8, 0.0), 0.8), {"base_color": f["ball_color"], "roughness": 0.35}),
        TexturedMesh("gold", *_sphere((1.15, 0.6, 0.4), 0.6), {"base_color": (1.0, 0.71, 0.29), "roughness": 0.3,
                                                               "metallic": 1.0}),
        TexturedMesh("leaf", *_card((0.1, 0.85, -1.3), 1.2, 1.6), {"base_color": f["leaf_rgba"], "roughness": 0.6,
                                                                   "opacity": f["leaf_rgba"],
                                                                   "opacity_mask": f["leaf_alpha"]}),
    ]


@dataclass
class RenderConfig:
    width: int = 160
    height: int = 120
    samples: int = 64
    max_depth: int = 8  # Tessera bounces; Mitsuba's max_depth is this + 1
    seed: int = 0
    texture_cache_mb: float | None = None  # tessera:textureCacheMemory, when authored


def camera_matrix() -> np.ndarray:
    """USD camera-to-world (row vectors) looking from CAMERA_ORIGIN at CAMERA_TARGET."""
    return look_at_matrix(CAMERA_ORIGIN, CAMERA_TARGET)


def _texture_node(stage, path: str, file: str, st, colour: bool):
    from pxr import Sdf, UsdShade

    tex = UsdShade.Shader.Define(stage, path)
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(file)
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB" if colour else "raw")
    return tex


def write_usd(path: Path, meshes: list[TexturedMesh], sky: Path, config: RenderConfig) -> Path:
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    for m in meshes:
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{m.name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(m.points))
        mesh.CreateFaceVertexCountsAttr([3] * len(m.triangles))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(m.triangles.reshape(-1)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(m.normals))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                      UsdGeom.Tokens.vertex)
        st.Set(Vt.Vec2fArray.FromNumpy(m.uvs))
        look = f"/World/Looks/{m.name}"
        material = UsdShade.Material.Define(stage, look)
        surface = UsdShade.Shader.Define(stage, f"{look}/Surface")
        surface.CreateIdAttr("UsdPreviewSurface")
        reader = UsdShade.Shader.Define(stage, f"{look}/st")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)

        def texture(name: str, file: str, colour: bool, look=look, st_out=st_out) -> UsdShade.Shader:
            return _texture_node(stage, f"{look}/{name}", file, st_out, colour)

        mat = m.material
        if isinstance(mat["base_color"], str):
            tex = texture("color", mat["base_color"], True)
            surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
                tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        else:
            surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*mat["base_color"]))
        if isinstance(mat["roughness"], str):
            tex = texture("roughness", mat["roughness"], False)
            surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).ConnectToSource(
                tex.CreateOutput("r", Sdf.ValueTypeNames.Float))
        else:
            surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(mat["roughness"])
        if "metallic" in mat:
            surface.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(mat["metallic"])
        if "normal" in mat:
            tex = texture("normal", mat["normal"], False)
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
            tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
            surface.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
                tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        if "opacity" in mat:
            tex = UsdShade.Shader(stage.GetPrimAtPath(f"{look}/color"))
            surface.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(
                tex.CreateOutput("a", Sdf.ValueTypeNames.Float))
            surface.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(0.5)
        material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    dome = UsdLux.DomeLight.Define(stage, "/World/Sky")
    dome.CreateTextureFileAttr(str(sky))
    dome.CreateTextureFormatAttr("latlong")
    write_usd_camera_and_settings(stage, camera_matrix(), FOV_DEGREES, config)
    if config.texture_cache_mb is not None:
        stage.GetPrimAtPath("/Render/Settings").CreateAttribute(
            "tessera:textureCacheMemory", Sdf.ValueTypeNames.Float).Set(float(config.texture_cache_mb))
        stage.GetRootLayer().Save()
    return path


def _write_ply(path: Path, m: TexturedMesh) -> None:
    """Binary PLY with normals and uv. Mitsuba's bitmaps put v = 0 at the image's top row
    (USD and Blender at its bottom row), so v is written as 1 - v. Its `normalmap` builds the
    tangent frame from dp/du and the normal alone (t = n x s), which is USD's +t direction
    either way, so the normal map file is shared."""
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(m.points)}",
              *(f"property float {p}" for p in ("x", "y", "z", "nx", "ny", "nz", "u", "v")),
              f"element face {len(m.triangles)}", "property list uchar int vertex_indices", "end_header"]
    uvs = np.stack([m.uvs[:, 0], 1 - m.uvs[:, 1]], -1)
    vertices = np.hstack([m.points, m.normals, uvs]).astype("<f4")
    faces = np.zeros(len(m.triangles), dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, m.triangles
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode())
        f.write(vertices.tobytes())
        f.write(faces.tobytes())


def mitsuba_scene_dict(folder: Path, meshes: list[TexturedMesh], sky: Path, config: RenderConfig) -> dict:

    scene: dict = {"type": "scene"}
    scene["integrator"] = {"type": "path", "max_depth": config.max_depth + 1, "rr_depth": 3}
    scene["sensor"] = mitsuba_sensor(CAMERA_ORIGIN, CAMERA_TARGET, FOV_DEGREES, config)
    # Mitsuba's envmap is the same lat-long convention as UsdLux's (u 0.5 is +Z, u 0.25 +X).
    scene["sky"] = {"type": "envmap", "filename": str(sky)}

    def bitmap(file: str, raw: bool) -> dict:
        return {"type": "bitmap", "filename": file, "raw": raw, "wrap_mode": "repeat", "filter_type": "bilinear"}

    for m in meshes:
        ply = folder / f"{m.name}.ply"
        _write_ply(ply, m)
        mat = m.material
        bsdf = {"type": "principled", "specular": 0.5,
                "base_color": bitmap(mat["base_color"], False) if isinstance(mat["base_color"], str)
                else {"type": "rgb", "value": mat["base_color"]},
                "roughness": bitmap(mat["roughness"], True) if isinstance(mat["roughness"], str)
                else mat["roughness"],
                "metallic": mat.get("metallic", 0.0)}
        if "normal" in mat:
            bsdf = {"type": "normalmap", "normalmap": bitmap(mat["normal"], True), "bsdf": bsdf}
        if "opacity_mask" in mat:
            bsdf = {"type": "twosided", "bsdf": bsdf}
            bsdf = {"type": "mask", "opacity": bitmap(mat["opacity_mask"], True), "bsdf": bsdf}
        scene[m.name] = {"type": "ply", "filename": str(ply), "bsdf": bsdf}
    return scene


def write_cycles_json(path: Path, folder: Path, meshes: list[TexturedMesh], sky: Path, config: RenderConfig) -> Path:
    """What bench/cycles_peer.py needs, in USD's (Y-up) coordinates: it converts."""
    arrays = {}
    entries = []
    for m in meshes:
        for key in ("points", "normals", "uvs", "triangles"):
            arrays[f"{m.name}_{key}"] = getattr(m, key)
        entries.append({"name": m.name, "material": m.material})
    np.savez(folder / "cycles_meshes.npz", **arrays)
    path.write_text(json.dumps({
        "meshes": entries, "arrays": str(folder / "cycles_meshes.npz"), "sky": str(sky),
        "camera_matrix": camera_matrix().tolist(), "fov_degrees": FOV_DEGREES,
        "width": config.width, "height": config.height, "max_depth": config.max_depth,
    }, indent=1))
    return path
