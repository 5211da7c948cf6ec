"""bench.agreement: the tables of a constructed grid whose counts are known."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from bench import agreement
from bench.stats import PAIR_COLUMNS

ROOT = Path(__file__).resolve().parents[2]


def _grid() -> pd.DataFrame:
    """stones, seeds 0-9: planner a walks seeds 0-5, b seeds 3-8, c seeds 0-1; flat, seeds
    0-3: all three walk seeds 0-2, none walks seed 3. The path and terrain-file columns are
    empty (NaN), as in bench.compare's rows of a family grid."""
    walk = {
        "stones": {"a": range(0, 6), "b": range(3, 9), "c": range(0, 2)},
        "flat": {"a": range(0, 3), "b": range(0, 3), "c": range(0, 3)},
    }
    rows = []
    for fam, seeds in (("stones", 10), ("flat", 4)):
        for seed in range(seeds):
            for planner in ("a", "b", "c"):
                row: dict = {c: 0.0 for c in PAIR_COLUMNS}
                row.update(path=math.nan, terrain_file=math.nan, faults=math.nan)
                row.update(
                    terrain=fam, seed=seed, planner=planner, success=seed in walk[fam][planner]
                )
                rows.append(row)
    return pd.DataFrame(rows)


def test_walked_by_count_is_the_constructed_one():
    wide = agreement.common_trials(_grid(), ["a", "b", "c"])
    assert len(wide) == 14  # the NaN pairing columns do not drop a trial
    counts = agreement.walked_by_count(wide)
    # stones: seeds 0-1 a, c (2); 2 a (1); 3-5 a, b (2); 6-8 b (1); 9 none (0)
    assert counts.loc["stones", [0, 1, 2, 3]].tolist() == [1, 4, 5, 0]
    assert counts.loc["flat", [0, 1, 2, 3]].tolist() == [1, 0, 0, 3]
    assert counts.loc["all", [0, 1, 2, 3]].tolist() == [2, 4, 5, 3]
    assert counts.loc["all", ["any", "every", "trials"]].tolist() == [12, 3, 14]


def test_pairs_count_the_discordant_trials_and_the_disagreement():
    t = agreement.pair_table(_grid(), ["a", "b", "c"]).set_index(["a", "b"])
    ab = t.loc[("a", "b")]
    # a only: stones 0-2; b only: stones 6-8; 6 of 14 trials differ
    assert (ab.a_only, ab.b_only, ab.pairs) == (3, 3, 14)
    assert ab.p_mcnemar == pytest.approx(1.0)
    assert ab.disagree == pytest.approx(6 / 14)
    ac = t.loc[("a", "c")]
    assert (ac.a_only, ac.b_only) == (4, 0)
    assert ac.p_mcnemar == pytest.approx(0.125)  # 4 : 0, two-sided exact


def test_cli_on_a_committed_grid_and_bad_input(capsys):
    # results/validation_075: quadsdk walks 57 and residual 47 of its 140 trials
    # (docs/training.md); 11 : 21 paired
    assert agreement.main([str(ROOT / "results" / "validation_075")]) == 0
    out = capsys.readouterr().out
    assert "| all | 57 | 47 |" in out
    assert "| quadsdk | residual | 140 | 21 : 11 |" in out
    assert (
        agreement.main([str(ROOT / "results" / "validation_075"), "--planners", "quadsdk,zz"]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "quadsdk, residual" in err and "zz" in err
    assert agreement.main([str(ROOT / "results" / "no_such_grid")]) == 2


def test_replicates_count_the_seeds_whose_outcome_every_command_shares():
    """Two commands (vx 0.5, 0.45) of the stones grid: at 0.45 planner a walks seeds 0-2
    (at 0.5: 0-5), b every seed (3-8), c none (0-1)."""
    fast = _grid()
    fast = fast[fast.terrain == "stones"]
    slow = fast.copy()
    slow["vx"] = 0.45
    walk = {"a": range(0, 3), "b": range(0, 10), "c": range(0)}
    slow["success"] = [s in walk[p] for s, p in zip(slow.seed, slow.planner, strict=True)]
    fast = fast.assign(vx=0.5)
    t = agreement.replicate_table(pd.concat([fast, slow]), ["a", "b", "c"])
    assert t is not None
    # a: 0-2 both, 3-5 one, 6-9 none; b: 3-8 both, the rest one; c: 0-1 one, 2-9 none
    assert t.loc["a", [0, 1, 2, "same", "seeds"]].tolist() == [4, 3, 3, 7, 10]
    assert t.loc["b", [0, 1, 2, "same"]].tolist() == [0, 4, 6, 6]
    assert t.loc["c", [0, 1, 2, "same"]].tolist() == [8, 2, 0, 8]
    assert agreement.replicate_table(fast, ["a", "b"]) is None  # one command
    assert "exactly k of the 2 commands" in agreement.report(pd.concat([fast, slow]), ["a", "b"])


def test_several_directories_join_and_a_planner_in_two_is_an_error(tmp_path, capsys):
    src = pd.read_csv(ROOT / "results" / "validation_075" / "trials.csv", dtype=str)
    for planner in ("quadsdk", "residual"):
        d = tmp_path / planner
        d.mkdir()
        src[src.planner == planner].to_csv(d / "trials.csv", index=False)
    assert agreement.main([str(tmp_path / "quadsdk"), str(tmp_path / "residual")]) == 0
    assert "| quadsdk | residual | 140 | 21 : 11 |" in capsys.readouterr().out
    v = str(ROOT / "results" / "validation_075")
    assert agreement.main([v, str(tmp_path / "residual")]) == 2
    assert "in both" in capsys.readouterr().err
