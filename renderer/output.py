"""OpenEXR products and PNG previews, written with OpenImageIO.

Channel names follow the conventions Nuke reads as layers (docs/aovs.md):

- the product's first color var is the unprefixed `R, G, B, A` (the rgba layer);
- another color-like var (color, albedo) is `<layer>.R, <layer>.G, <layer>.B[, .A]`;
- vectors (normal, position) are `<layer>.X, <layer>.Y, <layer>.Z`;
- depth is `Z` (Nuke's depth.Z) when its layer is named `depth` or `Z`, else `<layer>.Z`;
- a separate alpha var is `A` when the color layer has no alpha, else `<layer>.A`;
- other scalars (primId, instanceId, sampleCount) are one channel named `<layer>`.

`<layer>` is the RenderVar's `driver:parameters:aov:name` or else its prim name. Each
channel is half or float as its var's dataType says; integer dataTypes are stored as
float channels holding exact integers (ids below 2^24), which every compositor reads.

The EXR's display window is the full image, its data window the rendered region (a
dataWindowNDC or a tile), so tiles assemble into the whole frame bit for bit. Files are
written to a temporary name in the target folder and renamed into place, so a reader
never sees half a file.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from tessera.renderer.color import ColorManager, DisplayView
from tessera.renderer.errors import OutputError, SceneError
from tessera.renderer.settings import AOV_KIND, RenderVarSpec

MAX_PRIM_PATHS_METADATA = 20_000  # beyond this the id -> path table is left out


def channel_names(var: RenderVarSpec, primary_color: bool, color_has_alpha: bool) -> list[str]:
    """EXR channel names of a var (see the module docstring)."""
    n = var.components
    kind = AOV_KIND[var.aov]
    layer = var.layer
    if var.aov == "color" and primary_color:
        return ["R", "G", "B", "A"][:n]
    if kind == "color":
        return [f"{layer}.{c}" for c in ("R", "G", "B", "A")[:n]]
    if kind == "vector":
        return [f"{layer}.{c}" for c in ("X", "Y", "Z")[:n]]
    if kind == "depth":
        return ["Z"] if layer in ("depth", "Z", "z") else [f"{layer}.Z"]
    if var.aov == "alpha":
        return ["A"] if not color_has_alpha else [f"{layer}.A"]
    return [layer]


@dataclass
class ExrChannelGroup:
    names: list[str]
    data: np.ndarray  # float32 (h, w, len(names))
    half: bool


@dataclass
class ExrImage:
    """One product's pixels and metadata."""

    display_size: tuple[int, int]  # (width, height) of the full image
    data_window: tuple[int, int, int, int]  # half-open (x0, y0, x1, y1)
    groups: list[ExrChannelGroup] = field(default_factory=list)
    metadata: dict[str, object] = field(default_factory=dict)
    compression: str = "zip"
    pixel_aspect: float = 1.0


def product_channels(vars_: list[RenderVarSpec], aovs: dict[str, np.ndarray]) -> list[ExrChannelGroup]:
    """The channel groups of a product from the core's AOV arrays."""
    groups: list[ExrChannelGroup] = []
    primary_done = False
    color_alpha = False
    for var in vars_:
        primary = var.aov == "color" and not primary_done
        names = channel_names(var, primary, color_alpha)
        if primary:
            primary_done = True
            color_alpha = len(names) == 4
        data = np.asarray(aovs[var.aov], dtype=np.float32)
        if data.ndim == 2:
            data = data[:, :, None]
        data = data[:, :, : len(names)]
        if data.shape[2] < len(names):
            raise ValueError(f"AOV {var.aov} has {data.shape[2]} channels, {len(names)} needed")
        groups.append(ExrChannelGroup(names, data, var.data_type.half))
    seen: set[str] = set()
    for group in groups:
        for name in group.names:
            if name in seen:
                raise OutputError(f"two RenderVars write the EXR channel {name!r}; rename one "
                                  "(driver:parameters:aov:name)")
            seen.add(name)
    return groups


def ensure_writable(path: Path) -> None:
    """Create the folder of `path` and check it is writable, before rendering."""
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"cannot create the output folder: {error.strerror or error}",
                          file=str(path)) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError("the output folder is not writable", file=str(path))
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError("the output file exists and is not writable", file=str(path))


