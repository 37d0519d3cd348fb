"""MaterialX looks, material assignments, collections and material variants, as usdMtlx
translates them (reader.cpp: ReadCollections, AddMaterialVariants, ReadLook, the end of
UsdMtlxRead):

- each `variantset` / `variant` a material assignment selects becomes a USD variant set
  on the Material, whose variants hold the variant's values on the material's inputs;
- collections and `geom` attributes become CollectionAPI instances on
  /MaterialX/Collections (geometry paths re-rooted there; MaterialX geometry expressions
  with wildcards are not USD paths and are dropped with a warning);
- each look is /MaterialX/Looks/<look>: a prim with a Material per `materialassign`
  (referencing the translated material, with the assignment's variant selections) bound
  to the assignment's collection (or directly);
- /ModelRoot carries the variant set "LookVariant", one variant per look, referencing the
  look: referencing /ModelRoot applies a look to a model, where USD can express it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import MaterialX as mx

from tessera.renderer._usd import Sdf, Usd, UsdShade
from tessera.renderer.delegate.mtlx.ports import copy_value, make_input, usd_name
from tessera.renderer.delegate.mtlx.values import split_string_array

if TYPE_CHECKING:
    from tessera.renderer.delegate.mtlx.reader import Context

Variant = dict[str, mx.ValueElement]


def _children(element: mx.Element, category: str) -> list[mx.Element]:
    return [c for c in element.getChildren() if c.getCategory() == category]


def _variant_sets(document: mx.Document) -> dict[str, dict[str, Variant]]:
    sets: dict[str, dict[str, Variant]] = {}
    for variant_set in _children(document, "variantset"):
        variants: dict[str, Variant] = {}
        for variant in _children(variant_set, "variant"):
            values = {v.getName(): v for v in variant.getChildren() if isinstance(v, mx.ValueElement)}
            if values:
                variants[variant.getName()] = values
        if variants:
            sets[variant_set.getName()] = variants
    return sets


def _assigns(element: mx.Element, seen: set[str]) -> list[tuple[str, str]]:
    """(variant set, variant) of `element`'s variantassigns: the last one of a set wins."""
    result = []
    for assign in reversed(_children(element, "variantassign")):
        variant_set = assign.getAttribute("variantset")
        if variant_set not in seen:
            seen.add(variant_set)
            result.append((variant_set, assign.getAttribute("variant")))
    return result[::-1]


def _look_chain(look: mx.Look) -> list[mx.Look]:
    """`look` and the looks it inherits from, most derived first."""
    chain, names = [], set()
    current: mx.Element | None = look
    while isinstance(current, mx.Look) and current.getName() not in names:
        names.add(current.getName())
        chain.append(current)
        inherit = current.getInheritString()
        current = current.getDocument().getLook(inherit) if inherit else None
    return chain


class _Collections:
    def __init__(self, context: Context):
        self.context = context
        self.by_name: dict[str, Usd.CollectionAPI] = {}
        self.by_geom: dict[str, Usd.CollectionAPI] = {}
        self.by_assign: dict[str, Usd.CollectionAPI | None] = {}
        self._next = 1

    def _prim(self) -> Usd.Prim:
        return self.context.stage.DefinePrim(self.context.collections_path)

    def _add_geom(self, rel: Usd.Relationship, path: str) -> None:
        if Sdf.Path.IsValidPathString(path) and Sdf.Path(path).IsAbsolutePath():
            rel.AddTarget(Sdf.Path(path).ReplacePrefix(Sdf.Path.absoluteRootPath,
                                                       self.context.collections_path))
        else:
            self.context.warn(f"{self.context.file}: geometry '{path}' is not a USD path; left out "
                              f"of <{rel.GetPath()}>")

    def add(self, collection: mx.Collection, visiting: set[str] | None = None) -> Usd.CollectionAPI | None:
        visiting = visiting if visiting is not None else set()
        name = collection.getName()
        if name in visiting:
            self.context.warn(f"{self.context.file}: collection cycle at '{name}'")
            return None
        visiting.add(name)
        api = Usd.CollectionAPI.Apply(self._prim(), usd_name(name))
        self.by_name[name] = api
        document = collection.getDocument()
        for child_name in split_string_array(collection.getAttribute("includecollection")):
            child = document.getCollection(child_name)
            if child is not None and (child_api := self.add(child, visiting)):
                api.IncludePath(child_api.GetCollectionPath())
        prefix = collection.getActiveGeomPrefix()
        for path in split_string_array(collection.getAttribute("includegeom")):
            self._add_geom(api.CreateIncludesRel(), prefix + path)
        for path in split_string_array(collection.getAttribute("excludegeom")):
            self._add_geom(api.CreateExcludesRel(), prefix + path)
        return api

    def for_assign(self, assign: mx.MaterialAssign) -> None:
        result = None
        if name := assign.getAttribute("collection"):
            result = self.by_name.get(name)
            if result is None:
                self.context.warn(f"{self.context.file}: unknown collection '{name}' in "
                                  f"'{assign.getNamePath()}'")
        elif geom := assign.getAttribute("geom"):
            paths = sorted(set(split_string_array(geom)))
            key = ",".join(paths)
            result = self.by_geom.get(key)
            if result is None:
                prim = self._prim()
                while Usd.CollectionAPI(prim, f"geom_{self._next}"):
                    self._next += 1
                result = Usd.CollectionAPI.Apply(prim, f"geom_{self._next}")
                prefix = assign.getActiveGeomPrefix()
                for path in paths:
                    self._add_geom(result.CreateIncludesRel(), prefix + path)
                self.by_geom[key] = result
        self.by_assign[assign.getNamePath()] = result


