"""Frame lists and frame tokens in output paths, with husk's conventions.

Tokens in a product name or `-o` path (N is a zero-padding width):
  `$F`, `$FN`, `${F}`, `${FN}`  the integer part of the frame number
  `<F>`, `<FN>`                 the same, UDIM-style angle brackets
  `%d`, `%0Nd`                  printf style
  `$FF`, `${FF}`                the frame as a float (fractional frames)
"""

from __future__ import annotations

import math
import re

from renderer.errors import UsageError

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


_RANGE = re.compile(
    r"^\s*(-?\d+(?:\.\d+)?)\s*(?:-\s*(-?\d+(?:\.\d+)?)\s*(?:[x:]\s*(\d+(?:\.\d+)?))?)?\s*$"
)


def parse_frame_range(text: str) -> list[float]:
    """`"5"`, `"1-100"` or `"1-100x2"` (end inclusive) into a list of frames."""
    match = _RANGE.match(text)
    if not match:
        raise UsageError(f"bad frame range {text!r}; expected START, START-END or START-ENDxSTEP")
    start = float(match.group(1))
    end = float(match.group(2)) if match.group(2) is not None else start
    step = float(match.group(3)) if match.group(3) is not None else 1.0
    if step <= 0:
        raise UsageError(f"bad frame range {text!r}: the step must be positive")
    if end < start:
        raise UsageError(f"bad frame range {text!r}: the end is before the start")
    count = int((end - start) / step + 1e-9) + 1
    return [start + k * step for k in range(count)]


def frame_sequence(start: float, count: int = 1, increment: float = 1.0) -> list[float]:
    """husk's `-f START -n COUNT -i INC`."""
    if count < 1:
        raise UsageError(f"frame count must be at least 1, not {count}")
    if increment <= 0:
        raise UsageError(f"frame increment must be positive, not {increment}")
    return [start + k * increment for k in range(count)]
