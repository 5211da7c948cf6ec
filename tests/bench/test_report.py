"""Tests of bench.plots and bench.report: headless plots and report.md from the CSV alone."""

from __future__ import annotations

import inspect
import itertools
from pathlib import Path

import matplotlib.colors as mcolors
import matplotlib.image as mpimg
import matplotlib.patches as mpatches
import numpy as np
import pytest

from bench import plots, report
from bench.plots import PLOTS
from bench.schema import DUE_COLUMNS, TIMING_COLUMNS, complete_row, failure_row, read_csv, write_csv
from bench.spec import TrialSpec


def synthetic_rows() -> list[dict]:
    """2 planners × 2 terrains × 2 difficulties × 6 seeds; 'b' fails more on hard ground."""
    rng = np.random.default_rng(0)
    rows = []
    for terrain in ("flat", "rough"):
        for d in (0.0, 1.0):
            for seed in range(6):
                for planner in ("raibert", "quadsdk"):
                    spec = TrialSpec(
                        planner=planner, terrain=terrain, difficulty=d, seed=seed, duration=5.0
                    )
                    if terrain == "rough" and d == 1.0 and seed == 5 and planner == "quadsdk":
                        rows.append(failure_row(spec, "crashed", "worker killed by SIGSEGV"))
                        continue
                    fail = (
                        terrain == "rough"
                        and d == 1.0
                        and seed < (4 if planner == "raibert" else 1)
                    )
                    row = {"trial_id": spec.trial_id, **spec.to_dict()}
                    row["outcome"] = "fall" if fail else "success"
                    for name in DUE_COLUMNS:
                        row[name] = float(rng.normal(0.02, 0.01))
                    for name in (
                        "stability_samples",
                        "guard_clamps",
                        "guard_scalings",
                        "mpc_fail",
                        "wbc_fail",
                        "fallback_ticks",
                    ):
                        row[name] = int(rng.integers(0, 3))
                    row.update(planner_counters="{}", duration_s=2.0 if fail else 5.0)
                    row.update({n: 1.0 for n in TIMING_COLUMNS})
                    rows.append(complete_row(row))
    return rows


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("report") / "run"
    d.mkdir()
    write_csv(d / "trials.csv", synthetic_rows())
    return d


SAVE_DPI = 110
"""bench.plots saves at this resolution [dots per inch]."""


def decoded_png(path, fig=None) -> np.ndarray:
    """The image at `path` (H, W, RGB[A]) after checking it decodes, has the size of `fig`
    (or a plausible one) and is not a blank, single-colour canvas."""
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    if fig is not None:
        w, h = fig.get_size_inches() * SAVE_DPI
        assert abs(img.shape[1] - w) <= 1 and abs(img.shape[0] - h) <= 1, (img.shape, w, h)
    else:
        assert 200 <= img.shape[0] <= 4000 and 200 <= img.shape[1] <= 4000
    rgb = img[..., :3].reshape(-1, 3)
    colours = np.unique(np.round(rgb * 255).astype(np.uint8), axis=0)
    assert len(colours) > 20, f"{path.name}: {len(colours)} colours, a blank image"
    inked = (rgb.min(axis=1) < 0.9).mean()  # text, axes and data on a white canvas
    assert 0.01 < inked < 0.95, f"{path.name}: {inked:.3f} of the pixels are not white"
    return img


@pytest.fixture
def figures(monkeypatch):
    """The figure each plot function saves (bench.plots closes it after saving)."""
    saved: dict[str, object] = {}
    save = plots._save

    def keep(fig, path):
        saved[Path(path).name] = fig
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return saved


def _by_terrain(fig) -> dict[str, object]:
    return {ax.get_title(): ax for ax in fig.axes if ax.get_title()}


def test_each_plot_is_a_function_of_a_frame_and_a_path(results, tmp_path, figures):
    df = read_csv(results / "trials.csv")
    for name, fn in PLOTS.items():
        out = fn(df, tmp_path / f"{name}.png")
        assert out == tmp_path / f"{name}.png"
        decoded_png(out, figures[out.name])
    assert set(figures) == {f"{name}.png" for name in PLOTS}