def _add_material_variants(context: Context, sets: dict[str, dict[str, Variant]],
                           material_name: str, selections: list[tuple[str, str]]) -> None:
    material = context.materials.get(material_name)
    if material is None:
        return
    for set_name, variant_name in selections:
        values = sets.get(set_name, {}).get(variant_name)
        if values is None:
            continue
        variant_set = material.GetPrim().GetVariantSets().AddVariantSet(set_name)
        variant_set.AddVariant(variant_name)
        variant_set.SetVariantSelection(variant_name)
        with variant_set.GetVariantEditContext():
            for value in values.values():
                usd_input = make_input(material.ConnectableAPI(), value)
                if usd_input is not None:
                    copy_value(usd_input, value, context.warn)
        variant_set.ClearVariantSelection()


def _read_look(context: Context, look: mx.Look, root: Usd.Prim, collections: _Collections,
               selections: dict[str, list[tuple[str, str]]], has_collections: bool) -> None:
    if doc := look.getAttribute("doc"):
        root.SetDocumentation(doc)
    if inherit := look.getInheritString():
        root.GetReferences().AddInternalReference(root.GetPath().GetParentPath().AppendChild(usd_name(inherit)))
    if has_collections:
        root.GetReferences().AddInternalReference(context.collections_path)
    stage = context.stage
    materials_prim = stage.DefinePrim(root.GetPath().AppendChild("Materials"))
    used = {usd_name(a.getName()): 0 for a in look.getMaterialAssigns()}
    for child in materials_prim.GetAllChildren():
        used[child.GetName()] = 1  # inherited
    binding = UsdShade.MaterialBindingAPI.Apply(root)
    inherited_order = list(root.GetPropertyOrder())
    order = []
    for assign in look.getMaterialAssigns():
        material = context.materials.get(assign.getAttribute("material"))
        if material is None:
            context.warn(f"{context.file}: look '{look.getName()}' assigns unknown material "
                         f"'{assign.getAttribute('material')}'")
            continue
        name = usd_name(assign.getName())
        if used.get(name):
            n = used[name]
            candidate = f"{name}_{n}"
            while stage.GetPrimAtPath(materials_prim.GetPath().AppendChild(candidate)):
                n += 1
                candidate = f"{name}_{n}"
            used[name] = n + 1
            name = candidate
        else:
            used[name] = 1
        look_material = stage.DefinePrim(materials_prim.GetPath().AppendChild(name))
        if doc := assign.getAttribute("doc"):
            look_material.SetDocumentation(doc)
        look_material.GetReferences().AddInternalReference(material.GetPath())
        for set_name, variant_name in selections.get(assign.getNamePath(), []):
            look_material.GetVariantSet(set_name).SetVariantSelection(variant_name)
        collection = collections.by_assign.get(assign.getNamePath())
        if collection is not None:
            path = collection.GetCollectionPath().ReplacePrefix(
                collection.GetCollectionPath().GetPrimPath(), root.GetPath())
            local = Usd.CollectionAPI.GetCollection(stage, path)
            if local and binding.Bind(local, UsdShade.Material(look_material), name):
                order.append(binding.GetCollectionBindingRel(name).GetName())
        elif binding.Bind(UsdShade.Material(look_material)):
            order.append(binding.GetDirectBindingRel().GetName())
    if order:
        root.SetPropertyOrder(order + inherited_order)


def read_looks(document: mx.Document, context: Context) -> None:
    sets = _variant_sets(document)
    collections = _Collections(context)
    has_collections = False
    for collection in document.getCollections():
        collections.add(collection)
        has_collections = True
    selections: dict[str, list[tuple[str, str]]] = {}
    for look in document.getLooks():
        for assign in look.getMaterialAssigns():
            collections.for_assign(assign)
            seen: set[str] = set()
            chosen = _assigns(assign, seen)
            for inherited in _look_chain(look):
                chosen += _assigns(inherited, seen)
            selections[assign.getNamePath()] = chosen
            _add_material_variants(context, sets, assign.getAttribute("material"), chosen)
    stage = context.stage
    root = stage.DefinePrim(context.model_root)
    look_variants = root.GetVariantSets().AddVariantSet("LookVariant")
    for most_derived in document.getLooks():
        for look in reversed(_look_chain(most_derived)):  # inherited looks first
            look_prim = stage.DefinePrim(context.looks_path.AppendChild(usd_name(look.getName())))
            if look_prim.HasAuthoredReferences() or look_prim.GetChildren():
                continue
            _read_look(context, look, look_prim, collections, selections, has_collections)
            if look_variants.AddVariant(look.getName()):
                look_variants.SetVariantSelection(look.getName())
                with look_variants.GetVariantEditContext():
                    root.GetReferences().AddInternalReference(look_prim.GetPath())
    look_variants.ClearVariantSelection()


__all__ = ["read_looks"]
