"""The files a `.mtlx` document makes a render read: its xi:includes (recursively) and
the files its `filename` inputs name (textures), with the document's `fileprefix`
applied and anchored to the document, as the translated layer anchors them
(compose.py). The farm's submission check (farm/manager/assets.py) adds them to a
stage's dependencies, as it adds a layer's textures.
"""

from __future__ import annotations

from tessera.renderer.delegate.mtlx.document import MtlxReadError, anchor, read_document


def mtlx_dependencies(path: str) -> tuple[list[str], list[str]]:
    """(files, problems): the includes and the files named, and what could not be read
    (a document that does not parse, a missing include), as messages."""
    import MaterialX as mx

    from tessera.renderer.delegate.mtlx.ports import repeated_prefix
    from tessera.renderer.delegate.mtlx.values import usd_value

    try:
        read = read_document(path)
    except MtlxReadError as error:
        return [], [str(error)]
    files = list(read.named)  # read or not: a confined check cannot read one outside
    for element in read.document.traverseTree():
        if isinstance(element, mx.Input) and element.getType() == "filename":
            # The file the translation reads (it warns about a repeated fileprefix).
            value = repeated_prefix(element, usd_value(element), lambda _message: None)
            if value is not None and value.path:
                files.append(anchor(path, value.path))
    return sorted(set(files)), list(read.warnings)


__all__ = ["mtlx_dependencies"]
