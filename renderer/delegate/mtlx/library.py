"""The MaterialX standard library (the `materialx` package's data libraries) and the
nodedef a node instantiates, found the way usdMtlx finds it (reader.cpp,
_FindMatchingNodeDef): first among the document's own nodedefs, then by the node's
`nodedef` attribute, then among the standard library's nodedefs of the node's category
whose output type is the node's type and whose inputs match the node's exactly; the
nodedef flagged `isdefaultversion` (or one with no version) wins.
"""

from __future__ import annotations

import MaterialX as mx

from tessera.renderer.delegate.mtlx import stdlib
from tessera.renderer.delegate.mtlx.values import SHADER_TYPES


def standard_library() -> mx.Document:
    """The standard library as one document: the network compiler's (stdlib.py), loaded
    once per process (about 0.35 s) and read-only."""
    return stdlib.library()


def _version_match(nodedef: mx.NodeDef, version: str) -> tuple[bool, bool]:
    """(matches, explicitly the default) for a node asking for `version` ("" = default)."""
    if version:
        return nodedef.getVersionString() == version, False
    return True, nodedef.getDefaultVersion()


def _matching(document: mx.Document, node: mx.Node, interface: mx.Node | None) -> mx.NodeDef | None:
    best = None
    version = node.getVersionString()
    for nodedef in document.getMatchingNodeDefs(node.getCategory()):
        if not mx.targetStringsMatch(node.getTarget(), nodedef.getTarget()):
            continue
        if interface is not None and not interface.hasExactInputMatch(nodedef, ""):
            continue
        if nodedef.getType() != node.getType():
            continue
        matches, explicit_default = _version_match(nodedef, version)
        if not matches:
            continue
        if version or explicit_default:
            return nodedef
        best = nodedef  # implicitly a default: the last such one, as usdMtlx
    return best


def node_definition(node: mx.Node, match_inputs: bool | None = None) -> mx.NodeDef | None:
    """The nodedef `node` instantiates (its document's own, else the standard library's),
    or None for a node MaterialX does not know. `match_inputs`: whether the inputs' types
    must match too; by default not for shader nodes inside graphs, as usdMtlx's
    _GetNodeDef (a material's shader nodes are matched with inputs: AddShaderNode)."""
    nodedef = node.getNodeDef()
    if nodedef is not None:
        return nodedef
    if match_inputs is None:
        match_inputs = node.getType() not in SHADER_TYPES
    interface = node if match_inputs else None
    nodedef = _matching(node.getDocument(), node, interface)
    if nodedef is not None:
        return nodedef
    library = standard_library()
    if node.hasNodeDefString():
        nodedef = library.getNodeDef(node.getNodeDefString())
        if nodedef is not None:
            return nodedef
    return _matching(library, node, interface)


def inheritance_stack(nodedef: mx.NodeDef) -> list[mx.NodeDef]:
    """`nodedef` and the nodedefs it inherits from, most derived last."""
    stack: list[mx.NodeDef] = []
    seen: set[str] = set()
    current: mx.NodeDef | None = nodedef
    while current is not None:
        if current.getNamePath() in seen:
            raise ValueError(f"nodedef inheritance cycle at {current.getName()}")
        seen.add(current.getNamePath())
        stack.append(current)
        parent = current.getInheritString()
        found = current.getDocument().getChild(parent) if parent else None
        current = found if isinstance(found, mx.NodeDef) else None
    return stack[::-1]


def why_no_definition(node: mx.Node) -> str:
    """Why `node` matched no nodedef, for the warning: an unknown category, no nodedef of
    its output type, or the inputs whose types no nodedef of its category takes."""
    category, output_type = node.getCategory(), node.getType()
    candidates = [nd for doc in (node.getDocument(), standard_library())
                  for nd in doc.getMatchingNodeDefs(category)]
    if not candidates:
        return f"no node definition for '{category}' in the document or the standard library"
    typed = [nd for nd in candidates if nd.getType() == output_type]
    if not typed:
        types = sorted({nd.getType() for nd in candidates})
        return f"'{category}' has no node definition of type {output_type} (it has: {', '.join(types)})"
    mismatches = []
    for mtlx_input in node.getInputs():
        declared = {nd.getActiveInput(mtlx_input.getName()).getType() for nd in typed
                    if nd.getActiveInput(mtlx_input.getName()) is not None}
        if not declared:
            mismatches.append(f"input '{mtlx_input.getName()}' is not an input of '{category}'")
        elif mtlx_input.getType() not in declared:
            mismatches.append(f"input '{mtlx_input.getName()}' is {mtlx_input.getType()}, the node "
                              f"definitions take {' or '.join(sorted(declared))}")
    if mismatches:
        return "a type mismatch: " + "; ".join(mismatches)
    return f"no node definition of '{category}' ({output_type}) matches its inputs and version"


__all__ = ["inheritance_stack", "node_definition", "standard_library", "why_no_definition"]
