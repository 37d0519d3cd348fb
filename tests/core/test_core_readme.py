"""renderer/core/README.md documents the module's boundary: its index names every
symbol the module binds, and every class's members, so that the page cannot fall
behind the bindings."""

from __future__ import annotations

import re
from pathlib import Path

from tessera.renderer import _core as core

README = Path(__file__).resolve().parents[2] / "renderer" / "core" / "README.md"
INDEX_HEADING = "## Index of bound symbols"
ENTRY = re.compile(r"^- `(\w+)`(?:: (.*))?$")


def _index() -> dict[str, set[str]]:
    """{symbol: its members} from the README's index, one `- `name`: `a`, `b`` a line."""
    text = README.read_text()
    assert INDEX_HEADING in text
    section = text.split(INDEX_HEADING, 1)[1].split("\n## ", 1)[0]
    index: dict[str, set[str]] = {}
    for line in section.splitlines():
        if m := ENTRY.match(line):
            index[m[1]] = set(re.findall(r"`(\w+)`", m[2] or ""))
    return index


def _members(cls: type) -> set[str]:
    """The public names a class adds to its bases (an enum's: its values)."""
    if members := getattr(cls, "__members__", None):
        return set(members)
    inherited = {name for base in cls.__mro__[1:] for name in dir(base)}
    return {name for name in dir(cls) if not name.startswith("_") and name not in inherited}


def test_the_readme_index_lists_every_bound_symbol():
    index = _index()
    bound = {name for name in dir(core) if not name.startswith("_")}
    assert set(index) == bound, f"missing from the README: {bound - set(index)}; stale: {set(index) - bound}"


def test_the_readme_index_lists_every_member_of_each_class():
    for name, listed in _index().items():
        obj = getattr(core, name)
        actual = _members(obj) if isinstance(obj, type) else set()
        assert listed == actual, f"{name}: missing {actual - listed}; stale {listed - actual}"
