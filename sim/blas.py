"""One BLAS kernel and one SIMD level on every x86-64 machine, so that a trial replays bit
for bit across CPUs.

numpy's OpenBLAS picks its kernels by CPU at load time (DYNAMIC_ARCH): on an AVX-512 machine
the SkylakeX ones, on an AVX2 one (most AMD, older Intel) the Haswell ones. They sum in a
different order, the last bits of the MPC and WBC products differ, and a trial that falls
diverges from its committed row within a second. `pin()` sets ``OPENBLAS_CORETYPE=Haswell``
(AVX2 + FMA: every x86-64 CPU of the last decade) unless the user set it; `sim/__init__`
calls it, and every package's ``__init__`` imports ``sim`` first, so it happens before numpy
loads OpenBLAS. A process that imported numpy before any of our packages keeps its CPU's
kernel: `core()` reads the one in use, the manifest records it and `bench.replay` warns on a
difference (the fix: import one of the packages first, or export OPENBLAS_CORETYPE=Haswell).

numpy's own loops dispatch by CPU too: on an AVX-512 CPU (X86_V4) its arctan, exp, log,
arctan2, arccos and power differ from its AVX2 loops in the last bit (of 100,000 random
arguments: 11,974 arctans, 4,628 exps; the AVX2 ones are libm's), and the traversability
map's slopes (planners.traversability) with them: 74 of 280 validation rows on rough and
mixed differed from their committed rows on such a host, 0 with numpy's AVX-512 loops off.
`pin()` therefore also sets ``NPY_DISABLE_CPU_FEATURES`` (numpy's dispatch targets above
X86_V3, AVX2 + FMA) and caps torch's kernels at AVX2 (``ATEN_CPU_CAPABILITY``,
``ONEDNN_MAX_CPU_ISA``: the residual's actor sums in the same order on every CPU);
`numpy_simd()` names the levels numpy runs, which the manifest records.
"""

from __future__ import annotations

import ctypes
import glob
import os
import platform

KERNEL = "Haswell"
"""The OpenBLAS core type pinned on x86-64."""
PINNED = {
    "OPENBLAS_CORETYPE": KERNEL,
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
"""The variables `pin()` sets on x86-64 (numpy 2.4's dispatch targets above X86_V3 off)."""
THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""One BLAS / OpenMP thread, which `pin()` sets on every machine: the benchmark's workers and
training's processes always ran so, and a product that OpenBLAS splits over threads sums in
another order. A trial replayed in a process with the default pools (two threads on a
2-core host) could then end otherwise than its row: 3 of the 240 quadsdk rows of
results/teacher_variants_075_speeds (rough 0.75, seed 520, three speeds) replayed by
bench.replay changed outcome before this, none after."""
NUMPY_SIMD = ("X86_V3",)
"""numpy's dispatch levels in use under the pin (on any AVX2 + FMA CPU)."""


def pin() -> None:
    """Set `THREADS`, and `PINNED` on x86-64 (each unless already set); no effect on a
    library already loaded."""
    for name, value in THREADS.items():
        os.environ.setdefault(name, value)
    if platform.machine().lower() in ("x86_64", "amd64"):
        for name, value in PINNED.items():
            os.environ.setdefault(name, value)


def numpy_simd() -> list[str]:
    """numpy's SIMD dispatch levels in use in this process (e.g. ["X86_V3"] under the pin,
    ["X86_V3", "X86_V4", "AVX512_ICL"] on an AVX-512 CPU without it); [] where numpy does
    not say."""
    import importlib

    try:
        umath = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:
        return []
    features = getattr(umath, "__cpu_features__", {})
    return [t for t in getattr(umath, "__cpu_dispatch__", []) if features.get(t)]


def core() -> str | None:
    """The core type numpy's OpenBLAS runs with (e.g. "Haswell"); None where not found."""
    import numpy as np

    libs = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in sorted(glob.glob(os.path.join(libs, "libscipy_openblas*.so*"))):
        lib = ctypes.CDLL(path)  # already loaded by numpy: the same handle
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                value = fn()
                return value.decode().strip() if value else None
    return None


__all__ = ["KERNEL", "NUMPY_SIMD", "PINNED", "THREADS", "core", "numpy_simd", "pin"]
