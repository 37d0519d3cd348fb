"""UsdLux lights to the core's lights.

The radiance handed to the core is UsdLux's emitted radiance before normalization:

    L = color x intensity x 2^exposure x blackbody(colorTemperature)   (if enabled)

with `color` converted into the rendering space by its USD color space and the
blackbody tint (UsdLuxBlackbodyTemperatureAsRgb, luminance-normalised linear Rec.709)
converted likewise. `normalize` is passed through: the core divides by the light's
world-space area so its power no longer depends on its size (docs/lights.md). Shapes come
from the typed schemas (with their fallbacks: a DistantLight's intensity defaults to
50000), the transform is the light's world matrix including scale.

Light textures (`inputs:texture:file` on DomeLight and RectLight) are read by
light_textures.py into the rendering space (a dome's converted to lat-long) and handed to
the core beside the radiance, which multiplies them. A DomeLight_1's `poleAxis` (Z, or
"scene" on a Z-up stage) turns the dome so that its top pole is +Z before its transform.
A texture that cannot be read is warned about (prim and file) and the light emits its
constant colour, as UsdLux says of a light without one.

Not supported (warned about when authored): light filters and shaping, light and shadow
linking, PortalLight, GeometryLight and plugin lights.

Lights inside point-instancer prototypes become one core light per instance
(`LightAdapter.place`, called by instancers.py). A stage with no light of any kind can be
lit by the default rig (`default_light_rig`, docs/lights.md), added with the same sink
calls.

Between frames, a light whose inputs or transform vary is re-read and replaced with
`set_light`; nothing about a light needs a rebuild. A time-sampled `texture:file` is
resolved at each frame; a reader keeps its last image, so a file is read again only when
the path (or the file's modification time) changes.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from tessera.renderer import sandbox
from tessera.renderer._usd import Usd, UsdGeom, UsdLux
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate import light_textures
from tessera.renderer.delegate.records import LightDesc
from tessera.renderer.delegate.sync import SyncContext, UpdateStats

_KINDS: list[tuple[type, str]] = [
    (UsdLux.DistantLight, "distant"),
    (UsdLux.SphereLight, "sphere"),
    (UsdLux.RectLight, "rect"),
    (UsdLux.DiskLight, "disk"),
    (UsdLux.CylinderLight, "cylinder"),
    (UsdLux.DomeLight, "dome"),
]
if hasattr(UsdLux, "DomeLight_1"):
    _KINDS.append((UsdLux.DomeLight_1, "dome"))

UNSUPPORTED_LIGHTS = ("PortalLight", "GeometryLight", "PluginLight", "MeshLight")

# DomeLight_1 poleAxis Z (UsdLux): the dome's +Y pole turned to +Z and its longitude 0
# (+Z) to -Y, applied to the dome before its transform (row vectors: R @ world).
POLE_Z = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])


def light_kind(prim: Usd.Prim) -> str | None:
    for schema, kind in _KINDS:
        if prim.IsA(schema):
            return kind
    return None


def is_light(prim: Usd.Prim) -> bool:
    return prim.HasAPI(UsdLux.LightAPI) or light_kind(prim) is not None


def _value(attr: Usd.Attribute, time: Usd.TimeCode, default):
    value = attr.Get(time) if attr else None
    return default if value is None else value


# The default light rig (docs/lights.md): a white dome and a key light, for stages that
# ship without lights. The key is a normalized sun-sized distant light whose intensity is
# its illuminance: pi, so a white Lambertian card facing it reflects radiance 1 and a
# 0.18 card 0.18. The dome adds irradiance pi x 0.5 to any unshadowed side, so a 0.18 card
# facing the key reads 0.18 x (1 + 0.5) = 0.27.
DEFAULT_KEY_ILLUMINANCE = np.pi
DEFAULT_KEY_ANGLE = 0.53  # degrees: UsdLuxDistantLight's fallback, the sun's diameter
DEFAULT_DOME_RADIANCE = 0.5
# Towards the key, for a Y-up stage: 45 degrees above the horizon and 45 degrees to the
# left of the stage's front (+Z, where the default camera stands).
DEFAULT_KEY_DIRECTION_Y_UP = (-0.5, np.sqrt(0.5), 0.5)


def default_light_rig(up_axis: str) -> list[LightDesc]:
    """The default rig's dome and key, in the stage's up axis (for Z-up the front is -Y,
    as for the default camera, renderer/delegate/camera.py)."""
    towards_key = np.array(DEFAULT_KEY_DIRECTION_Y_UP)
    up = np.array([0.0, 1.0, 0.0])
    if up_axis == "Z":
        towards_key = np.array([towards_key[0], -towards_key[2], towards_key[1]])
        up = np.array([0.0, 0.0, 1.0])
    # A distant light shines along its -Z: its +Z row points at the key.
    x = np.cross(up, towards_key)
    x /= np.linalg.norm(x)
    key_xform = np.eye(4)
    key_xform[:3, :3] = [x, np.cross(towards_key, x), towards_key]
    dome = LightDesc(kind="dome", xform=np.eye(4), radiance=(DEFAULT_DOME_RADIANCE,) * 3,
                     camera_visible=False)
    key = LightDesc(kind="distant", xform=key_xform, radiance=(DEFAULT_KEY_ILLUMINANCE,) * 3,
                    normalize=True, angle=DEFAULT_KEY_ANGLE)
    return [dome, key]


@dataclass
class LightReading:
    desc: LightDesc
    warnings: list[str] = field(default_factory=list)


class LightReader:
    """One UsdLux light prim."""

    def __init__(self, prim: Usd.Prim, color: ColorManager):
        self.prim = prim
        self.kind = light_kind(prim)
        self.api = UsdLux.LightAPI(prim)
        self.color = color
        # The last texture read: (resolved path, mtime, format) -> image or error message.
        self._texture_key: tuple | None = None
        self._texture: light_textures.LightTexture | str | None = None

    def attributes(self) -> list[Usd.Attribute]:
        """Every attribute the light's description depends on (for change tracking)."""
        return [a for a in self.prim.GetAttributes() if a.GetName().startswith("inputs:")
                or a.GetName().startswith("tessera:light:") or a.GetName() == "treatAsPoint"]

    def time_varying(self) -> bool:
        return any(a.ValueMightBeTimeVarying() for a in self.attributes())

    def radiance(self, time: Usd.TimeCode) -> tuple[float, float, float]:
        api = self.api
        color_attr = api.GetColorAttr()
        color = self.color.attribute_color(color_attr, _value(color_attr, time, (1.0, 1.0, 1.0)))
        intensity = float(_value(api.GetIntensityAttr(), time, 1.0))
        exposure = float(_value(api.GetExposureAttr(), time, 0.0))
        scale = intensity * 2.0 ** exposure
        tint = (1.0, 1.0, 1.0)
        if bool(_value(api.GetEnableColorTemperatureAttr(), time, False)):
            tint = self.color.blackbody(float(_value(api.GetColorTemperatureAttr(), time, 6500.0)))
        return (color[0] * tint[0] * scale, color[1] * tint[1] * scale,
                color[2] * tint[2] * scale)

    def read(self, time: Usd.TimeCode, world: np.ndarray, prim_id: int) -> LightReading:
        if self.kind is None:
            raise ValueError(f"{self.prim.GetTypeName()} is not a supported light")
        api = self.api
        warnings: list[str] = []
        prim = self.prim
        desc = LightDesc(
            kind=self.kind,
            xform=np.asarray(world, dtype=np.float64),
            radiance=self.radiance(time),
            normalize=bool(_value(api.GetNormalizeAttr(), time, False)),
            diffuse=float(_value(api.GetDiffuseAttr(), time, 1.0)),
            specular=float(_value(api.GetSpecularAttr(), time, 1.0)),
            prim_id=prim_id,
        )
        visible_attr = prim.GetAttribute("tessera:light:cameraVisible")
        if self.kind == "dome":
            # The dome is the background: visible unless the user says otherwise.
            desc.camera_visible = (bool(visible_attr.Get(time))
                                   if visible_attr and visible_attr.HasAuthoredValue() else True)
        else:
            desc.camera_visible = bool(_value(visible_attr, time, False))
        if self.kind == "distant":
            desc.angle = float(_value(UsdLux.DistantLight(prim).GetAngleAttr(), time, 0.53))
        elif self.kind == "sphere":
            light = UsdLux.SphereLight(prim)
            desc.radius = float(_value(light.GetRadiusAttr(), time, 0.5))
            desc.treat_as_point = bool(_value(light.GetTreatAsPointAttr(), time, False))
        elif self.kind == "rect":
            light = UsdLux.RectLight(prim)
            desc.width = float(_value(light.GetWidthAttr(), time, 1.0))
            desc.height = float(_value(light.GetHeightAttr(), time, 1.0))
            desc.texture = self.texture(light.GetTextureFileAttr(), time, None, warnings)
        elif self.kind == "disk":
            desc.radius = float(_value(UsdLux.DiskLight(prim).GetRadiusAttr(), time, 0.5))
        elif self.kind == "cylinder":
            light = UsdLux.CylinderLight(prim)
            desc.radius = float(_value(light.GetRadiusAttr(), time, 0.5))
            desc.length = float(_value(light.GetLengthAttr(), time, 1.0))
            if bool(_value(light.GetTreatAsLineAttr(), time, False)):
                desc.treat_as_point = True  # the core's degenerate-shape flag: a line
        elif self.kind == "dome":
            fmt = str(_value(prim.GetAttribute("inputs:texture:format"), time, "automatic"))
            desc.texture = self.texture(prim.GetAttribute("inputs:texture:file"), time, fmt, warnings)
            if self.pole_axis() == "Z":
                desc.xform = POLE_Z @ desc.xform
        if list(api.GetFiltersRel().GetForwardedTargets()):
            warnings.append("light filters are not supported; ignored")
        if any(a.GetName().startswith(("inputs:shaping:", "shaping:")) and a.HasAuthoredValue()
               for a in prim.GetAttributes()):
            warnings.append("light shaping (cone, focus, IES) is not supported; ignored")
        return LightReading(desc, warnings)

    def pole_axis(self) -> str:
        """The dome's top pole: "Y" for a DomeLight; a DomeLight_1's `poleAxis`, "scene"
        meaning the stage's up axis."""
        if self.prim.GetTypeName() != "DomeLight_1":
            return "Y"
        axis = str(_value(self.prim.GetAttribute("poleAxis"), Usd.TimeCode.Default(), "scene"))
        if axis == "scene":
            axis = str(UsdGeom.GetStageUpAxis(self.prim.GetStage()))
        return "Z" if axis == "Z" else "Y"

    def texture(self, attr: Usd.Attribute, time: Usd.TimeCode, fmt: str | None,
                warnings: list[str]):
        """The light's `texture:file` image for the core (float32 (H, W, 3), a dome's in
        lat-long), or None: nothing authored, or a file that cannot be used (warned)."""
        paths = light_textures.asset_path(attr, time)
        if paths is None:
            return None
        authored, resolved = paths
        if not resolved:
            warnings.append(f"texture:file {authored} cannot be resolved (no such file); "
                            "the light emits its constant color")
            return None
        # The job's asset roots first (renderer/sandbox.py): nothing outside them is looked at.
        resolved = sandbox.check_readable(resolved, what=f"texture:file of {self.prim.GetPath()}")
        try:
            mtime = os.path.getmtime(resolved) if os.path.isfile(resolved) else None
        except OSError:
            mtime = None
        key = (resolved, mtime, fmt, self.color.rendering_space)
        if key != self._texture_key:
            try:
                self._texture = light_textures.load(attr, resolved, self.color, fmt)
            except (light_textures.LightTextureError, RuntimeError, ValueError, OSError) as error:
                self._texture = str(error)
            self._texture_key = key
        if isinstance(self._texture, str):
            warnings.append(f"texture:file {authored} cannot be used ({self._texture}); "
                            "the light emits its constant color")
            return None
        warnings.extend(self._texture.notes)
        return self._texture.rgb


