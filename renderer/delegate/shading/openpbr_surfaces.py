"""MaterialX surface shaders onto OpenPBR Surface parameters (the core's OpenPbrSurface).

`ND_open_pbr_surface_surfaceshader` maps 1:1. `ND_standard_surface_surfaceshader` goes
through MaterialX's own translation graph (`NG_standard_surface_to_open_pbr_surface`,
libraries/bxdf/translation), evaluated here node by node. `ND_gltf_pbr_surfaceshader`
follows the glTF 2.0 specification and its KHR_materials_* extensions, parameter by
parameter. Every default comes from MaterialX's standard library (the `materialx`
package), never from a table typed here. docs/materials.md lists what maps to what.

An input driven by a node graph arrives as a `Bound` marker (any value that is not a
number, a bool or a sequence of numbers counts as one). Where the mapping passes it
through unchanged (renamed) the marker comes back under the OpenPBR name; where the
mapping computes with it, the input's default is used instead and a warning says so.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

SURFACE_NODES = {
    "ND_open_pbr_surface_surfaceshader",
    "ND_standard_surface_surfaceshader",
    "ND_gltf_pbr_surfaceshader",
}
OPENPBR_NODEDEF = "ND_open_pbr_surface_surfaceshader"
_STANDARD_TO_OPENPBR = "NG_standard_surface_to_open_pbr_surface"
# The node categories _TranslationGraph.node evaluates: all that graph uses (tested).
TRANSLATION_CATEGORIES = frozenset({"convert", "dot", "dotproduct", "extract", "ifequal", "ifgreater",
                                    "mix", "multiply", "power"})
# The geometry inputs that are vectors in tangent space in the core (normal maps): only a
# driven one means anything; a constant is MaterialX's world-space default geomprop.
GEOMETRY_VECTORS = {"geometry_normal": "normal", "geometry_coat_normal": "coat_normal", "geometry_tangent": "tangent"}
# Not honoured: the coat's anisotropy follows geometry_tangent.
UNSUPPORTED_GEOMETRY = {"geometry_coat_tangent"}


@dataclass(frozen=True)
class Bound:
    """An input driven by a node graph: `input` is the surface node's input name."""

    input: str


def is_bound(value: object) -> bool:
    if isinstance(value, Bound):
        return True
    if value is None or isinstance(value, (bool, int, float)):
        return False
    if isinstance(value, Sequence) and not isinstance(value, str):
        return not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    return True


# --- MaterialX's standard library ---------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _library() -> Any:
    import MaterialX as mx

    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    return lib


def _python_value(value: Any) -> object:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    try:
        return tuple(float(v) for v in value)
    except TypeError:
        return value


@functools.lru_cache(maxsize=None)
def nodedef_defaults(nodedef: str) -> dict[str, object]:
    """Input name -> default value of a stdlib node definition (None: no default, e.g. a
    geomprop such as Nworld)."""
    nd = _library().getNodeDef(nodedef)
    if nd is None:
        raise KeyError(f"no MaterialX node definition {nodedef}")
    out: dict[str, object] = {}
    for inp in nd.getActiveInputs():
        out[inp.getName()] = _python_value(inp.getValue()) if inp.getValueString() else None
    return out


def openpbr_defaults() -> dict[str, object]:
    """The OpenPBR parameters (without the geometry vectors) and their defaults."""
    return {
        k: v
        for k, v in nodedef_defaults(OPENPBR_NODEDEF).items()
        if k not in GEOMETRY_VECTORS and k not in UNSUPPORTED_GEOMETRY
    }


# --- the mappings -------------------------------------------------------------------------


def _with_defaults(nodedef: str, inputs: Mapping[str, object], warnings: list[str]) -> dict[str, object]:
    defaults = nodedef_defaults(nodedef)
    values = dict(defaults)
    for name, value in inputs.items():
        if name not in defaults:
            warnings.append(f"{nodedef} has no input '{name}' (ignored)")
            continue
        values[name] = value
    return values


def _constant(name: str, value: object, default: object, warnings: list[str], why: str) -> object:
    if is_bound(value):
        warnings.append(f"input '{name}' is driven by a graph, but {why}: it renders as its default {default}")
        return default
    return value


def _open_pbr(inputs: Mapping[str, object], warnings: list[str]) -> dict[str, object]:
    values = _with_defaults(OPENPBR_NODEDEF, inputs, warnings)
    for name in UNSUPPORTED_GEOMETRY:
        if is_bound(values.get(name)):
            warnings.append(f"input '{name}' is not honoured (the coat follows geometry_tangent)")
    return {
        k: v for k, v in values.items() if k not in UNSUPPORTED_GEOMETRY and (k not in GEOMETRY_VECTORS or is_bound(v))
    }


