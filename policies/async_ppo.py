"""PPO with an asynchronous actor-learner loop: the environments step while the learner updates.

SB3's PPO alternates: every environment waits while the main process runs the policy's
forward pass between steps, and both wait while the learner updates. On 2 cores that left
the cores idle for a fifth of a run (docs/performance.md). Here every environment's worker
process holds a copy of the policy and collects a whole rollout (``n_steps`` per environment)
on its own, sampling its actions itself; while the learner updates on rollout k, the workers
collect rollout k+1 with the weights the learner had before that update. So rollout k+1 is
one update stale when the learner trains on it:

- the stored log-probabilities are the behaviour policy's (the workers' own), so PPO's ratio
  and its clip are against the policy that acted, as in PPO with a one-step-stale actor
  (APPO's setting; with one update of at most ``clip_range`` between the two the ratio starts
  near 1);
- the values (and the bootstrap of time-limited episodes and of the rollout's last state)
  are the learner's current critic's, computed in one batch when the rollout arrives;
- the rewards are normalised in the learner, step by step in the workers' order, exactly as
  VecNormalize.step_wait does (its running return statistics stay the run's);
- the learner replays the rollout through SB3's callbacks step by step (``locals`` with the
  step's ``infos`` and ``dones``), so the learning curve, the teacher guidance's labels and
  the checkpoints see what they see in SB3's loop;
- a callback's ``env_method`` at a rollout's start (the curriculum's progress) reaches the
  workers between two rollouts: it applies to the rollout collected next.

The first rollout is collected with the initial weights while the learner waits; the last
rollout's successor is never started. A worker's policy copy acts in NumPy where it can (the
cell actor's Gaussian form, policies.cellnp: 0.11-0.18 ms an action against torch's
0.45-0.84 ms for one observation), else through torch. Every draw is seeded (each worker's
NumPy and torch generators from the run's seed and its index), and what is collected does
not depend on timing, so a run is reproducible. ``AsyncRolloutVecEnv`` is an SB3
SubprocVecEnv (``step``, ``reset`` and ``env_method`` as SB3's, which the DAgger warm start
uses) with the ``collect`` command added; ``AsyncPPO`` overrides ``collect_rollouts`` only.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper
from stable_baselines3.common.vec_env.patch_gym import _patch_env

from sim.exceptions import ConfigError


def torch_seeds(seed: int, n_envs: int) -> list[int]:
    """The workers' torch seeds, derived from the run's ``seed``."""
    state = np.random.SeedSequence([seed, 0xA5C]).generate_state(n_envs)
    return [int(s) for s in state]


@dataclass(frozen=True)
class Rollout:
    """One worker's rollout of ``n`` steps (arrays indexed by step)."""

    obs: np.ndarray
    """Observations the actions were taken in, (n, obs) float32."""
    actions: np.ndarray
    """Sampled actions before clipping, (n, act) float32."""
    log_probs: np.ndarray
    """Their log-probabilities under the worker's policy, (n,) float32."""
    rewards: np.ndarray
    """Raw rewards, (n,) float64 (as SubprocVecEnv stacks them)."""
    dones: np.ndarray
    """Episode ended at the step, (n,) bool."""
    starts: np.ndarray
    """The step's observation starts an episode, (n,) bool."""
    infos: list[dict[str, Any]]
    last_obs: np.ndarray
    """The observation after the last step (after its reset, if it ended an episode)."""
    wall_s: float
    """The worker's time collecting, [s]."""


