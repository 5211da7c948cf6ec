"""Why the student does not imitate its teacher: labelled states and the tests of issue 17.

    python -m policies.diagnose --family stones --steps 3000 [--obs cells|patch]
        [--checkpoint DIR|none] [--driver teacher|student]

Runs the teacher (policies.teacher, Quad-SDK's spiral search around the Raibert footholds)
through the training environment on one terrain family, at training-range terrain seeds,
and keeps every policy step as a labelled state: the policy's observation, the teacher's
label (12,), the label mask, and a finer heightmap patch around each leg's Raibert foothold
than the policy sees. The states of even terrain seeds train, those of odd seeds are held
out. On the held-out states it measures, per leg entry whose teacher moves the foot
(|label| > `LARGE`):

- `student`: the shipped checkpoint's squared error (its actor mean, deterministic);
- `knn_obs`: k-nearest-neighbour regression on what the policy sees of that leg (its 9×9
  patch, phase and the common entries): an estimate of how far the label is a function of
  the observation at all (capacity-free);
- `knn_fine`: the same on the finer patch (2 cm, ±0.24 m by default; `--fine-n`,
  `--fine-half`): whether a sharper or wider view would make the label computable;
- `mlp_obs` / `mlp_fine`: a per-leg MLP (shared across legs, 2 × 256) fitted on the
  training states: capacity and the loss, separate from PPO;
- `zero`: predicting 0 (the label's own size);
- with the cell observation (`--obs cells`, the default: policies.cells, the teacher
  searching the grid the policy sees): `analytic`, the teacher's own rule
  (policies.cells.CellGrid.choose) applied to the observed masks (0 where the label is a
  function of the observation), and `cellnet`, the cell actor (policies.cellnet) fitted by
  the DAgger loss on the training states;
- `memoryless_teacher`: the same search run afresh on each state, without the teacher's
  memory of its previous footholds (how much of the label is that hidden state); and, under
  `memoryless_labels_large`, the k-NN on the policy's view fitted to those labels.

`--driver student` collects the states the deployed student visits (its own actions, each
state still labelled by the teacher): the agreement that decides a trial, where a teacher-
driven state never shows the student's own mistakes. There `student` is the deployed policy
(a cell actor's best cell, policies.residual.CELL_CHOICES) and `student_mean` the same
checkpoint acting with the softmax mean, on the same states.

`--obs patch` collects with residual_v4's observation (9 x 9 heightmap patches at 5 cm)
and its teacher (Quad-SDK's world-aligned search): the "before" of issue 17. The student is
scored only where it was trained on the observation collected.

Per predictor: `mse_large` (squared error on those entries), `far_large` (the fraction it
misses by more than `FAR`, 3 cm: a foot elsewhere) and `sign_agreement_large`.

Failure is data: a family with no large label reports n = 0. One JSON object on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from policies.env import ResidualFootstepEnv
from policies.env_config import Curriculum, EnvConfig, Stage
from policies.features import ObsConfig
from policies.teacher import TeacherPlanner, teacher_action
from sim.exceptions import ConfigError
from sim.terrain_families import TERRAINS

LARGE = 0.2
"""A label entry above this in magnitude (action units: 5 cm of the 25 cm box) moves a foot."""
FAR = 0.12
"""A prediction this far from a large label entry (3 cm) puts the foot elsewhere: a squared
error averages over the states, a trial ends at the first foot on a stone's rim."""
FINE_N, FINE_HALF = 25, 0.24
"""The finer patch: samples per side and half-width [m] (2 cm spacing)."""
OBS = {"cells": EnvConfig().obs, "patch": ObsConfig()}
"""The observations collected: the cell observation of new trainings, residual_v4's."""


