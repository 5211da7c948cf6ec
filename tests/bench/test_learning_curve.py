"""bench.learning_curve: validation seeds only, per-family rows, the figure."""

import pandas as pd

from bench import learning_curve as lc


def test_reference_or_held_out_seeds_are_refused(tmp_path, capsys):
    for first in ("0", "1000", "598"):  # 598 + 5 seeds leaves the validation range
        rc = lc.main(["--run", str(tmp_path), "--first-seed", first, "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and "validation range 500-599" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_unknown_family_and_a_folder_that_is_no_run(tmp_path, capsys):
    assert lc.main(["--run", str(tmp_path), "--terrain", "moon"]) == 2
    assert "moon" in capsys.readouterr().err
    assert lc.main(["--run", str(tmp_path), "--terrain", "flat", "--out", str(tmp_path)]) == 2
    assert "no imitation/ checkpoint" in capsys.readouterr().err


def test_rows_per_family_and_the_figure(tmp_path):
    df = pd.DataFrame(
        {
            "terrain": ["gaps", "gaps", "gaps", "stones"],
            "success": ["true", "false", "true", "false"],
            "residual_norm_mean": [0.02, 0.04, 0.03, 0.05],
        }
    )
    rows = lc.curve_rows(lc.Point("s0", 40000, tmp_path), df)
    assert rows[0] == {
        "run": "s0",
        "env_steps": 40000,
        "terrain": "gaps",
        "trials": 3,
        "successes": 2,
        "success_rate": 0.6667,
        "residual_norm_mean": 0.03,
    }
    assert rows[1]["successes"] == 0 and rows[1]["trials"] == 1
    later = lc.curve_rows(lc.Point("s0", 60000, tmp_path), df.assign(success="true"))
    path = lc.plot(pd.DataFrame(rows + later), tmp_path / "fig.png")
    assert path.stat().st_size > 1000


def test_a_shipped_checkpoint_is_a_point_at_its_dagger_plus_ppo_steps():
    from pathlib import Path

    # residual_v5 ran DAgger itself (40 000 steps) then 61 440 PPO steps; the second run's
    # PPO started from a warm start whose DAgger steps its manifest records under warm_start
    for name in ("residual_v5", "residual_v5_seed1"):
        pt = lc.checkpoint_point(Path("policies/checkpoints") / name, name)
        assert (pt.label, pt.steps) == (name, 40_000 + 61_440)


def test_deploy_modes_score_a_copy_with_the_switches_set(tmp_path, capsys):
    import json
    from pathlib import Path

    from policies.residual import DEFAULT_DEPLOY, DEPLOY_FIELDS, load_policy

    shipped = lc.checkpoint_point(Path("policies/checkpoints/residual_v6"), "v6")
    assert lc.with_deploy(shipped, "deployed", tmp_path) == shipped  # already deployed
    trained = lc.with_deploy(shipped, "as-trained", tmp_path)
    assert trained.checkpoint.parent == tmp_path and trained.steps == shipped.steps
    m = json.loads((trained.checkpoint / "manifest.json").read_text())
    assert m["deploy"] == {k: False for k in DEPLOY_FIELDS}
    assert load_policy(trained.checkpoint).manifest["deploy"] == m["deploy"]
    assert lc.with_deploy(trained, "as-trained", tmp_path) == trained
    back = lc.with_deploy(trained, "deployed", tmp_path)
    deployed = {k: DEFAULT_DEPLOY.get(k, False) for k in DEPLOY_FIELDS}
    assert json.loads((back.checkpoint / "manifest.json").read_text())["deploy"] == deployed
    assert (
        lc.main(["--run", str(tmp_path), "--deploy", "always", "--out", str(tmp_path / "o")]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert "deployed, as-trained" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_baselines_are_the_other_planners_on_the_curves_trials(tmp_path):
    import pytest

    from bench.grid import GridConfig
    from sim.exceptions import ConfigError

    grid = GridConfig(
        planners=("residual",), terrains=("gaps",), difficulties=(0.4, 0.6), seeds=2, first_seed=500
    )
    rows = [
        # planner, terrain, difficulty, seed, success
        ("raibert", "gaps", 0.4, 500, "true"),
        ("raibert", "gaps", 0.4, 501, "false"),
        ("raibert", "gaps", 0.6, 500, "false"),
        ("raibert", "gaps", 0.6, 501, "false"),
        ("raibert", "gaps", 0.8, 500, "true"),  # another difficulty
        ("raibert", "gaps", 0.4, 502, "true"),  # another seed
        ("raibert", "stones", 0.4, 500, "true"),  # another family
        ("residual", "gaps", 0.4, 500, "true"),  # the curve's own planner
    ]
    csv = tmp_path / "trials.csv"
    pd.DataFrame(rows, columns=["planner", "terrain", "difficulty", "seed", "success"]).to_csv(
        csv, index=False
    )
    base = lc.baseline_rows(csv, grid)
    assert base == [
        {"planner": "raibert", "terrain": "gaps", "trials": 4, "successes": 1, "success_rate": 0.25}
    ]
    path = lc.plot(
        pd.DataFrame(
            lc.curve_rows(
                lc.Point("s0", 1, tmp_path),
                pd.DataFrame(
                    {"terrain": ["gaps"], "success": ["true"], "residual_norm_mean": [0.01]}
                ),
            )
        ),
        tmp_path / "fig.png",
        pd.DataFrame(base),
    )
    assert path.stat().st_size > 1000
    pd.DataFrame(rows[:3], columns=["planner", "terrain", "difficulty", "seed", "success"]).to_csv(
        csv, index=False
    )
    with pytest.raises(ConfigError, match="3 of the 4 gaps trials"):
        lc.baseline_rows(csv, grid)


def test_replot_redraws_the_curve_with_new_baselines(tmp_path, capsys):
    out = tmp_path / "lc"
    assert lc.main(["--replot", "--terrain", "gaps", "--out", str(out)]) == 2
    assert "no " in capsys.readouterr().err and not out.exists()
    assert lc.main(["--terrain", "gaps", "--out", str(out)]) == 2
    assert "--replot" in capsys.readouterr().err
    out.mkdir()
    curve = pd.DataFrame(
        lc.curve_rows(
            lc.Point("s0", 40000, tmp_path),
            pd.DataFrame(
                {"terrain": ["gaps"] * 2, "success": ["true", "false"], "residual_norm_mean": 0.02}
            ),
        )
    )
    curve.to_csv(out / lc.CURVE_FILE, index=False)
    rows = [
        ("quadsdk", "gaps", d, s, str(s % 2 == 0).lower()) for d in (0.4, 0.6) for s in (500, 501)
    ]
    csv = tmp_path / "trials.csv"
    pd.DataFrame(rows, columns=["planner", "terrain", "difficulty", "seed", "success"]).to_csv(
        csv, index=False
    )
    args = ["--replot", "--terrain", "gaps", "--seeds", "2", "--out", str(out)]
    assert lc.main([*args, "--baselines", str(csv)]) == 0
    assert pd.read_csv(out / lc.CURVE_FILE).equals(curve)
    base = pd.read_csv(out / lc.BASELINE_FILE)
    assert base.to_dict("records") == [
        {"planner": "quadsdk", "terrain": "gaps", "trials": 4, "successes": 2, "success_rate": 0.5}
    ]
    assert (out / lc.FIGURE_FILE).stat().st_size > 1000
    assert lc.main([*args, "--run", str(tmp_path)]) == 2
