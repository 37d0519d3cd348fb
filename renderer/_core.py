"""`renderer._core`, the compiled core: the build this CPU runs (see core_build.py)."""

import importlib
import sys

from tessera.renderer.core_build import chosen_build

sys.modules[__name__] = importlib.import_module(f"tessera.renderer._core_{chosen_build()}")
