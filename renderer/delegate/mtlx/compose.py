"""The composition hook: `.mtlx` documents a stage reaches compose as the layers usdMtlx
would give, although usd-core has no file format for them.

How: before the stage is opened, `prepare(root_layer)` walks the layers the root layer
reaches by sublayers, references and payloads (every variant: each layer's own
dependency list, as renderer/sandbox.py walks them). Each `.mtlx` asset path is anchored
as composition anchors it, translated (reader.py), and the translation is registered in
Sdf's layer registry under the very identifier composition will look up: the anchored
path with the file format argument `target=usd` that a UsdStage's Pcp adds to every arc
(`/a/b.mtlx:SDF_FORMAT_ARGS:target=usd`; usd-core keeps that argument because it knows
no format for the extension). Composition's SdfLayer::FindOrOpen finds the layer in the
registry before it would look for a file format, so the arcs compose exactly as written:
nothing in the stage's own layers changes, and the stage's layer stack, arcs, variants
and prim paths are the ones usdMtlx would give.

The registered layer is an in-memory usda layer: Sdf.Layer.New cannot take an identifier
with arguments and SetIdentifier keeps a layer's arguments, so the layer is created
anonymous with a tag ending in ":SDF_FORMAT_ARGS:target=usd" (its arguments are then
`target=usd`) and renamed. It is made read-only (permission to save and edit off), so
`Usd.Stage.Save` can never write usda over the `.mtlx` (it raises "saving not allowed":
the layer counts as dirty, being authored in memory); its realPath is the `.mtlx` file,
so the sandbox's checks of used layers see the document. The layers are held by the
returned MtlxLayers, which the caller keeps for the stage's life (`attach`); a document
whose file (or an include) changed since it was translated is translated again.

When a usdMtlx file format is installed (`Sdf.FileFormat.FindByExtension("mtlx")`),
nothing is done: the plugin reads the documents itself.
"""

from __future__ import annotations

import os
import weakref
from dataclasses import dataclass, field

from tessera.renderer._usd import Ar, Sdf, Tf, Usd
from tessera.renderer.delegate.mtlx.document import MtlxReadError

TARGET_ARGS = {"target": "usd"}  # what a UsdStage's PcpCache adds to every arc
_FORMAT = "usda"


@dataclass
class _Translation:
    layer: Sdf.Layer
    signature: tuple
    warnings: list[str]


# identifier -> the translation registered under it (layers stay alive while a stage
# or an MtlxLayers holds them)
_registered: dict[str, _Translation] = {}


@dataclass
class MtlxLayers:
    """The translated documents one stage composes with, and what went wrong."""

    layers: list[Sdf.Layer] = field(default_factory=list)
    documents: list[str] = field(default_factory=list)  # the .mtlx files translated
    failed: list[str] = field(default_factory=list)  # .mtlx files that could not be read
    warnings: list[str] = field(default_factory=list)
    # The USD layers walked, held open until the stage has opened them itself.
    held: list[Sdf.Layer] = field(default_factory=list, repr=False)

    def attach(self, stage: Usd.Stage) -> None:
        _by_stage[stage] = self

    @staticmethod
    def of(stage: Usd.Stage) -> MtlxLayers:
        return _by_stage.get(stage) or MtlxLayers()


_by_stage: weakref.WeakKeyDictionary[Usd.Stage, MtlxLayers] = weakref.WeakKeyDictionary()


def plugin_installed() -> bool:
    return Sdf.FileFormat.FindByExtension("mtlx") is not None


def is_mtlx(asset_path: str) -> bool:
    path, _args = Sdf.Layer.SplitIdentifier(asset_path)
    return Ar.GetResolver().GetExtension(path).lower() == "mtlx"


def composition_identifier(anchored: str) -> str:
    """The identifier a UsdStage's composition looks an anchored `.mtlx` path up by."""
    path, args = Sdf.Layer.SplitIdentifier(anchored)
    return Sdf.Layer.CreateIdentifier(path, {**TARGET_ARGS, **args})


def _signature(files: list[str]) -> tuple:
    stamps = []
    for f in files:
        try:  # a file inside a package changes with its package
            st = os.stat(Ar.SplitPackageRelativePathOuter(f)[0] if Ar.IsPackageRelativePath(f) else f)
            stamps.append((f, st.st_mtime_ns, st.st_size))
        except OSError:
            stamps.append((f, None, None))
    return tuple(stamps)


def _new_layer(identifier: str) -> Sdf.Layer:
    _path, args = Sdf.Layer.SplitIdentifier(identifier)
    tag = "mtlx"
    if args:  # an anonymous tag carrying the arguments, so SetIdentifier accepts them
        tag += ":SDF_FORMAT_ARGS:" + "&".join(f"{k}={v}" for k, v in sorted(args.items()))
    return Sdf.Layer.CreateAnonymous(tag, Sdf.FileFormat.FindById(_FORMAT))


