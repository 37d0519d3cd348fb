"""Reading a `.mtlx` document and its `xi:include`s with the `materialx` package.

Every file is checked against the job's asset roots (renderer/sandbox.py) right before
it is read, like any USD layer: a document or an include outside the roots raises
AssetAccessError (the stage is refused, as for a layer). An include is anchored to the
file that includes it (MaterialX itself would search its search path instead; usdMtlx
anchors it too, utils.cpp _ReadFromString). A missing or unparsable include is a warning
naming both files, and the rest of the document is read; a document that does not parse
is a MtlxReadError naming the file (the caller warns and composes the stage without it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from tessera.renderer import sandbox
from tessera.renderer._usd import Ar


class MtlxReadError(Exception):
    """A `.mtlx` document that cannot be read (missing, not XML, not MaterialX)."""

    def __init__(self, file: str, message: str):
        super().__init__(f"{file}: {message}")
        self.file = file
        self.message = message


@dataclass
class MtlxDocument:
    document: Any  # MaterialX.Document
    file: str  # the path it was read from (as given)
    includes: list[str] = field(default_factory=list)  # every include read, anchored
    named: list[str] = field(default_factory=list)  # every include named (read or not)
    warnings: list[str] = field(default_factory=list)


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def anchor(including: str, href: str) -> str:
    """`href` (an include, a texture) anchored to the file `including` names; inside a
    package (`/a/b.usdz[c/d.mtlx]`) it stays inside the package, as usdMtlx anchors it."""
    if os.path.isabs(href):
        return os.path.normpath(href)
    if Ar.IsPackageRelativePath(including):
        outer, inner = Ar.SplitPackageRelativePathInner(including)
        return Ar.JoinPackageRelativePath(outer, os.path.normpath(os.path.join(os.path.dirname(inner), href)))
    return os.path.normpath(os.path.join(os.path.dirname(including), href))


def _package_text(path: str) -> str | None:
    """The text of a file inside a package (through Ar), or None when it is not there."""
    resolver = Ar.GetResolver()
    resolved = resolver.Resolve(path)
    asset = resolver.OpenAsset(resolved) if resolved else None
    return asset.GetBuffer().decode("utf-8", errors="replace") if asset is not None else None


def _read_into(document: Any, path: str, real: str, search_path: Any, options: Any) -> bool:
    """Read the file at `path` (real path `real`) into `document`; False if it is missing."""
    import MaterialX as mx

    if Ar.IsPackageRelativePath(path):
        text = _package_text(path)
        if text is None:
            return False
        mx.readFromXmlString(document, text, search_path, options)
        return True
    if not os.path.isfile(real):
        return False
    mx.readFromXmlFile(document, real, search_path, options)
    return True


def _read_options(including: str, result: MtlxDocument, stack: tuple[str, ...]) -> Any:
    import MaterialX as mx

    options = mx.XmlReadOptions()

    def read_include(library: Any, filename: Any, search_path: Any, _options: Any = None) -> None:
        href = filename.asString()
        path = anchor(including, href)
        result.named.append(path)
        # Outside the roots: AssetAccessError propagates and refuses the stage.
        real = sandbox.check_readable(path, what=f"xi:include '{href}' of {including}")
        if path in stack or real in stack:
            result.warnings.append(f"{including}: xi:include '{href}' includes itself (a cycle); "
                                   f"not read again")
            return
        try:
            found = _read_into(library, path, real, search_path, _read_options(path, result, (*stack, path)))
        except sandbox.AssetAccessError:
            raise
        except Exception as error:  # MaterialX's parse errors
            result.warnings.append(f"{path}: xi:include of {including} cannot be read "
                                   f"({_one_line(error)}); what it defines is missing")
            return
        if not found:
            result.warnings.append(f"{including}: xi:include '{href}' not found ({path}); "
                                   f"what it defines is missing")
            return
        result.includes.append(path)

    options.readXIncludeFunction = read_include
    return options


def read_document(path: str) -> MtlxDocument:
    """Read `path` and its includes (see the module doc for what fails how)."""
    import MaterialX as mx

    real = sandbox.check_readable(path, what="MaterialX document")
    document = mx.createDocument()
    result = MtlxDocument(document, path)
    try:
        found = _read_into(document, path, real, mx.FileSearchPath(), _read_options(path, result, (path,)))
    except sandbox.AssetAccessError:
        raise
    except Exception as error:
        raise MtlxReadError(path, f"not a readable MaterialX document ({_one_line(error)})") from None
    if not found:
        raise MtlxReadError(path, "no such MaterialX document")
    return result


__all__ = ["MtlxDocument", "MtlxReadError", "anchor", "read_document"]
