"""Frame range expressions, as farm users write them.

Grammar (comma-separated items, spaces ignored):
    item   := frame | start "-" end [ ("x" | ":") step ]
    frame  := integer (may be negative: `-5`, `-10--2`)
so `1-100`, `1-100x2`, `1-99:2`, `1,5,9`, `1-10,20-30x5`. The result is sorted and
de-duplicated; an item whose end is below its start is an error rather than an empty
range, because that is always a typo on a farm.
"""

from __future__ import annotations

import re

from farm.errors import FrameRangeError

_ITEM = re.compile(r"^(?P<start>-?\d+)(?:-(?P<end>-?\d+)(?:[x:](?P<step>\d+))?)?$")

# A job with more frames than this is almost certainly a typo (1-1000000).
MAX_FRAMES = 100_000


def parse_frame_range(text: str) -> list[int]:
    """Parse a frame range expression into a sorted list of unique frames."""
    if not isinstance(text, str) or not text.strip():
        raise FrameRangeError("empty frame range")
    frames: set[int] = set()
    for raw in text.split(","):
        item = raw.replace(" ", "")
        match = _ITEM.match(item)
        if not match:
            raise FrameRangeError(f"bad frame range item {raw.strip()!r} in {text!r}")
        start = int(match["start"])
        if match["end"] is None:
            frames.add(start)
            continue
        end = int(match["end"])
        step = int(match["step"] or 1)
        if step <= 0:
            raise FrameRangeError(f"step must be positive in {raw.strip()!r}")
        if end < start:
            raise FrameRangeError(f"range {raw.strip()!r} ends before it starts")
        if (end - start) // step + 1 + len(frames) > MAX_FRAMES:
            raise FrameRangeError(f"frame range {text!r} has more than {MAX_FRAMES} frames")
        frames.update(range(start, end + 1, step))
    if len(frames) > MAX_FRAMES:
        raise FrameRangeError(f"frame range {text!r} has more than {MAX_FRAMES} frames")
    return sorted(frames)


def format_frame_range(frames: list[int]) -> str:
    """The shortest expression in this grammar for a list of frames (runs with a step)."""
    values = sorted(set(frames))
    if not values:
        return ""
    parts: list[str] = []
    i = 0
    while i < len(values):
        j = i
        if i + 1 < len(values):
            step = values[i + 1] - values[i]
            while j + 1 < len(values) and values[j + 1] - values[j] == step:
                j += 1
        if j - i >= 2:
            step = values[i + 1] - values[i]
            parts.append(f"{values[i]}-{values[j]}" + (f"x{step}" if step != 1 else ""))
            i = j + 1
        else:
            parts.append(str(values[i]))
            i += 1
    return ",".join(parts)
