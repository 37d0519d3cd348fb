"""Benchmarks against peers measured in the same run (see each module's docstring)."""

import os as _os

# Set before any benchmark imports numpy: OpenBLAS's idle worker threads spin and would
# take a core from the renderers being timed (the renderer sets the same for itself).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
