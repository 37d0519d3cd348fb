"""The render entry point: open a stage once, render frames (or tiles of frames) to EXRs.

This is the API the CLI, the farm workers and the REST service call; it is kept stable.

```python
from tessera.renderer.session import RenderSession, RenderOverrides

session = RenderSession("scene.usda", RenderOverrides(
    settings_prim=None,   # RenderSettings prim path; None: the stage's (see settings.py)
    camera=None,          # camera prim path overriding the settings' camera
    resolution=None,      # (width, height) overriding every product's resolution
    samples=None, seed=None, max_depth=None,
    threads=None,         # None or 0: all cores
    output_paths=None,    # one path per RenderProduct, in order, with frame tokens
    default_lights=False, # light a stage without lights by the default rig (docs/lights.md)
))
result = session.render_frame(
    1.0,                  # frame (a float: subframes are fine)
    tile=None,            # (tiles_x, tiles_y, index): only that tile of the data window
    progress=None)        # callable(fraction 0..1) -> bool; False cancels
result.outputs            # list[pathlib.Path]: one EXR per RenderProduct
result.stats              # RenderStats: samples (per pixel), seconds (core render time),
                          # nan_count, warnings, errors (skipped prims), partial, and the
                          # sync/delegate/commit/write seconds and change-tracking counts
dataclasses.asdict(result.stats)  # the same as plain data (JSON-able)
result.preview            # the PNG when RenderOverrides.preview was given, else None
session.open_seconds      # stage open + settings + OCIO + core import
session.close()
```

- The stage and the core scene stay loaded between frames. `render_frame` on the same
  session updates only what varies in time (delegate change tracking): moved instances,
  deformed meshes (a BVH refit), changed lights.
- Tiles: index `i` is tile (i % tiles_x, i // tiles_x), counted from the top-left of the
  data window; tile edges are `x0 + k * width // tiles_x`. A tile's EXR has the tile as
  its data window and the full display window; its pixels are bit-identical to the same
  pixels of a whole-frame render, so assembling tiles reproduces the frame exactly. Tile
  files are named by `renderer.output.tile_output_path` (`_tileNN` before the extension,
  or a `<TILE>` token in the path).
- Errors are `renderer.errors.TesseraError` subclasses naming the file and prim; map them
  to exit codes or statuses with `renderer.errors.exit_code_for`. Problems that did not
  stop the render are in `result.stats.warnings` (strings) and `result.stats.errors`
  (prims that were skipped: the render is partial, `result.stats.partial`).
"""

from __future__ import annotations

import dataclasses
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tessera.renderer import __version__, _core, sandbox
from tessera.renderer._usd import Sdf, Tf, Usd, UsdGeom
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate import camera as cam
from tessera.renderer.delegate.core_sink import CoreSink
from tessera.renderer.delegate.mtlx import compose as mtlx_compose
from tessera.renderer.delegate.records import CameraDesc
from tessera.renderer.delegate.scene import StageDelegate
from tessera.renderer.delegate.sync import DelegateOptions, UpdateStats
from tessera.renderer.errors import (
    OutputError,
    PrimProblem,
    RenderCancelled,
    SceneError,
    UsageError,
    UsdFileError,
)
from tessera.renderer.frames import expand_frame_tokens
from tessera.renderer.output import (
    ExrImage,
    ensure_writable,
    prim_paths_metadata,
    product_channels,
    tile_output_path,
    write_exr,
    write_preview,
)
from tessera.renderer.settings import (
    DEFAULT_WIDTH,
    EXR_COMPRESSIONS,
    RenderProductSpec,
    RenderSpec,
    ViewSpec,
    data_window_pixels,
    read_render_spec,
    with_overrides,
)

Progress = Callable[[float], bool]


