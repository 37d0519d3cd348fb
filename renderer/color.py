"""Color management with OpenColorIO.

- The config is `$OCIO` when set, else the built-in `ocio://cg-config-latest`.
- The rendering space is RenderSettings' `renderingColorSpace` when authored, else the
  config's `scene_linear` role. USD's color space names (`lin_rec709_scene`,
  `lin_ap1_scene`, `srgb_rec709_scene`, ...) are the interop IDs of the ASWF color
  interop forum, which OCIO's built-in configs carry as aliases, so they resolve by name.
- Authored colors are converted from their source space into the rendering space on
  load. The source space follows USD's rules (UsdColorSpaceAPI): the attribute's own
  `colorSpace` metadata, else the nearest ancestor's `colorSpace:name`, else
  `lin_rec709_scene`, the space USD assumes for unmanaged color.
- The preview goes through the config's default display and view (or ones given).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import PyOpenColorIO as ocio

from tessera.renderer._usd import Usd, UsdLux
from tessera.renderer.errors import SceneError, UsageError

BUILTIN_CONFIG = "ocio://cg-config-latest"
# USD's assumption for colors with no color space opinion (Color User's Guide).
USD_DEFAULT_COLOR_SPACE = "lin_rec709_scene"
# UsdLuxBlackbodyTemperatureAsRgb returns linear Rec.709 values.
BLACKBODY_COLOR_SPACE = "lin_rec709_scene"
# Names that carry no color: values pass through unchanged.
_PASSTHROUGH = {"raw", "data", "identity", "unknown", ""}


@lru_cache(maxsize=8)
def _load_config(source: str) -> ocio.Config:
    # CreateFromFile takes both a path and an ocio:// URI of a built-in config.
    return ocio.Config.CreateFromFile(source)


def config_source() -> str:
    """Where the config comes from: `$OCIO` or the built-in config."""
    return os.environ.get("OCIO") or BUILTIN_CONFIG


@dataclass(frozen=True)
class DisplayView:
    display: str
    view: str


class ColorManager:
    """One OCIO config and rendering space for a render; caches its processors."""

    def __init__(self, rendering_space: str | None = None, *, config: str | None = None):
        self.config_source = config or config_source()
        try:
            self.config = _load_config(self.config_source)
        except (ocio.Exception, ocio.ExceptionMissingFile) as error:  # the second is no subclass of the first
            raise SceneError(f"cannot load the OCIO config: {error}", file=self.config_source) from error
        requested = rendering_space or "scene_linear"
        space = self.config.getColorSpace(requested)
        if space is None:
            raise SceneError(
                f"renderingColorSpace {requested!r} is not a color space of the OCIO config "
                f"{self.config_source!r}"
            )
        self.rendering_space: str = space.getName()
        self._cpu: dict[tuple[str, str], ocio.CPUProcessor | None] = {}
        self._usd_cache = Usd.ColorSpaceHashCache()

    # -- names ------------------------------------------------------------------------

    def resolve(self, name: str) -> str | None:
        """The config's canonical name for a color space name or alias; None if unknown
        or a pass-through name (raw, data)."""
        if name.lower() in _PASSTHROUGH:
            return None
        space = self.config.getColorSpace(name)
        if space is None:
            return None
        return space.getName()

    def rendering_space_interop_id(self) -> str:
        """The interop ID (e.g. `lin_ap1_scene`) of the rendering space, for EXR tags."""
        space = self.config.getColorSpace(self.rendering_space)
        interop = space.getInteropID() if hasattr(space, "getInteropID") else ""
        return interop or self.rendering_space

    # -- conversions ------------------------------------------------------------------

    def _processor(self, source: str) -> ocio.CPUProcessor | None:
        """CPU processor from `source` to the rendering space; None for an identity."""
        key = (source, self.rendering_space)
        if key not in self._cpu:
            canonical = self.resolve(source)
            if canonical is None or canonical == self.rendering_space:
                self._cpu[key] = None
            else:
                processor = self.config.getProcessor(canonical, self.rendering_space)
                self._cpu[key] = processor.getDefaultCPUProcessor()
        return self._cpu[key]

    def to_rendering(self, rgb, source: str = USD_DEFAULT_COLOR_SPACE) -> tuple[float, float, float]:
        """One RGB triple from `source` into the rendering space."""
        values = [float(v) for v in rgb]
        cpu = self._processor(source)
        if cpu is None:
            return (values[0], values[1], values[2])
        out = cpu.applyRGB(values)
        return (float(out[0]), float(out[1]), float(out[2]))

    def array_to_rendering(self, rgb: np.ndarray, source: str = USD_DEFAULT_COLOR_SPACE) -> np.ndarray:
        """An (..., 3) float32 array from `source` into the rendering space."""
        data = np.ascontiguousarray(rgb, dtype=np.float32)
        cpu = self._processor(source)
        if cpu is None or data.size == 0:
            return data
        flat = data.reshape(-1).copy()
        cpu.applyRGB(flat)
        return flat.reshape(data.shape)

    def array_convert(self, rgb: np.ndarray, source: str, target: str) -> np.ndarray:
        """An (..., 3) float32 array from `source` to `target` (both names of the
        config); a copy, unchanged when the two are the same space."""
        data = np.array(rgb, dtype=np.float32, order="C", copy=True)
        src, dst = self.resolve(source), self.resolve(target)
        if src is None or dst is None or src == dst or data.size == 0:
            return data
        key = (src, dst)
        cpu = self._cpu.get(key)
        if cpu is None:
            cpu = self.config.getProcessor(src, dst).getDefaultCPUProcessor()
            self._cpu[key] = cpu
        # A packed image descriptor over the array: 3x faster than applyRGB's list path
        # for texture-sized arrays, the same values.
        cpu.apply(ocio.PackedImageDesc(data.reshape(-1), data.size // 3, 1, 3))
        return data

    def source_space(self, attribute: Usd.Attribute) -> str:
        """The color space an attribute's values are authored in, by USD's rules."""
        name = Usd.ColorSpaceAPI.ComputeColorSpaceName(attribute, self._usd_cache)
        return str(name) if name else USD_DEFAULT_COLOR_SPACE

    def attribute_color(self, attribute: Usd.Attribute, value) -> tuple[float, float, float]:
        """An authored color3 value of `attribute`, in the rendering space."""
        return self.to_rendering(value, self.source_space(attribute))

    def blackbody(self, kelvin: float) -> tuple[float, float, float]:
        """UsdLux's blackbody tint (luminance-normalised, 6500 K ~ white) in the rendering
        space. usd-core's own UsdLuxBlackbodyTemperatureAsRgb is the reference."""
        rgb = UsdLux.BlackbodyTemperatureAsRgb(float(kelvin))
        return self.to_rendering((rgb[0], rgb[1], rgb[2]), BLACKBODY_COLOR_SPACE)

    # -- display ----------------------------------------------------------------------

    def default_display_view(self) -> DisplayView:
        display = self.config.getDefaultDisplay()
        return DisplayView(display, self.config.getDefaultView(display))

    def display_view(self, display: str | None = None, view: str | None = None) -> DisplayView:
        """A display/view of the config (defaults where not given); UsageError naming
        the choices when the config has no such display or view."""
        displays = list(self.config.getDisplays())
        display = display or self.config.getDefaultDisplay()
        if display not in displays:
            raise UsageError(f"the OCIO config has no display {display!r}; displays: "
                             + ", ".join(displays))
        views = list(self.config.getViews(display))
        view = view or self.config.getDefaultView(display)
        if view not in views:
            raise UsageError(f"display {display!r} has no view {view!r}; views: "
                             + ", ".join(views))
        return DisplayView(display, view)

    def to_display(
        self, rgba: np.ndarray, display_view: DisplayView | None = None
    ) -> np.ndarray:
        """A float (H, W, 4) image in the rendering space through a display/view
        transform; returns display-referred float RGB (H, W, 3), not yet quantised."""
        dv = display_view or self.default_display_view()
        transform = ocio.DisplayViewTransform(
            src=self.rendering_space, display=dv.display, view=dv.view
        )
        cpu = self.config.getProcessor(transform).getDefaultCPUProcessor()
        rgb = np.ascontiguousarray(rgba[..., :3], dtype=np.float32).copy()
        # Background and NaN-free guarantee come from the core; keep inputs finite anyway
        # so a stray value cannot poison the LUTs of an ACES view.
        np.nan_to_num(rgb, copy=False, nan=0.0, posinf=65504.0, neginf=0.0)
        flat = rgb.reshape(-1)
        cpu.applyRGB(flat)
        return flat.reshape(rgb.shape)
