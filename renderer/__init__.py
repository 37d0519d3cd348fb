"""Tessera's renderer: the USD scene layer (delegate), settings, color, output and CLI
over the C++ path-tracing core `tessera.renderer._core`."""

import os as _os
from importlib import metadata as _metadata

try:
    # The distribution's version: from git tags when the wheel was built, or written by
    # scripts/install_dev_package.py for a development checkout.
    __version__ = _metadata.version("tessera")
except _metadata.PackageNotFoundError:
    __version__ = "0+unknown"

# OpenBLAS's worker threads spin after a BLAS call and steal cores from the render
# threads; the scene layer needs no threaded BLAS.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
