"""UsdShade materials: binding resolution, and the UsdPreviewSurface of a material
compiled into constants plus a shading program (renderer/delegate/shading).

Binding: the RenderSettings' `materialBindingPurposes` are tried in order (`full`,
`preview`, and `""` or `"allPurpose"` for the allPurpose binding); each purpose takes only
bindings of that purpose (an allPurpose binding counts only where allPurpose is listed),
so the list means exactly what UsdRender says. GeomSubsets of family `materialBind` give
per-face materials.

Surface: the material's `mtlx` surface output when it has one (a MaterialX node
definition, ND_..., compiled by shading/mtlx_network.py), else its `surface` output for
the `tessera` render context, else the universal one. A UsdPreviewSurface is compiled
by shading/network.py: unconnected inputs become MaterialDesc constants (through
interface connections, colours converted), inputs driven by UsdUVTexture /
UsdPrimvarReader_* / UsdTransform2d networks become a ShadingProgramDesc the core
evaluates per shading point. A UsdPrimvarReader of
`displayColor` straight into diffuseColor uses the mesh's vertex colours instead. Any
other surface shader is replaced by the displayColor fallback material, with a warning
naming the prim.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tessera.renderer._usd import Usd, UsdGeom, UsdShade
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.mtlx import stdlib
from tessera.renderer.delegate.records import MaterialDesc
from tessera.renderer.delegate.shading.mtlx_network import MtlxCompiler
from tessera.renderer.delegate.shading.network import NetworkCompiler
from tessera.renderer.delegate.shading.program import ShadingProgramDesc
from tessera.renderer.delegate.shading.textures import TexturePreparer

RENDER_CONTEXT = "tessera"
MTLX_CONTEXT = "mtlx"


SURFACE_SHADERS = {"ND_UsdPreviewSurface_surfaceshader", "ND_open_pbr_surface_surfaceshader",
                   "ND_standard_surface_surfaceshader", "ND_gltf_pbr_surfaceshader",
                   "ND_surface"}


@dataclass
class ResolvedMaterial:
    """A material ready for the core, with what it needs from the mesh."""

    key: str  # cache key: USD path or a fallback's description
    desc: MaterialDesc
    path: str | None  # the USD Material prim, None for fallbacks
    warnings: list[str] = field(default_factory=list)
    time_varying: list[Usd.Attribute] = field(default_factory=list)
    program: ShadingProgramDesc | None = None
    # OpenPBR parameters (constants) of an OpenPBR surface, whose program binds OpenPBR
    # names; None for a UsdPreviewSurface (desc). The sink makes an _core.OpenPbrSurface.
    openpbr: dict[str, object] | None = None


def is_emissive(resolved: ResolvedMaterial) -> bool:
    """Whether a material may emit: a constant emission, or a program driving one."""
    bound = resolved.program.bound_inputs() if resolved.program is not None else set()
    if resolved.openpbr is not None:
        luminance = resolved.openpbr.get("emission_luminance", 0.0)
        color = resolved.openpbr.get("emission_color", (1.0, 1.0, 1.0))
        constant = isinstance(luminance, (int, float)) and luminance > 0 and max(color) > 0
        return constant or bool(bound & {"emission_luminance", "emission_color"})
    return max(resolved.desc.emissive_color) > 0 or "emissiveColor" in bound


def binding_purpose(purpose: str) -> str:
    """A `materialBindingPurposes` entry as a UsdShade material purpose. UsdShade's
    `allPurpose` token is the empty token (UsdShadeTokens->allPurpose); Houdini writes the
    token's name, `"allPurpose"`, which names no binding of its own and means the same."""
    return "" if purpose == "allPurpose" else purpose


def bound_material(prim: Usd.Prim, purposes: list[str]) -> UsdShade.Material | None:
    """The material bound to `prim` for the first purpose in `purposes` that has one.

    Each purpose is resolved by UsdShade's ComputeBoundMaterial (ancestors, collections,
    binding strength). For a named purpose it falls back to the allPurpose binding; that
    fallback counts only where `""` comes in the list, so `["full"]` ignores allPurpose
    bindings and `["preview", "full", ""]` prefers a full binding to an allPurpose one."""
    api = UsdShade.MaterialBindingAPI(prim)
    for purpose in map(binding_purpose, purposes):
        material, relationship = api.ComputeBoundMaterial(purpose or UsdShade.Tokens.allPurpose)
        if material and _relationship_purpose(relationship) == purpose:
            return material
    return None


