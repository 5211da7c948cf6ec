"""Compile the native parts of the control stack (`make setup` runs it; seconds to a minute).

    python -m sim.native.build [--force]

Builds `sim/native/_native<EXT_SUFFIX>` from its C++ sources with g++ against the headers
and libraries the venv's packages ship: Pinocchio, Boost.Python and Eigen from the cmeel
prefix, MuJoCo's from its package, pybind11's headers. The flags are the ones bit-for-bit
replay depends on: x86-64's baseline instruction set (no -march: Pinocchio's wheel is built
so) and no fused multiply-adds (-ffp-contract=off, as numba compiles controllers.wbc_kernel).
Exit 0 when the module is built (or up to date), 2 with a one-line error when it cannot be.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCES = {
    "_native": tuple(
        HERE / f
        for f in (
            "module.cpp",
            "wbc_front.cpp",
            "world.cpp",
            "stack.cpp",
            "mpc.cpp",
            "course.cpp",
            "search.cpp",
            "stability.cpp",
            "feasible.cpp",
        )
    )
}
"""Module name -> its C++ sources."""
HEADERS = (HERE / "native.hpp", HERE / "libs.hpp")
DEFINES = (
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)
"""Pinocchio's interface definitions (its CMake targets' INTERFACE_COMPILE_DEFINITIONS)."""
FLAGS = ("-O2", "-std=c++17", "-shared", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden")


STAMPED = (
    "pin", "mujoco", "numpy", "daqp", "quadprog", "cmeel-boost", "cmeel-eigen", "pybind11",
)  # fmt: skip
"""Packages whose headers or libraries the module is built against (or whose ABI it calls):
their versions are stamped beside it, and a module built against others is not loaded."""


def versions() -> dict[str, str]:
    """Installed versions of the STAMPED packages."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in STAMPED:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "missing"
    return out


def stamp_path(name: str) -> Path:
    """The versions module `name` was built against (JSON beside it)."""
    return HERE / f"{name}.stamp.json"


class BuildError(RuntimeError):
    """The native module cannot be built here (one line)."""


def module_path(name: str) -> Path:
    """Where module `name` is (or would be) built."""
    return HERE / f"{name}{sysconfig.get_config_var('EXT_SUFFIX')}"


def _prefix() -> Path:
    import cmeel  # noqa: F401  (the package that puts the prefix on sys.path)

    for entry in map(Path, sys.path):
        candidate = entry / "cmeel.prefix"
        if (candidate / "include" / "pinocchio").is_dir():
            return candidate
    site = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"
    if (site / "include" / "pinocchio").is_dir():
        return site
    raise BuildError("Pinocchio's headers (cmeel.prefix/include/pinocchio) not found")


def _mujoco() -> Path:
    """MuJoCo's shared library in its Python package (headers beside it in include/)."""
    import mujoco

    here = Path(mujoco.__file__).parent
    found = sorted(here.glob("libmujoco.so*"))
    if not found or not (here / "include" / "mujoco" / "mujoco.h").is_file():
        raise BuildError(f"MuJoCo's library or headers not found in {here}")
    return found[0]


def command(name: str) -> list[str]:
    """The g++ command line that builds module `name`."""
    import pybind11

    prefix = _prefix()
    if not (prefix / "include" / "eigen3" / "Eigen").is_dir():
        raise BuildError("Eigen's headers not found in cmeel.prefix (install cmeel-eigen)")
    compiler = os.environ.get("CXX", "g++")
    if shutil.which(compiler) is None:
        raise BuildError(f"no C++ compiler {compiler!r} on PATH")
    lib = prefix / "lib"
    mj = _mujoco()
    return [
        compiler,
        *FLAGS,
        *(f"-D{d}" for d in DEFINES),
        f"-I{prefix / 'include'}",
        f"-I{prefix / 'include' / 'eigen3'}",
        f"-I{pybind11.get_include()}",
        f"-I{sysconfig.get_paths()['include']}",
        f"-I{mj.parent / 'include'}",
        *map(str, SOURCES[name]),
        f"-L{lib}",
        "-lpinocchio_default",
        f"-lboost_python{sys.version_info.major}{sys.version_info.minor}",
        f"-Wl,-rpath,{lib}",
        f"-l:{mj.name}",
        f"-L{mj.parent}",
        f"-Wl,-rpath,{mj.parent}",
        "-ldl",
    ]


def build(name: str, force: bool = False) -> Path:
    """Build module `name` (unless newer than its source); its path."""
    out = module_path(name)
    newest = max(f.stat().st_mtime for f in (*SOURCES[name], *HEADERS))
    stamp = stamp_path(name)
    current = json.dumps(versions(), sort_keys=True)
    fresh = out.is_file() and out.stat().st_mtime >= newest
    if not force and fresh and stamp.is_file() and stamp.read_text() == current:
        return out
    fd, tmp = tempfile.mkstemp(suffix=out.suffix, dir=HERE)
    os.close(fd)
    cmd = command(name) + ["-o", tmp]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr)
            raise BuildError(f"g++ failed on {name}: {first.strip()[:300]}")
        os.replace(tmp, out)
        stamp.write_text(current)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    args = p.parse_args(argv)
    try:
        for name in SOURCES:
            print(f"built {build(name, args.force)}")
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
