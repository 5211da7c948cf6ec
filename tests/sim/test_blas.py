"""sim.blas: numpy's OpenBLAS runs the pinned kernel once our packages are imported first."""

import os
import platform
import subprocess
import sys

import pytest

from sim import blas

X86 = platform.machine().lower() in ("x86_64", "amd64")


@pytest.mark.skipif(not X86, reason="the kernel is pinned on x86-64 only")
def test_this_process_runs_the_pinned_kernel():
    assert blas.core() == os.environ.get("OPENBLAS_CORETYPE") == blas.KERNEL


def _numpy_first(unset: tuple[str, ...], what: str, manifest: str) -> list[str]:
    """A fresh process without ``unset`` that imports numpy before our packages: it prints
    ``what`` (a sim.blas expression) and the version_mismatches of ``manifest``."""
    env = {k: v for k, v in os.environ.items() if k not in unset}
    code = (
        "import numpy\n"
        "from bench.manifest import version_mismatches\n"
        "from sim import blas\n"
        f"print({what})\n"
        f"print(version_mismatches({manifest}))\n"
    )
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.splitlines()


@pytest.mark.skipif(not X86, reason="the kernel is pinned on x86-64 only")
def test_numpy_first_keeps_the_cpu_s_kernel_and_the_manifest_says_so():
    out = _numpy_first(("OPENBLAS_CORETYPE",), "blas.core()", "{'blas_core': 'NoSuchCore'}")
    assert out[0]  # the kernel numpy picked for this CPU, named
    assert "OpenBLAS kernel: results made with NoSuchCore, running " + out[0] in out[1]


AVX512 = X86 and "avx512f" in open("/proc/cpuinfo").read()


@pytest.mark.skipif(not X86, reason="the SIMD levels are pinned on x86-64 only")
def test_numpy_runs_its_avx2_loops_whose_arctan_and_exp_are_libm_s():
    """Under the pin numpy dispatches no further than X86_V3 on any CPU; its arctan and exp
    are then libm's (on an AVX-512 CPU its own AVX-512 loops differ in the last bit)."""
    import math

    import numpy as np

    assert blas.numpy_simd() == list(blas.NUMPY_SIMD)
    for name, value in blas.PINNED.items():
        assert os.environ.get(name) == value
    rng = np.random.default_rng(0)
    b = rng.normal(0.0, 1.0, 20000) * 10.0 ** rng.integers(-6, 2, 20000)
    e = rng.uniform(-40.0, 5.0, 20000)
    assert np.array_equal(np.arctan(b), [math.atan(v) for v in b])
    assert np.array_equal(np.exp(e), [math.exp(v) for v in e])


@pytest.mark.skipif(not AVX512, reason="needs an AVX-512 CPU to see numpy's own dispatch")
def test_numpy_first_on_an_avx512_cpu_runs_its_avx512_loops_and_the_manifest_says_so():
    out = _numpy_first(
        tuple(blas.PINNED), "' '.join(blas.numpy_simd())", "{'numpy_simd': ['X86_V3']}"
    )
    assert "X86_V4" in out[0].split()
    assert "numpy SIMD: results made with X86_V3, running " + out[0] in out[1]


def test_importing_sim_first_runs_one_blas_thread():
    """A fresh process without the thread variables that imports sim before numpy runs
    numpy's OpenBLAS on one thread, as the benchmark's workers do (a replay in-process then
    sums its products in their order)."""
    env = {k: v for k, v in os.environ.items() if k not in blas.THREADS}
    code = (
        "import sim, os, ctypes, glob, numpy\n"
        "libs = glob.glob(os.path.join(os.path.dirname(os.path.dirname(numpy.__file__)),"
        " 'numpy.libs', 'libscipy_openblas*.so*'))\n"
        "lib = ctypes.CDLL(libs[0])\n"
        "fn = getattr(lib, 'scipy_openblas_get_num_threads64_', None)"
        " or getattr(lib, 'scipy_openblas_get_num_threads')\n"
        "print(os.environ['OPENBLAS_NUM_THREADS'], fn())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["1", "1"]
