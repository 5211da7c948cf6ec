"""Checkpoints of the residual footstep policy, and the policy callable they load into.

The planner itself (prior + residual + guards + swing hold) is planners.residual; this
module turns a trained checkpoint into its policy (``load_policy``: a callable
(ctx, nominal) -> action, through the observation features of policies.features) and builds
the planner a checkpoint was trained for (``planner_from_checkpoint``, the registry's
"residual").

A checkpoint is a directory::

    model.zip           SB3 PPO policy
    vecnormalize.pkl    SB3 VecNormalize statistics (observation normalisation)
    learning_curve.csv  one row per PPO rollout
    manifest.json       format, sha256 of every file above, the EnvConfig the policy was
                        trained with, the training command, steps, wall time, seed, git commit

``load_policy`` checks the manifest, every hash and the observation / action spaces before
anything runs and raises ``sim.exceptions.ConfigError`` (one line) on any mismatch; it never
falls back to an untrained policy. Inference is deterministic (``deterministic=True``,
VecNormalize with ``training=False`` and ``norm_reward=False``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import types
import typing
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from episode.loop import PLAN_EVERY
from planners.base import PlanContext
from planners.raibert import RaibertPlanner
from planners.residual import ResidualPlanner
from policies.env import ACTION_SPACE, EnvConfig, observation_space
from policies.features import observe
from policies.teacher import TeacherPlanner
from sim.exceptions import ConfigError
from sim.mjcf import ContactParams
from sim.provenance import file_sha256

FORMAT = "stepbench-residual-v1"
"""Manifest format tag."""
MODEL_FILE = "model.zip"
VECNORM_FILE = "vecnormalize.pkl"
CURVE_FILE = "learning_curve.csv"
MANIFEST_FILE = "manifest.json"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "residual_v6"
"""The committed policy."""
DEPLOY_FIELDS = ("hazard_only", "guard_moved_only", "keep_safe")
"""The manifest's ``deploy``: planners.residual.ResidualConfig switches the planner of a
checkpoint turns on when deployed (each a bool; missing: off). They change what the
residual planner does with the policy's action, not the policy, and training does not use
them (policies.train writes ``DEFAULT_DEPLOY``)."""
DEFAULT_DEPLOY = {"hazard_only": True, "guard_moved_only": True}
"""What ``policies.train`` writes: the residual acts only where the prior's foothold is
unsafe, and the legs it leaves alone keep the prior's foothold (a residual that does
nothing is Raibert): see planners.residual.ResidualConfig."""
CELL_CHOICES = ("best", "mean")
"""How a cell actor (policies.cellnet) acts when deployed, the manifest's ``cell_choice``
(default "best"): each leg's best-scored cell, or the softmax mean of the cells' actions
(what PPO trains; the mean of two close cells lands between them)."""


# --------------------------------------------------------------------------- config <-> JSON
def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A (nested) frozen dataclass as JSON-ready dicts and lists."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Rebuild dataclass ``cls`` from ``config_to_dict`` output (missing keys: defaults)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{cls.__name__}: unknown fields {', '.join(unknown)}")
    return cls(**{k: _convert(hints[k], v) for k, v in data.items()})


def _convert(hint: Any, value: Any) -> Any:
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return config_from_dict(hint, value)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        return _convert(next(a for a in args if a is not type(None)), value)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v) for v in value)
        return tuple(_convert(a, v) for a, v in zip(args, value, strict=True))
    if hint is float and isinstance(value, int):
        return float(value)
    return value


# --------------------------------------------------------------------------- files
def checkpoint_dir(checkpoint: str | Path | None) -> Path:
    """The checkpoint directory of ``checkpoint`` (None: the committed default; a file inside
    a checkpoint directory, e.g. its manifest.json or model.zip, names that directory)."""
    p = DEFAULT_CHECKPOINT if checkpoint is None else Path(checkpoint)
    if p.is_file():
        p = p.parent
    if not p.is_dir():
        raise ConfigError(
            f"residual checkpoint {p}: no such directory (train one with python -m policies.train)"
        )
    return p


def read_manifest(directory: Path) -> dict[str, Any]:
    """The validated manifest of checkpoint ``directory`` (format, files and hashes)."""
    path = directory / MANIFEST_FILE
    if not path.is_file():
        raise ConfigError(f"residual checkpoint {directory}: no {MANIFEST_FILE}")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:  # ValueError: bad JSON or not UTF-8
        raise ConfigError(f"residual checkpoint {path}: unreadable manifest ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ConfigError(f"residual checkpoint {path}: not a {FORMAT} manifest")
    files = manifest.get("files")
    if not isinstance(files, dict) or not {MODEL_FILE, VECNORM_FILE} <= set(files):
        raise ConfigError(f"residual checkpoint {path}: manifest lacks {MODEL_FILE} hashes")
    for name, digest in files.items():
        f = directory / name
        if not f.is_file():
            raise ConfigError(f"residual checkpoint {directory}: missing {name}")
        actual = file_sha256(f)
        if actual != digest:
            raise ConfigError(
                f"residual checkpoint {f}: sha256 {actual[:12]}… does not match the "
                f"manifest's {str(digest)[:12]}…"
            )
    return manifest


def write_manifest(directory: Path, manifest: dict[str, Any], files: list[str]) -> Path:
    """Write ``manifest`` with format tag and the sha256 of ``files`` (names in directory)."""
    body = {"format": FORMAT, **manifest}
    body["files"] = {name: file_sha256(directory / name) for name in files}
    path = directory / MANIFEST_FILE
    path.write_text(json.dumps(body, indent=2, sort_keys=True) + "\n")
    return path


LEGACY_ENV_FIELDS = {"hold_moved_only": False}
"""EnvConfig fields added after checkpoints were made, with the value those checkpoints ran
with (a missing field would otherwise take today's default)."""


def env_config_of(manifest: dict[str, Any]) -> EnvConfig:
    """The EnvConfig a checkpoint (or training state) was made with."""
    return config_from_dict(EnvConfig, {**LEGACY_ENV_FIELDS, **manifest["env_config"]})


class _SpacesOnly(gym.Env):
    """A stand-in env carrying only the spaces, for VecNormalize.load at inference."""

    metadata = {"render_modes": []}

    def __init__(self, obs_space: gym.spaces.Box) -> None:
        self.observation_space = obs_space
        self.action_space = ACTION_SPACE

    def reset(self, *, seed=None, options=None):  # pragma: no cover - never stepped
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, dtype=np.float32), {}

    def step(self, action):  # pragma: no cover - never stepped
        raise NotImplementedError


