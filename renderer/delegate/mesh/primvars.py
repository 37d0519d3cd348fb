"""The primvars shading programs read, exported per triangle corner: float32 (T, 3, k),
k = the primvar's own width (1..4), from any interpolation (constant, uniform, vertex,
varying, faceVarying; indexed or not), inherited constant primvars included. Primvars
of a colour type (color3f...) are colours: converted into the rendering space by their
colour space, as authored colours are; the others are data and pass as they are.
"""

from __future__ import annotations

import numpy as np

from tessera.renderer._usd import Sdf, Usd, UsdGeom
from tessera.renderer.color import ColorManager
from tessera.renderer.delegate.mesh.reader import MeshGeometry
from tessera.renderer.delegate.mesh.topology import expand_primvar, inherited_primvar
from tessera.renderer.delegate.shading.nodes import type_width


def export_primvars(reader, geometry: MeshGeometry, names: dict[str, int], time: Usd.TimeCode,
                    color: ColorManager) -> tuple[dict[str, np.ndarray], list[str]]:
    """(name -> (T, 3, k) float32, warnings) for the primvars `names` the mesh has."""
    out: dict[str, np.ndarray] = {}
    warnings: list[str] = []
    api = UsdGeom.PrimvarsAPI(reader.prim)
    tessellated = getattr(reader, "tessellated", False)
    for name in sorted(names):
        if name == "st" and tessellated and geometry.uvs is not None:
            out[name] = np.ascontiguousarray(geometry.uvs, dtype=np.float32)
            authored = inherited_primvar(api, name)
            if authored is not None and authored.GetInterpolation() != UsdGeom.Tokens.constant:
                warnings.append("primvars:st is authored, but a tessellated gprim (an implicit "
                                "Cube, Sphere, ...) has no authored topology for it to follow: "
                                "its own st is used (docs/usd-support.md)")
            continue
        pv = inherited_primvar(api, name)
        if pv is None:
            continue  # the program's fallback applies (no warning: readers say what to use)
        type_name = pv.GetTypeName().scalarType
        width = type_width(str(type_name))
        if width == 0:
            warnings.append(f"primvars:{name} is {pv.GetTypeName()}, not a number a shading "
                            "program can read; the reader's fallback is used")
            continue
        try:
            if tessellated:
                if pv.GetInterpolation() != UsdGeom.Tokens.constant:
                    raise ValueError("is not constant (a tessellated gprim has only its own "
                                     "st and constant primvars)")
                values = np.asarray(pv.ComputeFlattened(time), dtype=np.float32).reshape(-1, width)
                array = expand_primvar(values, "constant", geometry.topo)
            else:
                array = reader.read_program_primvar(pv, time, width)
        except ValueError as error:
            warnings.append(f"primvars:{name} {error}; the reader's fallback is used")
            continue
        array = array.reshape(len(geometry.topo.tri_face), 3, -1)[:, :, :4]
        if pv.GetTypeName().role == Sdf.ValueTypeNames.Color3f.role and array.shape[2] >= 3:
            source = color.source_space(pv.GetAttr())
            array = array.copy()
            array[:, :, :3] = color.array_to_rendering(array[:, :, :3], source)
        out[name] = np.ascontiguousarray(array, dtype=np.float32)
    return out, warnings
