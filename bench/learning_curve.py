"""Validation-seed success per terrain family against training steps (issue 17's figure).

    python -m bench.learning_curve --run runs/residual_v5:seed0 --run runs/residual_v5_seed1:seed1 \
        --out results/learning_curve [--difficulties 0.4,0.6] [--seeds 5] [--first-seed 500] \
        [--last-only] [--checkpoint policies/checkpoints/residual_v5:seed0]
    python -m bench.learning_curve --replot --out results/learning_curve --baselines CSV

For each training run directory (policies.train's ``--run-dir``; ``:label`` names its line)
the points are the DAgger warm start (``imitation/``, at its environment steps) and every
periodic PPO checkpoint (``checkpoints/step_<n>``, exported by policies.export into
``<run-dir>/exported/``, at the warm start's steps plus n; ``--last-only``: the last one).
``--checkpoint DIR[:label]`` adds an exported checkpoint (a policies.train ``--out``) as one
more point of its line, at its manifest's DAgger plus PPO steps.
``--deploy`` says how each point's policy drives the planner: ``deployed`` (the default) with
the switches ``policies.train`` writes (policies.residual.DEFAULT_DEPLOY, what a shipped
checkpoint runs with), ``as-trained`` with none (the policy acting everywhere, as in the
training env); a point whose manifest says otherwise is scored through a copy of it under
OUT/checkpoints/ with the manifest's ``deploy`` field set.
Each point runs the residual planner with that checkpoint on every family at the given
difficulties and VALIDATION seeds (sim.seeds: the range for choosing checkpoints; reference
and held-out seeds are refused), through the same trials as bench.compare. Writes
OUT/<label>/<steps>/trials.csv per point (resumable), OUT/curve.csv (one row per run, point
and family) and OUT/learning_curve.png; with ``--baselines CSV`` (a results trials.csv that
holds other planners on the same trials, e.g. results/calibration) OUT/baselines.csv and
a dashed line per planner. ``--replot`` runs nothing: it redraws OUT's figure from its
curve.csv (after a baseline's rows changed; the run directories are not committed).
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from bench.compare import OneLineParser, comma_list, default_workers
from bench.grid import GridConfig
from bench.runner import RunConfig, run_grid
from sim import seeds
from sim.exceptions import ConfigError, StepbenchError
from sim.terrain_families import TERRAINS

CURVE_FILE = "curve.csv"
FIGURE_FILE = "learning_curve.png"
BASELINE_FILE = "baselines.csv"
DEPLOY_MODES = ("deployed", "as-trained")
"""How a point's policy drives the residual planner (see the module docstring)."""


@dataclass(frozen=True)
class Point:
    """One checkpoint of a run: its label, environment steps and directory."""

    label: str
    steps: int
    checkpoint: Path


def run_points(run_dir: Path, label: str, export_dir: Path, last_only: bool = False) -> list[Point]:
    """The warm start and every periodic checkpoint of ``run_dir`` (with ``last_only`` the
    last one only; exported under ``export_dir`` on first use), in step order."""
    from policies.export import export
    from policies.residual import read_manifest

    warm = run_dir / "imitation"
    if not (warm / "manifest.json").is_file():
        raise ConfigError(f"{run_dir}: no imitation/ checkpoint (not a policies.train run dir)")
    m = read_manifest(warm)
    base = int((m.get("imitation") or {}).get("steps", 0))
    points = [Point(label, base, warm)]
    periodic = sorted((run_dir / "checkpoints").glob("step_*"))
    for src in periodic[-1:] if last_only else periodic:
        n = int(src.name.split("_")[1])
        dst = export_dir / f"{label}_{n:010d}"
        if not (dst / "manifest.json").is_file():
            export(src, dst)
        points.append(Point(label, base + n, dst))
    return points


def checkpoint_point(directory: Path, label: str) -> Point:
    """An exported checkpoint as a point: its DAgger steps (its own or its warm start's) plus
    its PPO steps, read from its manifest."""
    from policies.residual import read_manifest

    m = read_manifest(directory)
    im = m.get("imitation") or (m.get("warm_start") or {}).get("imitation") or {}
    return Point(label, int(im.get("steps", 0)) + int(m.get("steps", 0)), directory)


def check_deploy_mode(mode: str) -> None:
    """Raise ConfigError unless ``mode`` is one of DEPLOY_MODES."""
    if mode not in DEPLOY_MODES:
        raise ConfigError(f"unknown --deploy {mode!r}; valid: {', '.join(DEPLOY_MODES)}")