@dataclass
class LightRecord:
    light_id: int
    reader: LightReader
    prim_id: int
    varies: bool  # the light's inputs, or its prim's transform for an authored light
    placement: np.ndarray | None = None  # light to world of an instanced light, else None
    moved: bool = False  # a new placement the core does not have yet


class LightAdapter:
    """UsdLux lights of one core scene (a PrimAdapter, renderer/delegate/sync.py), the
    authored ones and those a point instancer places (instancers.py)."""

    def __init__(self, context: SyncContext):
        self.context = context
        self.records: list[LightRecord] = []
        self._instanced: dict[int, LightRecord] = {}  # by light id

    @staticmethod
    def accepts(prim: Usd.Prim) -> bool:
        return is_light(prim)

    def populate(self, prim: Usd.Prim, time: Usd.TimeCode) -> None:
        ctx = self.context
        reader = self.reader(prim)
        if reader is None:
            return
        prim_id = ctx.prim_id(str(prim.GetPath()))
        light_id = ctx.sink.add_light(self._read(reader, time, ctx.world(prim), prim_id))
        self.records.append(LightRecord(light_id, reader, prim_id,
                                        reader.time_varying() or ctx.xform_varies(prim)))

    def reader(self, prim: Usd.Prim) -> LightReader | None:
        """The reader of a light prim; None for a light type the core has not (counted
        in SyncContext.unsupported)."""
        reader = LightReader(prim, self.context.color)
        if reader.kind is None:
            self.context.unsupported[str(prim.GetTypeName()) or "LightAPI prim"] += 1
            return None
        return reader

    def _read(self, reader: LightReader, time: Usd.TimeCode, world: np.ndarray,
              prim_id: int) -> LightDesc:
        reading = reader.read(time, world, prim_id)
        for warning in reading.warnings:
            self.context.problem(warning, str(reader.prim.GetPath()))
        return reading.desc

    def place(self, reader: LightReader, placements: np.ndarray, prim_id: int,
              time: Usd.TimeCode) -> list[int]:
        """One core light per placement (light to world, (N, 4, 4)) of a light inside a
        point instancer's prototype: the prim is read once, the placement replaces its
        transform."""
        desc = self._read(reader, time, np.eye(4), prim_id)
        ids = []
        for placement in placements:
            # desc.xform is the light's own turn (a DomeLight_1's pole axis) or identity.
            light_id = self.context.sink.add_light(dataclasses.replace(desc, xform=desc.xform @ placement))
            record = LightRecord(light_id, reader, prim_id, reader.time_varying(), placement)
            self.records.append(record)
            self._instanced[light_id] = record
            ids.append(light_id)
        return ids

    def move(self, light_ids: list[int], placements: np.ndarray) -> None:
        """New placements of instanced lights (the instancer moved its instances); the core
        gets them in `update`, which runs after the instancers'."""
        for light_id, placement in zip(light_ids, placements):
            record = self._instanced[light_id]
            if not np.array_equal(record.placement, placement):
                record.placement, record.moved = placement, True

    def add_default_rig(self) -> None:
        """The default light rig, through the same sink calls as authored lights."""
        up_axis = str(UsdGeom.GetStageUpAxis(self.context.stage))
        for desc in default_light_rig(up_axis):
            self.context.sink.add_light(desc)

    def time_varying(self) -> bool:
        return any(light.varies for light in self.records)

    def update(self, time: Usd.TimeCode, stats: UpdateStats) -> None:
        ctx = self.context
        for light in self.records:
            if not (light.varies or light.moved):
                continue
            world = ctx.world(light.reader.prim) if light.placement is None else light.placement
            reading = light.reader.read(time, world, light.prim_id)
            for warning in reading.warnings:
                ctx.problem(warning, str(light.reader.prim.GetPath()))
            ctx.sink.set_light(light.light_id, reading.desc)
            light.moved = False
            stats.lights_updated += 1
