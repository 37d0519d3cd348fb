"""Puts tests/ on sys.path so the volume tests share tests/stagekit.py and volkit.py."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
