"""Puts tests/ on sys.path so the MaterialX tests share tests/stagekit.py."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