def _vec(x: object) -> tuple[float, ...] | float:
    return tuple(float(v) for v in x) if isinstance(x, tuple) else float(x)


def _binary(op, a, b):
    if isinstance(a, tuple) or isinstance(b, tuple):
        n = len(a) if isinstance(a, tuple) else len(b)
        aa = a if isinstance(a, tuple) else (a,) * n
        bb = b if isinstance(b, tuple) else (b,) * n
        return tuple(op(x, y) for x, y in zip(aa, bb))
    return op(a, b)


def _is_one(x: object) -> bool:
    return (x == 1.0) if not isinstance(x, tuple) else all(v == 1.0 for v in x)


@dataclass
class _Term:
    """A node's value with the driven inputs at their defaults; `passthrough`: the marker
    when the value is exactly one driven input (unchanged); `driven`: inputs it reads."""

    value: object
    passthrough: object = None
    driven: frozenset[str] = frozenset()


class _TranslationGraph:
    """Evaluates one of MaterialX's translation nodegraphs for constant inputs, tracking
    which outputs are exactly a driven input (1:1) and which compute with one."""

    def __init__(self, graph_name: str, values: Mapping[str, object], defaults: Mapping[str, object]):
        self.graph = _library().getNodeGraph(graph_name)
        if self.graph is None:
            raise KeyError(f"no MaterialX node graph {graph_name}")
        nd = self.graph.getNodeDef()
        self.interface = {i.getName(): _python_value(i.getValue()) for i in nd.getActiveInputs()}
        self.values = values
        self.defaults = defaults
        self.cache: dict[str, _Term] = {}

    def _interface(self, name: str) -> _Term:
        value = self.values.get(name, self.interface.get(name))
        if is_bound(value):
            default = self.defaults.get(name, self.interface.get(name))
            return _Term(default, value, frozenset({name}))
        return _Term(value)

    def _input(self, node: Any, name: str) -> _Term:
        inp = node.getInput(name)
        if inp is None:
            raise KeyError(f"node {node.getName()} has no input {name}")
        if inp.getInterfaceName():
            return self._interface(inp.getInterfaceName())
        if inp.getNodeName():
            return self.node(inp.getNodeName())
        return _Term(_python_value(inp.getValue()))

    def node(self, name: str) -> _Term:
        if name not in self.cache:
            self.cache[name] = self._evaluate(self.graph.getNode(name))
        return self.cache[name]

    def _evaluate(self, node: Any) -> _Term:
        cat = node.getCategory()
        get = functools.partial(self._input, node)
        if cat in ("dot", "convert"):
            t = get("in")
            v = t.value
            if cat == "convert" and node.getType() in ("float", "integer") and isinstance(v, bool):
                v = float(v)
            return _Term(v, t.passthrough, t.driven)
        if cat == "multiply":
            a, b = get("in1"), get("in2")
            driven = a.driven | b.driven
            through = (
                a.passthrough
                if not b.driven and _is_one(b.value)
                else (b.passthrough if not a.driven and _is_one(a.value) else None)
            )
            return _Term(_binary(lambda x, y: x * y, a.value, b.value), through, driven)
        if cat == "mix":
            fg, bg, m = get("fg"), get("bg"), get("mix")
            value = _binary(lambda f, g: f * m.value + g * (1 - m.value), fg.value, bg.value)
            through = None
            if not m.driven and m.value == 0:
                through, value = bg.passthrough, bg.value
            elif not m.driven and m.value == 1:
                through, value = fg.passthrough, fg.value
            return _Term(value, through, fg.driven | bg.driven | m.driven)
        if cat in ("ifgreater", "ifequal"):
            v1, v2, in1, in2 = get("value1"), get("value2"), get("in1"), get("in2")
            taken = in1 if ((v1.value > v2.value) if cat == "ifgreater" else (v1.value == v2.value)) else in2
            # The branch taken is exact only when the condition is a constant.
            cond_driven = v1.driven | v2.driven
            return _Term(taken.value, None if cond_driven else taken.passthrough, taken.driven | cond_driven)
        if cat == "dotproduct":
            a, b = get("in1"), get("in2")
            return _Term(float(sum(x * y for x, y in zip(a.value, b.value))), None, a.driven | b.driven)
        if cat == "power":
            a, b = get("in1"), get("in2")
            return _Term(_binary(lambda x, y: math.pow(max(x, 0.0), y), a.value, b.value), None, a.driven | b.driven)
        if cat == "extract":
            t, i = get("in"), get("index")
            return _Term(float(t.value[int(i.value)]), None, t.driven | i.driven)
        # TRANSLATION_CATEGORIES, all the graph uses in the installed MaterialX (tested); a
        # newer library's new node stops here, by name.
        raise ValueError(f"MaterialX's {_STANDARD_TO_OPENPBR} uses a '{cat}' node, which Tessera's "
                         f"evaluation of it does not know (node {node.getName()})")

    def output(self, name: str) -> _Term:
        out = self.graph.getOutput(name)
        return self.node(out.getNodeName())


