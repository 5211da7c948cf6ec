"""Compiled parts of the control stack, bit for bit the Python code they replace.

`python -m sim.native.build` (run by `make setup`) compiles them into one module, `_native`:
the set-up of the whole-body QP (`wbc_front.cpp`, for controllers.wbc), the world's step and
state readout (`world.cpp`, for sim.world), the references (`stack.cpp`), the stack's
nominal tick (`tick.cpp`, for controllers.stack), the MPC's build, solve and prediction
(`mpc.cpp`, for controllers.mpc), the trial loop's geometry (`course.cpp`, for
episode.course, episode.loop and sim.terrain), Quad-SDK's spiral search (`search.cpp`, for
planners.quadsdk), the stability observer's sample (`stability.cpp`, for bench.stability),
the feasible-region check (`feasible.cpp`, for bench.feasible), the safety guards
(`guards.cpp`, for planners.guards) and the nominal footholds of Raibert and Quad-SDK
(`nominal.cpp`). `module()` gives it when it is built, else None, and the Python paths run
instead with the same results, only slower (bench.perf prints which).
"""

from __future__ import annotations

import glob
import json
import os
from collections.abc import Callable
from functools import cache
from types import ModuleType
from typing import Any


@cache
def numpy_blas() -> str:
    """Path of the OpenBLAS library numpy computes its products with (already loaded)."""
    import numpy as np

    libs = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    found = sorted(glob.glob(os.path.join(libs, "libscipy_openblas64_*.so*")))
    if not found:
        raise ImportError(f"numpy's OpenBLAS (libscipy_openblas64_) not found in {libs}")
    return found[0]


@cache
def module() -> ModuleType | None:
    """The compiled `_native` module, or None when it is not built, was built against other
    versions of the packages it uses (`build.STAMPED`), or fails to load."""
    from sim.native import build

    stamp = build.stamp_path("_native")
    if not stamp.is_file() or json.loads(stamp.read_text()) != build.versions():
        return None
    try:
        from sim.native import _native  # type: ignore[attr-defined]

        _native.init_blas(numpy_blas())
    except (ImportError, RuntimeError):
        return None
    return _native


LIBM = ("cos", "sin", "hypot", "arctan")
"""numpy's functions of float64 arrays that compiled parts call as libm's: the body
reference calls all four (and falls back to numpy's hypot and arctan where they differ)."""
PLANNER_LIBM = ("cos", "sin", "hypot")
"""The ones the planners' and guards' compiled parts call (`bound`): no arctan, whose numpy
loop is vectorised on AVX-512 CPUs (9 of 4096 arguments differ there in the last bit)."""


@cache
def libm_is_numpys(names: tuple[str, ...] = LIBM) -> bool:
    """Whether numpy's ``names`` (of `LIBM`) of float64 arrays are libm's on this CPU, which
    the compiled planners' parts and the body reference call (numpy may vectorise them,
    e.g. with AVX-512): compared on 4096 random arguments each, once per process; False when
    the module is not built."""
    unknown = set(names) - set(LIBM)
    if unknown:
        raise ValueError(f"libm_is_numpys: unknown {sorted(unknown)}; valid: {', '.join(LIBM)}")
    module_ = module()
    if module_ is None:
        return False
    import numpy as np

    rng = np.random.default_rng(0)
    a = rng.uniform(-10.0, 10.0, 4096)
    b = rng.normal(0.0, 1.0, 4096) * 10.0 ** rng.integers(-6, 2, 4096)
    c, s, h, t = module_.libm(a, b)
    ours = {"cos": (np.cos(a), c), "sin": (np.sin(a), s), "hypot": (np.hypot(a, b), h),
            "arctan": (np.arctan(b), t)}  # fmt: skip
    return all(np.array_equal(*ours[name]) for name in names)


def bound(
    current: tuple[object, Any] | None, key: object, make: Callable[[ModuleType], Any]
) -> tuple[object, Any]:
    """`current` when it was made for `key` (a terrain, a map), else (key, make(module)): a
    compiled object bound to one terrain; None in its place where the module is not built or
    numpy's cos / sin / hypot are not libm's (`libm_is_numpys(PLANNER_LIBM)`: the planners'
    compiled parts call libm)."""
    if current is not None and current[0] is key:
        return current
    mod = module()
    return (key, make(mod) if mod is not None and libm_is_numpys(PLANNER_LIBM) else None)


def available() -> bool:
    """Whether the compiled module is built and loads."""
    return module() is not None


__all__ = ["LIBM", "PLANNER_LIBM", "available", "bound", "libm_is_numpys", "module", "numpy_blas"]
