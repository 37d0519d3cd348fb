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


def _read_options(including: str, result: MtlxDocument, stack: tuple[str, ...]) -> Any:
    import MaterialX as mx

    options = mx.XmlReadOptions()

    def read_include(library: Any, filename: Any, search_path: Any, _options: Any = None) -> None:
        href = filename.asString()
        path = os.path.normpath(os.path.join(os.path.dirname(including), href))
        result.named.append(path)
        # Outside the roots: AssetAccessError propagates and refuses the stage.
        real = sandbox.check_readable(path, what=f"xi:include '{href}' of {including}")
        if path in stack or real in stack:
            result.warnings.append(f"{including}: xi:include '{href}' includes itself (a cycle); "
                                   f"not read again")
            return
        if not os.path.isfile(real):
            result.warnings.append(f"{including}: xi:include '{href}' not found ({path}); "
                                   f"what it defines is missing")
            return
        try:
            mx.readFromXmlFile(library, real, search_path, _read_options(path, result, (*stack, path)))
        except sandbox.AssetAccessError:
            raise
        except Exception as error:  # MaterialX's parse errors
            result.warnings.append(f"{path}: xi:include of {including} cannot be read "
                                   f"({_one_line(error)}); what it defines is missing")
            return
        result.includes.append(path)

    options.readXIncludeFunction = read_include
    return options


def read_document(path: str) -> MtlxDocument:
    """Read `path` and its includes (see the module doc for what fails how)."""
    import MaterialX as mx

    real = sandbox.check_readable(path, what="MaterialX document")
    if not os.path.isfile(real):
        raise MtlxReadError(path, "no such MaterialX document")
    document = mx.createDocument()
    result = MtlxDocument(document, path)
    try:
        mx.readFromXmlFile(document, real, mx.FileSearchPath(), _read_options(path, result, (path,)))
    except sandbox.AssetAccessError:
        raise
    except Exception as error:
        raise MtlxReadError(path, f"not a readable MaterialX document ({_one_line(error)})") from None
    return result


__all__ = ["MtlxDocument", "MtlxReadError", "read_document"]
