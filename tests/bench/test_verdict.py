"""bench.verdict: the README's tables from a constructed grid whose answer is known."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench import verdict
from bench.stats import PAIR_COLUMNS

REFERENCE = Path(__file__).resolve().parents[2] / "results" / "reference"


def _grid() -> pd.DataFrame:
    """Two families x 12 seeds. stones: residual walks seeds 0-9, quadsdk 0-1, raibert none;
    flat: all walk every seed but residual fails seeds 0-1."""
    rows = []
    for fam in ("flat", "stones"):
        for seed in range(12):
            for planner in ("raibert", "quadsdk", "residual"):
                if fam == "stones":
                    ok = {"raibert": False, "quadsdk": seed < 2, "residual": seed < 10}[planner]
                else:
                    ok = not (planner == "residual" and seed < 2)
                row = {c: 0.0 for c in PAIR_COLUMNS}
                row.update(
                    terrain=fam,
                    seed=seed,
                    planner=planner,
                    success=ok,
                    residual_norm_mean=0.04 if planner == "residual" else 0.0,
                )
                rows.append(row)
    return pd.DataFrame(rows)


def test_counts_and_the_paired_tests_are_the_constructed_ones():
    df = _grid()
    assert verdict.discordant(df[df.terrain == "stones"], "residual", "quadsdk")[:2] == (8, 0)
    a_only, b_only, p = verdict.discordant(df, "residual", "quadsdk")
    assert (a_only, b_only) == (8, 2)
    assert 0.05 < p < 0.2  # 8 : 2, two-sided exact: 0.109
    table = verdict.success_table(df, "residual")
    assert "| stones (12) | 0 | 2 | 10 | 4.0 cm |" in table
    assert "| **all 24** | **12** | **14** | **20** | **4.0 cm** |" in table
    paired = verdict.paired_table(df, "residual")
    assert "| residual vs raibert | 10 : 2, p = 0.039 |" in paired
    assert "stones 10 : 0 (p = 0.002)" in paired
    assert paired.count("| yes |") == 2  # flat 0 : 2 is not significant


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert verdict.main([str(tmp_path)]) == 2
    assert "no trials.csv" in capsys.readouterr().err


def test_baselines_come_from_another_grid_on_the_learned_planner_s_trials():
    df = _grid()
    learned = df[(df.planner == "residual") & (df.seed < 6)]
    merged = verdict.with_baselines(learned, df, "residual")
    assert sorted(merged.planner.value_counts().to_dict().items()) == [
        ("quadsdk", 12),
        ("raibert", 12),
        ("residual", 12),
    ]
    assert set(merged.seed) == set(range(6))


def test_the_default_planner_is_the_default_grid_s_learned_one(tmp_path, capsys):
    """Without --planner the verdict is residual_100hz's (planners.registry.DEFAULT_LEARNED,
    what `make bench` runs); a grid holding `residual` instead names its planners."""
    lines = (REFERENCE / "trials.csv").read_text().splitlines()
    stones = [lines[0], *(ln for ln in lines[1:] if ",stones," in ln)]
    (tmp_path / "trials.csv").write_text("\n".join(stones) + "\n")
    assert verdict.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| stones (50) |" in out and "| residual_100hz vs quadsdk |" in out
    renamed = [ln.replace("residual_100hz", "residual") for ln in stones]
    (tmp_path / "trials.csv").write_text("\n".join(renamed) + "\n")
    assert verdict.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "'residual_100hz' not in" in err and "valid: raibert, quadsdk, residual" in err