def with_deploy(point: Point, mode: str, cache: Path) -> Point:
    """The point with a checkpoint whose ``deploy`` switches are those of ``mode``
    (DEPLOY_MODES): its own where they already are, else a copy under ``cache``."""
    from policies.residual import DEFAULT_DEPLOY, DEPLOY_FIELDS, read_manifest

    check_deploy_mode(mode)
    want = {k: mode == "deployed" and bool(DEFAULT_DEPLOY.get(k, False)) for k in DEPLOY_FIELDS}
    manifest = read_manifest(point.checkpoint)
    have = manifest.get("deploy") or {}
    if {k: bool(have.get(k, False)) for k in DEPLOY_FIELDS} == want:
        return point
    dst = cache / f"{point.label}_{point.steps:010d}_{mode}"
    if not (dst / "manifest.json").is_file():
        tmp = dst.with_name(dst.name + ".partial")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(point.checkpoint, tmp)
        manifest["deploy"] = want
        manifest["deploy_from"] = str(point.checkpoint)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
        tmp.rename(dst)
    return replace(point, checkpoint=dst)


def evaluate(point: Point, grid: GridConfig, out: Path, workers: int) -> pd.DataFrame:
    """The point's validation trials (run or resumed into ``out``)."""
    g = replace(grid, checkpoint=str(point.checkpoint.resolve()))
    run = RunConfig(out=out, workers=workers, resume=True, progress=False)
    run_grid(g, run)
    return pd.read_csv(out / "trials.csv")


def _successes(g: pd.DataFrame) -> dict[str, object]:
    """Trials, successes and the success rate of the trials ``g``."""
    ok = g["success"].astype(str).str.lower().eq("true")
    return {
        "trials": int(len(g)),
        "successes": int(ok.sum()),
        "success_rate": round(float(ok.mean()), 4),
    }


def curve_rows(point: Point, df: pd.DataFrame) -> list[dict[str, object]]:
    """Per family: trials, successes and the success rate of one point's trials."""
    return [
        {
            "run": point.label,
            "env_steps": point.steps,
            "terrain": family,
            **_successes(g),
            "residual_norm_mean": round(float(g["residual_norm_mean"].mean()), 5),
        }
        for family, g in df.groupby("terrain", sort=True)
    ]


def baseline_rows(trials: Path, grid: GridConfig) -> list[dict[str, object]]:
    """Per planner other than the residual and family: successes on the trials of ``grid``
    (the same families, difficulties and seeds) found in the results CSV ``trials``."""
    df = pd.read_csv(trials)
    seed_set = set(grid.seed_values)
    df = df[
        df["terrain"].isin(grid.terrains)
        & df["difficulty"].isin(grid.difficulties)
        & df["seed"].isin(seed_set)
        & ~df["planner"].isin(grid.planners)
    ]
    want = len(grid.difficulties) * len(seed_set)
    rows = []
    for (planner, family), g in df.groupby(["planner", "terrain"], sort=True):
        if len(g) != want:
            raise ConfigError(
                f"{trials}: {planner} has {len(g)} of the {want} {family} trials of the curve"
            )
        rows.append({"planner": planner, "terrain": family, **_successes(g)})
    return rows