def _translate(identifier: str, file: str) -> _Translation | MtlxReadError:
    # MaterialX is imported only for a stage that has a .mtlx.
    from tessera.renderer.delegate.mtlx.document import read_document
    from tessera.renderer.delegate.mtlx.reader import translate

    warnings: list[str] = []
    try:
        read = read_document(file)
    except MtlxReadError as error:
        return error
    warnings.extend(read.warnings)
    existing = _registered.get(identifier)
    if existing is not None and Sdf.Layer.Find(identifier) == existing.layer:
        layer = existing.layer  # a changed document: translated again in place
        layer.SetPermissionToEdit(True)
        layer.Clear()
        translate(read.document, file, warnings.append, layer)
    else:
        layer = _new_layer(identifier)
        translate(read.document, file, warnings.append, layer)
        layer.identifier = identifier
    layer.SetPermissionToSave(False)
    layer.SetPermissionToEdit(False)
    return _Translation(layer, _signature([file, *read.named]), warnings)  # a missing include may appear


def register(anchored: str) -> tuple[_Translation | None, MtlxReadError | None]:
    """Translate the `.mtlx` at `anchored` (an anchored asset path) and register it under
    its composition identifier; an unchanged document registered before is reused."""
    identifier = composition_identifier(anchored)
    path, _args = Sdf.Layer.SplitIdentifier(anchored)
    file = str(Ar.GetResolver().Resolve(path)) or path
    existing = _registered.get(identifier)
    found = Sdf.Layer.Find(identifier)
    if existing is not None and found == existing.layer:
        files = [f for f, *_ in existing.signature]
        if _signature(files) == existing.signature:
            return existing, None
    elif found is not None:
        return None, None  # someone else's layer (a plugin's): composition uses it
    result = _translate(identifier, file)
    if isinstance(result, MtlxReadError):
        if existing is not None and found == existing.layer:
            # Translated before, unreadable now: composed as missing, not as it was.
            existing.layer.SetPermissionToEdit(True)
            existing.layer.Clear()
            existing.layer.SetPermissionToEdit(False)
            del _registered[identifier]
        return None, result
    _registered[identifier] = result
    return result, None


def prepare(root_layer: str) -> MtlxLayers:
    """Translate and register every `.mtlx` the stage rooted at `root_layer` reaches;
    keep the result alive while the stage is opened and used."""
    result = MtlxLayers()
    if plugin_installed():
        return result
    # Resolved as the stage will resolve them: under the context Usd.Stage.Open makes
    # for its root layer (search paths relative to it, for the default resolver).
    context = Ar.GetResolver().CreateDefaultContextForAsset(os.path.abspath(root_layer))
    with Ar.ResolverContextBinder(context):
        _walk(root_layer, result)
    return result


def _walk(root_layer: str, result: MtlxLayers) -> None:
    held = result.held
    seen: set[str] = set()
    todo = [os.path.abspath(root_layer)]
    resolver = Ar.GetResolver()
    while todo:
        identifier = todo.pop()
        if identifier in seen:
            continue
        seen.add(identifier)
        try:
            layer = Sdf.Layer.FindOrOpen(identifier)
        except Tf.ErrorException:
            layer = None
        if layer is None:  # missing or unreadable: composition reports it, as without .mtlx
            continue
        held.append(layer)
        for dep in layer.GetCompositionAssetDependencies():
            if not dep or dep.startswith("`"):  # an expression: seen only once composed
                continue
            anchored = Sdf.ComputeAssetPathRelativeToLayer(layer, dep)
            if is_mtlx(anchored):
                if anchored in seen:
                    continue
                seen.add(anchored)
                translation, error = register(anchored)
                if error is not None:
                    result.failed.append(Sdf.Layer.SplitIdentifier(anchored)[0])
                    result.warnings.append(f"{error}; the stage is composed without it "
                                           f"(layer @{layer.identifier}@ names it as @{dep}@)")
                elif translation is not None:
                    result.layers.append(translation.layer)
                    result.documents.append(Sdf.Layer.SplitIdentifier(anchored)[0])
                    result.warnings.extend(translation.warnings)
            else:
                todo.append(str(resolver.Resolve(anchored)) or anchored)


def open_stage(root_layer: str) -> tuple[Usd.Stage, MtlxLayers]:
    """Usd.Stage.Open with the `.mtlx` documents composed (the session's open_stage
    adds the sandbox and error handling around it)."""
    layers = prepare(root_layer)
    stage = Usd.Stage.Open(root_layer)
    layers.held.clear()  # the stage holds what it composed
    if stage is not None:
        layers.attach(stage)
    return stage, layers


__all__ = ["MtlxLayers", "composition_identifier", "is_mtlx", "open_stage", "plugin_installed",
           "prepare", "register"]
