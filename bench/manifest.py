"""manifest.json beside trials.csv: what produced it, on what, with which configuration.

Holds package versions, the git commit (and whether the tree was dirty), CPU and platform,
the full configuration, the seeds, and sha256 hashes of the checkpoint and user terrain
files (and of the residual planner's default checkpoint when the grid uses it). `config_key`
hashes what defines the trials (grid, metrics, those hashes); `--resume` refuses a directory
whose key differs.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from bench.spec import DEFAULT_ROBOT
from sim.blas import core as blas_core
from sim.blas import numpy_simd
from sim.exceptions import ConfigError
from sim.provenance import file_sha256, git_info

MANIFEST = "manifest.json"
PACKAGES = (
    "stepbench",
    "numpy",
    "scipy",
    "pandas",
    "mujoco",
    "pin",
    "proxsuite",
    "osqp",
    "qpsolvers",
    "daqp",
    "quadprog",
    "casadi",
    "torch",
    "stable-baselines3",
    "matplotlib",
    "tqdm",
    "ray",
)


def installed_version(name: str) -> str | None:
    """Installed version of distribution `name` (None: not installed)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def package_versions() -> dict[str, str | None]:
    """Installed version of each package that can change a result (None: not installed)."""
    return {name: installed_version(name) for name in PACKAGES}


def cpu_info() -> dict[str, Any]:
    model = platform.processor() or None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "model": model,
        "count": os.cpu_count(),
        "available": affinity,
        "machine": platform.machine(),
    }


def _default_checkpoint(grid: dict[str, Any]) -> dict[str, Any] | None:
    """The residual planner's committed default checkpoint, when the grid uses it."""
    from planners import LEARNED_PLANNERS

    if grid.get("checkpoint") or not set(LEARNED_PLANNERS) & set(grid.get("planners", ())):
        return None
    try:
        from policies.residual import DEFAULT_CHECKPOINT
    except Exception:  # noqa: BLE001 - the policy package is optional here
        return None
    path = Path(DEFAULT_CHECKPOINT)
    return {"path": str(path), "sha256": file_sha256(path) if path.exists() else None}


def config_key(config: dict[str, Any]) -> str:
    """sha256 of the trial-defining configuration (canonical JSON)."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def build_manifest(
    grid: dict[str, Any],
    metrics: dict[str, Any],
    run: dict[str, Any],
    seeds: list[int],
    n_trials: int,
) -> dict[str, Any]:
    """The manifest of a run (grid = GridConfig.to_dict() of the resolved grid)."""
    hashes = {}
    for key in ("checkpoint", "terrain_file"):
        if grid.get(key):
            hashes[key] = {"path": grid[key], "sha256": file_sha256(grid[key])}
    default = _default_checkpoint(grid)
    if default is not None:
        hashes["checkpoint"] = default
    trial_config = {
        "grid": grid,
        "metrics": metrics,
        "hashes": {k: v["sha256"] for k, v in sorted(hashes.items())},
    }
    return {
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "config_key": config_key(trial_config),
        "config": {"grid": grid, "metrics": metrics, "run": run},
        "seeds": seeds,
        "n_trials": n_trials,
        "robot": grid.get("robot", DEFAULT_ROBOT),
        "hashes": hashes,
        "git": git_info(),
        "packages": package_versions(),
        "blas_core": blas_core(),
        "numpy_simd": numpy_simd(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu_info(),
        "argv": sys.argv,
    }


def write_manifest(directory: Path, manifest: dict[str, Any]) -> Path:
    path = Path(directory) / MANIFEST
    tmp = path.with_name(MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def read_manifest(directory: Path) -> dict[str, Any] | None:
    path = Path(directory) / MANIFEST
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: unreadable manifest ({exc})") from None


def version_mismatches(manifest: dict[str, Any]) -> list[str]:
    """One line per package whose version in `manifest["packages"]` differs from the one
    installed now (e.g. "mujoco: results made with 4.0.1, running 4.1.0"), and one if the
    OpenBLAS kernel or numpy's SIMD levels do (sim.blas); [] when all agree or the manifest
    records none."""
    recorded = manifest.get("packages") or {}
    out = []
    for name in sorted(recorded):
        then, now = recorded[name], installed_version(name)
        if then == now:
            continue
        made = f"made with {then}" if then is not None else "made without it"
        running = f"running {now}" if now is not None else "not installed now"
        out.append(f"{name}: results {made}, {running}")
    then_core = manifest.get("blas_core")
    now_core = blas_core()
    if then_core and now_core and then_core != now_core:
        out.append(
            f"OpenBLAS kernel: results made with {then_core}, running {now_core} "
            "(export OPENBLAS_CORETYPE=" + then_core + ", see sim.blas)"
        )
    then_simd, now_simd = manifest.get("numpy_simd"), numpy_simd()
    if then_simd is not None and now_simd and list(then_simd) != now_simd:
        out.append(
            f"numpy SIMD: results made with {' '.join(then_simd) or 'baseline'}, running "
            f"{' '.join(now_simd)} (import one of stepbench's packages before numpy, see sim.blas)"
        )
    return out


def warn_version_mismatches(directory: Path) -> list[str]:
    """Print `warning: ...` on stderr for each version_mismatches line of DIR/manifest.json
    (nothing when there is no manifest); return the lines. Raises ConfigError if the
    manifest is unreadable."""
    manifest = read_manifest(Path(directory))
    lines = version_mismatches(manifest) if manifest else []
    for line in lines:
        print(f"warning: {line}", file=sys.stderr)
    return lines


def check_same_config(
    directory: Path,
    manifest: dict[str, Any],
    metrics_defaults: dict[str, Any] | None = None,
    ignore_hashes: bool = False,
) -> None:
    """Raise ConfigError (naming what differs) unless `directory` holds the same config.

    metrics_defaults: today's MetricsConfig as a dict; a metrics setting added after the
    directory was made counts as its default there (it did not exist, so the old run did
    what the default does). ignore_hashes: the input files' hashes (the checkpoint's) may
    differ (the rows that depend on them are run again)."""
    old = read_manifest(directory)
    if old is None:
        return
    if old.get("config_key") == manifest["config_key"]:
        return
    if metrics_defaults is not None or ignore_hashes:
        cfg = old.get("config", {})
        hashes = manifest.get("hashes", {}) if ignore_hashes else old.get("hashes", {})
        filled = {
            "grid": cfg.get("grid", {}),
            "metrics": {**(metrics_defaults or {}), **cfg.get("metrics", {})},
            "hashes": {k: v["sha256"] for k, v in sorted(hashes.items())},
        }
        if config_key(filled) == manifest["config_key"]:
            return

    def flat(m: dict[str, Any]) -> dict[str, Any]:
        c = m.get("config", {})
        hashes = {f"{k} sha256": v.get("sha256") for k, v in m.get("hashes", {}).items()}
        return {**c.get("grid", {}), **c.get("metrics", {}), **hashes}

    before, now = flat(old), flat(manifest)
    diff = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
    raise ConfigError(
        f"--resume: {directory} was made with another configuration "
        f"(differs in: {', '.join(diff) or 'code version'}); use another --out"
    )


__all__ = [
    "MANIFEST",
    "build_manifest",
    "check_same_config",
    "config_key",
    "package_versions",
    "read_manifest",
    "version_mismatches",
    "warn_version_mismatches",
    "write_manifest",
]