class _Worker:
    """One environment and its copy of the policy, in a worker process."""

    def __init__(self, env: gym.Env, torch_seed: int) -> None:
        self.env = env
        self.torch_seed = torch_seed
        self.policy: Any = None
        self.rng = np.random.default_rng(torch_seed)
        """The Gaussian's draws of the NumPy actor (policies.cellnp)."""
        self.obs: np.ndarray | None = None
        self.start = True
        self.ep_return = 0.0
        self.ep_len = 0
        self.t0 = time.perf_counter()

    def reset(self, seed: int | None, options: dict | None) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(seed=seed, **({"options": options} if options else {}))
        self.obs, self.start, self.ep_return, self.ep_len = obs, True, 0.0, 0
        return obs, info

    def step(self, action: np.ndarray, monitor: bool) -> tuple[Any, ...]:
        """SubprocVecEnv's step (auto-reset); ``monitor``: add VecMonitor's ``episode``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        done = bool(terminated or truncated)
        info["TimeLimit.truncated"] = bool(truncated and not terminated)
        self.ep_return += float(reward)
        self.ep_len += 1
        reset_info: dict = {}
        if done:
            info["terminal_observation"] = obs
            if monitor:
                t = round(time.perf_counter() - self.t0, 6)
                info["episode"] = {"r": self.ep_return, "l": self.ep_len, "t": t}
            obs, reset_info = self.env.reset()
            self.ep_return, self.ep_len = 0.0, 0
        self.obs, self.start = obs, done
        return obs, reward, done, info, reset_info

    def build(self, spec: tuple[type, dict[str, Any]]) -> None:
        import torch

        torch.manual_seed(self.torch_seed)
        cls, params = spec
        self.policy = cls(**params)
        self.policy.set_training_mode(False)

    def collect(self, weights: dict[str, np.ndarray], temperature: float | None, n: int) -> Rollout:
        import torch

        if self.policy is None or self.obs is None:
            raise RuntimeError("collect before the policy is built and the environment reset")
        t0 = time.perf_counter()
        self.policy.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()})
        if temperature is not None:
            self.policy.mlp_extractor.temperature = temperature
        fast = _numpy_actor(self.policy)
        space = self.env.action_space
        assert isinstance(space, gym.spaces.Box)
        obs_l, act_l, lp_l, rew_l, done_l, start_l, infos = [], [], [], [], [], [], []
        for _ in range(n):
            obs = self.obs
            if fast is not None:
                a, lp = fast.act(obs, self.rng)
            else:
                with torch.no_grad():
                    dist = self.policy.get_distribution(self.policy.obs_to_tensor(obs)[0])
                    action = dist.get_actions()
                    lp = float(dist.log_prob(action).reshape(-1)[0])
                a = action.numpy()
            a = a.reshape(space.shape)
            obs_l.append(obs)
            start_l.append(self.start)
            act_l.append(a)
            lp_l.append(lp)
            _, reward, done, info, _ = self.step(np.clip(a, space.low, space.high), monitor=True)
            rew_l.append(reward)
            done_l.append(done)
            infos.append(info)
        assert self.obs is not None
        return Rollout(
            obs=np.asarray(obs_l, dtype=np.float32),
            actions=np.asarray(act_l, dtype=np.float32),
            log_probs=np.asarray(lp_l, dtype=np.float32),
            rewards=np.asarray(rew_l, dtype=np.float64),
            dones=np.asarray(done_l, dtype=bool),
            starts=np.asarray(start_l, dtype=bool),
            infos=infos,
            last_obs=np.asarray(self.obs, dtype=np.float32),
            wall_s=time.perf_counter() - t0,
        )


def _numpy_actor(policy: Any) -> Any:
    """The NumPy form of ``policy``'s Gaussian actor (policies.cellnp) where it has one (the
    cell actor's Gaussian form), else None (torch acts)."""
    from policies.cellnet import CellPolicy
    from policies.cellnp import NumpyCellActor

    if isinstance(policy, CellPolicy) and not policy.categorical:
        return NumpyCellActor(policy)
    return None


def _serve(remote: Any, parent_remote: Any, env_fn: CloudpickleWrapper, torch_seed: int) -> None:
    """A worker process: SubprocVecEnv's commands, plus ``build_policy`` and ``collect``."""
    from stable_baselines3.common.env_util import is_wrapped

    parent_remote.close()
    w = _Worker(_patch_env(env_fn.var()), torch_seed)
    env = w.env
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "step":
            remote.send(w.step(data, monitor=False))
        elif cmd == "collect":
            remote.send(w.collect(*data))
        elif cmd == "reset":
            remote.send(w.reset(*data))
        elif cmd == "build_policy":
            w.build(data.var)
            remote.send(None)
        elif cmd == "close":
            env.close()
            remote.close()
            break
        elif cmd == "get_spaces":
            remote.send((env.observation_space, env.action_space))
        elif cmd == "env_method":
            remote.send(env.get_wrapper_attr(data[0])(*data[1], **data[2]))
        elif cmd == "get_attr":
            remote.send(env.get_wrapper_attr(data))
        elif cmd == "has_attr":
            try:
                env.get_wrapper_attr(data)
                remote.send(True)
            except AttributeError:
                remote.send(False)
        elif cmd == "set_attr":
            setattr(env, data[0], data[1])
            remote.send(None)
        elif cmd == "is_wrapped":
            remote.send(is_wrapped(env, data))
        else:
            raise NotImplementedError(f"unknown worker command {cmd!r}")


class AsyncRolloutVecEnv(SubprocVecEnv):
    """SubprocVecEnv whose workers also collect whole rollouts with their own policy copy."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], seed: int = 0) -> None:
        self.waiting = False
        self.closed = False
        self.policy_built = False
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        pipes = [ctx.Pipe() for _ in env_fns]
        self.remotes = tuple(p[0] for p in pipes)
        self.work_remotes = tuple(p[1] for p in pipes)
        self.processes = []
        for work, remote, fn, tseed in zip(
            self.work_remotes, self.remotes, env_fns, torch_seeds(seed, len(env_fns)), strict=True
        ):
            args = (work, remote, CloudpickleWrapper(fn), tseed)
            proc = ctx.Process(target=_serve, args=args, daemon=True)  # type: ignore[attr-defined]
            proc.start()
            self.processes.append(proc)
            work.close()
        self.remotes[0].send(("get_spaces", None))
        obs_space, act_space = self.remotes[0].recv()
        VecEnv.__init__(self, len(env_fns), obs_space, act_space)

    def start_collect(self, policy: Any, n_steps: int) -> None:
        """Every worker collects ``n_steps`` with a copy of ``policy``'s current weights."""
        if self.waiting:
            raise RuntimeError("a collection is already running")
        if not self.policy_built:
            spec = CloudpickleWrapper((type(policy), policy._get_constructor_parameters()))
            for remote in self.remotes:
                remote.send(("build_policy", spec))
            for remote in self.remotes:
                remote.recv()
            self.policy_built = True
        weights = {k: v.detach().cpu().numpy().copy() for k, v in policy.state_dict().items()}
        temperature = getattr(policy.mlp_extractor, "temperature", None)
        for remote in self.remotes:
            remote.send(("collect", (weights, temperature, n_steps)))
        self.waiting = True

    def wait_collect(self) -> list[Rollout]:
        """The rollouts of the running collection, one per environment."""
        if not self.waiting:
            raise RuntimeError("no collection is running")
        out = [remote.recv() for remote in self.remotes]
        self.waiting = False
        return out


