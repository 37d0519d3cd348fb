"""MaterialX's `surface` node (ND_surface: a surface shader built from PBR nodes, a BSDF
and an EDF) onto OpenPBR Surface parameters, which the core renders.

What maps (docs/materials.md, "MaterialX PBR nodes"):

- `bsdf` from `oren_nayar_diffuse_bsdf` or `burley_diffuse_bsdf`: OpenPBR's base alone
  (`specular_weight` 0): `weight` -> `base_weight`, `color` -> `base_color`, `roughness`
  -> `base_diffuse_roughness`, `normal` -> `geometry_normal`. OpenPBR's rough diffuse is
  the energy-preserving Oren-Nayar (EON); at roughness 0 both are Lambert.
- `bsdf` unconnected: no reflection at all (base and specular weights 0).
- `edf` from `uniform_edf`: `color` -> `emission_color`, `emission_luminance` 1 (MaterialX's
  EDF radiance is its colour; OpenPBR's is luminance x colour).
- `opacity` -> `geometry_opacity`, `thin_walled` -> `geometry_thin_walled`.

Any other BSDF or EDF node (layer, mix, dielectric_bsdf, conductor_bsdf, conical_edf,
...) is not mapped: a warning names it and the surface keeps the OpenPBR default for the
part it would have given (a 0.8 white diffuse base for a BSDF, no emission for an EDF).

`surface_entries` returns, per OpenPBR parameter, where its value comes from (a node and
one of its inputs, read by the compiler as a constant or a driven signal) or a constant.
"""

from __future__ import annotations

from dataclasses import dataclass

SURFACE_NODE = "ND_surface"
DIFFUSE_BSDFS = {"oren_nayar_diffuse_bsdf", "burley_diffuse_bsdf"}
_DIFFUSE_INPUTS = {"weight": "base_weight", "color": "base_color",
                   "roughness": "base_diffuse_roughness", "normal": "geometry_normal"}


@dataclass(frozen=True)
class Entry:
    """OpenPBR parameter `param` takes input `input` of graph node `node`."""

    param: str
    node: object  # mtlx_graph.GraphNode
    input: str


def surface_entries(compilation, node) -> tuple[list[Entry], dict[str, object], list[str]]:
    """(inputs to read, constants, warnings) of an ND_surface node. `compilation` is the
    MtlxCompilation (its `_source` follows connections and warns on bad ones)."""
    from tessera.renderer.delegate.shading.mtlx_graph import Interface, Link

    entries: list[Entry] = [Entry("geometry_opacity", node, "opacity"),
                            Entry("geometry_thin_walled", node, "thin_walled")]
    constants: dict[str, object] = {"specular_weight": 0.0}
    warnings: list[str] = []

    def linked(name: str):
        source = compilation._source(node, name)
        while isinstance(source, Interface):
            source = compilation._source(source.node, source.input)
        return source if isinstance(source, Link) else None

    bsdf = linked("bsdf")
    if bsdf is None:
        constants["base_weight"] = 0.0
    elif bsdf.node.nodedef.node in DIFFUSE_BSDFS:
        for name, param in _DIFFUSE_INPUTS.items():
            entries.append(Entry(param, bsdf.node, name))
        if bsdf.node.nodedef.node == "burley_diffuse_bsdf":
            warnings.append(f"node {bsdf.node.path} (burley_diffuse_bsdf) renders as OpenPBR's "
                            "diffuse (energy-preserving Oren-Nayar at the same roughness)")
    else:
        warnings.append(f"node {bsdf.node.path} ({bsdf.node.nodedef.name}) as the bsdf of "
                        f"{node.path} is not supported by Tessera (only oren_nayar_diffuse_bsdf "
                        "and burley_diffuse_bsdf are); the surface uses OpenPBR's default base")
    edf = linked("edf")
    if edf is not None:
        if edf.node.nodedef.node == "uniform_edf":
            entries.append(Entry("emission_color", edf.node, "color"))
            constants["emission_luminance"] = 1.0
        else:
            warnings.append(f"node {edf.node.path} ({edf.node.nodedef.name}) as the edf of "
                            f"{node.path} is not supported by Tessera (only uniform_edf is); "
                            "the surface does not emit")
    return entries, constants, warnings