def _same_box(a: gym.Space, b: gym.spaces.Box) -> bool:
    return (
        isinstance(a, gym.spaces.Box)
        and a.shape == b.shape
        and np.allclose(a.low, b.low)
        and np.allclose(a.high, b.high)
    )


# --------------------------------------------------------------------------- policy
class ResidualPolicy:
    """A validated checkpoint: observation -> action in [-1, 1]^12, deterministically.

    Called as ``policy(ctx, nominal)`` it is a planners.residual.Policy: the observation
    features (policies.features) of the PlanContext and the prior's footholds, then ``act``."""

    def __init__(self, directory: Path, manifest: dict[str, Any], model: Any, vecnorm: Any):
        self._traced: tuple[Any, Any] | None = None
        """(the extractor's ``hard`` switch, the traced actor mean) of `_actor`."""
        self.directory = directory
        self.manifest = manifest
        self.env_cfg: EnvConfig = env_config_of(manifest)
        self.model = model
        self.vecnorm = vecnorm
        obs = self.env_cfg.obs
        self.cells = (
            TeacherPlanner(prior=self.env_cfg.prior, grid=obs.cell_grid()) if obs.cells else None
        )
        """The map and guards behind the observation's cell masks (ObsConfig.cells)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (12,) for one observation."""
        x = self.vecnorm.normalize_obs(np.asarray(obs, dtype=np.float32)[None, :])
        action = self._mean_action(x)
        return np.clip(np.asarray(action, dtype=float).reshape(12), -1.0, 1.0)

    def _mean_action(self, x: np.ndarray) -> np.ndarray:
        """What ``model.predict(x, deterministic=True)`` returns, for a diagonal-Gaussian
        actor: the Gaussian's mean, clipped to the action space, by the same network calls
        (stable-baselines3's predict also re-sets the eval mode, validates the observation and
        builds the distribution, ~0.2 ms a query; the mean is its mode)."""
        import torch
        from stable_baselines3.common.distributions import DiagGaussianDistribution

        policy = self.model.policy
        # a categorical cell actor (policies.cellcat) deployed ``hard`` outputs its mode
        hard_cells = getattr(policy, "categorical", False) and policy.mlp_extractor.hard
        if not (
            (isinstance(policy.action_dist, DiagGaussianDistribution) or hard_cells)
            and not policy.squash_output
            and not policy.training
            and x.dtype == np.float32
            and x.shape == (1, *policy.observation_space.shape)
        ):
            action, _ = self.model.predict(x, deterministic=True)
            return np.asarray(action)
        with torch.inference_mode():
            mean = self._actor(policy, x)(torch.as_tensor(x))
        space = policy.action_space
        return np.clip(mean.numpy().reshape((-1, *space.shape)), space.low, space.high)

    def _actor(self, policy: Any, x: np.ndarray) -> Any:
        """The actor's mean (features, latent, action net) traced by TorchScript for one
        observation of x's shape: the same aten calls without Python between them (0.67 ->
        0.45 ms a query here), their numbers bit for bit; traced again when the extractor's
        deployment switch (``hard``: a branch the trace fixes) changes."""
        import torch

        key = getattr(policy.mlp_extractor, "hard", None)
        if self._traced is None or self._traced[0] != key:
            actor = _mean_actor_class()(policy).eval()
            with torch.no_grad(), warnings.catch_warnings():
                # deprecated in torch 2.13 (constraints.txt pins it) in favour of
                # torch.compile, whose fused kernels would not give the same numbers
                warnings.simplefilter("ignore", DeprecationWarning)
                traced = torch.jit.trace(actor, torch.as_tensor(x), check_trace=False)
            self._traced = (key, traced)
        return self._traced[1]

    def __call__(self, ctx: PlanContext, nominal: np.ndarray) -> np.ndarray:
        """The action (12,) for the planner's view: PlanContext and prior footholds (4, 3)."""
        return self.act(observe(ctx, nominal, self.env_cfg.obs, self.cells))

    def unsafe(self, ctx: PlanContext, nominal: np.ndarray) -> np.ndarray:
        """(4,) the legs whose prior foothold is not a safe cell of the teacher's map (in or
        on the rim of a hole, on a step edge: where the teacher corrects it); a
        planners.residual.Hazard. Needs the cell observation (ObsConfig.cells)."""
        if self.cells is None:
            raise ConfigError(f"residual checkpoint {self.directory}: no cells, no hazard test")
        self.cells.prepare(ctx)
        safe, _ = self.cells.lookup(np.asarray(nominal, dtype=float)[:, 0:2])
        return ~safe


