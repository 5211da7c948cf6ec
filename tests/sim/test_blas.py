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


@pytest.mark.skipif(not X86, reason="the kernel is pinned on x86-64 only")
def test_numpy_first_keeps_the_cpu_s_kernel_and_the_manifest_says_so():
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    code = (
        "import numpy\n"
        "from bench.manifest import version_mismatches\n"
        "from sim import blas\n"
        "print(blas.core())\n"
        "print(version_mismatches({'blas_core': 'NoSuchCore'}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert out[0]  # the kernel numpy picked for this CPU, named
    assert "OpenBLAS kernel: results made with NoSuchCore, running " + out[0] in out[1]