@dataclass
class RenderOverrides:
    """Command-line / API overrides of what the stage's UsdRender prims say."""

    settings_prim: str | None = None
    camera: str | None = None
    resolution: tuple[int, int] | None = None
    samples: int | None = None
    seed: int | None = None
    threads: int | None = None
    output_paths: list[str] | None = None
    max_depth: int | None = None
    compression: str | None = None
    preview: str | None = None  # a PNG path (frame tokens allowed) for the first product
    preview_display: str | None = None  # OCIO display of the preview (default: the config's)
    preview_view: str | None = None  # OCIO view of the preview (default: the display's)
    # Light a stage that has no light with the default rig (docs/lights.md); off, so that
    # a production frame is never lit by surprise.
    default_lights: bool = False


@dataclass
class RenderStats:
    samples: int = 0
    seconds: float = 0.0
    nan_count: int = 0
    warnings: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)  # skipped prims/vars: a partial render
    sync_seconds: float = 0.0  # USD -> core scene (populate or update) and BVH commit
    delegate_seconds: float = 0.0  # of which: reading USD into core arrays (populate/update)
    commit_seconds: float = 0.0  # of which: the core's BVH builds/refits
    write_seconds: float = 0.0  # EXR and preview writing
    rebuilt: bool = False  # the core scene was (re)built for this frame
    instances_moved: int = 0
    meshes_refit: int = 0
    lights_updated: int = 0

    @property
    def partial(self) -> bool:
        return bool(self.errors)


@dataclass
class FrameResult:
    frame: float
    outputs: list[Path]
    stats: RenderStats
    preview: Path | None = None
    tile: tuple[int, int, int] | None = None


@dataclass
class _View:
    """A resolved view: the camera and raster one core render uses.

    Pixel coordinates are the display window's (0..width, 0..height, y down). With
    overscan (a dataWindowNDC beyond 0..1) the core renders a larger image whose
    aperture grows by the same pixels, so display pixel (x, y) is render pixel
    (x + pad_left, y + pad_top) and sees exactly what it would without overscan."""

    camera: CameraDesc  # the display camera (EXR metadata)
    width: int
    height: int
    pixel_aspect: float
    data_window: tuple[int, int, int, int]
    window: tuple[int, int, int, int]  # what is rendered: the data window or a tile of it
    render_camera: CameraDesc | None = None  # the camera the core gets (overscan: larger)
    render_size: tuple[int, int] | None = None
    pad: tuple[int, int] = (0, 0)  # (left, top) overscan pixels

    def core_window(self) -> tuple[int, int, int, int]:
        x0, y0, x1, y1 = self.window
        left, top = self.pad
        return (x0 + left, y0 + top, x1 + left, y1 + top)


def overscan_camera(camera: CameraDesc, width: int, height: int,
                    data_window: tuple[int, int, int, int]
                    ) -> tuple[CameraDesc, tuple[int, int], tuple[int, int]]:
    """The camera, image size and (left, top) padding that render a data window reaching
    beyond the image: apertures grow by the padding at the same size per pixel and the
    offsets move the center, so every display pixel keeps its view ray."""
    x0, y0, x1, y1 = data_window
    left, top = max(0, -x0), max(0, -y0)
    right, bottom = max(0, x1 - width), max(0, y1 - height)
    if not (left or top or right or bottom):
        return camera, (width, height), (0, 0)
    per_x = camera.horizontal_aperture / width
    per_y = camera.vertical_aperture / height
    big = dataclasses.replace(
        camera,
        horizontal_aperture=per_x * (width + left + right),
        vertical_aperture=per_y * (height + top + bottom),
        horizontal_aperture_offset=camera.horizontal_aperture_offset + per_x * (right - left) / 2,
        vertical_aperture_offset=camera.vertical_aperture_offset + per_y * (top - bottom) / 2,
    )
    return big, (width + left + right, height + top + bottom), (left, top)


