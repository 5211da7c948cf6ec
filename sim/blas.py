"""One BLAS kernel on every x86-64 machine, so that a trial replays bit for bit across CPUs.

numpy's OpenBLAS picks its kernels by CPU at load time (DYNAMIC_ARCH): on an AVX-512 machine
the SkylakeX ones, on an AVX2 one (most AMD, older Intel) the Haswell ones. They sum in a
different order, the last bits of the MPC and WBC products differ, and a trial that falls
diverges from its committed row within a second. `pin()` sets ``OPENBLAS_CORETYPE=Haswell``
(AVX2 + FMA: every x86-64 CPU of the last decade) unless the user set it; `sim/__init__`
calls it, and every package's ``__init__`` imports ``sim`` first, so it happens before numpy
loads OpenBLAS. A process that imported numpy before any of our packages keeps its CPU's
kernel: `core()` reads the one in use, the manifest records it and `bench.replay` warns on a
difference (the fix: import one of the packages first, or export OPENBLAS_CORETYPE=Haswell).
"""

from __future__ import annotations

import ctypes
import glob
import os
import platform

KERNEL = "Haswell"
"""The OpenBLAS core type pinned on x86-64."""


def pin() -> None:
    """Set OPENBLAS_CORETYPE (x86-64, not already set); no effect once OpenBLAS is loaded."""
    if platform.machine().lower() in ("x86_64", "amd64"):
        os.environ.setdefault("OPENBLAS_CORETYPE", KERNEL)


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


__all__ = ["KERNEL", "core", "pin"]
