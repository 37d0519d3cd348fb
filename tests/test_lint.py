"""The repository passes `ruff check` (rules in pyproject.toml, [tool.ruff]).

ruff is in the `test` extras, so the suite keeps the code lint-clean from now on.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_ruff_check_passes() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "."],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, f"ruff check found problems (exit {proc.returncode}):\n{proc.stdout}{proc.stderr}"