def plot(curve: pd.DataFrame, path: Path, baselines: pd.DataFrame | None = None) -> Path:
    """One panel per family: success rate against environment steps, a line per run; each
    baseline planner (``baseline_rows``) a dashed horizontal line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    families = sorted(curve["terrain"].unique())
    cols = min(4, len(families))
    rows = -(-len(families) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax, fam in zip(axes.ravel(), families, strict=False):
        for run, g in curve[curve["terrain"] == fam].groupby("run", sort=True):
            g = g.sort_values("env_steps")
            ax.plot(g["env_steps"] / 1000, g["success_rate"], marker="o", label=run)
        if baselines is not None and len(baselines):
            for k, (planner, g) in enumerate(
                baselines[baselines["terrain"] == fam].groupby("planner", sort=True)
            ):
                ax.axhline(
                    float(g["success_rate"].iloc[0]),
                    color=f"C{k + 4}",
                    linestyle="--",
                    linewidth=1.2,
                    label=planner,
                )
        ax.set_title(fam)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel("environment steps [k]")
        ax.set_ylabel("validation success")
    for ax in axes.ravel()[len(families) :]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _write_rows(path: Path, rows: list[dict[str, object]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _labelled(spec: str) -> tuple[Path, str]:
    """``PATH[:label]`` -> (path, label), the label defaulting to the folder's name."""
    path, _, label = spec.partition(":")
    return Path(path), label or Path(path).name


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m bench.learning_curve", description=__doc__)
    p.add_argument("--run", action="append", default=[], help="RUN_DIR[:label]")
    p.add_argument(
        "--replot",
        action="store_true",
        help="no runs: redraw OUT's figure from its curve.csv (with --baselines, new dashed lines)",
    )
    p.add_argument(
        "--checkpoint", action="append", default=[], help="CHECKPOINT_DIR[:label], one point"
    )
    p.add_argument("--out", type=Path, default=Path("results/learning_curve"))
    p.add_argument(
        "--terrain",
        default="all",
        help=f"families, comma-separated, or all ({', '.join(TERRAINS)})",
    )
    p.add_argument("--difficulties", type=comma_list(float, "difficulties"), default=(0.4, 0.6))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--first-seed", type=int, default=seeds.VALIDATION.start)
    p.add_argument("--duration", type=float, default=15.0)
    p.add_argument("--workers", type=int, default=default_workers())
    p.add_argument(
        "--last-only", action="store_true", help="the warm start and the last checkpoint only"
    )
    p.add_argument(
        "--baselines",
        type=Path,
        help="a results trials.csv holding the other planners on the curve's trials (dashed lines)",
    )
    p.add_argument(
        "--deploy",
        default=DEPLOY_MODES[0],
        help=f"how each point's policy drives the planner: {', '.join(DEPLOY_MODES)}",
    )
    a = p.parse_args(argv)
    try:
        check_deploy_mode(a.deploy)  # before any export or copy
        if (
            not seeds.VALIDATION.start
            <= a.first_seed
            <= a.first_seed + a.seeds - 1
            < seeds.VALIDATION.stop
        ):
            raise ConfigError(
                f"seeds {a.first_seed}-{a.first_seed + a.seeds - 1} must lie in the validation "
                f"range {seeds.VALIDATION.start}-{seeds.VALIDATION.stop - 1}"
            )
        families = TERRAINS if a.terrain == "all" else tuple(a.terrain.split(","))
        bad = [f for f in families if f not in TERRAINS]
        if bad:
            raise ConfigError(f"unknown family {bad[0]!r}; valid: {', '.join(TERRAINS)}, all")
        grid = GridConfig(
            planners=("residual",),
            terrains=tuple(families),
            difficulties=tuple(a.difficulties),
            seeds=a.seeds,
            first_seed=a.first_seed,
            duration=a.duration,
        )
        if not a.run and not a.checkpoint and not a.replot:
            raise ConfigError("give --run RUN_DIR (or --checkpoint DIR), or --replot")
        if a.replot and (a.run or a.checkpoint):
            raise ConfigError("--replot redraws OUT/curve.csv: give no --run or --checkpoint")
        if a.replot and not (a.out / CURVE_FILE).is_file():
            raise ConfigError(f"--replot: no {a.out / CURVE_FILE}; run the points first")
        runs = [_labelled(spec) for spec in a.run]
        points = [pt for d, lab in runs for pt in run_points(d, lab, d / "exported", a.last_only)]
        points += [checkpoint_point(d, lab) for d, lab in map(_labelled, a.checkpoint)]
        points = [with_deploy(pt, a.deploy, a.out / "checkpoints") for pt in points]
        if a.baselines is not None and not a.baselines.is_file():
            raise ConfigError(f"--baselines {a.baselines}: no such file")
        base = baseline_rows(a.baselines, grid) if a.baselines is not None else []
        rows: list[dict[str, object]] = []
        for pt in points:
            df = evaluate(pt, grid, a.out / pt.label / f"{pt.steps:07d}", a.workers)
            new = curve_rows(pt, df)
            rows += new
            ok = sum(int(str(r["successes"])) for r in new)
            print(json.dumps({"run": pt.label, "env_steps": pt.steps, "successes": ok}))
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.replot:
        rows = pd.read_csv(a.out / CURVE_FILE).to_dict("records")
    a.out.mkdir(parents=True, exist_ok=True)
    _write_rows(a.out / CURVE_FILE, rows)
    if base:
        _write_rows(a.out / BASELINE_FILE, base)
    plot(pd.DataFrame(rows), a.out / FIGURE_FILE, pd.DataFrame(base) if base else None)
    print(f"{len(points)} points; {a.out / CURVE_FILE}, {a.out / FIGURE_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