def _relationship_purpose(relationship: Usd.Relationship) -> str:
    if not relationship:
        return ""
    if ":collection:" in relationship.GetName():
        return str(UsdShade.MaterialBindingAPI.CollectionBinding(relationship).GetMaterialPurpose())
    return str(UsdShade.MaterialBindingAPI.DirectBinding(relationship).GetMaterialPurpose())


def material_subsets(prim: Usd.Prim) -> list[UsdGeom.Subset]:
    """GeomSubsets of the `materialBind` family, when the mesh has them."""
    if not prim.IsA(UsdGeom.Imageable):
        return []
    return list(UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets())


class MaterialReader:
    """Turns USD materials into MaterialDescs and programs; one per material path."""

    def __init__(self, color: ColorManager, file: str,
                 textures: TexturePreparer | None = None):
        self.color = color
        self.file = file
        self.textures = textures or TexturePreparer(color)
        self.compiler = NetworkCompiler(color, self.textures.prepare)
        self.mtlx_compiler = MtlxCompiler(color, self.textures.prepare)
        self._cache: dict[str, ResolvedMaterial] = {}
        self.last_warning: str | None = None

    # -- fallbacks ----------------------------------------------------------------------

    def display_color_material(self, constant_color: tuple[float, float, float] | None,
                               opacity: float | None) -> ResolvedMaterial:
        """The displayColor/displayOpacity fallback: a constant color (already in the
        rendering space) or the mesh's vertex colors when `constant_color` is None."""
        desc = MaterialDesc(opacity=1.0 if opacity is None else float(opacity))
        if constant_color is None:
            desc.use_vertex_color = True
            key = f"fallback:vertex:{desc.opacity}"
        else:
            desc.diffuse_color = tuple(float(c) for c in constant_color)
            key = f"fallback:{desc.diffuse_color}:{desc.opacity}"
        return ResolvedMaterial(key, desc, None)

    # -- UsdPreviewSurface --------------------------------------------------------------

    def read(self, material: UsdShade.Material, time: Usd.TimeCode) -> ResolvedMaterial | None:
        """The material at a time; None when its surface is not a UsdPreviewSurface
        (the caller uses the fallback and reports the warning in `last_warning`)."""
        path = str(material.GetPath())
        cached = self._cache.get(path)
        if cached is not None:
            return cached
        mtlx = self._mtlx_surface_shader(material)
        if mtlx is not None:
            compiled = self.mtlx_compiler.compile(material, mtlx, time)
        else:
            if self.last_warning is not None:
                return None
            shader = self._surface_shader(material)
            if shader is None:
                return None
            compiled = self.compiler.compile(material, shader, time)
        resolved = ResolvedMaterial(path, compiled.desc, path, compiled.warnings,
                                    compiled.time_varying, compiled.program, compiled.openpbr)
        self._cache[path] = resolved
        return resolved

    def _mtlx_surface_shader(self, material: UsdShade.Material) -> UsdShade.Shader | None:
        """The shader behind `outputs:mtlx:surface` when the material has one (preferred
        over the universal output, as usdview and Karma do): a MaterialX node definition
        (ND_...). Not one: None with `last_warning` set."""
        self.last_warning = None
        output = material.GetSurfaceOutput(MTLX_CONTEXT)
        if not output or not output.HasConnectedSource():
            return None
        sources, _invalid = output.GetConnectedSources()
        shader = UsdShade.Shader(sources[0].source.GetPrim()) if sources else None
        if not shader:
            self.last_warning = f"{output.GetAttr().GetPath()} connects to no shader"
            return None
        shader_id = str(shader.GetShaderId() or "")
        if stdlib.nodedef(shader_id) is None or shader_id not in SURFACE_SHADERS:
            self.last_warning = (
                f"shader {shader.GetPath()} is {shader_id or 'of no known id'!s}, not a "
                f"MaterialX surface Tessera renders ({', '.join(sorted(SURFACE_SHADERS))}); "
                "the displayColor fallback is used")
            return None
        return shader

    def _surface_shader(self, material: UsdShade.Material) -> UsdShade.Shader | None:
        self.last_warning = None
        # The tessera-context output when authored, else the universal one.
        output = material.ComputeSurfaceSource(RENDER_CONTEXT)
        shader = output[0] if output else None
        if not shader:
            self.last_warning = "material has no surface shader; the displayColor fallback is used"
            return None
        shader_id = shader.GetShaderId()
        if shader_id != "UsdPreviewSurface":
            self.last_warning = (
                f"shader {shader.GetPath()} is {shader_id or 'of no known id'!s}, not "
                "UsdPreviewSurface; the displayColor fallback is used")
            return None
        return shader
