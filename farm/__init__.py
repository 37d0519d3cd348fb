"""Tessera's render farm: jobs, the persistent store, scheduling, workers, assembly."""

import os as _os

# Render subprocesses import numpy through farm modules before the renderer: make sure
# OpenBLAS never starts threads that would spin beside the render threads.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
