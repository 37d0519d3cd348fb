"""Light textures: UsdLux `inputs:texture:file` on DomeLight and RectLight, read into
the float32 (H, W, 3) image in the rendering space that `_core.Light.texture` takes
(docs/lights.md says what users get).

- The file is the attribute's resolved asset path (Ar): a plain file, or a member of a
  `.usdz` package (`pkg.usdz[tex.exr]`), whose bytes come through
  `Ar.GetResolver().OpenAsset` (written to a temporary file for OpenImageIO).
- Colour: the attribute's own `colorSpace` metadata, else the file's own colour space
  (OpenImageIO's `oiio:ColorSpace`: sRGB for 8-bit PNG/JPEG, linear Rec.709 for HDR),
  else linear Rec.709 (`lin_rec709_scene`, USD's space for unmanaged colour) for float
  and half images and sRGB for 8- and 16-bit integer ones; then converted into the
  rendering space by renderer/color.py. `raw` passes the values through.
- DomeLight `inputs:texture:format`: `latlong` as is; `mirroredBall`, `angular` and
  `cubeMapVerticalCross` converted to a lat-long map with numpy (bilinear, at a size that
  keeps the source's detail); `automatic` picks by the image's aspect ratio: 2:1
  lat-long, 3:4 vertical cross, square angular (see docs/lights.md).

Orientation of the converted formats, in the dome's frame (the lat-long map's, UsdLux /
OpenEXR: +Y up, longitude 0 = +Z, longitude pi/2 = +X, the image's left half +X):
- mirroredBall: the ball as an orthographic camera at +Z looking down -Z sees it, +Y up
  the image and +X to its right; the centre reflects +Z, the rim -Z.
- angular: the same view with the radius linear in the angle from +Z (the rim is -Z).
- cubeMapVerticalCross: 3 x 4 faces, the cube unfolded as seen from inside: +Y on top,
  then +X, +Z, -X left to right, then -Y, then -Z upside down at the bottom; +Z's face is
  the lat-long map's centre.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
import OpenImageIO as oiio

from tessera.renderer._usd import Ar, Sdf, Usd
from tessera.renderer.color import USD_DEFAULT_COLOR_SPACE, ColorManager

FORMATS = ("automatic", "latlong", "mirroredBall", "angular", "cubeMapVerticalCross")

# OpenImageIO's colour space names for the interop IDs the configs know.
_LINEAR_NAMES = {"linear", "lin_srgb", "lin_rec709", "lin_rec709_scene", "scene_linear"}
_SRGB_NAMES = {"srgb", "srgb_rec709_scene", "srgb_texture", "srgb_tx", "srgb_rec709_display"}
_SRGB = "srgb_rec709_scene"


class LightTextureError(Exception):
    """A light texture that cannot be used; the message names the file and why."""


@dataclass
class LightTexture:
    rgb: np.ndarray  # float32 (H, W, 3), rendering space; lat-long for a dome
    source_space: str  # the colour space it was converted from ("raw" for none)
    notes: list[str]  # what the reading chose on its own (automatic format, ...)


# -- reading ---------------------------------------------------------------------------

def asset_path(attr: Usd.Attribute, time: Usd.TimeCode) -> tuple[str, str] | None:
    """(authored path, resolved path) of an asset attribute at `time`; None when nothing
    is authored; the resolved path is "" when Ar cannot resolve it."""
    value = attr.Get(time) if attr else None
    if not isinstance(value, Sdf.AssetPath) or not value.path:
        return None
    return value.path, value.resolvedPath or ""


def _read_pixels(path: str) -> tuple[np.ndarray, oiio.ImageSpec]:
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise LightTextureError(f"cannot read {path}: {buf.geterror()}")
    spec = buf.spec()
    if spec.width <= 0 or spec.height <= 0:
        raise LightTextureError(f"{path} holds an empty image")
    pixels = buf.get_pixels(oiio.FLOAT)
    if buf.has_error or pixels is None:
        raise LightTextureError(f"cannot read the pixels of {path}: {buf.geterror()}")
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return pixels, spec


def read_image(resolved: str) -> tuple[np.ndarray, oiio.ImageSpec]:
    """The pixels (H, W, C) float32 and spec of a resolved asset path; package members
    (`a.usdz[b.exr]`) are read through Ar."""
    if resolved.endswith("]") and "[" in resolved:
        asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
        if asset is None:
            raise LightTextureError(f"cannot open {resolved} through the asset resolver")
        data = asset.GetBuffer()
        if data is None:
            raise LightTextureError(f"cannot read {resolved} through the asset resolver")
        member = resolved[resolved.rindex("[") + 1:-1]
        suffix = os.path.splitext(member)[1] or ".img"
        fd, tmp = tempfile.mkstemp(suffix=suffix, prefix="tessera-light-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(bytes(data))
            return _read_pixels(tmp)
        finally:
            os.unlink(tmp)
    if not os.path.isfile(resolved):
        raise LightTextureError(f"{resolved} does not exist")
    return _read_pixels(resolved)


def _rgb(pixels: np.ndarray) -> np.ndarray:
    c = pixels.shape[2]
    if c >= 3:
        return np.ascontiguousarray(pixels[:, :, :3])
    return np.ascontiguousarray(np.repeat(pixels[:, :, :1], 3, axis=2))


def source_space(attr: Usd.Attribute, spec: oiio.ImageSpec, color: ColorManager) -> str:
    """The colour space the file's texels are in (module docstring's rule)."""
    if attr and attr.HasColorSpace():
        return str(attr.GetColorSpace())
    name = str(spec.get_string_attribute("oiio:ColorSpace", "")).strip()
    if name:
        low = name.lower()
        if low in _LINEAR_NAMES:
            return USD_DEFAULT_COLOR_SPACE
        if low in _SRGB_NAMES:
            return _SRGB
        if color.resolve(name) is not None:
            return name
    if spec.format.basetype in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE):
        return USD_DEFAULT_COLOR_SPACE
    return _SRGB


def to_rendering(rgb: np.ndarray, source: str, color: ColorManager) -> np.ndarray:
    if source.lower() in ("raw", "data", "identity"):
        return np.ascontiguousarray(rgb, dtype=np.float32)
    if color.resolve(source) is None:
        raise LightTextureError(f"colour space {source!r} is not in the OCIO config")
    return color.array_to_rendering(rgb, source)


def load(attr: Usd.Attribute, resolved: str, color: ColorManager, fmt: str | None) -> LightTexture:
    """A light texture from its resolved path: RGB in the rendering space, converted to
    lat-long when `fmt` (a DomeLight's texture:format) says so; `fmt` None for a rect."""
    pixels, spec = read_image(resolved)
    source = source_space(attr, spec, color)
    rgb = to_rendering(_rgb(pixels), source, color)
    notes: list[str] = []
    if fmt is not None:
        chosen = fmt
        if fmt == "automatic":
            chosen = automatic_format(rgb.shape[1], rgb.shape[0])
            if chosen != "latlong":
                notes.append(f"texture:format automatic: a {rgb.shape[1]}x{rgb.shape[0]} image is read "
                             f"as {chosen}")
        elif fmt not in FORMATS:
            raise LightTextureError(f"unknown texture:format {fmt!r}")
        rgb = to_latlong(rgb, chosen)
    rgb = np.where(np.isfinite(rgb), np.maximum(rgb, 0), 0).astype(np.float32)
    return LightTexture(np.ascontiguousarray(rgb), source, notes)


# -- formats ---------------------------------------------------------------------------

def automatic_format(width: int, height: int) -> str:
    """`automatic` by the aspect ratio: 2:1 lat-long, 3:4 vertical cross, square angular;
    anything else is taken as lat-long."""
    if 4 * width == 3 * height:
        return "cubeMapVerticalCross"
    if width == height:
        return "angular"
    return "latlong"


def latlong_directions(height: int) -> np.ndarray:
    """The dome-frame direction of each texel centre of a (height, 2 height) lat-long map
    (UsdLux: top +Y, longitude +pi at the left edge, longitude 0 = +Z, pi/2 = +X)."""
    width = 2 * height
    s = (np.arange(width) + 0.5) / width
    t = (np.arange(height) + 0.5) / height
    theta = np.pi * t[:, None] * np.ones((1, width))
    lon = np.pi * (1 - 2 * s[None, :]) * np.ones((height, 1))
    st = np.sin(theta)
    return np.stack([st * np.sin(lon), np.cos(theta), st * np.cos(lon)], axis=-1)


def bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray, x0=0, y0=0, w=None, h=None) -> np.ndarray:
    """img sampled at pixel coordinates (x, y) (texel centres at integers), within the
    window [x0, x0 + w) x [y0, y0 + h) (its edges clamp)."""
    w = img.shape[1] if w is None else w
    h = img.shape[0] if h is None else h
    x = np.clip(x, 0, w - 1)
    y = np.clip(y, 0, h - 1)
    ix, iy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    ax, ay = (x - ix)[..., None], (y - iy)[..., None]
    ix1, iy1 = np.minimum(ix + 1, w - 1), np.minimum(iy + 1, h - 1)
    ix, ix1, iy, iy1 = ix + x0, ix1 + x0, iy + y0, iy1 + y0
    top = img[iy, ix] * (1 - ax) + img[iy, ix1] * ax
    bottom = img[iy1, ix] * (1 - ax) + img[iy1, ix1] * ax
    return (top * (1 - ay) + bottom * ay).astype(np.float32)