def _standard_surface(inputs: Mapping[str, object], warnings: list[str]) -> dict[str, object]:
    nodedef = "ND_standard_surface_surfaceshader"
    values = _with_defaults(nodedef, inputs, warnings)
    defaults = nodedef_defaults(nodedef)
    graph = _TranslationGraph(_STANDARD_TO_OPENPBR, values, defaults)
    out: dict[str, object] = {}
    for param in openpbr_defaults():
        term = graph.output(param + "_out") if graph.graph.getOutput(param + "_out") else None
        if term is None:
            out[param] = nodedef_defaults(OPENPBR_NODEDEF)[param]
            continue
        if term.passthrough is not None:
            out[param] = term.passthrough
            continue
        for name in sorted(term.driven):
            warnings.append(
                f"input '{name}' is driven by a graph, but standard_surface's {param} is computed "
                f"from it (MaterialX's translation to OpenPBR): it uses its default "
                f"{defaults.get(name)}"
            )
        value = term.value
        out[param] = bool(value) if param == "geometry_thin_walled" else value
    for src, dst in (
        ("normal", "geometry_normal"),
        ("coat_normal", "geometry_coat_normal"),
        ("tangent", "geometry_tangent"),
    ):
        if src in values and is_bound(values[src]):
            out[dst] = values[src]
    # Inputs the translation does not carry over, when set away from their defaults.
    translated = set(graph.interface) | {"normal", "coat_normal", "tangent"}
    for name, value in values.items():
        if name not in translated and value != defaults.get(name):
            warnings.append(f"standard_surface input '{name}' has no OpenPBR counterpart (ignored)")
    return out


def _gltf_pbr(inputs: Mapping[str, object], warnings: list[str]) -> dict[str, object]:
    nodedef = "ND_gltf_pbr_surfaceshader"
    v = _with_defaults(nodedef, inputs, warnings)
    d = nodedef_defaults(nodedef)
    out = openpbr_defaults()

    def const(name: str, why: str) -> Any:
        return _constant(name, v[name], d[name], warnings, why)

    # Renamed 1:1 (glTF's metallic-roughness core and KHR_materials_{ior, specular,
    # transmission, clearcoat, iridescence}).
    for src, dst in (
        ("base_color", "base_color"),
        ("metallic", "base_metalness"),
        ("roughness", "specular_roughness"),
        ("ior", "specular_ior"),
        ("specular", "specular_weight"),
        ("specular_color", "specular_color"),
        ("transmission", "transmission_weight"),
        ("clearcoat", "coat_weight"),
        ("clearcoat_roughness", "coat_roughness"),
        ("iridescence", "thin_film_weight"),
        ("iridescence_ior", "thin_film_ior"),
        ("sheen_roughness", "fuzz_roughness"),
        ("emissive", "emission_color"),
        ("emissive_strength", "emission_luminance"),
        ("anisotropy_strength", "specular_roughness_anisotropy"),
        ("normal", "geometry_normal"),
        ("clearcoat_normal", "geometry_coat_normal"),
        ("tangent", "geometry_tangent"),
    ):
        if v.get(src) is not None:
            out[dst] = v[src]
    for name in ("normal", "clearcoat_normal", "tangent"):
        if v.get(name) is not None and not is_bound(v[name]):
            out.pop(
                {
                    "normal": "geometry_normal",
                    "clearcoat_normal": "geometry_coat_normal",
                    "tangent": "geometry_tangent",
                }[name],
                None,
            )
    out["base_weight"] = 1.0
    # KHR_materials_clearcoat: a fixed IOR of 1.5, layered by albedo scaling alone.
    out["coat_ior"] = 1.5
    out["coat_darkening"] = 0.0
    # KHR_materials_iridescence: thickness in nanometres; OpenPBR's is in micrometres.
    out["thin_film_thickness"] = float(const("iridescence_thickness", "the thickness is rescaled")) / 1000.0
    # KHR_materials_sheen: sheenColor is both colour and strength.
    sheen = const("sheen_color", "fuzz_weight and fuzz_color are split from it")
    peak = max(sheen)
    out["fuzz_weight"] = min(1.0, peak)
    out["fuzz_color"] = tuple(c / peak for c in sheen) if peak > 0 else (1.0, 1.0, 1.0)
    # KHR_materials_volume: thickness 0 is thin-walled; attenuation over a distance.
    out["geometry_thin_walled"] = float(const("thickness", "it only decides thin-walled or not")) == 0.0
    distance = v.get("attenuation_distance")
    if distance is not None and not is_bound(distance) and math.isfinite(float(distance)) and distance > 0:
        out["transmission_depth"] = float(distance)
        out["transmission_color"] = v["attenuation_color"]
    elif is_bound(v.get("attenuation_color")) or is_bound(distance):
        warnings.append("attenuation_color/attenuation_distance driven by a graph: no volume attenuation")
    # glTF alphaMode: OPAQUE 0, MASK 1, BLEND 2.
    mode = int(const("alpha_mode", "it selects how alpha applies"))
    alpha = v["alpha"]
    if mode == 0:
        out["geometry_opacity"] = 1.0
    elif mode == 2:
        out["geometry_opacity"] = alpha
    else:
        cutoff = float(const("alpha_cutoff", "the mask threshold is constant"))
        if is_bound(alpha):
            warnings.append("alpha_mode MASK with a driven alpha renders it as blended opacity (no cut-out)")
            out["geometry_opacity"] = alpha
        else:
            out["geometry_opacity"] = 1.0 if float(alpha) >= cutoff else 0.0
    rotation = const("anisotropy_rotation", "the tangent is rotated by a constant")
    if float(rotation) != 0 and not is_bound(out.get("geometry_tangent")):
        out["tangent"] = (math.cos(float(rotation)), math.sin(float(rotation)), 0.0)
    if is_bound(v["occlusion"]):
        warnings.append("input 'occlusion' (baked ambient occlusion) is not used by a path tracer (ignored)")
    if v["dispersion"] != 0:
        warnings.append("input 'dispersion' is not rendered (one IOR for all wavelengths)")
    return out


