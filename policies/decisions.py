"""How far training moved a cell actor's deployed decisions (issue 17's diagnosis of PPO).

    python -m policies.decisions BASE LATER [--families stones,gaps,rough,stairs,mixed]
        [--episodes 4] [--steps 60] [--seed 0]

BASE and LATER are checkpoint directories (e.g. a run's ``imitation/`` warm start and one of
its exported PPO checkpoints); BASE ``rule`` is LATER's own cell actor with the parameters
it learns back at their initial values (the convolution's output and the z head 0, the
gains policies.cellnet.PRIOR): the teacher's rule, which the actor starts as. LATER drives
the training environment (policies.env, its EnvConfig) for ``--episodes`` episodes of at
most ``--steps`` policy steps per family, at training-range terrain seeds and difficulties
drawn in [0.3, 0.9]; on every state both
policies act (``ResidualPolicy.act``: the deployed best cell of a cell actor, acting on
every leg). Printed as one JSON object:

- ``legs``: leg decisions compared; ``differ``: those whose x-y action differs between the
  two (by more than 1e-6); ``moved_base`` / ``moved_later``: those each moves at all;
- for LATER's cell actor (policies.cellnet), the score margin of each leg's best cell over
  its second (``margin_median``, ``margin_p10``, the shares below 1 and 5) and the share of
  legs whose best cell has a softmax probability below 0.99 at the actor's training
  temperature (``soft_share``): where the softmax mean that PPO differentiates is not the
  best cell already, so that a policy gradient reaches the decision at all.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from collections.abc import Callable, Sequence

import numpy as np

from policies.cellnet import PRIOR
from policies.env import ResidualFootstepEnv
from policies.residual import ResidualPolicy, load_policy
from sim import seeds
from sim.exceptions import StepbenchError
from sim.terrain_families import TERRAINS

Act = Callable[[np.ndarray], np.ndarray]
FAMILIES = ("stones", "gaps", "rough", "stairs", "mixed")
MOVED_TOL = 1e-6


def score_margins(scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``scores`` (N, K): the best score minus the second best, and the best
    entry's softmax probability."""
    s = np.asarray(scores, dtype=float)
    top = np.sort(s, axis=1)[:, ::-1]
    z = np.exp(s - top[:, :1])
    return top[:, 0] - top[:, 1], 1.0 / z.sum(axis=1)


def compare(base: Act, later: Act, observations: Sequence[np.ndarray]) -> dict[str, int]:
    """Counts of leg decisions (x-y of each leg) that differ between two policies, and that
    each moves, on the same observations."""
    out = {"legs": 0, "differ": 0, "moved_base": 0, "moved_later": 0}
    for obs in observations:
        a = np.asarray(base(obs), dtype=float).reshape(4, 3)[:, 0:2]
        b = np.asarray(later(obs), dtype=float).reshape(4, 3)[:, 0:2]
        out["legs"] += 4
        out["differ"] += int(np.sum(np.any(np.abs(a - b) > MOVED_TOL, axis=1)))
        out["moved_base"] += int(np.sum(np.any(np.abs(a) > MOVED_TOL, axis=1)))
        out["moved_later"] += int(np.sum(np.any(np.abs(b) > MOVED_TOL, axis=1)))
    return out


def initial_rule(policy: ResidualPolicy) -> ResidualPolicy:
    """``policy`` with its cell actor's learned score terms back at their initial values."""
    import torch

    model = copy.deepcopy(policy.model)
    ex = model.policy.mlp_extractor
    if not hasattr(ex, "scores"):
        raise StepbenchError(f"{policy.directory}: not a cell actor, it has no initial rule")
    with torch.no_grad():
        for layer in (ex.conv[-1], ex.z_head):
            layer.weight.zero_()
            layer.bias.zero_()
        ex.dist_cost.fill_(PRIOR["dist"])
        ex.prefer.copy_(torch.tensor([PRIOR["forward"], PRIOR["outward"]]))
        ex.safe_gain.fill_(PRIOR["safe"])
        ex.feasible_gain.fill_(PRIOR["feasible"])
    return ResidualPolicy(policy.directory, policy.manifest, model, policy.vecnorm)


def rollout_states(
    policy: ResidualPolicy, families: Sequence[str], episodes: int, steps: int, seed: int
) -> list[np.ndarray]:
    """Observations of ``policy`` driving its training environment (see the module doc)."""
    env = ResidualFootstepEnv(policy.env_cfg)
    rng = np.random.default_rng([seed, 0xDEC15])
    lo = max(seeds.TRAINING.start, policy.env_cfg.curriculum.seed_low)
    hi = min(seeds.TRAINING.stop, policy.env_cfg.curriculum.seed_high)
    states: list[np.ndarray] = []
    for family in families:
        for _ in range(episodes):
            options = {"terrain": family, "difficulty": float(rng.uniform(0.3, 0.9))}
            obs, _ = env.reset(seed=int(rng.integers(lo, hi)), options=options)
            for _ in range(steps):
                states.append(obs)
                obs, _, term, trunc, _ = env.step(policy.act(obs).astype(np.float32))
                if term or trunc:
                    break
    return states


def cell_margins(policy: ResidualPolicy, states: Sequence[np.ndarray]) -> dict[str, float]:
    """The score margins of ``policy``'s cell actor on ``states`` (empty if it has none)."""
    import torch

    ex = policy.model.policy.mlp_extractor
    if not hasattr(ex, "scores") or not states:
        return {}
    x = policy.vecnorm.normalize_obs(np.asarray(states, dtype=np.float32))
    with torch.no_grad():
        s, _ = ex.scores(torch.as_tensor(x))
    scores = s.reshape(-1, s.shape[-1]).numpy()
    gap, _ = score_margins(scores)
    _, pmax = score_margins(scores / float(getattr(ex, "temperature", 1.0)))
    return {
        "margin_median": round(float(np.median(gap)), 2),
        "margin_p10": round(float(np.quantile(gap, 0.1)), 2),
        "margin_below_1": round(float(np.mean(gap < 1.0)), 4),
        "margin_below_5": round(float(np.mean(gap < 5.0)), 4),
        "soft_share": round(float(np.mean(pmax < 0.99)), 4),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m policies.decisions", description=__doc__)
    p.add_argument("base", help="checkpoint directory (e.g. RUN/imitation) or 'rule'")
    p.add_argument("later", help="checkpoint directory (e.g. RUN/exported/NAME_<steps>)")
    p.add_argument("--families", default=",".join(FAMILIES), help=f"of: {', '.join(TERRAINS)}")
    p.add_argument("--episodes", type=int, default=4, help="episodes per family")
    p.add_argument("--steps", type=int, default=60, help="policy steps per episode at most")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    families = [f for f in a.families.split(",") if f]
    bad = [f for f in families if f not in TERRAINS]
    if bad or not families or a.episodes < 1 or a.steps < 1 or a.seed < 0:
        what = f"unknown family {bad[0]!r}" if bad else "--episodes, --steps >= 1, --seed >= 0"
        print(f"error: {what}; valid families: {', '.join(TERRAINS)}", file=sys.stderr)
        return 2
    try:
        later = load_policy(a.later)
        base = initial_rule(later) if a.base == "rule" else load_policy(a.base)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    states = rollout_states(later, families, a.episodes, a.steps, a.seed)
    out = {"base": a.base, "later": a.later, **compare(base.act, later.act, states)}
    out["differ_share"] = round(out["differ"] / max(out["legs"], 1), 5)
    out.update(cell_margins(later, states))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["cell_margins", "compare", "initial_rule", "rollout_states", "score_margins"]