def ball_coordinates(d: np.ndarray, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) in [-1, 1]^2 (a right, b up) of directions d on a mirroredBall or angular
    image (module docstring's view)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    theta = np.arccos(np.clip(z, -1, 1))  # from +Z, the image's centre
    r_xy = np.sqrt(x * x + y * y)
    safe = np.where(r_xy > 0, r_xy, 1)
    if fmt == "mirroredBall":
        rho = np.sin(theta / 2)  # the ball's normal halfway between +Z and d
    else:
        rho = theta / np.pi
    return np.where(r_xy > 0, x / safe, 0) * rho, np.where(r_xy > 0, y / safe, 0) * rho


# Vertical cross faces: (column, row) in the 3 x 4 grid, and the face coordinates
# (fx right, fy down, in [-1, 1]) of a direction whose major axis is the face's.
def _cross_face(d: np.ndarray):
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    col = np.zeros(x.shape, np.int64)
    row = np.zeros(x.shape, np.int64)
    fx = np.zeros(x.shape)
    fy = np.zeros(x.shape)

    def put(mask, c, r, u, v):
        col[mask], row[mask] = c, r
        fx[mask], fy[mask] = u[mask], v[mask]

    with np.errstate(divide="ignore", invalid="ignore"):
        zmaj = (az >= ax) & (az >= ay)
        xmaj = ~zmaj & (ax >= ay)
        ymaj = ~zmaj & ~xmaj
        put(zmaj & (z > 0), 1, 1, -x / az, -y / az)    # +Z front: d = (-fx, -fy, 1)
        put(zmaj & (z <= 0), 1, 3, -x / az, y / az)    # -Z back, upside down: (-fx, fy, -1)
        put(xmaj & (x > 0), 0, 1, z / ax, -y / ax)     # +X left: (1, -fy, fx)
        put(xmaj & (x <= 0), 2, 1, -z / ax, -y / ax)   # -X right: (-1, -fy, -fx)
        put(ymaj & (y > 0), 1, 0, -x / ay, z / ay)     # +Y top: (-fx, 1, fy)
        put(ymaj & (y <= 0), 1, 2, -x / ay, -z / ay)   # -Y bottom: (-fx, -1, -fy)
    return col, row, fx, fy


def to_latlong(rgb: np.ndarray, fmt: str) -> np.ndarray:
    """A DomeLight image in format `fmt` as a lat-long map (dome frame)."""
    h, w = rgb.shape[:2]
    if fmt == "latlong":
        return rgb
    if fmt in ("mirroredBall", "angular"):
        n = min(w, h)
        d = latlong_directions(n)  # (n, 2n): the ball's detail at its centre and rim
        a, b = ball_coordinates(d, fmt)
        return bilinear(rgb, (a + 1) / 2 * w - 0.5, (1 - b) / 2 * h - 0.5)
    if fmt == "cubeMapVerticalCross":
        if 4 * w != 3 * h:
            raise LightTextureError(f"a cubeMapVerticalCross is 3:4 (width:height); this image is {w}x{h}")
        face = w // 3
        d = latlong_directions(2 * face)
        col, row, fx, fy = _cross_face(d)
        out = np.empty(d.shape, np.float32)
        for c, r in ((1, 1), (1, 3), (0, 1), (2, 1), (1, 0), (1, 2)):
            m = (col == c) & (row == r)
            out[m] = bilinear(rgb, (fx[m] + 1) / 2 * face - 0.5, (fy[m] + 1) / 2 * face - 0.5,
                              x0=c * face, y0=r * face, w=face, h=face)
        return out
    raise LightTextureError(f"unknown texture:format {fmt!r}")


# -- the inverse maps, for tests: where a dome-frame direction lands on each format ------

def latlong_pixel(d, width: int, height: int) -> tuple[float, float]:
    """Continuous pixel coordinates (x right, y down, texel centres at +0.5) of a
    direction on a lat-long map."""
    x, y, z = (float(v) for v in d)
    lon = np.arctan2(x, z)
    s = (0.5 - lon / (2 * np.pi)) % 1.0
    t = np.arccos(np.clip(y, -1, 1)) / np.pi
    return s * width, t * height
