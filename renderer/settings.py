"""UsdRender settings: what to render, at which size, into which files.

Reads the RenderSettings prim (explicit path, else the stage's `renderSettingsPrimPath`,
else the first RenderSettings prim under /Render, else the first in the stage), its
RenderProducts and their RenderVars, and the `tessera:*` renderer settings declared by
the schema plugin in schemas/tessera. A stage with no settings gets sensible defaults:
one product `<stage name>.$F4.exr` with a float RGBA color layer, 1280 pixels wide with
the camera's aspect ratio.

Values a RenderProduct authors itself (resolution, camera, pixelAspectRatio,
dataWindowNDC, aspectRatioConformPolicy) override the RenderSettings' ones, as
UsdRenderSettingsBase specifies.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from tessera.renderer._usd import Sdf, Usd, UsdRender
from tessera.renderer.errors import PrimProblem, SceneError

# Defaults of the tessera:* settings; schemas/tessera/generatedSchema.usda declares the
# same fallbacks (tests/settings checks they agree).
TESSERA_DEFAULTS: dict[str, object] = {
    "tessera:samples": 64,
    "tessera:maxDepth": 8,
    "tessera:rouletteDepth": 3,
    "tessera:clampIndirect": 0.0,
    "tessera:seed": 0,
    "tessera:pixelFilter": "gaussian",
    "tessera:pixelFilterWidth": 2.0,
    "tessera:compression": "zip",
    "tessera:subdivisionLevel": 0,
    "tessera:textureCacheMemory": 1024.0,  # MB, OIIO TextureSystem's own default
}
PIXEL_FILTERS = ("gaussian", "blackman-harris", "box")
EXR_COMPRESSIONS = (
    "none", "rle", "zips", "zip", "piz", "pxr24", "b44", "b44a", "dwaa", "dwab", "htj2k",
)
CONFORM_POLICIES = (
    "expandAperture", "cropAperture", "adjustApertureWidth", "adjustApertureHeight",
    "adjustPixelAspectRatio",
)
DEFAULT_WIDTH = 1280  # no RenderSettings at all: width, height from the camera's aspect

# RenderVar sourceName (raw / intrinsic) -> the core's AOV name. Hydra's and the common
# renderer spellings are accepted so that stages written for other delegates render.
AOV_SOURCES: dict[str, str] = {
    "color": "color", "ci": "color", "c": "color", "rgba": "color", "beauty": "color",
    "alpha": "alpha", "a": "alpha",
    "depth": "depth", "z": "depth",
    "normal": "normal", "n": "normal", "nw": "normal", "normals": "normal",
    "position": "position", "p": "position", "pw": "position",
    "albedo": "albedo",
    "primid": "primId", "id": "primId",
    "instanceid": "instanceId",
    "samplecount": "sampleCount", "samples": "sampleCount",
    "emission": "emission", "direct": "direct", "indirect": "indirect",
    "volume": "volume",
}
# Light path expressions that mean "all light reaching the camera": the beauty.
BEAUTY_LPES = {"c.*", "c.*[<l.>o]", "c[<l.>o]", "c.*<l.>", "c.*l", "c.*[lo]"}
# Natural channel count of each AOV the core produces.
AOV_COMPONENTS: dict[str, int] = {
    "color": 4, "alpha": 1, "depth": 1, "normal": 3, "position": 3, "albedo": 3,
    "primId": 1, "instanceId": 1, "sampleCount": 1, "emission": 3, "direct": 3, "indirect": 3,
    "volume": 3,
}
# What kind of values an AOV holds, which decides its EXR channel suffixes.
AOV_KIND: dict[str, str] = {
    "color": "color", "alpha": "scalar", "depth": "depth", "normal": "vector",
    "position": "vector", "albedo": "color", "primId": "scalar", "instanceId": "scalar",
    "sampleCount": "scalar", "emission": "color", "direct": "color", "indirect": "color",
    "volume": "color",
}


@dataclass(frozen=True)
class DataType:
    """A RenderVar dataType token decoded: channel count and storage."""

    token: str
    components: int
    half: bool
    integer: bool


_DATA_TYPE = re.compile(
    r"^(color|float|half|double|point|normal|vector|texCoord|int|uint|int64|uint64)([2-4]?)([fhd]?)$"
)


def parse_data_type(token: str) -> DataType:
    """`color3f`, `color4h`, `float`, `half`, `float3`, `normal3f`, `int`... (Sdf value
    type names, as UsdRenderVar.dataType takes them)."""
    t = str(token).strip()
    match = _DATA_TYPE.match(t)
    if not match:
        raise ValueError(f"unsupported RenderVar dataType {token!r}")
    name, digits, suffix = match.groups()
    integer = name in ("int", "uint", "int64", "uint64")
    if integer and suffix:
        raise ValueError(f"unsupported RenderVar dataType {token!r}")
    # Role types (color, point, normal, vector, texCoord) need their precision suffix.
    if name in ("color", "point", "normal", "vector", "texCoord") and not (digits and suffix):
        raise ValueError(f"unsupported RenderVar dataType {token!r}")
    if name in ("float", "half", "double") and suffix:
        raise ValueError(f"unsupported RenderVar dataType {token!r}")
    half = name == "half" or suffix == "h"
    return DataType(t, int(digits) if digits else 1, half, integer)


@dataclass
class RenderVarSpec:
    """One AOV of a product. `layer` names its channels in the EXR."""

    path: str | None
    layer: str
    source_name: str
    source_type: str
    data_type: DataType
    aov: str

    @property
    def components(self) -> int:
        return min(self.data_type.components, AOV_COMPONENTS[self.aov])


@dataclass
class ViewSpec:
    """Camera and raster of a render; products with equal views share one render."""

    camera_path: str | None
    resolution: tuple[int, int] | None  # None: DEFAULT_WIDTH and the camera's aspect
    pixel_aspect: float
    data_window_ndc: tuple[float, float, float, float]
    conform_policy: str
    disable_depth_of_field: bool


@dataclass
class RenderProductSpec:
    path: str | None
    name: str  # productName as authored: may hold frame tokens
    product_type: str
    vars: list[RenderVarSpec]
    view: ViewSpec
    compression: str


@dataclass
class RenderSpec:
    """Everything UsdRender (and the tessera:* settings) say about a render."""

    settings_path: str | None
    view: ViewSpec
    products: list[RenderProductSpec]
    included_purposes: list[str]
    material_binding_purposes: list[str]
    rendering_color_space: str | None
    samples: int
    max_depth: int
    seed: int
    pixel_filter: str
    pixel_filter_width: float
    compression: str
    subdivision_level: int = 0
    clamp_indirect: float = 0.0  # 0: off
    roulette_depth: int = 3  # first bounce at which Russian roulette may end a path
    texture_cache_memory: float = 1024.0  # MB of texture tiles (tessera:textureCacheMemory)
    problems: list[PrimProblem] = field(default_factory=list)


def _get(attr: Usd.Attribute, time: Usd.TimeCode, default=None):
    if not attr or not attr.IsValid():
        return default
    value = attr.Get(time)
    return default if value is None else value


def _tessera(prim: Usd.Prim, name: str, time: Usd.TimeCode):
    """A tessera:* value: authored, else the schema fallback, else our default (the
    latter only when the schema plugin failed to load)."""
    return _get(prim.GetAttribute(name), time, TESSERA_DEFAULTS[name])


def find_settings_prim(stage: Usd.Stage, path: str | None, file: str) -> Usd.Prim | None:
    """The RenderSettings prim to use, or None when the stage has none."""
    if path:
        prim = stage.GetPrimAtPath(path) if Sdf.Path.IsValidPathString(path) else None
        if not prim:
            raise SceneError("render settings prim not found", file=file, prim=path)
        if not prim.IsA(UsdRender.Settings):
            raise SceneError(
                f"not a RenderSettings prim (it is a {prim.GetTypeName() or 'typeless prim'})",
                file=file, prim=path,
            )
        return prim
    staged = UsdRender.Settings.GetStageRenderSettings(stage)
    if staged:
        return staged.GetPrim()
    meta = stage.GetMetadata("renderSettingsPrimPath")
    if meta:
        raise SceneError(
            "the stage's renderSettingsPrimPath names no RenderSettings prim", file=file, prim=meta
        )
    candidates = []
    render_root = stage.GetPrimAtPath("/Render")
    roots = [render_root] if render_root else []
    roots.append(stage.GetPseudoRoot())
    for root in roots:
        for prim in Usd.PrimRange(root):
            if prim.IsA(UsdRender.Settings):
                candidates.append(prim)
                break
        if candidates:
            break
    return candidates[0] if candidates else None


def _view(base: Usd.Prim | None, parent: ViewSpec | None, time: Usd.TimeCode) -> ViewSpec:
    """ViewSpec of a RenderSettingsBase prim: authored values, else the parent's (for a
    product), else the schema's fallbacks."""
    if base is None:
        return ViewSpec(None, None, 1.0, (0.0, 0.0, 1.0, 1.0), "expandAperture", False)
    schema = UsdRender.SettingsBase(base)

    def pick(attr: Usd.Attribute, parent_value):
        if parent is not None and not attr.HasAuthoredValue():
            return parent_value
        return _get(attr, time, parent_value)

    targets = schema.GetCameraRel().GetForwardedTargets()
    camera = str(targets[0]) if targets else (parent.camera_path if parent else None)
    res = pick(schema.GetResolutionAttr(), parent.resolution if parent else None)
    resolution = (int(res[0]), int(res[1])) if res is not None else None
    ndc = pick(schema.GetDataWindowNDCAttr(), parent.data_window_ndc if parent else None)
    return ViewSpec(
        camera_path=camera,
        resolution=resolution,
        pixel_aspect=float(pick(schema.GetPixelAspectRatioAttr(), parent.pixel_aspect if parent else 1.0)),
        data_window_ndc=tuple(float(v) for v in ndc) if ndc is not None else (0.0, 0.0, 1.0, 1.0),
        conform_policy=str(pick(schema.GetAspectRatioConformPolicyAttr(),
                                parent.conform_policy if parent else "expandAperture")),
        disable_depth_of_field=bool(pick(schema.GetDisableDepthOfFieldAttr(),
                                         parent.disable_depth_of_field if parent else False)),
    )