def openpbr_parameters(node_id: str, inputs: Mapping[str, object]) -> tuple[dict[str, object], list[str]]:
    """OpenPBR parameter name -> value (or the `Bound` marker of a 1:1 driven input) for a
    MaterialX surface node's inputs, and the warnings of the mapping. Missing inputs take
    their stdlib defaults. Raises KeyError for a node that is not in SURFACE_NODES."""
    warnings: list[str] = []
    if node_id == OPENPBR_NODEDEF:
        params = _open_pbr(inputs, warnings)
    elif node_id == "ND_standard_surface_surfaceshader":
        params = _standard_surface(inputs, warnings)
    elif node_id == "ND_gltf_pbr_surfaceshader":
        params = _gltf_pbr(inputs, warnings)
    else:
        raise KeyError(f"{node_id} is not an OpenPBR-mapped surface (one of {sorted(SURFACE_NODES)})")
    if float(_numeric(params.get("subsurface_weight", 0.0))) > 0 or is_bound(params.get("subsurface_weight")):
        warnings.append("subsurface renders as diffuse reflection in subsurface_color (no random walk)")
    film = is_bound(params.get("thin_film_weight")) or float(_numeric(params.get("thin_film_weight", 0.0))) > 0
    transmissive = (
        is_bound(params.get("transmission_weight")) or float(_numeric(params.get("transmission_weight", 0.0))) > 0
    )
    if film and transmissive:
        warnings.append("thin_film is rendered on the opaque and metal base only (not on transmission's Fresnel)")
    return params, warnings


def _numeric(value: object) -> object:
    return 0.0 if is_bound(value) else value


def core_field(param: str) -> str:
    """The OpenPbrSurface field (and ShadingProgram.bind name) of an OpenPBR parameter."""
    return GEOMETRY_VECTORS.get(param, param)


def openpbr_surface(params: Mapping[str, object]) -> Any:
    """A `_core.OpenPbrSurface` with the constant parameters set; bound ones keep their
    defaults (a program on the material drives them)."""
    from tessera.renderer import _core

    surface = _core.OpenPbrSurface()
    for name, value in params.items():
        if is_bound(value) or value is None:
            continue
        field = core_field(name)
        if field in ("normal", "coat_normal") or (field == "tangent" and name == "geometry_tangent"):
            continue  # constants there are MaterialX's world-space geomprops, not maps
        current = getattr(surface, field)
        if isinstance(current, bool):
            setattr(surface, field, bool(value))
        elif isinstance(current, float):
            setattr(surface, field, float(value))
        else:
            setattr(surface, field, tuple(float(c) for c in value))
    return surface
