"""The vector width the kernels are compiled for: 512 bits where the CPU has AVX-512.

LLVM's tuning for recent Xeons prefers 256-bit vectors even where 512-bit ones exist; the
engine's lane loops are long, regular and free of calls, and run faster at 512 (case 3, a
block of 64 runs, alternated A/B on this machine's Sapphire Rapids: see README, Speed).
The width changes no bit: every lane rounds as the scalar code does, and nothing is
reassociated or contracted (no fastmath). `IT2EXP_VECTOR_BITS=256` keeps LLVM's default.

numba reads NUMBA_CPU_FEATURES when it creates its code generator (its first compile or
cache load in the process) and then for the whole process, so the setting is made
through that variable, at import of it2exp.compiled: the host's features plus
"-prefer-256-bit". It then applies to all numba code of the process, and to the
processes it starts; a NUMBA_CPU_FEATURES set by the user is left alone. numba's cache
keys on the features, so each width is compiled once.
"""
from __future__ import annotations

import os

VECTOR_BITS = "IT2EXP_VECTOR_BITS"


def configure_vector_width() -> None:
    """Set NUMBA_CPU_FEATURES for 512-bit vectors unless IT2EXP_VECTOR_BITS=256, the user set
    NUMBA_CPU_FEATURES, or the CPU lacks AVX-512F. ValueError for any other width."""
    bits = os.environ.get(VECTOR_BITS, "512")
    if bits not in ("256", "512"):
        raise ValueError(f"{VECTOR_BITS}={bits!r}: the kernels' vector width must be 256 or 512 (bits)")
    if bits == "256" or "NUMBA_CPU_FEATURES" in os.environ:
        return
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    if features.get("avx512f"):
        os.environ["NUMBA_CPU_FEATURES"] = features.flatten() + ",-prefer-256-bit"


def vector_width() -> str:
    """What this process's kernels are compiled for, in words (benchmarks print it)."""
    if os.environ.get("NUMBA_CPU_FEATURES", "").endswith(",-prefer-256-bit"):
        return "512-bit vectors (AVX-512; IT2EXP_VECTOR_BITS=256 for LLVM's default)"
    return "LLVM's default vector width for this CPU (IT2EXP_VECTOR_BITS=512 and AVX-512 give 512 bits)"
