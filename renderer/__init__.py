"""Tessera's renderer: the USD scene layer (delegate), settings, color, output and CLI
over the C++ path-tracing core `renderer._core`."""

__version__ = "0.1.0"

import os as _os

# OpenBLAS's worker threads spin after a BLAS call and steal cores from the render
# threads; the scene layer needs no threaded BLAS.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
