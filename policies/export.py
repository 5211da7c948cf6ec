"""Turn a periodic training checkpoint into a loadable policy checkpoint (with a manifest).

    python -m policies.export runs/residual_v5/checkpoints/step_0000020480 OUT

policies.train saves ``<run-dir>/checkpoints/step_<n>/`` (model, VecNormalize statistics and
the run's state) to resume from; benchmarks load only checkpoint directories with a manifest
(policies.residual). This writes one for a periodic checkpoint: the same model and
statistics, the run's environment configuration, its first command, and the step count, so
that the learning curve's points (validation success against environment steps) run through
``bench.compare --checkpoint``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from policies.env import observation_space
from policies.residual import MODEL_FILE, VECNORM_FILE, _SpacesOnly, env_config_of
from policies.train import save_policy
from policies.train_callbacks import STATE_FILE
from sim.exceptions import ConfigError, StepbenchError


def export(source: Path, out: Path) -> Path:
    """Write the policy checkpoint ``out`` of periodic checkpoint ``source``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    for name in (MODEL_FILE, VECNORM_FILE, STATE_FILE):
        if not (source / name).is_file():
            raise ConfigError(f"{source}: not a training checkpoint (no {name})")
    if out.exists():
        raise ConfigError(f"{out} exists: choose a new directory")
    state = json.loads((source / STATE_FILE).read_text())
    env_cfg = env_config_of(state)
    venv = DummyVecEnv([lambda: _SpacesOnly(observation_space(env_cfg.obs))])
    vecnorm = VecNormalize.load(str(source / VECNORM_FILE), venv)
    model = PPO.load(source / MODEL_FILE, device="cpu")
    manifest = {
        "command": state["commands"][0],
        "exported_from": str(source),
        "steps": int(model.num_timesteps),
        "imitation": state.get("imitation"),
        "wall_time_s": round(float(state.get("checkpoint_wall_s", 0.0)), 1),
    }
    return save_policy(model, vecnorm, out, env_cfg, manifest)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m policies.export", description=__doc__)
    p.add_argument("source", type=Path, help="<run-dir>/checkpoints/step_<n>")
    p.add_argument("out", type=Path, help="new checkpoint directory")
    a = p.parse_args(argv)
    try:
        out = export(a.source, a.out)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