def _set_attribute(spec: oiio.ImageSpec, name: str, value: object) -> None:
    if isinstance(value, np.ndarray) and value.shape == (4, 4):
        spec.attribute(name, oiio.TypeMatrix, tuple(float(v) for v in value.reshape(-1)))
    elif isinstance(value, bool) or isinstance(value, (int, np.integer)):
        spec.attribute(name, int(value))
    elif isinstance(value, (float, np.floating)):
        spec.attribute(name, float(value))
    else:
        spec.attribute(name, str(value))


def _temporary(path: Path) -> Path:
    # Same folder (rename stays atomic), same extension (OIIO picks the format by it).
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


def write_exr(path: Path, image: ExrImage) -> Path:
    """Write a multi-channel EXR; returns the path."""
    x0, y0, x1, y1 = image.data_window
    width, height = x1 - x0, y1 - y0
    names = [n for g in image.groups for n in g.names]
    if not names:
        raise OutputError("nothing to write: the product has no channels", file=str(path))
    spec = oiio.ImageSpec(width, height, len(names), oiio.TypeFloat)
    spec.channelnames = tuple(names)
    spec.channelformats = tuple(oiio.TypeHalf if g.half else oiio.TypeFloat
                                for g in image.groups for _ in g.names)
    spec.x, spec.y = x0, y0
    spec.full_x, spec.full_y = 0, 0
    spec.full_width, spec.full_height = image.display_size
    alpha = [i for i, n in enumerate(names) if n == "A"]
    spec.alpha_channel = alpha[0] if alpha else -1
    spec.z_channel = names.index("Z") if "Z" in names else -1
    spec.attribute("compression", image.compression)
    spec.attribute("PixelAspectRatio", float(image.pixel_aspect))
    for key, value in image.metadata.items():
        _set_attribute(spec, key, value)
    pixels = np.concatenate([g.data for g in image.groups], axis=2)
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    ensure_writable(path)
    temporary = _temporary(path)
    out = oiio.ImageOutput.create(str(temporary))
    if out is None:
        raise OutputError(f"OpenImageIO cannot write this format: {oiio.geterror()}",
                          file=str(path))
    try:
        if not out.open(str(temporary), spec):
            raise OutputError(f"cannot open for writing: {out.geterror()}", file=str(path))
        if not out.write_image(pixels):
            raise OutputError(f"cannot write the image: {out.geterror()}", file=str(path))
        if not out.close():
            raise OutputError(f"cannot finish the file: {out.geterror()}", file=str(path))
        os.replace(temporary, path)
    except OutputError:
        if temporary.exists():
            temporary.unlink()
        raise
    except OSError as error:
        if temporary.exists():
            temporary.unlink()
        raise OutputError(f"cannot write: {error.strerror or error}", file=str(path)) from None
    return path


