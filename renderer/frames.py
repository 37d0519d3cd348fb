"""Frame ranges and frame tokens: one grammar for `tessera render` and the farm
(`tessera submit`, a job's `frames` and `outputs`), with husk's conventions.

Frame ranges (comma-separated items, spaces ignored):
    item   := frame | start "-" end [ ("x" | ":") step ]
    frame  := a number, negative or fractional allowed: `-5`, `-10--2`, `12.5`
so `1-100`, `1-100x2`, `1-99:2`, `1,5,9`, `1-10,20-30x5`, `10-12x0.5`. The end is
inclusive; the result is sorted and de-duplicated. An item whose end is before its start
is an error rather than an empty range, and so is a list of more than MAX_FRAMES frames:
both are always typos. The farm renders whole frames only (`parse_whole_frame_range`).

Frame tokens in a product name, an `-o` path or a job's `outputs` (N is a zero-padding
width; a negative frame keeps its sign in front of the padding, `-0003`):
  `$F`, `$FN`, `${F}`, `${FN}`  the integer part of the frame number
  `<F>`, `<FN>`                 the same, UDIM-style angle brackets
  `%d`, `%0Nd`                  printf style
  `$FF`, `${FF}`                the frame as a float (fractional frames)
"""

from __future__ import annotations

import math
import re

from tessera.renderer.errors import UsageError


class FrameRangeError(UsageError):
    """A frame range expression that does not follow the grammar above."""


_TOKEN = re.compile(
    r"\$\{FF\}|\$FF|\$\{F(\d*)\}|\$F(\d*)|<F(\d*)>|%(0?\d*)d"
)


def _frame_int(frame: float) -> int:
    # Houdini's $F is the integer part of the frame; the epsilon keeps 12.9999999 (a
    # sum of float increments) from becoming 12.
    return int(math.floor(frame + 1e-6))


def _float_text(frame: float) -> str:
    text = f"{frame:.6f}".rstrip("0").rstrip(".")
    return text or "0"


def expand_frame_tokens(template: str, frame: float) -> str:
    """`template` with every frame token replaced by `frame`."""

    def replace(match: re.Match[str]) -> str:
        if match.group(0) in ("$FF", "${FF}"):
            return _float_text(frame)
        width = next((g for g in match.groups() if g is not None), "")
        width = width.lstrip("0") or "0"
        number = _frame_int(frame)
        sign = "-" if number < 0 else ""
        return sign + str(abs(number)).zfill(int(width))

    return _TOKEN.sub(replace, template)


def has_frame_token(template: str) -> bool:
    return _TOKEN.search(template) is not None


# ASCII digits only: `\d` and float() also take full-width and other Unicode digits.
_NUMBER = r"-?[0-9]+(?:\.[0-9]+)?"
_ITEM = re.compile(rf"^(?P<start>{_NUMBER})(?:-(?P<end>{_NUMBER})(?:[x:](?P<step>[0-9]+(?:\.[0-9]+)?))?)?$")

# A list of more frames than this is almost certainly a typo (1-1000000).
MAX_FRAMES = 100_000


def parse_frame_range(text: str) -> list[float]:
    """A frame range expression as a sorted list of unique frames."""
    if not isinstance(text, str) or not text.strip():
        raise FrameRangeError("empty frame range")
    frames: set[float] = set()
    for raw in text.split(","):
        item = raw.replace(" ", "")
        match = _ITEM.match(item)
        if not match:
            raise FrameRangeError(f"bad frame range item {raw.strip()!r} in {text!r} (expected START, "
                                  "START-END or START-ENDxSTEP, comma-separated)")
        start = float(match["start"])
        end_text = match["end"] or match["start"]
        if not all(math.isfinite(float(v)) for v in (start, end_text, match["step"] or 1)):
            raise FrameRangeError(f"frame number too large in {raw.strip()!r}")
        if match["end"] is None:
            frames.add(start)
            continue
        end = float(match["end"])
        step = float(match["step"] or 1)
        if step <= 0:
            raise FrameRangeError(f"step must be positive in {raw.strip()!r}")
        if end < start:
            raise FrameRangeError(f"range {raw.strip()!r} ends before it starts")
        count = int((end - start) / step + 1e-9) + 1
        if count + len(frames) > MAX_FRAMES:
            raise FrameRangeError(f"frame range {text!r} has more than {MAX_FRAMES} frames")
        frames.update(start + k * step for k in range(count))
    if len(frames) > MAX_FRAMES:
        raise FrameRangeError(f"frame range {text!r} has more than {MAX_FRAMES} frames")
    return sorted(frames)


def parse_whole_frame_range(text: str) -> list[int]:
    """A frame range of whole frames only (the farm's tasks and outputs are keyed by
    integer frame)."""
    frames = parse_frame_range(text)
    fractional = next((f for f in frames if not f.is_integer()), None)
    if fractional is not None:
        raise FrameRangeError(f"frame range {text!r} has the fractional frame {fractional:g}; "
                              "a farm job renders whole frames")
    return [int(f) for f in frames]


def format_frame_range(frames: list[int]) -> str:
    """The shortest expression in this grammar for a list of whole frames (runs with a
    step)."""
    values = sorted(set(frames))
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


def frame_sequence(start: float, count: int = 1, increment: float = 1.0) -> list[float]:
    """husk's `-f START -n COUNT -i INC`."""
    if count < 1:
        raise UsageError(f"frame count must be at least 1, not {count}")
    if increment <= 0:
        raise UsageError(f"frame increment must be positive, not {increment}")
    return [start + k * increment for k in range(count)]
