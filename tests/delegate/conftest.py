"""Puts tests/ on sys.path so the scene-layer tests share tests/stagekit.py; prepared
textures go to a cache of the test session, never the user's."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


@pytest.fixture(autouse=True)
def _texture_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("TESSERA_TEXTURE_CACHE", str(tmp_path_factory.getbasetemp() / "textures"))