def write_preview(path: Path, rgba: np.ndarray, display_size: tuple[int, int],
                  data_window: tuple[int, int, int, int], color: ColorManager,
                  display_view: DisplayView | None = None) -> Path:
    """An 8-bit sRGB-display PNG (or any 8-bit format OIIO writes) of the color AOV,
    through the OCIO display/view transform; pixels outside the data window are black."""
    width, height = display_size
    x0, y0, x1, y1 = data_window
    frame = np.zeros((height, width, 4), dtype=np.float32)
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if cx1 > cx0 and cy1 > cy0:
        frame[cy0:cy1, cx0:cx1] = rgba[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
    display = color.to_display(frame, display_view)
    # Round to nearest: a deterministic quantisation (no dither) so previews compare.
    rgb8 = np.clip(np.rint(np.clip(display, 0.0, 1.0) * 255.0), 0, 255).astype(np.uint8)
    ensure_writable(path)
    temporary = _temporary(path)
    spec = oiio.ImageSpec(width, height, 3, oiio.TypeUInt8)
    dv = display_view or color.default_display_view()
    spec.attribute("Software", "Tessera")
    spec.attribute("tessera:display", dv.display)
    spec.attribute("tessera:view", dv.view)
    out = oiio.ImageOutput.create(str(temporary))
    if out is None or not out.open(str(temporary), spec):
        raise OutputError(f"cannot write the preview: {oiio.geterror()}", file=str(path))
    ok = out.write_image(np.ascontiguousarray(rgb8))
    ok = out.close() and ok
    if not ok:
        raise OutputError(f"cannot write the preview: {out.geterror()}", file=str(path))
    os.replace(temporary, path)
    return path


def read_color_layer(path: Path) -> tuple[np.ndarray, tuple[int, int], tuple[int, int, int, int], oiio.ImageSpec]:
    """The first RGB(A) layer of an EXR as float32 (h, w, 4) over its data window, with the
    display size and the data window. Every channel is read converted to float by the file
    reader itself: a file mixes half and float channels (color4h beside float depth), and
    a per-channel copy of such a buffer gives garbage."""
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise OutputError(f"cannot read the image: {oiio.geterror()}", file=str(path))
    try:
        spec = image.spec()
        pixels = image.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise OutputError(f"cannot read the image: {image.geterror()}", file=str(path))
    finally:
        image.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    names = list(spec.channelnames)
    picked = [names.index(n) for n in ("R", "G", "B") if n in names]
    if len(picked) < 3:  # no unprefixed rgba layer: the first three channels
        picked = list(range(min(3, len(names))))
    rgba = np.zeros((spec.height, spec.width, 4), dtype=np.float32)
    for c, index in enumerate(picked):
        rgba[..., c] = pixels[..., index]
    rgba[..., 3] = pixels[..., names.index("A")] if "A" in names else 1.0
    window = (spec.x, spec.y, spec.x + spec.width, spec.y + spec.height)
    return rgba, (spec.full_width, spec.full_height), window, spec


def exr_color_manager(spec: oiio.ImageSpec) -> ColorManager:
    """The color management an EXR was written with: Tessera's tags (`tessera:ocioConfig`,
    `tessera:colorSpace`), else the config in use with the file's `oiio:ColorSpace`
    (an interop ID such as `lin_ap1_scene`), else the config's scene_linear role."""
    config = spec.getattribute("tessera:ocioConfig") or None
    for space in (spec.getattribute("tessera:colorSpace"), spec.getattribute("oiio:ColorSpace"), None):
        for source in ((config, None) if config else (None,)):
            try:
                return ColorManager(space or None, config=source)
            except SceneError:
                continue
    return ColorManager()


def write_preview_of_exr(exr: Path, png: Path, *, max_size: int | None = None,
                         display_view: DisplayView | None = None) -> Path:
    """The preview `tessera render --preview` writes, made from an EXR on disk: the file's
    own color space through the OCIO display/view (write_preview), so a frame's preview
    from the farm and the CLI's preview of the same render are the same pixels (up to the
    rounding of half channels). Frames larger than `max_size` are box-filtered down by a
    whole factor in scene-linear before the view transform."""
    rgba, (width, height), window, spec = read_color_layer(exr)
    color = exr_color_manager(spec)
    if max_size and max(width, height) > max_size:
        frame = np.zeros((height, width, 4), dtype=np.float32)
        x0, y0, x1, y1 = window
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
        if cx1 > cx0 and cy1 > cy0:
            frame[cy0:cy1, cx0:cx1] = rgba[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
        k = -(-max(width, height) // max_size)
        width, height = max(1, width // k), max(1, height // k)
        rgba = frame[:height * k, :width * k].reshape(height, k, width, k, 4).mean(axis=(1, 3))
        window = (0, 0, width, height)
    return write_preview(png, rgba, (width, height), window, color, display_view)


def prim_paths_metadata(paths: list[str]) -> str | None:
    """JSON list indexed by primId (0 = no prim), or None when too large to embed."""
    if len(paths) > MAX_PRIM_PATHS_METADATA:
        return None
    return json.dumps(paths, separators=(",", ":"))


def tile_output_path(path: Path, tile: tuple[int, int, int]) -> Path:
    """Where a tile of `path` goes: a `<TILE>` token is replaced by the tile index,
    else `_tile<NN>` is inserted before the extension (husk's default suffix)."""
    index = tile[2]
    text = str(path)
    if "<TILE>" in text:
        return Path(text.replace("<TILE>", f"{index:02d}"))
    return path.with_name(f"{path.stem}_tile{index:02d}{path.suffix}")


def read_exr(path: Path) -> tuple[oiio.ImageSpec, np.ndarray]:
    """Read an EXR back as float32 (h, w, channels) with its spec (tests and tools)."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OutputError(f"cannot read: {oiio.geterror()}", file=str(path))
    try:
        spec = inp.spec()
        pixels = inp.read_image(oiio.FLOAT)
    finally:
        inp.close()
    return spec, np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, -1)
