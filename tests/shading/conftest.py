"""The shading tests share tests/stagekit.py and write prepared textures to a cache of
their own (TESSERA_TEXTURE_CACHE), never the user's."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


@pytest.fixture(autouse=True)
def texture_cache(tmp_path, monkeypatch) -> Path:
    cache = tmp_path / "texture-cache"
    monkeypatch.setenv("TESSERA_TEXTURE_CACHE", str(cache))
    return cache
