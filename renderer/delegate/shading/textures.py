"""Texture preparation: a UsdUVTexture `file` becomes a tiled, MIP-mapped file that the
core's OpenImageIO TextureSystem reads, linear in the rendering space (colour inputs) or
raw (data inputs). docs/textures.md is the user's page for all of it.

- Resolution goes through USD's asset resolver (Ar): `Sdf.AssetPath.resolvedPath`, or
  for `<UDIM>` paths each tile 1001..1999 anchored to the layer that authored the value.
  Members of `.usdz` packages (`pkg.usdz[tex.png]`) are read with Ar's OpenAsset and
  written to the cache first: OIIO cannot open a package path.
- Colour, per the UsdPreviewSurface spec's `sourceColorSpace`: `sRGB` decodes the sRGB
  transfer function (RGB, never alpha); `raw` takes the texels as they are; `auto` takes
  the file's own colour-space metadata (not OIIO's default guess for PNG/JPEG), else sRGB
  for 8-bit images of 3 or 4 channels, else raw. The file attribute's `colorSpace` metadata, when
  authored, names the source space instead. Textures driving colour inputs are then
  converted with OCIO into the rendering space (raw colour texels are linear Rec.709,
  USD's space for colour without an opinion); data textures (roughness, normal,
  opacity...) are never gamut-converted and only decoded when `sRGB` is asked for.
- The prepared file is a `.tx` (tiled TIFF, 64x64 tiles, MIP-mapped, zip) written with
  OIIO's make_texture into the cache directory ($TESSERA_TEXTURE_CACHE, default
  ~/.cache/tessera/textures), named by the file's content hash and the conversion, so a
  second render (or another farm process) reuses it. Files are written to a temporary
  name and renamed into place, atomically, so concurrent processes never see half a file.
  A file that needs no conversion and is already tiled and MIP-mapped is used as it is.
- Storage: textures that need no conversion keep their format (8-bit stays 8-bit);
  converted ones are half floats when the source has 8 bits (measured over every 8-bit
  code: at most 3.9% of an 8-bit step, docs/textures.md), float otherwise.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from tessera.renderer import sandbox
from tessera.renderer._usd import Ar, Sdf
from tessera.renderer.color import USD_DEFAULT_COLOR_SPACE, ColorManager

CACHE_ENV = "TESSERA_TEXTURE_CACHE"
UDIM_TOKEN = "<UDIM>"
UDIM_TILES = range(1001, 2000)  # ten tiles across, up to 99 rows
SRGB_SPACE = "srgb_rec709_scene"
TILE_SIZE = 64
# Formats whose OIIO readers report `oiio:ColorSpace` sRGB by default when the file says
# nothing: there, sRGB counts as the file's only with an ICC profile behind it; other
# spaces (a PNG's gAMA 1.0 reads as lin_rec709_scene) always come from the file.
_GUESSED_METADATA = {"png", "jpeg", "gif", "bmp", "targa", "ico", "pnm", "webp"}
_SRGB_NAMES = {"srgb_rec709_scene", "srgb", "srgb_texture", "srgb - texture", "srgb_tx"}
# Bump when the prepared files change for the same input and conversion.
_PREPARATION_VERSION = "1"


class TextureError(Exception):
    """The texture cannot be prepared; the message says why (no such file, not an
    image, a missing package member...)."""


def cache_directory() -> Path:
    """$TESSERA_TEXTURE_CACHE, else ~/.cache/tessera/textures."""
    configured = os.environ.get(CACHE_ENV)
    return Path(configured).expanduser() if configured else \
        Path.home() / ".cache" / "tessera" / "textures"


@dataclass(frozen=True)
class TextureRequest:
    """What the compiler knows about one UsdUVTexture file."""

    asset: Sdf.AssetPath
    layer: Sdf.Layer | None = None  # the layer that authored the value (anchors UDIM tiles)
    source_color_space: str = "auto"  # UsdUVTexture sourceColorSpace: auto | raw | sRGB
    color_space: str | None = None  # the file attribute's colorSpace metadata
    role: str = "color"  # "color": converted into the rendering space; "data": raw
    what: str = "texture"  # names the file in the asset sandbox's refusals (the node's path)


@dataclass(frozen=True)
class Conversion:
    """OCIO source -> target for RGB; None source: the texels are used as they are."""

    source: str | None = None
    target: str | None = None
    half: bool = False

    @property
    def identity(self) -> bool:
        return self.source is None

    def key(self) -> str:
        if self.identity:
            return f"v{_PREPARATION_VERSION}:as-is"
        storage = "half" if self.half else "float"
        return f"v{_PREPARATION_VERSION}:{self.source}->{self.target}:{storage}"


@dataclass
class PreparationStats:
    written: int = 0  # .tx files made by this process
    reused: int = 0  # found in the cache
    direct: int = 0  # used as they are (already tiled + MIP-mapped, no conversion)
    extracted: int = 0  # package members written to the cache


@dataclass
class _Source:
    """One image to prepare: where OIIO reads it and its content hash."""

    identifier: str  # the resolved path (a package-relative path for usdz members)
    readable: Path  # a plain file OIIO can open
    digest: str
    packaged: bool


class TexturePreparer:
    """Prepares textures for one render process; remembers what it prepared."""

    def __init__(self, color: ColorManager, cache_dir: Path | None = None):
        self.color = color
        self.cache_dir = Path(cache_dir) if cache_dir else cache_directory()
        self.stats = PreparationStats()
        self._done: dict[tuple, str] = {}
        self._failed: dict[tuple, str] = {}

    # -- the entry point ---------------------------------------------------------------

    def prepare(self, request: TextureRequest) -> str:
        """The path to hand `ShadingProgram.add_texture`; raises TextureError."""
        authored = request.asset.path
        key = (authored, request.asset.resolvedPath,
               request.layer.identifier if request.layer else None,
               request.source_color_space, request.color_space, request.role)
        if key in self._done:
            return self._done[key]
        if key in self._failed:
            raise TextureError(self._failed[key])
        try:
            if UDIM_TOKEN in authored:
                result = self._prepare_udim(request)
            else:
                result = self._prepare_one(self._locate(request), request)
        except TextureError as error:
            self._failed[key] = str(error)
            raise
        self._done[key] = result
        return result

    # -- resolution ---------------------------------------------------------------------

    def _anchored(self, path: str, layer: Sdf.Layer | None) -> str:
        """`path` as USD anchors it to the layer that authored it (used for UDIM tiles
        and for naming what is missing; resolved paths come from USD itself)."""
        if layer is None:
            return path
        if layer.GetFileFormat().IsPackage() or Ar.IsPackageRelativePath(layer.identifier):
            # Inside a package a relative path names a member: anchor it as one.
            if not (path.startswith(("./", "../", "/")) or Ar.IsPackageRelativePath(path)):
                path = "./" + path
            return Sdf.ComputeAssetPathRelativeToLayer(layer, path)
        # Search-path-like paths ("textures/a.png") are anchored where the file exists.
        return str(Ar.GetResolver().CreateIdentifier(path, Ar.ResolvedPath(layer.resolvedPath)))

    def _locate(self, request: TextureRequest) -> _Source:
        resolved = request.asset.resolvedPath
        if not resolved:
            anchored = self._anchored(request.asset.path, request.layer)
            resolved = str(Ar.GetResolver().Resolve(anchored) or "")
            if not resolved:
                if Ar.IsPackageRelativePath(anchored):
                    package, member = Ar.SplitPackageRelativePathOuter(anchored)
                    raise TextureError(f"{request.asset.path}: the package {package} has no "
                                       f"member {member}")
                raise TextureError(f"{request.asset.path} cannot be resolved (no such file)")
        return self._source(resolved, request.what)

    def _source(self, resolved: str, what: str) -> _Source:
        # The job's asset roots first (renderer/sandbox.py): a file outside them is not
        # read, and the refusal fails the render rather than falling back.
        real = sandbox.check_readable(resolved, what=what)
        if Ar.IsPackageRelativePath(resolved):
            package, member = Ar.SplitPackageRelativePathOuter(resolved)
            asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
            if asset is None:
                raise TextureError(f"the package {package} has no member {member}")
            data = bytes(asset.GetBuffer())
            digest = hashlib.sha256(data).hexdigest()
            suffix = Path(member.rsplit("[", 1)[-1].rstrip("]")).suffix or ".img"
            target = self.cache_dir / f"{digest[:40]}{suffix.lower()}"
            if not target.exists():
                self._write_atomic(target, lambda tmp: tmp.write_bytes(data))
                self.stats.extracted += 1
            return _Source(resolved, target, digest, True)
        path = Path(real)
        try:
            digest = _file_digest(path)
        except OSError as error:
            raise TextureError(f"{resolved} cannot be read: {error.strerror or error}") from None
        return _Source(resolved, path, digest, False)

    # -- one image ----------------------------------------------------------------------

    def _prepare_one(self, source: _Source, request: TextureRequest,
                     name: str | None = None) -> str:
        info = _inspect(source)
        conversion = self._conversion(info, request)
        if conversion.identity and info.tiled and info.mipmapped and name is None:
            self.stats.direct += 1
            return str(source.readable)
        if name is None:
            name = f"{source.digest[:40]}-{_short_hash(conversion.key())}.tx"
        target = self.cache_dir / name
        if target.exists():
            self.stats.reused += 1
            return str(target)
        self._write_atomic(target, lambda tmp: self._make_texture(source, info, conversion, tmp))
        self.stats.written += 1
        return str(target)

    def _conversion(self, info: _ImageInfo, request: TextureRequest) -> Conversion:
        rendering = self.color.rendering_space
        if request.role != "color":
            # Data: raw unless sRGB decoding is asked for (the transfer only, no gamut).
            if request.source_color_space == "sRGB":
                return Conversion(SRGB_SPACE, USD_DEFAULT_COLOR_SPACE, info.eight_bit)
            return Conversion()
        source = self._color_source(info, request)
        canonical = self.color.resolve(source)
        if canonical is None or canonical == self.color.resolve(rendering):
            return Conversion()
        return Conversion(canonical, rendering, info.eight_bit)

    def _color_source(self, info: _ImageInfo, request: TextureRequest) -> str:
        if request.color_space:
            return request.color_space
        if request.source_color_space == "sRGB":
            return SRGB_SPACE
        if request.source_color_space == "raw":
            return USD_DEFAULT_COLOR_SPACE
        if info.metadata_space and self.color.resolve(info.metadata_space):
            return info.metadata_space
        if info.eight_bit and info.channels in (3, 4):
            return SRGB_SPACE
        return USD_DEFAULT_COLOR_SPACE

    def _make_texture(self, source: _Source, info: _ImageInfo, conversion: Conversion,
                      output: Path) -> None:
        config = oiio.ImageSpec()
        config.attribute("tile_width", TILE_SIZE)
        config.attribute("tile_height", TILE_SIZE)
        config.attribute("compression", "zip")
        config.attribute("tiff:half", 1)  # TIFF keeps half texels half (else: float)
        # maketx's analyses (constant/monochrome/opaque detection, averages, SHA-1) are
        # for files shared between renders by name; this cache is keyed by content and
        # the core needs none of them. Off, make_texture takes half the time.
        for analysis in ("hash", "constant_color_detect", "monochrome_detect", "opaque_detect",
                         "compute_average"):
            config.attribute(f"maketx:{analysis}", 0)
        if info.wrapmodes:
            config.attribute("wrapmodes", info.wrapmodes)
        if conversion.identity:
            buf = _read(source)
        else:
            buf = self._converted(source, info, conversion)
            config.attribute("oiio:ColorSpace", conversion.target)
        if buf.has_error:
            raise TextureError(f"{source.identifier} cannot be read: {_error(buf.geterror())}")
        # Texels are stored as read (straight alpha): without the unassociated flag neither
        # make_texture nor the core's TextureSystem premultiplies them.
        buf.specmod().erase_attribute("oiio:UnassociatedAlpha")
        if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, str(output), config):
            raise TextureError(f"{source.identifier} cannot be read: "
                               f"{_error(oiio.geterror())}")

    def _converted(self, source: _Source, info: _ImageInfo, conversion: Conversion) -> oiio.ImageBuf:
        """The image as float RGB(A) with RGB converted; 1-/2-channel images become
        (v, v, v) / (v, v, v, a) first so the conversion sees the colour the core reads."""
        buf = _read(source)
        pixels = buf.get_pixels(oiio.FLOAT) if not buf.has_error else None
        if pixels is None or buf.has_error:
            raise TextureError(f"{source.identifier} cannot be read: {_error(buf.geterror())}")
        pixels = np.asarray(pixels, dtype=np.float32)
        if pixels.ndim == 2:
            pixels = pixels[:, :, None]
        if pixels.ndim == 4:  # volume images: the first slice
            pixels = pixels[0]
        channels = pixels.shape[2]
        if channels == 1:
            pixels = np.repeat(pixels, 3, axis=2)
        elif channels == 2:
            pixels = np.concatenate([np.repeat(pixels[:, :, :1], 3, axis=2), pixels[:, :, 1:]],
                                    axis=2)
        else:
            pixels = pixels[:, :, :4]
        rgb = self.color.array_convert(pixels[:, :, :3], conversion.source, conversion.target)
        out = np.concatenate([rgb, pixels[:, :, 3:]], axis=2) if pixels.shape[2] == 4 else rgb
        height, width, count = out.shape
        spec = oiio.ImageSpec(width, height, count, oiio.HALF if conversion.half else oiio.FLOAT)
        spec.x, spec.y = buf.spec().x, buf.spec().y
        result = oiio.ImageBuf(spec)
        result.set_pixels(oiio.ROI(spec.x, spec.x + width, spec.y, spec.y + height, 0, 1, 0, count),
                          np.ascontiguousarray(out))
        return result

    # -- UDIM ---------------------------------------------------------------------------

    def _prepare_udim(self, request: TextureRequest) -> str:
        authored = request.asset.path
        resolver = Ar.GetResolver()
        tiles: dict[int, _Source] = {}
        for tile in UDIM_TILES:
            anchored = self._anchored(authored.replace(UDIM_TOKEN, str(tile)), request.layer)
            # Checked before the probe: whether a tile exists outside the roots is not asked.
            sandbox.check_readable(anchored, what=request.what)
            resolved = str(resolver.Resolve(anchored) or "")
            if resolved:
                tiles[tile] = self._source(resolved, request.what)
        if not tiles:
            raise TextureError(f"{authored}: no UDIM tile found ({UDIM_TILES.start}-"
                               f"{UDIM_TILES.stop - 1})")
        infos = {tile: _inspect(src) for tile, src in tiles.items()}
        conversions = {tile: self._conversion(infos[tile], request) for tile in tiles}
        direct = all(c.identity and infos[t].tiled and infos[t].mipmapped and not tiles[t].packaged
                     for t, c in conversions.items())
        if direct:
            first = min(tiles)
            head, _, tail = tiles[first].identifier.rpartition(str(first))
            self.stats.direct += len(tiles)
            return f"{head}{UDIM_TOKEN}{tail}"
        set_key = "|".join(f"{t}:{tiles[t].digest}:{conversions[t].key()}" for t in sorted(tiles))
        set_name = _short_hash(set_key, 40)
        for tile, src in tiles.items():
            self._prepare_one(src, request, name=f"{set_name}.{tile}.tx")
        return str(self.cache_dir / f"{set_name}.{UDIM_TOKEN}.tx")

    # -- files --------------------------------------------------------------------------

    def _write_atomic(self, target: Path, write) -> None:
        """`write(tmp)` then rename tmp to target: readers (other processes too) see no
        file or the whole file, never a partial one."""
        try:
            self.cache_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise TextureError(f"the texture cache {self.cache_dir} cannot be created: "
                               f"{error.strerror or error}") from None
        tmp = target.with_name(f".{target.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
                               f"{target.suffix}")
        try:
            write(tmp)
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                tmp.unlink()


@dataclass
class _ImageInfo:
    channels: int
    eight_bit: bool
    tiled: bool
    mipmapped: bool
    metadata_space: str | None
    wrapmodes: str | None
    format_name: str = ""
    extra: dict = field(default_factory=dict)


def _read(source: _Source) -> oiio.ImageBuf:
    """The image with its colour channels as stored: UsdUVTexture's rgb and a are
    separate signals (a PNG's colour under alpha 0.5 is the colour, not half of it)."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    buf = oiio.ImageBuf(str(source.readable), 0, 0, config)
    buf.read(force=True)
    return buf


def _inspect(source: _Source) -> _ImageInfo:
    image = oiio.ImageInput.open(str(source.readable))
    if image is None:
        raise TextureError(f"{source.identifier} cannot be read as an image: "
                           f"{_error(oiio.geterror())}")
    try:
        spec = image.spec()
        format_name = image.format_name()
        mipmapped = bool(image.seek_subimage(0, 1))
    finally:
        image.close()
    space = spec.get_string_attribute("oiio:ColorSpace") or None
    if space and format_name in _GUESSED_METADATA and space.lower() in _SRGB_NAMES \
            and spec.getattribute("ICCProfile") is None:
        space = None  # OIIO's default for the format, not read from the file
    if space and space.endswith("_display"):
        space = None  # a display encoding (OIIO's reading of some ICC profiles), not a texture's
    return _ImageInfo(
        channels=spec.nchannels,
        eight_bit=spec.format.basetype in (oiio.UINT8, oiio.INT8),
        tiled=spec.tile_width > 0,
        mipmapped=mipmapped,
        metadata_space=space,
        wrapmodes=spec.get_string_attribute("wrapmodes") or None,
        format_name=format_name,
    )


# (path, mtime, size) -> sha256: scene rebuilds (animated structure) and every material
# that names a file hash it once per process.
_DIGESTS: dict[tuple[str, int, int], str] = {}


def _file_digest(path: Path) -> str:
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    found = _DIGESTS.get(key)
    if found is None:
        found = _DIGESTS[key] = _hash_file(path)
    return found


def _hash_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _short_hash(text: str, length: int = 12) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def _error(message: str) -> str:
    message = " ".join(str(message).split())
    return (message[:300] + "...") if len(message) > 300 else (message or "unknown error")