@functools.cache
def _mean_actor_class() -> type:
    """The torch module of an actor-critic policy's mean action, for tracing (made on first
    use: this module imports torch lazily)."""
    import torch

    class MeanActor(torch.nn.Module):
        def __init__(self, policy: Any) -> None:
            super().__init__()
            self.policy = policy

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            p = self.policy
            features = p.extract_features(x, p.pi_features_extractor)
            return p.action_net(p.mlp_extractor.forward_actor(features))

    return MeanActor


_LOADED: dict[tuple[str, str], ResidualPolicy] = {}
"""Policies loaded in this process, by (directory, manifest): a benchmark worker builds one
planner per trial; the hashes are checked on every load, the model is read once."""


def load_policy(checkpoint: str | Path | None = None) -> ResidualPolicy:
    """Load and validate a checkpoint (None: the committed default). Raises ConfigError."""
    directory = checkpoint_dir(checkpoint).resolve()
    manifest = read_manifest(directory)
    key = (str(directory), json.dumps(manifest, sort_keys=True))
    if key not in _LOADED:
        _LOADED[key] = _load(directory, manifest)
    return _LOADED[key]


def _load(directory: Path, manifest: dict[str, Any]) -> ResidualPolicy:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    try:
        env_cfg = env_config_of(manifest)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"residual checkpoint {directory}: bad env_config ({exc})") from None
    obs_space = observation_space(env_cfg.obs)
    import torch

    torch.set_num_threads(1)  # a 2-layer MLP per 0.05 s: threads only contend with the sim
    try:
        model = PPO.load(
            directory / MODEL_FILE,
            device="cpu",
            custom_objects={"learning_rate": 0.0, "lr_schedule": lambda _: 0.0},
        )
    except Exception as exc:  # noqa: BLE001 - any unreadable zip is a config error
        raise ConfigError(f"residual checkpoint {directory}: cannot load model ({exc})") from None
    if not _same_box(model.observation_space, obs_space):
        raise ConfigError(
            f"residual checkpoint {directory}: model observation space "
            f"{model.observation_space} does not match its env_config's {obs_space}"
        )
    if not _same_box(model.action_space, ACTION_SPACE):
        raise ConfigError(
            f"residual checkpoint {directory}: model action space {model.action_space} "
            f"is not {ACTION_SPACE}"
        )
    try:
        venv = DummyVecEnv([lambda: _SpacesOnly(obs_space)])
        vecnorm = VecNormalize.load(str(directory / VECNORM_FILE), venv)
    except Exception as exc:  # noqa: BLE001 - a bad pickle or a space mismatch
        raise ConfigError(
            f"residual checkpoint {directory}: cannot load {VECNORM_FILE} ({exc})"
        ) from None
    vecnorm.training = False
    vecnorm.norm_reward = False
    choice = manifest.get("cell_choice", CELL_CHOICES[0])
    if choice not in CELL_CHOICES:
        raise ConfigError(
            f"residual checkpoint {directory}: cell_choice {choice!r}; valid: "
            f"{', '.join(CELL_CHOICES)}"
        )
    deploy_of(directory, manifest)
    model.policy.set_training_mode(False)  # what every predict sets (inference only here)
    extractor: Any = getattr(model.policy, "mlp_extractor", None)
    if hasattr(extractor, "hard"):  # a cell actor (policies.cellnet)
        extractor.hard = choice == "best"
    return ResidualPolicy(directory, manifest, model, vecnorm)


