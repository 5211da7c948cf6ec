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
import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from concurrent.futures import ThreadPoolExecutor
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
            "guards.cpp",
            "nominal.cpp",
            "tick.cpp",
            "episode.cpp",
        )
    )
}
"""Module name -> its C++ sources."""
HEADERS = (
    HERE / "native.hpp",
    HERE / "libs.hpp",
    HERE / "reference.hpp",
    HERE / "wbc_front.hpp",
    HERE / "tick.hpp",
    HERE / "world.hpp",
    HERE / "checks.hpp",
)
DEFINES = (
    "NDEBUG",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)
"""NDEBUG (Eigen's and Pinocchio's assertions off: they check, they compute nothing) and
Pinocchio's interface definitions (its CMake targets' INTERFACE_COMPILE_DEFINITIONS)."""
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


def _flags() -> tuple[list[str], list[str]]:
    """(compile, link) arguments of the module: g++ and its flags, defines and include
    directories; the libraries it links."""
    import pybind11

    prefix = _prefix()
    if not (prefix / "include" / "eigen3" / "Eigen").is_dir():
        raise BuildError("Eigen's headers not found in cmeel.prefix (install cmeel-eigen)")
    compiler = os.environ.get("CXX", "g++")
    if shutil.which(compiler) is None:
        raise BuildError(f"no C++ compiler {compiler!r} on PATH")
    lib = prefix / "lib"
    mj = _mujoco()
    compile_args = [
        compiler,
        *FLAGS,
        *(f"-D{d}" for d in DEFINES),
        f"-I{prefix / 'include'}",
        f"-I{prefix / 'include' / 'eigen3'}",
        f"-I{pybind11.get_include()}",
        f"-I{sysconfig.get_paths()['include']}",
        f"-I{mj.parent / 'include'}",
    ]
    link_args = [
        f"-L{lib}",
        "-lpinocchio_default",
        f"-lboost_python{sys.version_info.major}{sys.version_info.minor}",
        f"-Wl,-rpath,{lib}",
        f"-l:{mj.name}",
        f"-L{mj.parent}",
        f"-Wl,-rpath,{mj.parent}",
        "-ldl",
    ]
    return compile_args, link_args


def command(name: str) -> list[str]:
    """The one g++ command line that builds module `name` (what `build` runs in parts)."""
    compile_args, link_args = _flags()
    return [*compile_args, *map(str, SOURCES[name]), *link_args]


OBJECTS = HERE / ".obj"
"""Compiled sources, by a digest of everything that goes into them (git-ignored)."""


def _object(source: Path, compile_args: list[str], versions_json: str) -> Path:
    """Where `source`'s object is kept: named by the digest of its text, the headers', the
    compile arguments and the packages' versions (an unchanged source is not compiled again)."""
    h = hashlib.sha256()
    for part in (" ".join(compile_args), versions_json):
        h.update(part.encode())
    for f in (source, *HEADERS):
        h.update(f.read_bytes())
    return OBJECTS / f"{source.stem}-{h.hexdigest()[:16]}.o"


def _compile(source: Path, obj: Path, compile_args: list[str]) -> str:
    """Compile `source` into `obj` (atomically); "" or g++'s first error line."""
    fd, tmp = tempfile.mkstemp(suffix=".o", dir=OBJECTS)
    os.close(fd)
    try:
        cmd = [*(a for a in compile_args if a != "-shared"), "-c", str(source), "-o", tmp]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr)
            return f"g++ failed on {source.name}: {first.strip()[:300]}"
        os.replace(tmp, obj)
        return ""
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def build(name: str, force: bool = False) -> Path:
    """Build module `name` (unless newer than its source); its path. Each source is compiled
    on its own, in parallel, and its object kept: a change recompiles only what it touches."""
    out = module_path(name)
    # this file too: its flags and defines go into every object
    newest = max(f.stat().st_mtime for f in (*SOURCES[name], *HEADERS, Path(__file__)))
    stamp = stamp_path(name)
    current = json.dumps(versions(), sort_keys=True)
    fresh = out.is_file() and out.stat().st_mtime >= newest
    if not force and fresh and stamp.is_file() and stamp.read_text() == current:
        return out
    compile_args, link_args = _flags()
    OBJECTS.mkdir(exist_ok=True)
    objects = [_object(src, compile_args, current) for src in SOURCES[name]]
    todo = [(s, o) for s, o in zip(SOURCES[name], objects, strict=True) if force or not o.is_file()]
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        errors = [e for e in pool.map(lambda so: _compile(so[0], so[1], compile_args), todo) if e]
    if errors:
        raise BuildError(errors[0])
    keep = set(objects)
    for old in OBJECTS.glob("*.o"):  # objects of earlier versions of the sources
        if old not in keep and old.stem.rsplit("-", 1)[0] in {s.stem for s in SOURCES[name]}:
            old.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=out.suffix, dir=HERE)
    os.close(fd)
    try:
        cmd = [compile_args[0], "-shared", *map(str, objects), *link_args, "-o", tmp]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr)
            raise BuildError(f"linking {name} failed: {first.strip()[:300]}")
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
