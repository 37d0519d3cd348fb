"""Which build of the compiled core this machine runs: the x86-64-v4 (AVX-512) one where
the CPU has it, else the baseline x86-64 one. Both are built from the same sources and
compute the same bits (tests/core/test_path_stream.py), so a farm may mix machines.

`TESSERA_CORE=baseline` (or `avx512`) picks one by hand, for tests and profiling.
"""

from __future__ import annotations

import os

BUILDS = ("baseline", "avx512")
# What -march=x86-64-v4 lets the compiler use.
_V4_FLAGS = {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl", "avx2", "fma", "bmi2"}


def cpu_runs_avx512() -> bool:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return _V4_FLAGS <= set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return False


def chosen_build() -> str:
    chosen = os.environ.get("TESSERA_CORE", "")
    if chosen in BUILDS:
        return chosen
    return "avx512" if cpu_runs_avx512() else "baseline"