def _aov_for(source_name: str, source_type: str) -> str | None:
    key = source_name.strip().lower()
    if source_type in ("raw", "intrinsic", ""):
        return AOV_SOURCES.get(key)
    if source_type == "lpe":
        return "color" if key.replace(" ", "") in BEAUTY_LPES else None
    return None  # primvar and unknown source types: not produced yet


def read_render_var(prim: Usd.Prim, file: str, time: Usd.TimeCode) -> RenderVarSpec:
    var = UsdRender.Var(prim)
    source_name = str(_get(var.GetSourceNameAttr(), time, "") or prim.GetName())
    source_type = str(_get(var.GetSourceTypeAttr(), time, "raw"))
    token = str(_get(var.GetDataTypeAttr(), time, "color3f"))
    try:
        data_type = parse_data_type(token)
    except ValueError as error:
        raise SceneError(str(error), file=file, prim=str(prim.GetPath())) from error
    aov = _aov_for(source_name, source_type)
    if aov is None:
        raise SceneError(
            f"RenderVar source {source_name!r} (sourceType {source_type!r}) is not an AOV "
            f"Tessera produces; see docs/aovs.md",
            file=file, prim=str(prim.GetPath()),
        )
    # husk's and Karma's convention for naming the EXR layer of a var.
    layer = _get(prim.GetAttribute("driver:parameters:aov:name"), time, None) or prim.GetName()
    return RenderVarSpec(str(prim.GetPath()), str(layer), source_name, source_type, data_type, aov)


