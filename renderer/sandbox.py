"""The asset sandbox: every file the renderer opens is checked against the job's roots
at the moment it is opened.

A farm job may read only its bundle and the farm's shared roots. The server checks a
stage's dependencies when the job is submitted (farm/manager/assets.py), but that check
cannot see everything (an OpenVDBAsset whose `filePath` is typed `string`, frame-token
paths, textures named by expressions) and a file on shared storage can be swapped for a
symlink after it. So the render process checks again, here, on the render node: the
render child calls `configure(roots)` with the job's roots before it opens the stage,
and every reader calls `check_readable(path)` right before it opens a file and opens
the path it returns (the file's real path) instead of the one it was given.

    from tessera.renderer import sandbox
    real = sandbox.check_readable(path, what="texture")   # AssetAccessError if outside
    buf = oiio.ImageBuf(real)

Outside a farm job (the `tessera render` CLI) no roots are configured and
`check_readable` returns the path unchanged.

The answer never depends on whether the file exists: a path outside the roots is refused
before anything looks at it, with the same message, so a job cannot probe a render
node's file system through its log. A path must lie inside a root both as written
(normalised, `..` folded) and once its symlinks are resolved. The real path is what the
reader opens, so a link swapped in later is seen by the next check; the window between
the check and the open is what the OS-level confinement of the render child
(farm/worker/confine.py, Landlock) closes where the kernel has it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

from tessera.renderer.errors import ExitCode, TesseraError


class AssetAccessError(TesseraError):
    """A file the render would open lies outside the job's asset roots."""

    exit_code = ExitCode.SCENE
    kind = "asset-access"


_roots: tuple[tuple[str, ...], tuple[str, ...]] | None = None  # (as given, resolved); None: no sandbox


def configure(roots: Iterable[str | os.PathLike[str]] | None) -> None:
    """Confine reads to `roots` (folders); None lifts the sandbox (the CLI's default)."""
    global _roots
    if roots is None:
        _roots = None
        return
    given = tuple(os.path.normpath(os.path.abspath(os.fspath(r))) for r in roots)
    _roots = (given, tuple(os.path.realpath(r) for r in given))


def roots() -> list[str] | None:
    """The configured roots (resolved), or None when there is no sandbox."""
    return None if _roots is None else list(_roots[1])


def _under(path: str, folders: Iterable[str]) -> bool:
    return any(path == f or path.startswith(f.rstrip("/") + "/") for f in folders)


def check_readable(path: str | os.PathLike[str], *, what: str = "file") -> str:
    """The path to open for `path` (its real path), or AssetAccessError when it lies
    outside the job's roots. Call it right before opening; `what` names the file in the
    message ("texture", "VDB file", "layer @x.usda@"). A file inside a USD package
    (`/b/x.usdz[tex/a.png]`) is as readable as its package."""
    text = os.fspath(path)
    if _roots is None:
        return text
    outer, member = text, ""
    if text.endswith("]") and "[" in text:
        outer, member = text.split("[", 1)
        member = "[" + member
    given, resolved = _roots
    if not outer or "\x00" in outer:
        raise AssetAccessError(f"{what} has no usable path", file=text.replace("\x00", "\\0"))
    lexical = os.path.normpath(os.path.abspath(outer))
    # Lexically outside: refused without touching the file system there.
    if not (_under(lexical, given) or _under(lexical, resolved)):
        raise AssetAccessError(f"{what} is outside the job's asset roots", file=text)
    real = os.path.realpath(lexical)
    if not _under(real, resolved):
        # Named inside, but a link leads out: the same answer, and the target is not shown.
        raise AssetAccessError(f"{what} is outside the job's asset roots", file=text)
    return real + member


def check_stage_layers(root_layer: str) -> list[object]:
    """Check and open, before the stage is composed, every layer the stage's root layer
    reaches by sublayers, references and payloads (in every variant: the layers' own
    dependency lists, not a composed stage's). A `.mtlx` is checked here and its
    includes as the document is read (delegate/mtlx/document.py). Returns the opened layers: the caller
    keeps them alive while it opens the stage, which then finds them already loaded and
    reads nothing else by these arcs. Raises AssetAccessError before a layer outside the
    roots is opened. Without roots it does nothing."""
    if _roots is None:
        return []
    from tessera.renderer._usd import Ar, Sdf

    check_readable(root_layer, what="stage")
    held: list[object] = []
    seen: set[str] = set()
    todo = [os.path.abspath(root_layer)]
    resolver = Ar.GetResolver()
    while todo:
        identifier = todo.pop()
        if identifier in seen:
            continue
        seen.add(identifier)
        layer = Sdf.Layer.FindOrOpen(identifier)
        if layer is None:  # missing or unreadable: composition reports it
            continue
        held.append(layer)
        for dep in layer.GetCompositionAssetDependencies():
            if not dep or dep.startswith("`"):  # an expression: checked once composed
                continue
            anchored = Sdf.ComputeAssetPathRelativeToLayer(layer, dep)
            target = str(resolver.Resolve(anchored)) or anchored
            check_readable(target, what=f"layer @{dep}@")
            if resolver.GetExtension(Sdf.Layer.SplitIdentifier(anchored)[0]).lower() == "mtlx":
                # A MaterialX document: read (and its xi:includes checked) by
                # delegate/mtlx/document.py when it is translated, not by Sdf.
                continue
            todo.append(target)
    return held


def check_used_layers(stage: object) -> None:
    """After composition: every layer the stage uses lies inside the roots (what
    `check_stage_layers` could not foresee, such as variable expressions in asset paths).
    Its contents never reach a render: the session refuses the stage."""
    if _roots is None:
        return
    for layer in stage.GetUsedLayers():  # type: ignore[attr-defined]
        if layer.anonymous:
            continue
        check_readable(layer.realPath or layer.identifier, what=f"layer @{layer.identifier}@")


def in_roots(path: str | os.PathLike[str]) -> bool:
    """Whether `check_readable` would accept `path` (no exception)."""
    try:
        check_readable(path)
    except AssetAccessError:
        return False
    return True


__all__ = ["AssetAccessError", "check_readable", "check_stage_layers", "check_used_layers", "configure",
           "in_roots", "roots"]
