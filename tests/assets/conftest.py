"""The public-asset tests: tests/ on sys.path (assetkit), and one texture cache for the
module's renders (TESSERA_TEXTURE_CACHE, never the user's)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="module")
def texture_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("texture-cache")