def default_product(stage_file: str, view: ViewSpec, compression: str) -> RenderProductSpec:
    stem = Path(stage_file).stem or "render"
    color = RenderVarSpec(None, "color", "color", "raw", parse_data_type("color4f"), "color")
    return RenderProductSpec(None, f"{stem}.$F4.exr", "raster", [color], view, compression)


def read_render_spec(
    stage: Usd.Stage, file: str, settings_path: str | None = None,
    time: Usd.TimeCode | None = None,
) -> RenderSpec:
    """The RenderSpec of a stage; raises SceneError for settings that cannot render.

    Problems with one product or var (a var of an unsupported source, a product of an
    unsupported type) do not stop the render: they are left out and reported in
    `problems` as skipped, so the rest renders and the exit code says partial.
    """
    time = Usd.TimeCode.Default() if time is None else time
    prim = find_settings_prim(stage, settings_path, file)
    problems: list[PrimProblem] = []
    view = _view(prim, None, time)
    if prim is None:
        compression = str(TESSERA_DEFAULTS["tessera:compression"])
        return RenderSpec(
            settings_path=None, view=view,
            products=[default_product(file, view, compression)],
            included_purposes=["default", "render"],
            material_binding_purposes=["full", ""],
            rendering_color_space=None,
            samples=int(TESSERA_DEFAULTS["tessera:samples"]),
            max_depth=int(TESSERA_DEFAULTS["tessera:maxDepth"]),
            seed=int(TESSERA_DEFAULTS["tessera:seed"]),
            pixel_filter=str(TESSERA_DEFAULTS["tessera:pixelFilter"]),
            pixel_filter_width=float(TESSERA_DEFAULTS["tessera:pixelFilterWidth"]),
            compression=compression,
        )
    settings = UsdRender.Settings(prim)
    where = str(prim.GetPath())
    compression = str(_tessera(prim, "tessera:compression", time))
    if compression not in EXR_COMPRESSIONS:
        raise SceneError(f"unknown tessera:compression {compression!r}", file=file, prim=where)
    pixel_filter = str(_tessera(prim, "tessera:pixelFilter", time))
    if pixel_filter not in PIXEL_FILTERS:
        raise SceneError(
            f"unknown tessera:pixelFilter {pixel_filter!r}; use one of {', '.join(PIXEL_FILTERS)}",
            file=file, prim=where,
        )
    products: list[RenderProductSpec] = []
    for target in settings.GetProductsRel().GetForwardedTargets():
        product_prim = stage.GetPrimAtPath(target)
        if not product_prim or not product_prim.IsA(UsdRender.Product):
            raise SceneError(
                "RenderSettings.products targets a prim that is not a RenderProduct",
                file=file, prim=str(target),
            )
        product = UsdRender.Product(product_prim)
        product_type = str(_get(product.GetProductTypeAttr(), time, "raster"))
        if product_type != "raster":
            problems.append(PrimProblem(
                f"productType {product_type!r} is not supported (only 'raster'); product skipped",
                file, str(target), skipped=True))
            continue
        vars_: list[RenderVarSpec] = []
        for var_target in product.GetOrderedVarsRel().GetForwardedTargets():
            var_prim = stage.GetPrimAtPath(var_target)
            if not var_prim or not var_prim.IsA(UsdRender.Var):
                raise SceneError(
                    "RenderProduct.orderedVars targets a prim that is not a RenderVar",
                    file=file, prim=str(var_target),
                )
            try:
                vars_.append(read_render_var(var_prim, file, time))
            except SceneError as error:
                problems.append(PrimProblem(error.message + "; var skipped", file,
                                            str(var_target), skipped=True))
        if not vars_:
            if product.GetOrderedVarsRel().GetForwardedTargets():
                problems.append(PrimProblem("no renderable RenderVar left; product skipped",
                                            file, str(target), skipped=True))
                continue
            # A product with no vars: the beauty, as renderers commonly do.
            vars_.append(RenderVarSpec(None, "color", "color", "raw",
                                       parse_data_type("color4f"), "color"))
        name = str(_get(product.GetProductNameAttr(), time, "") or "")
        if not name:
            name = f"{product_prim.GetName()}.$F4.exr"
        own_compression = str(_get(product_prim.GetAttribute("tessera:compression"), time, "") or "")
        own_compression = own_compression or str(
            _get(product_prim.GetAttribute("driver:parameters:OpenEXR:compression"), time, "") or "")
        if own_compression and own_compression not in EXR_COMPRESSIONS:
            raise SceneError(f"unknown EXR compression {own_compression!r}", file=file,
                             prim=str(target))
        products.append(RenderProductSpec(
            str(target), name, product_type, vars_, _view(product_prim, view, time),
            own_compression or compression,
        ))
    if not products and not settings.GetProductsRel().GetForwardedTargets():
        products.append(default_product(file, view, compression))
    if not products:
        raise SceneError("no RenderProduct of the settings can be rendered", file=file, prim=where)
    purposes = _get(settings.GetIncludedPurposesAttr(), time, ["default", "render"])
    binding = _get(settings.GetMaterialBindingPurposesAttr(), time, ["full", ""])
    space = _get(settings.GetRenderingColorSpaceAttr(), time, None)
    spec = RenderSpec(
        settings_path=where, view=view, products=products,
        included_purposes=[str(p) for p in purposes],
        material_binding_purposes=[str(p) for p in binding],
        rendering_color_space=str(space) if space else None,
        samples=int(_tessera(prim, "tessera:samples", time)),
        max_depth=int(_tessera(prim, "tessera:maxDepth", time)),
        seed=int(_tessera(prim, "tessera:seed", time)),
        pixel_filter=pixel_filter,
        pixel_filter_width=float(_tessera(prim, "tessera:pixelFilterWidth", time)),
        compression=compression,
        subdivision_level=int(_tessera(prim, "tessera:subdivisionLevel", time)),
        clamp_indirect=float(_tessera(prim, "tessera:clampIndirect", time)),
        roulette_depth=int(_tessera(prim, "tessera:rouletteDepth", time)),
        texture_cache_memory=float(_tessera(prim, "tessera:textureCacheMemory", time)),
        problems=problems,
    )
    _validate(spec, file)
    return spec


