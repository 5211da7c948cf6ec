"""Callbacks and run state of a PPO training run (policies.train): curriculum progress,
reward-term logging into the learning curve, periodic checkpoints and their resumption."""

from __future__ import annotations

import csv
import json
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from policies.cellnet import annealed_temperature
from policies.env import REWARD_TERMS
from policies.guided import GuidanceConfig, make_guidance
from policies.imitation import set_torch_threads
from policies.residual import CURVE_FILE, MODEL_FILE, VECNORM_FILE
from sim.exceptions import ConfigError

STATE_FILE = "train_state.json"
CURVE_FIELDS = (
    "timesteps",
    "wall_s",
    "episodes",
    "ep_rew_mean",
    "ep_len_mean",
    "progress",
    "residual_norm_mean",
    "rew_prog",
    "rew_track",
    "rew_stab",
    "rew_res",
    "rew_coll",
    "rew_alive",
    "rew_foot",
    "end_fall",
    "end_diverged",
    "end_solver_failure",
    "end_support_margin",
    "end_support_edge",
    "end_support_area",
    "end_time_limit",
    "end_field_edge",
)


def make_callbacks(
    total: int,
    run_dir: Path,
    every: int,
    wall0: float,
    progress_bar: bool,
    rollout: int,
    guidance: GuidanceConfig | None = None,
    seed: int = 0,
    threads: tuple[int, int] = (1, 1),
    temperature: tuple[float, float] | None = None,
) -> list[Any]:
    """The training run's SB3 callbacks: torch's thread count (``threads``: while the
    environments step, while the learner updates), the cell actor's annealed softmax
    temperature (``temperature``: at the start, at the end; None: left as built), curriculum
    progress, reward-term logging and the learning curve, periodic checkpoints, DAgger
    guidance (if active), a progress bar."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Threads(BaseCallback):
        """torch's threads: ``threads[0]`` for a rollout's forward passes, ``threads[1]``
        from its end (the guidance's fit, which comes after this callback, and PPO's
        update)."""

        def _on_rollout_start(self) -> None:
            set_torch_threads(threads[0])

        def _on_rollout_end(self) -> None:
            set_torch_threads(threads[1])

        def _on_step(self) -> bool:
            return True

    class Temperature(BaseCallback):
        """The cell actor's temperature for the coming rollout and its update (the PPO ratio's
        old and new log-probabilities are at the same temperature), from the run's progress,
        so a resumed run continues the schedule."""

        def _on_rollout_start(self) -> None:
            assert temperature is not None
            t = annealed_temperature(*temperature, self.num_timesteps / total)
            extractor: Any = self.model.policy.mlp_extractor  # a CellExtractor
            extractor.temperature = t
            self.logger.record("train/cell_temperature", t)

        def _on_step(self) -> bool:
            return True

    class Curriculum(BaseCallback):
        """Tell every environment the training progress before each rollout."""

        def _on_rollout_start(self) -> None:
            self.training_env.env_method("set_progress", self.num_timesteps / total)

        def _on_step(self) -> bool:
            return True

    class Terms(BaseCallback):
        """Log reward terms, terminations and residual size; append the learning curve (its
        ``wall_s`` counts the run's time before a resume too)."""

        def _on_training_start(self) -> None:
            self._reset()
            self.episodes = 0
            state = run_dir / STATE_FILE
            before = json.loads(state.read_text()) if state.is_file() else {}
            self.wall_before = float(before.get("wall_s_before", 0.0))

        def _reset(self) -> None:
            self.sums: dict[str, float] = defaultdict(float)
            self.n = 0
            self.ends: dict[str, int] = defaultdict(int)
            self.n_end = 0

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                for k, v in info.get("reward_terms", {}).items():
                    self.sums[k] += v
                res = info.get("residual")
                if res is not None:
                    self.sums["residual_norm"] += float(np.linalg.norm(res, axis=1).mean())
                self.n += 1
                if done:
                    self.ends[info.get("termination") or "time_limit"] += 1
                    self.n_end += 1
                    self.episodes += 1
            return True

        def _on_rollout_end(self) -> None:
            n = max(self.n, 1)
            row: dict[str, Any] = {
                "timesteps": self.num_timesteps,
                "wall_s": round(self.wall_before + time.perf_counter() - wall0, 2),
                "episodes": self.episodes,
                "progress": round(self.num_timesteps / total, 4),
                "residual_norm_mean": self.sums["residual_norm"] / n,
            }
            buf = self.model.ep_info_buffer
            row["ep_rew_mean"] = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
            row["ep_len_mean"] = float(np.mean([e["l"] for e in buf])) if buf else float("nan")
            for k in REWARD_TERMS:
                row[f"rew_{k}"] = self.sums[k] / n
                self.logger.record(f"reward/{k}", row[f"rew_{k}"])
            for k in CURVE_FIELDS:
                if k.startswith("end_"):
                    row[k] = self.ends[k[4:]] / self.n_end if self.n_end else 0.0
                    self.logger.record(f"termination/{k[4:]}", row[k])
            self.logger.record("residual/norm_mean_m", row["residual_norm_mean"])
            path = run_dir / CURVE_FILE
            new = not path.exists()
            with open(path, "a", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
                if new:
                    w.writeheader()
                w.writerow({k: row[k] for k in CURVE_FIELDS})
            self._reset()

    class Checkpoints(BaseCallback):
        """Save model + VecNormalize every ``every`` steps (after the PPO update)."""

        def _on_training_start(self) -> None:
            self.last = self.num_timesteps

        def _on_rollout_start(self) -> None:
            if self.num_timesteps - self.last >= every:
                save_checkpoint(self.model, run_dir, wall0)
                self.last = self.num_timesteps

        def _on_step(self) -> bool:
            return True

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            from tqdm import tqdm

            end = -(-total // rollout) * rollout  # PPO stops after the rollout that passes total
            self.bar = tqdm(total=end, initial=self.num_timesteps, unit="step", smoothing=0.1)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    cbs = [
        Threads(),
        *([Temperature()] if temperature else []),
        Curriculum(),
        Terms(),
        Checkpoints(),
    ]
    if guidance is not None and guidance.active:
        cbs.append(make_guidance(guidance, seed))
    return cbs + [Progress()] if progress_bar else cbs


def save_checkpoint(model, run_dir: Path, wall0: float) -> Path:
    """run_dir/checkpoints/step_<n>/ with the model, VecNormalize and the run's state."""
    d = run_dir / "checkpoints" / f"step_{model.num_timesteps:010d}"
    d.mkdir(parents=True, exist_ok=True)
    model.save(d / MODEL_FILE)
    model.get_vec_normalize_env().save(str(d / VECNORM_FILE))
    state = json.loads((run_dir / STATE_FILE).read_text())
    state["checkpoint_wall_s"] = state["wall_s_before"] + time.perf_counter() - wall0
    (d / STATE_FILE).write_text(json.dumps(state, indent=2) + "\n")
    return d


def latest_checkpoint(run_dir: Path) -> Path:
    """The newest periodic checkpoint of ``run_dir``."""
    found = sorted((run_dir / "checkpoints").glob("step_*"))
    found = [d for d in found if (d / MODEL_FILE).is_file() and (d / STATE_FILE).is_file()]
    if not found:
        raise ConfigError(f"--resume: no checkpoint under {run_dir / 'checkpoints'}")
    return found[-1]


__all__ = ["CURVE_FIELDS", "STATE_FILE", "latest_checkpoint", "make_callbacks", "save_checkpoint"]