def async_env_of(env: VecEnv) -> AsyncRolloutVecEnv:
    """The AsyncRolloutVecEnv under ``env``'s VecEnv wrappers."""
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    if not isinstance(env, AsyncRolloutVecEnv):
        raise ConfigError("AsyncPPO needs an AsyncRolloutVecEnv under its wrappers")
    return env


class AsyncPPO(PPO):
    """SB3 PPO whose rollouts come from AsyncRolloutVecEnv's workers (the module docstring)."""

    def collect_rollouts(  # type: ignore[override]
        self, env: VecEnv, callback: Any, rollout_buffer: Any, n_rollout_steps: int
    ) -> bool:
        import torch

        venv = async_env_of(env)
        vecnorm = self.get_vec_normalize_env()
        if vecnorm is not None and vecnorm.norm_obs:
            raise ConfigError("AsyncPPO: the workers act on raw observations (norm_obs=False)")
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        if not venv.waiting:  # the first rollout: collected now, with these weights
            venv.start_collect(self.policy, n_rollout_steps)
        t0 = time.perf_counter()
        parts = venv.wait_collect()
        t1 = time.perf_counter()
        callback.on_rollout_start()  # the workers are idle: its env_method calls reach them
        n_envs = env.num_envs
        if self.num_timesteps + n_rollout_steps * n_envs < self._total_timesteps:
            venv.start_collect(self.policy, n_rollout_steps)  # the next, while this one trains
        obs = np.stack([p.obs for p in parts], axis=1)  # (n, envs, obs)
        actions = np.stack([p.actions for p in parts], axis=1)
        log_probs = torch.as_tensor(np.stack([p.log_probs for p in parts], axis=1))
        raw_rewards = np.stack([p.rewards for p in parts], axis=1)
        all_dones = np.stack([p.dones for p in parts], axis=1)
        starts = np.stack([p.starts for p in parts], axis=1)
        last_obs = np.stack([p.last_obs for p in parts])
        with torch.no_grad():
            flat = torch.as_tensor(obs.reshape(n_rollout_steps * n_envs, -1))
            values = self.policy.predict_values(flat).reshape(n_rollout_steps, n_envs)
        for t in range(n_rollout_steps):
            dones = all_dones[t]
            infos = [p.infos[t] for p in parts]
            new_obs = obs[t + 1] if t + 1 < n_rollout_steps else last_obs
            rewards = raw_rewards[t].copy()
            if vecnorm is not None:  # as VecNormalize.step_wait, in the workers' step order
                if vecnorm.training:
                    vecnorm._update_reward(rewards)
                rewards = vecnorm.normalize_reward(rewards)
                vecnorm.returns[dones] = 0
            self.num_timesteps += n_envs
            callback.update_locals({"infos": infos, "dones": dones, "new_obs": new_obs})
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            for idx, done in enumerate(dones):
                info = infos[idx]
                if done and info.get("TimeLimit.truncated", False):
                    terminal = self.policy.obs_to_tensor(info["terminal_observation"])[0]
                    with torch.no_grad():
                        rewards[idx] += self.gamma * float(self.policy.predict_values(terminal)[0])
            rollout_buffer.add(obs[t], actions[t], rewards, starts[t], values[t], log_probs[t])
        self._last_obs = last_obs
        self._last_episode_starts = dones
        with torch.no_grad():
            last_values = self.policy.predict_values(torch.as_tensor(last_obs))
        rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
        callback.update_locals({"infos": infos, "dones": dones, "new_obs": last_obs})
        t2 = time.perf_counter()
        callback.on_rollout_end()  # the teacher guidance's fit
        # the learner's time per rollout: waiting for the workers, replaying their rollout,
        # the callbacks' rollout end (the guidance's fit); PPO's update in ``train``
        self.logger.record("async/collect_s", float(max(p.wall_s for p in parts)))
        self.logger.record("async/wait_s", t1 - t0)
        self.logger.record("async/replay_s", t2 - t1)
        self.logger.record("async/rollout_end_s", time.perf_counter() - t2)
        return True

    def train(self) -> None:
        t0 = time.perf_counter()
        super().train()
        self.logger.record("async/update_s", time.perf_counter() - t0)


__all__ = ["AsyncPPO", "AsyncRolloutVecEnv", "Rollout", "async_env_of", "torch_seeds"]