def _validate(spec: RenderSpec, file: str) -> None:
    where = spec.settings_path
    if spec.samples < 1:
        raise SceneError(f"tessera:samples must be at least 1, not {spec.samples}", file=file, prim=where)
    if spec.max_depth < 0:
        raise SceneError(f"tessera:maxDepth must not be negative ({spec.max_depth})", file=file, prim=where)
    if not 0 <= spec.subdivision_level <= 4:
        raise SceneError(f"tessera:subdivisionLevel must be 0 to 4, not {spec.subdivision_level}",
                         file=file, prim=where)
    if not spec.pixel_filter_width > 0:
        raise SceneError("tessera:pixelFilterWidth must be positive", file=file, prim=where)
    if spec.roulette_depth < 1:
        raise SceneError(f"tessera:rouletteDepth must be at least 1, not {spec.roulette_depth}",
                         file=file, prim=where)
    if not spec.texture_cache_memory > 0:
        raise SceneError(f"tessera:textureCacheMemory must be a positive number of MB, not "
                         f"{spec.texture_cache_memory}", file=file, prim=where)
    if not spec.clamp_indirect >= 0:
        raise SceneError(f"tessera:clampIndirect must be 0 (off) or positive, not {spec.clamp_indirect}",
                         file=file, prim=where)
    for product in spec.products:
        view = product.view
        if view.resolution is not None and (view.resolution[0] < 1 or view.resolution[1] < 1):
            raise SceneError(f"resolution {view.resolution} is empty", file=file,
                             prim=product.path or where)
        if not view.pixel_aspect > 0:
            raise SceneError("pixelAspectRatio must be positive", file=file, prim=product.path or where)
        x0, y0, x1, y1 = view.data_window_ndc
        if not (x1 > x0 and y1 > y0):
            raise SceneError(f"dataWindowNDC {view.data_window_ndc} is empty", file=file,
                             prim=product.path or where)
        if view.conform_policy not in CONFORM_POLICIES:
            raise SceneError(f"unknown aspectRatioConformPolicy {view.conform_policy!r}",
                             file=file, prim=product.path or where)
        layers = [v.layer for v in product.vars]
        if len(set(layers)) != len(layers):
            raise SceneError("two RenderVars of the product have the same name", file=file,
                             prim=product.path or where)