def tile_window(window: tuple[int, int, int, int], tile: tuple[int, int, int]
                ) -> tuple[int, int, int, int]:
    """The sub-window of tile `index` in a (tiles_x, tiles_y) grid, row-major from the
    top-left; edges at x0 + k * width // tiles_x so tiles never overlap nor leave gaps."""
    tiles_x, tiles_y, index = tile
    if tiles_x < 1 or tiles_y < 1:
        raise UsageError(f"tile count must be at least 1 x 1, not {tiles_x} x {tiles_y}")
    if not 0 <= index < tiles_x * tiles_y:
        raise UsageError(f"tile index {index} is outside 0..{tiles_x * tiles_y - 1}")
    x0, y0, x1, y1 = window
    w, h = x1 - x0, y1 - y0
    if tiles_x > w or tiles_y > h:
        raise UsageError(f"{tiles_x} x {tiles_y} tiles do not fit a {w} x {h} window")
    tx, ty = index % tiles_x, index // tiles_x
    return (x0 + tx * w // tiles_x, y0 + ty * h // tiles_y,
            x0 + (tx + 1) * w // tiles_x, y0 + (ty + 1) * h // tiles_y)


def _tf_message(error: Tf.ErrorException) -> str:
    """The human part of a Tf error: the commentary of its first TfError (the parser's
    "file:line:column: what"), not the C++ function and source line around it."""
    commentaries = [" ".join(e.commentary.split()) for e in error.args
                    if isinstance(e, Tf.Error) and e.commentary.strip()]
    return commentaries[0] if commentaries else "cannot be parsed"


def open_stage(path: str | Path) -> Usd.Stage:
    """Open a USD stage or raise UsdFileError naming the file."""
    file = str(path)
    sandbox.check_readable(file, what="stage")  # before anything looks at the file
    if not Path(file).exists():
        raise UsdFileError("no such file", file=file)
    if Path(file).is_dir():
        raise UsdFileError("is a folder, not a USD file", file=file)
    if not Sdf.FileFormat.FindByExtension(Path(file).suffix.lstrip(".") or "x"):
        raise UsdFileError("not a USD file (unknown extension; expected .usd, .usda, .usdc "
                           "or .usdz)", file=file)
    try:
        # With a job's asset roots (renderer/sandbox.py), every layer is checked before
        # it is read, and what composition used is checked again.
        held = sandbox.check_stage_layers(file)
        # .mtlx documents are translated and registered so that they compose
        # (delegate/mtlx/compose.py); their files are checked against the roots as read.
        stage, _mtlx_layers = mtlx_compose.open_stage(file)
        del held
    except Tf.ErrorException as error:
        detail = _tf_message(error)
        raise UsdFileError(f"cannot open as a USD stage: {detail}", file=file) from None
    if stage is None:
        raise UsdFileError("cannot open as a USD stage", file=file)
    sandbox.check_used_layers(stage)
    return stage


def _composition_problems(stage: Usd.Stage, file: str) -> list[PrimProblem]:
    """The stage's composition errors (each skips what it would have composed: a partial
    render), and the warnings of its .mtlx documents. An arc to a .mtlx that could not be
    read is a warning, not an error: the document's own warning names the file, and the
    prims bound to its materials fall back as unbound ones do."""
    mtlx = mtlx_compose.MtlxLayers.of(stage)
    problems = [PrimProblem(w, None, None) for w in mtlx.warnings]
    for error in stage.GetCompositionErrors():
        text = str(error)
        if any(f"@{failed}@" in text or f"@{failed}:SDF_FORMAT_ARGS:" in text for failed in mtlx.failed):
            problems.append(PrimProblem(f"composed without an unreadable MaterialX document: {text}", file))
        else:
            problems.append(PrimProblem(f"composition error: {text}", file, None, skipped=True))
    return problems


class RenderSession:
    """A stage opened for rendering, with its core scene kept warm between frames."""

    def __init__(self, stage_path: str | Path, overrides: RenderOverrides | None = None):
        opened = _time.perf_counter()
        self.file = str(stage_path)
        self.overrides = overrides or RenderOverrides()
        self.stage = open_stage(stage_path)
        self.open_seconds = 0.0  # stage open, settings, OCIO config, core import
        self.first_render_at: float | None = None  # perf_counter() when the core first rendered
        self._stage_problems = _composition_problems(self.stage, self.file)
        spec = self._spec(Usd.TimeCode.Default())
        self._check_camera(spec)
        self.color = ColorManager(spec.rendering_color_space)
        # The texture cache is process-wide: the last session opened sets its limit.
        _core.configure_textures(float(spec.texture_cache_memory))
        self.preview_display_view = self.color.display_view(
            self.overrides.preview_display, self.overrides.preview_view)
        self.delegate = StageDelegate(
            self.stage, self.file, self.color,
            DelegateOptions(list(spec.included_purposes), list(spec.material_binding_purposes),
                            spec.subdivision_level, self.overrides.default_lights),
            CoreSink)
        self._stage_cameras = cam.find_cameras(self.stage)
        self._closed = False
        self.open_seconds = _time.perf_counter() - opened

    # -- settings -----------------------------------------------------------------------

    # Overrides that change only how a frame is sampled or where it is written: the
    # scene stays warm (the farm's sample passes change samples and seed between renders).
    PER_RENDER_OVERRIDES = ("samples", "seed", "output_paths", "max_depth", "threads")

    def set_overrides(self, **changes: Any) -> None:
        """Change per-render overrides (`PER_RENDER_OVERRIDES`) of an open session; the
        next `render_frame` uses them. Anything else needs a new session."""
        unknown = sorted(set(changes) - set(self.PER_RENDER_OVERRIDES))
        if unknown:
            raise UsageError(f"{', '.join(unknown)} cannot change on an open session "
                             f"(only {', '.join(self.PER_RENDER_OVERRIDES)})")
        previous, self.overrides = self.overrides, dataclasses.replace(self.overrides, **changes)
        try:
            self._spec(Usd.TimeCode.Default())  # validate now, not at the next frame
        except Exception:
            self.overrides = previous  # a refused change leaves the session as it was
            raise

    def product_names(self, time: float | None = None) -> list[str]:
        """The RenderProducts' `productName` templates (frame tokens unexpanded), in the
        order `output_paths` overrides them."""
        code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
        spec = read_render_spec(self.stage, self.file, self.overrides.settings_prim, code)
        return [str(p.name) for p in spec.products]

    def _spec(self, time: Usd.TimeCode) -> RenderSpec:
        o = self.overrides
        if o.resolution is not None and (len(o.resolution) != 2 or min(o.resolution) < 1):
            raise UsageError(f"resolution must be two positive integers, not {o.resolution}")
        if o.samples is not None and o.samples < 1:
            raise UsageError(f"samples must be at least 1, not {o.samples}")
        if o.compression is not None and o.compression not in EXR_COMPRESSIONS:
            raise UsageError(f"unknown EXR compression {o.compression!r}; use one of "
                             f"{', '.join(EXR_COMPRESSIONS)}")
        spec = read_render_spec(self.stage, self.file, o.settings_prim, time)
        spec = with_overrides(spec, camera=o.camera,
                              resolution=tuple(int(v) for v in o.resolution) if o.resolution else None,
                              samples=o.samples, seed=o.seed, max_depth=o.max_depth)
        if o.compression:
            spec.products = [dataclasses.replace(p, compression=o.compression) for p in spec.products]
        if o.output_paths:
            if len(o.output_paths) > len(spec.products):
                raise UsageError(f"{len(o.output_paths)} output paths given for "
                                 f"{len(spec.products)} render product(s)")
        return spec

    def _check_camera(self, spec: RenderSpec) -> None:
        for product in spec.products:
            path = product.view.camera_path
            if path is None:
                continue
            prim = self.stage.GetPrimAtPath(path) if Sdf.Path.IsValidPathString(path) else None
            given = "given with -c/--camera" if self.overrides.camera == path else \
                "named by the render settings"
            if not prim:
                raise SceneError(f"camera prim not found (it is {given})", file=self.file, prim=path)
            if not prim.IsA(UsdGeom.Camera):
                raise SceneError(f"not a Camera prim (it is a {prim.GetTypeName() or 'typeless prim'}; "
                                 f"{given})", file=self.file, prim=path)

    def render_spec(self, frame: float) -> RenderSpec:
        """The render settings (with the overrides) that apply at a frame."""
        return self._spec(Usd.TimeCode(float(frame)))

    def product_paths(self, frame: float, spec: RenderSpec | None = None,
                      tile: tuple[int, int, int] | None = None) -> list[Path]:
        """The EXR paths the products of a frame are written to."""
        spec = spec or self._spec(Usd.TimeCode(frame))
        paths = []
        for i, product in enumerate(spec.products):
            template = product.name
            if self.overrides.output_paths and i < len(self.overrides.output_paths):
                template = self.overrides.output_paths[i]
            path = Path(expand_frame_tokens(template, frame))
            if not path.suffix:
                path = path.with_suffix(".exr")
            if path.suffix.lower() != ".exr":
                # Products hold scene-linear, multi-channel data: OpenEXR only. A
                # display-referred image is what --preview is for.
                raise OutputError("render products are written as OpenEXR (.exr); use "
                                  "--preview for a PNG", file=str(path))
            if tile is not None:
                path = tile_output_path(path, tile)
            paths.append(path)
        if len(set(paths)) != len(paths):
            raise OutputError("two render products write the same file; give each its own "
                              "productName or -o path", file=str(paths[0]))
        return paths

    # -- views --------------------------------------------------------------------------

    def _camera_prim(self, view: ViewSpec, warnings: list[str]) -> Usd.Prim | None:
        if view.camera_path:
            return self.stage.GetPrimAtPath(view.camera_path)
        if self._stage_cameras:
            return self._stage_cameras[0]
        return None

    def resolve_view(self, view: ViewSpec, frame: float) -> _View:
        """Camera, resolution and windows of `view` at `frame`, for the whole frame."""
        return self._resolve_view(view, Usd.TimeCode(float(frame)), None, [])

    def _resolve_view(self, view: ViewSpec, time: Usd.TimeCode, tile, warnings: list[str]) -> _View:
        prim = self._camera_prim(view, warnings)
        if view.resolution is not None:
            width, height = view.resolution
        else:
            aspect = cam.camera_aspect(prim, time) if prim else \
                cam.DEFAULT_HORIZONTAL_APERTURE / cam.DEFAULT_VERTICAL_APERTURE
            width = DEFAULT_WIDTH
            height = max(1, int(round(DEFAULT_WIDTH / (aspect * view.pixel_aspect))))
        if prim is not None:
            desc, pixel_aspect = cam.CameraReader(prim).read(
                time, width, height, view.pixel_aspect, view.conform_policy,
                view.disable_depth_of_field)
            if not view.camera_path and len(self._stage_cameras) > 1:
                warnings.append(f"no camera set by the render settings or -c; using "
                                f"{prim.GetPath()}, the first of {len(self._stage_cameras)} cameras")
        else:
            up = UsdGeom.GetStageUpAxis(self.stage)
            desc = cam.default_camera(self.delegate.world_bounds(), str(up), width, height,
                                      view.pixel_aspect)
            pixel_aspect = view.pixel_aspect
            warnings.append("the stage has no camera: rendering through a default camera "
                            "framing the scene's bounds")
        data_window = data_window_pixels(view.data_window_ndc, width, height)
        if data_window[2] <= data_window[0] or data_window[3] <= data_window[1]:
            raise SceneError(f"dataWindowNDC {view.data_window_ndc} covers no pixel",
                             file=self.file)
        render_camera, render_size, pad = overscan_camera(desc, width, height, data_window)
        window = tile_window(data_window, tile) if tile is not None else data_window
        return _View(desc, width, height, pixel_aspect, data_window, window,
                     render_camera, render_size, pad)

    # -- rendering ----------------------------------------------------------------------

    def render_frame(self, frame: float, tile: tuple[int, int, int] | None = None,
                     progress: Progress | None = None) -> FrameResult:
        """Render one frame (or one tile of it) to one EXR per RenderProduct."""
        if self._closed:
            raise UsageError("render_frame on a closed RenderSession")
        if tile is not None:
            tile = (int(tile[0]), int(tile[1]), int(tile[2]))
        started = _time.perf_counter()
        time = Usd.TimeCode(float(frame))
        spec = self._spec(time)
        stats = RenderStats()
        warnings: list[str] = []
        paths = self.product_paths(frame, spec, tile)
        for path in paths:
            ensure_writable(path)
        preview_path = None
        if self.overrides.preview and tile is None:
            preview_path = Path(expand_frame_tokens(self.overrides.preview, frame))
            ensure_writable(preview_path)
        elif self.overrides.preview:
            warnings.append("no preview is written for a tile render")

        t_delegate = _time.perf_counter()
        update: UpdateStats = self.delegate.update(time)
        # Value clips open their layers while values are read: refuse the frame if one
        # came from outside the job's roots (renderer/sandbox.py), before anything of it
        # is written.
        sandbox.check_used_layers(self.stage)
        stats.delegate_seconds = _time.perf_counter() - t_delegate
        stats.rebuilt = update.rebuilt
        stats.instances_moved = update.instances_moved
        stats.meshes_refit = update.meshes_refit
        stats.lights_updated = update.lights_updated
        problems = (list(self._stage_problems) + list(spec.problems) +
                    list(self.delegate.problems) + list(self.delegate.frame_problems))

        groups: dict[tuple, list[int]] = {}
        for i, product in enumerate(spec.products):
            v = product.view
            key = (v.camera_path, v.resolution, v.pixel_aspect, v.data_window_ndc,
                   v.conform_policy, v.disable_depth_of_field)
            groups.setdefault(key, []).append(i)
        sink = self.delegate.sink
        outputs: list[Path | None] = [None] * len(spec.products)
        preview_written = None
        sync = _time.perf_counter() - started
        render_seconds = 0.0
        for group_index, indices in enumerate(groups.values()):
            products = [spec.products[i] for i in indices]
            view = self._resolve_view(products[0].view, time, tile, warnings)
            t0 = _time.perf_counter()
            sink.set_camera(view.render_camera or view.camera)
            sink.commit()
            stats.commit_seconds += _time.perf_counter() - t0
            sync += _time.perf_counter() - t0
            aovs = []
            for product in products:
                for var in product.vars:
                    if var.aov not in aovs:
                        aovs.append(var.aov)
            want_preview = preview_path is not None and preview_written is None
            if want_preview and "color" not in aovs:
                aovs.append("color")
            result = self._render(sink, spec, view, frame, aovs, progress, group_index, len(groups))
            render_seconds += float(getattr(result, "seconds", 0.0))
            stats.samples = spec.samples  # per pixel; the core's result.samples is the total
            stats.nan_count += int(getattr(result, "nan_count", 0))
            arrays = {name: np.asarray(result.aovs[name]) for name in aovs}
            t_write = _time.perf_counter()
            for product, index in zip(products, indices):
                image = ExrImage(
                    display_size=(view.width, view.height),
                    data_window=view.window,
                    groups=product_channels(product.vars, arrays),
                    metadata=self._metadata(spec, product, view, frame, result, tile),
                    compression=product.compression,
                    pixel_aspect=view.pixel_aspect,
                )
                outputs[index] = write_exr(paths[index], image)
            if want_preview:
                preview_written = write_preview(preview_path, arrays["color"],
                                                (view.width, view.height), view.window, self.color,
                                                self.preview_display_view)
            stats.write_seconds += _time.perf_counter() - t_write
        if stats.nan_count:
            warnings.append(f"{stats.nan_count} samples were NaN or infinite and were left out "
                            "of the image (tessera:nanCount)")
        stats.seconds = render_seconds
        stats.sync_seconds = sync
        for problem in problems:
            (stats.errors if problem.skipped else stats.warnings).append(str(problem))
        stats.warnings.extend(f"{self.file}: {w}" for w in dict.fromkeys(warnings))
        return FrameResult(float(frame), [p for p in outputs if p is not None], stats,
                           preview_written, tile)

    def _render(self, sink: CoreSink, spec: RenderSpec, view: _View, frame: float,
                aovs: list[str], progress: Progress | None, group: int, groups: int):
        width, height = view.render_size or (view.width, view.height)
        # Non-square pixels need no field of their own: the conformed apertures are mapped
        # onto the pixels independently in x and y, which gives them their shape.
        settings = _core.RenderSettings(
            width=width, height=height, samples=spec.samples, max_depth=spec.max_depth,
            seed=spec.seed, frame=float(frame), clamp_indirect=spec.clamp_indirect, roulette_depth=spec.roulette_depth,
            filter=spec.pixel_filter, filter_width=spec.pixel_filter_width,
            threads=int(self.overrides.threads or 0))
        callback = None
        if progress is not None:
            def callback(done: int, total: int) -> bool:
                fraction = (group + (done / total if total else 1.0)) / groups
                keep_going = progress(min(max(fraction, 0.0), 1.0))
                return keep_going is not False
        if self.first_render_at is None:
            self.first_render_at = _time.perf_counter()  # "time to first pixel" for benches
        try:
            return _core.render(sink.scene, settings, window=view.core_window(), aovs=aovs,
                                progress=callback)
        except _core.Cancelled:
            raise RenderCancelled("render cancelled", file=self.file) from None

    def _metadata(self, spec: RenderSpec, product: RenderProductSpec, view: _View,
                  frame: float, result: Any, tile) -> dict[str, object]:
        camera = view.camera
        world_to_camera = np.linalg.inv(camera.xform)
        meta: dict[str, object] = {
            "software": f"Tessera {__version__}",
            "tessera:version": __version__,
            "worldToCamera": world_to_camera,
            "worldToNDC": world_to_camera @ camera.projection_matrix(),
            "oiio:ColorSpace": self.color.rendering_space_interop_id(),
            "tessera:colorSpace": self.color.rendering_space,
            "tessera:ocioConfig": self.color.config_source,
            "tessera:stage": str(Path(self.file).resolve()),
            "tessera:frame": float(frame),
            "tessera:samples": int(spec.samples),
            "tessera:sampleTotal": int(getattr(result, "samples", 0)),
            "tessera:maxDepth": spec.max_depth,
            "tessera:clampIndirect": spec.clamp_indirect,
            "tessera:rouletteDepth": spec.roulette_depth,
            "tessera:seed": spec.seed,
            "tessera:pixelFilter": spec.pixel_filter,
            "tessera:pixelFilterWidth": spec.pixel_filter_width,
            "tessera:renderTime": float(getattr(result, "seconds", 0.0)),
            "tessera:nanCount": int(getattr(result, "nan_count", 0)),
            "tessera:camera": camera.path or "(default camera)",
            "tessera:aovs": ",".join(f"{v.layer}={v.aov}" for v in product.vars),
        }
        if spec.settings_path:
            meta["tessera:renderSettings"] = spec.settings_path
        if product.path:
            meta["tessera:renderProduct"] = product.path
        if tile is not None:
            meta["tessera:tile"] = f"{tile[0]}x{tile[1]}:{tile[2]}"
        table = prim_paths_metadata(self.delegate.prim_paths)
        if table is not None and any(v.aov == "primId" for v in product.vars):
            meta["tessera:primPaths"] = table
        return meta

    def close(self) -> None:
        """Release the core scene and the stage."""
        self._closed = True
        self.delegate.close()
        self.stage = None

    def __enter__(self) -> RenderSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def default_frame(stage: Usd.Stage) -> float:
    """The frame rendered when none is given: the stage's start time code, else 1."""
    if stage.HasAuthoredTimeCodeRange():
        return float(stage.GetStartTimeCode())
    return 1.0


__all__ = [
    "FrameResult",
    "RenderOverrides",
    "RenderSession",
    "RenderStats",
    "default_frame",
    "open_stage",
    "tile_window",
]