def collect(
    family: str,
    steps: int,
    difficulty: tuple[float, float],
    seed: int,
    fine_n: int = FINE_N,
    fine_half: float = FINE_HALF,
    obs_cfg: ObsConfig = OBS["cells"],
    driver: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Labelled states on `family` (terrain seeds from the training range), driven by the
    teacher's labels or by ``driver`` (observation -> action)."""
    cur = Curriculum(stages=(Stage(1.0, (family,), (1.0,), difficulty),))
    cfg = replace(EnvConfig(), curriculum=cur, obs=obs_cfg)
    env = ResidualFootstepEnv(cfg)
    rng = np.random.default_rng(seed)
    obs_l, lab_l, mask_l, fine_l, tseed_l, fresh_l = [], [], [], [], [], []
    obs, info = env.reset(seed=int(rng.integers(2**31 - 1)))
    for _ in range(steps):
        ctx, nominal = env._context_nominal()
        label = env.teacher_action()
        # the same search without the teacher's memory of its previous footholds
        fresh = TeacherPlanner(prior=cfg.prior, grid=env.teacher.grid).plan(ctx).footholds
        yaw0 = float(ctx.state.rpy[2])
        fresh_l.append(teacher_action(fresh, nominal, yaw0, cfg.action).astype(np.float32))
        ground = ctx.state.foot_pos[:, 2] - ctx.foot_radius
        yaw = float(ctx.state.rpy[2])
        fine = np.stack(
            [
                np.clip(
                    np.asarray(
                        ctx.terrain.patch(
                            float(nominal[k, 0]), float(nominal[k, 1]), fine_half, fine_n, yaw
                        )
                    )
                    - ground[k],
                    -cfg.obs.patch_clip,
                    cfg.obs.patch_clip,
                ).ravel()
                for k in range(4)
            ]
        )
        obs_l.append(obs)
        lab_l.append(label)
        mask_l.append(env.label_mask())
        fine_l.append(fine.astype(np.float32))
        tseed_l.append(info["terrain_seed"])
        obs, _, term, trunc, _ = env.step(label if driver is None else driver(obs))
        if term or trunc:
            obs, info = env.reset(seed=int(rng.integers(2**31 - 1)))
    return {
        "obs": np.asarray(obs_l, dtype=np.float32),
        "label": np.asarray(lab_l, dtype=np.float32),
        "mask": np.asarray(mask_l, dtype=np.float32),
        "fine": np.asarray(fine_l, dtype=np.float32),
        "tseed": np.asarray(tseed_l),
        "fresh": np.asarray(fresh_l, dtype=np.float32),
    }


def leg_views(data: dict[str, np.ndarray], cfg: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-leg inputs (N, 4, ·): the common entries + that leg's maps of the observation,
    and the common entries + its fine patch."""
    lay = cfg.obs.layout
    obs = data["obs"]
    common = np.concatenate([obs[:, lay[k]] for k in lay if k != "patches"], axis=1)
    n = cfg.obs.channels * cfg.obs.patch_n**2
    coarse = obs[:, lay["patches"]].reshape(-1, 4, n)
    leg_id = np.broadcast_to(np.eye(4, dtype=np.float32), (obs.shape[0], 4, 4))
    c = np.broadcast_to(common[:, None, :], (obs.shape[0], 4, common.shape[1]))
    return (
        np.concatenate([c, leg_id, coarse], axis=2),
        np.concatenate([c, leg_id, data["fine"]], axis=2),
    )


def knn_predict(x_tr: np.ndarray, y_tr: np.ndarray, x_te: np.ndarray, k: int = 5) -> np.ndarray:
    """Mean label of the k nearest training inputs (Euclidean, standardised inputs)."""
    mu, sd = x_tr.mean(0), x_tr.std(0) + 1e-6
    a, b = (x_tr - mu) / sd, (x_te - mu) / sd
    out = np.empty((len(b), y_tr.shape[1]), dtype=np.float32)
    for s in range(0, len(b), 256):
        d = (b[s : s + 256, None, :] - a[None, :, :]) ** 2
        idx = np.argpartition(d.sum(-1), k, axis=1)[:, :k]
        out[s : s + 256] = y_tr[idx].mean(1)
    return out


def mlp_predict(
    x_tr: np.ndarray, y_tr: np.ndarray, w_tr: np.ndarray, x_te: np.ndarray, seed: int
) -> np.ndarray:
    """A 2 × 256 tanh MLP fitted by the DAgger loss (weights 1 + 4|label|, masked)."""
    import torch

    torch.manual_seed(seed)
    mu, sd = x_tr.mean(0), x_tr.std(0) + 1e-6
    xt = torch.as_tensor((x_tr - mu) / sd)
    yt, wt = torch.as_tensor(y_tr), torch.as_tensor(w_tr * (1.0 + 4.0 * np.abs(y_tr)))
    net = torch.nn.Sequential(
        torch.nn.Linear(xt.shape[1], 256),
        torch.nn.Tanh(),
        torch.nn.Linear(256, 256),
        torch.nn.Tanh(),
        torch.nn.Linear(256, 3),
    )
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    gen = np.random.default_rng(seed)
    for _ in range(60):
        order = gen.permutation(len(xt))
        for s in range(0, len(xt), 256):
            i = torch.as_tensor(order[s : s + 256])
            loss = (wt[i] * (net(xt[i]) - yt[i]) ** 2).sum() / wt[i].sum().clamp(min=1e-6)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        return net(torch.as_tensor((x_te - mu) / sd)).numpy()


def cellnet_predict(
    x_tr: np.ndarray,
    y_tr: np.ndarray,
    w_tr: np.ndarray,
    x_te: np.ndarray,
    cfg: EnvConfig,
    seed: int,
    epochs: int = 40,
) -> np.ndarray:
    """The cell actor (policies.cellnet, as policies.train builds it) fitted on whole
    observations (N, obs) by the DAgger loss (weights 1 + 4|label|, masked); (M, 12)."""
    import torch

    from policies.cellnet import CellExtractor
    from policies.train import TrainConfig, policy_spec

    torch.manual_seed(seed)
    _, kw = policy_spec(TrainConfig(), cfg)
    keys = ("n_common", "n_channels", "cell_n", "cell_res", "radius", "scale_xy", "deadband")
    net = CellExtractor(
        x_tr.shape[1],
        **{k: kw[k] for k in keys},
        width=16,
        vf_arch=[8],
        activation_fn=torch.nn.Tanh,
    )
    xt, yt = torch.as_tensor(x_tr), torch.as_tensor(y_tr)
    wt = torch.as_tensor(w_tr * (1.0 + 4.0 * np.abs(y_tr)))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    gen = np.random.default_rng(seed)
    for _ in range(epochs):
        order = gen.permutation(len(xt))
        for s in range(0, len(xt), 64):
            i = torch.as_tensor(order[s : s + 64])
            out = net.forward_actor(xt[i])
            loss = (wt[i] * (out - yt[i]) ** 2).sum() / wt[i].sum().clamp(min=1e-6)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        return net.forward_actor(torch.as_tensor(x_te)).numpy()


def analytic_predict(obs: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """The teacher's rule on the observed masks (N, 12): per leg the action onto the cell
    policies.cells.CellGrid.choose picks, 0 where no safe cell is seen."""
    from policies.cellnet import cell_actions

    o = cfg.obs
    grid = o.cell_grid()
    k = grid.size
    maps = obs[:, o.layout["patches"]].reshape(len(obs), 4, o.channels, k)
    acts = cell_actions(grid.cfg.n, grid.cfg.res, cfg.action.scale_xy, cfg.action.deadband)
    out = np.zeros((len(obs), 4, 3), dtype=np.float32)
    for t in range(len(obs)):
        cell, found, _ = grid.choose(maps[t, :, 1] > 0.5, maps[t, :, 2] > 0.5)
        out[t, :, 0:2] = np.where(found[:, None], acts[cell], 0.0)
    return out.reshape(len(obs), 12)


def student_predict(checkpoint: str | None, obs: np.ndarray) -> np.ndarray:
    """The checkpoint's deterministic action (its normalisation applied)."""
    from policies.residual import load_policy

    pol = load_policy(checkpoint)
    return np.stack([pol.act(o) for o in obs]).astype(np.float32)


def diagnose(
    data: dict[str, np.ndarray],
    checkpoint: str | None,
    seed: int,
    score_student: bool = True,
    obs_cfg: ObsConfig = OBS["cells"],
) -> dict[str, Any]:
    """The held-out errors of every predictor on the large label entries (checkpoint None:
    the committed student; scored only if it observes ``obs_cfg``)."""
    cfg = replace(EnvConfig(), obs=obs_cfg)
    coarse, fine = leg_views(data, cfg)
    test = (data["tseed"] % 2) == 1
    train = ~test
    lab = data["label"].reshape(-1, 4, 3)
    mask = data["mask"].reshape(-1, 4, 3)

    def per_leg(a: np.ndarray, sel: np.ndarray) -> np.ndarray:
        return a[sel].reshape(-1, a.shape[-1])

    y_tr, y_te = per_leg(lab, train), per_leg(lab, test)
    w_tr, m_te = per_leg(mask, train), per_leg(mask, test)
    large = (np.abs(y_te) > LARGE) & (m_te > 0)
    preds: dict[str, np.ndarray] = {"zero": np.zeros_like(y_te)}
    if large.any() and train.any():
        for name, view in (("obs", coarse), ("fine", fine)):
            x_tr, x_te = per_leg(view, train), per_leg(view, test)
            preds[f"knn_{name}"] = knn_predict(x_tr, y_tr, x_te)
            preds[f"mlp_{name}"] = mlp_predict(x_tr, y_tr, w_tr, x_te, seed)
        if obs_cfg.cells:
            preds["analytic"] = analytic_predict(data["obs"][test], cfg).reshape(-1, 3)
            w_obs = data["mask"][train] * 1.0
            preds["cellnet"] = cellnet_predict(
                data["obs"][train], data["label"][train], w_obs, data["obs"][test], cfg, seed
            ).reshape(-1, 3)
        if score_student:
            from policies.residual import load_policy

            pol = load_policy(checkpoint)
            if pol.env_cfg.obs == obs_cfg:
                preds["student"] = student_predict(checkpoint, data["obs"][test]).reshape(-1, 3)
                ex = pol.model.policy.mlp_extractor
                if getattr(ex, "hard", False):  # the same actor with its softmax mean
                    ex.hard = False
                    try:
                        mean = student_predict(checkpoint, data["obs"][test])
                    finally:
                        ex.hard = True
                    preds["student_mean"] = mean.reshape(-1, 3)
    out: dict[str, Any] = {
        "states": int(len(data["obs"])),
        "terrain_seeds": int(len(np.unique(data["tseed"]))),
        "train_states": int(train.sum()),
        "test_states": int(test.sum()),
        "large_entries_test": int(large.sum()),
        "large_fraction_test": float(large.mean()),
        "mse_large": {},
        "far_large": {},
        "sign_agreement_large": {},
    }
    memoryless: dict[str, Any] | None = None
    if "fresh" in data and large.any():
        # how much of the label is the teacher's memory: its label against the memoryless
        # search's on the same states, and the k-NN on the policy's view fitted to the latter
        f_tr, f_te = (
            per_leg(data["fresh"].reshape(-1, 4, 3), train),
            per_leg(data["fresh"].reshape(-1, 4, 3), test),
        )
        preds["memoryless_teacher"] = f_te
        if train.any():
            x_tr, x_te = per_leg(coarse, train), per_leg(coarse, test)
            knn_f = knn_predict(x_tr, f_tr, x_te)
            big_f = (np.abs(f_te) > LARGE) & (m_te > 0)
            if big_f.any():
                memoryless = {
                    "entries": int(big_f.sum()),
                    "zero": round(float(np.mean(f_te[big_f] ** 2)), 4),
                    "knn_obs": round(float(np.mean((knn_f - f_te)[big_f] ** 2)), 4),
                }
    for name, p in preds.items():
        if large.any():
            err = (p - y_te)[large]
            out["mse_large"][name] = round(float(np.mean(err**2)), 4)
            out["far_large"][name] = round(float(np.mean(np.abs(err) > FAR)), 4)
            agree = np.sign(p[large]) == np.sign(y_te[large])
            out["sign_agreement_large"][name] = round(float(np.mean(agree)), 3)
    if memoryless is not None:
        out["memoryless_labels_large"] = memoryless
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m policies.diagnose", description=__doc__)
    p.add_argument("--family", default="stones", help=f"one of: {', '.join(TERRAINS)}")
    p.add_argument("--steps", type=int, default=3000, help="labelled policy steps")
    p.add_argument("--difficulty", default="0.4,0.8", help="lo,hi")
    p.add_argument(
        "--checkpoint", default=None, help="student to score (default: the committed one; none)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--obs", default="cells", help=f"observation and teacher: {', '.join(OBS)}")
    p.add_argument("--fine-n", type=int, default=FINE_N, help="finer patch: samples per side")
    p.add_argument("--fine-half", type=float, default=FINE_HALF, help="its half-width [m]")
    p.add_argument("--driver", default="teacher", help="who acts: teacher or student")
    a = p.parse_args(argv)
    try:
        if a.family not in TERRAINS:
            raise ConfigError(f"unknown family {a.family!r}; valid: {', '.join(TERRAINS)}")
        if a.obs not in OBS:
            raise ConfigError(f"unknown --obs {a.obs!r}; valid: {', '.join(OBS)}")
        if a.steps < 1:
            raise ConfigError(f"--steps must be >= 1, got {a.steps}")
        if a.fine_n < 1 or a.fine_n % 2 == 0 or not a.fine_half > 0:
            raise ConfigError("--fine-n must be odd and >= 1, --fine-half > 0")
        if a.driver not in ("teacher", "student"):
            raise ConfigError(f"unknown --driver {a.driver!r}; valid: teacher, student")
        if a.driver == "student" and a.checkpoint == "none":
            raise ConfigError("--driver student needs a checkpoint (not none)")
        lo, hi = (float(v) for v in a.difficulty.split(","))
        driver = None
        if a.driver == "student":
            from policies.residual import load_policy

            driver = load_policy(a.checkpoint).act
        data = collect(
            a.family, a.steps, (lo, hi), a.seed, a.fine_n, a.fine_half, OBS[a.obs], driver
        )
        res = diagnose(data, a.checkpoint, a.seed, a.checkpoint != "none", OBS[a.obs])
    except (ConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    res.update(
        family=a.family,
        difficulty=[lo, hi],
        steps=a.steps,
        seed=a.seed,
        obs=a.obs,
        driver=a.driver,
        fine_patch=[a.fine_n, a.fine_half],
    )
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