def with_overrides(
    spec: RenderSpec, *, camera: str | None = None, resolution: tuple[int, int] | None = None,
    samples: int | None = None, seed: int | None = None, max_depth: int | None = None,
) -> RenderSpec:
    """The spec with command-line / API overrides applied to it and every product."""
    def view(v: ViewSpec) -> ViewSpec:
        return dataclasses.replace(
            v, camera_path=camera or v.camera_path, resolution=resolution or v.resolution)

    products = [dataclasses.replace(p, view=view(p.view)) for p in spec.products]
    return dataclasses.replace(
        spec, view=view(spec.view), products=products,
        samples=samples if samples is not None else spec.samples,
        seed=seed if seed is not None else spec.seed,
        max_depth=max_depth if max_depth is not None else spec.max_depth,
    )


def data_window_pixels(
    ndc: tuple[float, float, float, float], width: int, height: int
) -> tuple[int, int, int, int]:
    """dataWindowNDC -> the half-open pixel window (x0, y0, x1, y1), y down from the top.

    NDC (0,0) is the bottom-left of the aperture, (1,1) the top-right (UsdRender). A
    pixel belongs to the window when its center lies inside it, so adjacent windows
    tile the image without overlap.
    """
    xmin, ymin, xmax, ymax = ndc
    x0 = math.ceil(xmin * width - 0.5)
    x1 = math.ceil(xmax * width - 0.5)
    y0 = math.ceil((1.0 - ymax) * height - 0.5)
    y1 = math.ceil((1.0 - ymin) * height - 0.5)
    return (x0, y0, x1, y1)