def deploy_of(directory: Path, manifest: dict[str, Any]) -> dict[str, bool]:
    """The validated ``deploy`` switches of a manifest (DEPLOY_FIELDS; missing: none)."""
    deploy = manifest.get("deploy", {})
    if not isinstance(deploy, dict):
        raise ConfigError(f"residual checkpoint {directory}: deploy must be a mapping")
    bad = sorted(k for k in deploy if k not in DEPLOY_FIELDS)
    if bad:
        raise ConfigError(
            f"residual checkpoint {directory}: unknown deploy field {bad[0]!r}; valid: "
            f"{', '.join(DEPLOY_FIELDS)}"
        )
    for k, v in deploy.items():
        if not isinstance(v, bool):
            raise ConfigError(f"residual checkpoint {directory}: deploy.{k} must be true or false")
    return dict(deploy)


# --------------------------------------------------------------------------- planner
def planner_from_checkpoint(
    checkpoint: str | Path | None = None, query_period: float | None = None
) -> ResidualPlanner:
    """The residual planner of a checkpoint (None: the committed default): the Raibert prior,
    guards, action scaling, swing hold and policy period of the checkpoint's EnvConfig, so
    the planner runs what the policy was trained on, with the manifest's ``deploy``
    switches (DEPLOY_FIELDS) on top. ``query_period`` [s] asks the policy that often
    instead of once per its training period (see `planner_every_plan`). Raises ConfigError."""
    policy = load_policy(checkpoint)
    deploy = deploy_of(policy.directory, policy.manifest)
    cfg = dataclasses.replace(
        policy.env_cfg.residual(),
        hazard_only=deploy.get("hazard_only", False),
        guard_moved_only=deploy.get("guard_moved_only", False),
        keep_safe=deploy.get("keep_safe", False),
    )
    if query_period is not None:
        cfg = dataclasses.replace(cfg, policy_dt=float(query_period))
    hazard = policy.unsafe if cfg.hazard_only or cfg.keep_safe else None
    return ResidualPlanner(RaibertPlanner(policy.env_cfg.prior), policy, cfg, hazard)


PLAN_PERIOD = PLAN_EVERY * ContactParams().timestep
"""Seconds between two planner calls of the episode loop (0.01 s: 100 Hz)."""


def planner_every_plan(checkpoint: str | Path | None = None) -> ResidualPlanner:
    """The planner ``residual_100hz``: a checkpoint's residual planner that asks its policy
    at every planner call (`PLAN_PERIOD`) instead of once per training period (0.05 s) and
    holding the action in between. The action is an offset from the Raibert foothold, which
    moves with the body: held for 0.05 s at 0.5 m/s, a chosen cell drifts by up to 2.5 cm,
    onto a rim it was chosen to avoid. Asked every 0.01 s, residual_v6 walks 95 of 240
    validation trials at 0.75 (gaps, stones, rough, mixed at 0.49, 0.5 and 0.51 m/s; seeds
    510-529) against 74 at its training period (53 : 32, p = 0.030) and quadsdk's 92
    (docs/training.md, top). The policy, its training and its observations are unchanged."""
    return planner_from_checkpoint(checkpoint, query_period=PLAN_PERIOD)


__all__ = [
    "CELL_CHOICES",
    "PLAN_PERIOD",
    "DEFAULT_CHECKPOINT",
    "DEFAULT_DEPLOY",
    "DEPLOY_FIELDS",
    "FORMAT",
    "ResidualPolicy",
    "checkpoint_dir",
    "config_from_dict",
    "config_to_dict",
    "deploy_of",
    "file_sha256",
    "load_policy",
    "planner_every_plan",
    "planner_from_checkpoint",
    "read_manifest",
    "write_manifest",
]