def test_success_plot_shows_each_planners_rates(results, tmp_path, figures):
    plots.success_vs_difficulty(read_csv(results / "trials.csv"), tmp_path / "s.png")
    panels = _by_terrain(figures["s.png"])
    assert set(panels) == {"flat", "rough"}
    # rough, difficulty 0 / 1: raibert 6/6, 2/6; quadsdk 6/6, 4/6 (its crash is a failure)
    want = {"flat": {"raibert": [1, 1], "quadsdk": [1, 1]}}
    want["rough"] = {"raibert": [1, 2 / 6], "quadsdk": [1, 4 / 6]}
    for terrain, ax in panels.items():
        lines = {c.get_label(): c.lines[0] for c in ax.containers}  # one errorbar per planner
        assert set(lines) == {"raibert", "quadsdk"}
        for planner, rates in want[terrain].items():
            np.testing.assert_allclose(lines[planner].get_ydata(), rates)
            assert np.all(np.diff(lines[planner].get_xdata()) > 0.9)  # difficulties 0 and 1


def test_failure_modes_bars_are_the_outcome_shares(results, tmp_path, figures):
    plots.failure_modes(read_csv(results / "trials.csv"), tmp_path / "f.png")
    rough = _by_terrain(figures["f.png"])["rough"]
    bars = [(p.get_x(), p.get_height(), p.get_facecolor()) for p in rough.patches]
    by_x: dict[float, list] = {}
    for x, h, colour in bars:
        by_x.setdefault(round(x, 6), []).append((h, colour))
    assert len(by_x) == 2  # one stacked bar per planner
    for stack in by_x.values():
        assert sum(h for h, _ in stack) == pytest.approx(1.0)
    fall = mcolors.to_rgba(plots.OUTCOME_COLOURS["fall"])
    falls = sorted(h for stack in by_x.values() for h, c in stack if c == fall)
    assert falls == pytest.approx([1 / 12, 4 / 12])  # quadsdk 1 fall, raibert 4 of 12


def test_margin_and_residual_plots_draw_every_planner(results, tmp_path, figures):
    df = read_csv(results / "trials.csv")
    plots.margin_distributions(df, tmp_path / "m.png")
    fig = figures["m.png"]
    metrics = inspect.signature(plots.margin_distributions).parameters["metrics"].default
    terrains = ("flat", "rough")
    assert len(fig.axes) == len(metrics) * len(terrains)  # rows: metrics, columns: terrains
    drawn = 0
    for ax, (metric, terrain) in zip(fig.axes, itertools.product(metrics, terrains), strict=True):
        t = df[df.terrain == terrain]
        want = [p for p in ("raibert", "quadsdk") if t[t.planner == p][metric].notna().any()]
        boxes = [a for a in ax.patches if isinstance(a, mpatches.PathPatch)]
        assert len(boxes) == len(want), (metric, terrain)
        if want:
            assert [x.get_text() for x in ax.get_xticklabels()] == want
        drawn += len(boxes)
    assert drawn >= 2 * len(terrains)  # the synthetic frame fills margin_min and margin_mean
    plots.residual_magnitude(df, tmp_path / "r.png")
    for ax in figures["r.png"].axes:
        assert len(ax.collections) == 2 and len(ax.lines) == 2  # scatter + median per planner
        n = sum(len(c.get_offsets()) for c in ax.collections)
        assert n == len(df[df.terrain == ax.get_title()])


def test_report_from_the_csv_alone(results, capsys):
    assert report.main([str(results)]) == 0
    text = (results / "report.md").read_text()
    for heading in (
        "## Success rate",
        "## Paired comparison",
        "## Stability criteria",
        "## Failure modes",
        "## Solver failures",
        "Crashed and timed-out",
    ):
        assert heading in text
    # rough, difficulty 1: raibert 2/6, quadsdk 4/6 (its crashed trial is a failure, not a
    # missing row); pairs: both 1, raibert only 1 (the crash), quadsdk only 3, neither 1
    assert "| 1 | 2/6 = 0.33 [0.10, 0.70] | 4/6 = 0.67 [0.30, 0.90] |" in text
    assert "| 1 | raibert vs quadsdk | 6 | 1 | 1 | 3 | 1 | -0.33 [-0.83, 0.33] | 0.625 |" in text
    # the whole grid pooled: the 12 flat and 6 easy rough pairs add to "both" only
    whole = text.split("### whole grid")[1]
    assert "| all | raibert vs quadsdk | 24 | 19 | 1 | 3 | 1 | -0.08 [" in whole
    for name in PLOTS:
        assert (results / "plots" / f"{name}.png").is_file()
    assert report.render(read_csv(results / "trials.csv")) == report.render(
        read_csv(results / "trials.csv")
    )


def test_report_of_a_missing_directory_is_exit_2(tmp_path, capsys):
    assert report.main([str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and err.count("\n") == 1


def test_every_outcome_has_a_colour():
    from bench.plots import OUTCOME_COLOURS
    from bench.schema import OUTCOMES

    assert set(OUTCOME_COLOURS) == set(OUTCOMES)
