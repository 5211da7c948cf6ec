"""A cell-choosing actor for the residual policy: a convolution over each leg's candidate cells
and a soft-argmax over them.

The teacher (policies.teacher) moves a foot to a cell of its candidate grid (policies.cells),
the nearest one that is safe and feasible. A regressor from a flattened patch to a shift
must learn a step function of the whole patch (which cell wins flips with one cell's
state); here "go to that cell" is one output: each leg's maps (height, safe, feasible, as
channels over the n x n cells) pass through a few 3 x 3 convolutions to one score per cell,
plus a learned cost of the cell's distance from the nominal foothold and a learned
preference for forward and outward cells; the leg's x-y action is the softmax-weighted mean
of the cells' own actions (the action that moves the foot onto that cell, through the action
box and its dead zone). When the scores single out one cell the action is that cell's
exactly, the centre cell's being 0. Deployed (``hard``, set by policies.residual when it
loads a checkpoint) the leg takes the best-scored cell itself, the mode of the choice: the
soft mean of two close cells lands between them, on a stone's rim or in the gap (residual_v5
on stones 0.25 / 0.5, validation seeds 500-504: 2/5 and 0/5 with the mean, 5/5 and 5/5 with
the best cell). Training (rollouts and the PPO loss) uses the mean. The z action is a
linear function of the leg's common inputs (0 at the start). One network serves the four
legs (a one-hot of the leg among its inputs); the critic is an MLP on the whole observation.

``CellPolicy`` is an SB3 ``ActorCriticPolicy`` (PPO saves and loads it by import path with its
``policy_kwargs``).

``factored`` computes the same function with the same parameters in fewer operations, for
training: the common inputs' four channels are constant over a leg's cells, so their share of
the 3 x 3 layer is a per-leg vector per kernel tap, summed over the taps that land inside the
grid (``taps``), and only the leg's maps go through the convolution (3 of its 7 input
channels), in channels-last layout; the 1 x 1 layers are matrix products over (cells,
channels), over the 121 cells within the search radius only (the 48 others' scores are
masked anyway: a quarter less of the memory-bound per-cell work, 0.16 -> 0.125 ms a sample of
DAgger's forward and backward pass). The float rounding differs (a score differs by ~1e-8 of
its size), so a checkpoint keeps the form it was trained with (its ``policy_kwargs``;
residual_v6 predates it: plain).
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from policies.cellcat import CellCategorical
from policies.cellcat import imitation_loss as cell_imitation_loss
from policies.legnet import N_LEGS, _mlp

PRIOR = {"safe": 300.0, "feasible": 150.0, "dist": 50.0, "forward": 0.5, "outward": 0.15}
"""Initial scores: with the convolution's output 0 (its last layer starts at zero), the
softmax is the teacher's rule (policies.cells): a safe cell outscores an unsafe one by 300
and a safe and feasible one by 450, 50 per cell of distance, ties broken toward forward
then outward cells. So sharp a softmax is the rule itself, and its gradient reaches the
scores only near ties. Imitation then starts from the rule and learns what the rule's view
misses (the guards' clamps, the swing hold); PPO from there."""
_OUTWARD = (1.0, -1.0, 1.0, -1.0)
"""+1 where heading +y points away from the body (FL, RL)."""


def annealed_temperature(start: float, end: float, progress: float) -> float:
    """The softmax temperature at a run's ``progress`` in [0, 1] (clipped), geometric from
    ``start`` to ``end``: each equal share of the run divides it by the same factor."""
    p = min(max(float(progress), 0.0), 1.0)
    return float(start * (end / start) ** p)


def cell_actions(n: int, res: float, scale_xy: float, deadband: float) -> np.ndarray:
    """(n*n, 2) the action (heading x, y) that moves a foot onto each cell, row-major."""
    s = (np.arange(n) - n // 2) * res
    lx, ly = np.meshgrid(s, s)
    u = np.clip(np.column_stack([lx.ravel(), ly.ravel()]) / scale_xy, -1.0, 1.0)
    if deadband > 0.0:
        big = np.abs(u) >= deadband
        u = np.where(big, np.sign(u) * (deadband + (1.0 - deadband) * np.abs(u)), 0.0)
    return u


class CellExtractor(nn.Module):
    """Actor latent (B, 12): per leg the soft-argmax over its cells; critic latent: an MLP."""

    def __init__(
        self,
        feature_dim: int,
        n_common: int,
        n_channels: int,
        cell_n: int,
        cell_res: float,
        radius: float,
        scale_xy: float,
        deadband: float,
        width: int,
        vf_arch: list[int],
        activation_fn: type[nn.Module],
        factored: bool = False,
        temperature: float = 1.0,
        categorical: bool = False,
    ) -> None:
        super().__init__()
        if not temperature > 0.0:
            raise ValueError(f"CellExtractor: temperature must be > 0, got {temperature}")
        k = cell_n * cell_n
        if n_common + N_LEGS * n_channels * k != feature_dim:
            raise ValueError(
                f"CellExtractor: {n_common} + 4 x {n_channels} x {k} != observation {feature_dim}"
            )
        self.n_common, self.n_channels, self.cell_n = n_common, n_channels, cell_n
        leg_in = n_common + N_LEGS
        self.film = nn.Linear(leg_in, 4)
        """Four channels of the leg's common inputs, broadcast over its cells."""
        self.conv = nn.Sequential(
            nn.Conv2d(n_channels + 4, width, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(width, width, 1),
            nn.ReLU(),
            nn.Conv2d(width, 1, 1),
        )
        """One 3 x 3 layer (a cell and its neighbours), then a per-cell MLP."""
        self.z_head = nn.Linear(leg_in, 1)
        for layer in (self.z_head, self.conv[-1]):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)
        self.dist_cost = nn.Parameter(torch.tensor(PRIOR["dist"]))
        """Score lost per cell of distance from the nominal foothold."""
        self.prefer = nn.Parameter(torch.tensor([PRIOR["forward"], PRIOR["outward"]]))
        """Score gained per cell forward and per cell outward."""
        self.safe_gain = nn.Parameter(torch.tensor(PRIOR["safe"]))
        self.feasible_gain = nn.Parameter(torch.tensor(PRIOR["feasible"]))
        """Score of a safe cell, and added where it is also feasible (channels 1 and 2)."""
        self.has_masks = n_channels >= 3
        s = (np.arange(cell_n) - cell_n // 2).astype(np.float32)
        lx, ly = np.meshgrid(s, s)
        self.register_buffer("cx", torch.as_tensor(lx.ravel()))
        self.register_buffer("cy", torch.as_tensor(ly.ravel()))
        self.register_buffer("dist", torch.as_tensor(np.hypot(lx, ly).ravel()))
        self.register_buffer(
            "outside", torch.as_tensor(np.hypot(lx, ly).ravel() * cell_res > radius + 1e-9)
        )
        act = cell_actions(cell_n, cell_res, scale_xy, deadband).astype(np.float32)
        self.register_buffer("cell_act", torch.as_tensor(act))
        self.hard = False
        """Take each leg's best-scored cell instead of the softmax mean (deployment only: the
        PPO loss differentiates the mean)."""
        self.register_buffer("leg_id", torch.eye(N_LEGS))
        self.register_buffer("outward", torch.tensor(_OUTWARD))
        self.factored = factored
        self.temperature = float(temperature)
        """The softmax mean's temperature over the scores (1: residual_v6's). The scores'
        own scale (PRIOR: a cell of distance is 50) saturates the softmax at 1, so the mean
        that DAgger and PPO differentiate is the best cell on ~97 % of the legs and their
        gradients reach the choice only near ties (docs/training.md); a higher temperature
        keeps mass on the neighbouring cells while training. The deployed best cell does
        not depend on it."""
        """Compute the convolution factored (module docstring): same function, other rounding."""
        self.categorical = categorical
        """Training's actor output is the cells' scores and the z means (B, 4 K + 4) for a
        categorical choice of cell (policies.cellcat), not the softmax mean; ``hard`` (the
        mode, deployed) is the same in both forms."""
        inside = F.pad(torch.ones(cell_n, cell_n), (1, 1, 1, 1))
        taps = [inside[i : i + cell_n, j : j + cell_n] for i in range(3) for j in range(3)]
        self.register_buffer("taps", torch.stack(taps, dim=-1).reshape(-1, 9), persistent=False)
        """(K, 9): 1 where the 3 x 3 kernel's tap (row-major) reads a cell inside the grid."""
        self.register_buffer(
            "inside_idx", torch.nonzero(~self.outside).reshape(-1), persistent=False
        )
        """The cells within the radius (the factored form's per-cell layers run on these)."""
        self.value_net = nn.Sequential(*_mlp([feature_dim, *vf_arch], activation_fn))
        self.latent_dim_pi = 3 * N_LEGS
        self.latent_dim_vf = vf_arch[-1] if vf_arch else feature_dim

    def scores(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Cell scores (B, 4, K) of observations (B, obs), and the per-leg inputs (B, 4, ·)."""
        b, n = x.shape[0], self.cell_n
        common = x[:, : self.n_common].unsqueeze(1).expand(b, N_LEGS, self.n_common)
        leg = torch.cat([common, self.leg_id.unsqueeze(0).expand(b, N_LEGS, N_LEGS)], dim=-1)
        maps = x[:, self.n_common :].reshape(b * N_LEGS, self.n_channels, n, n)
        film = self.film(leg).reshape(b * N_LEGS, 4)
        s = self._conv(maps, film).reshape(b, N_LEGS, n * n)
        if self.has_masks:
            safe = maps[:, 1].reshape(b, N_LEGS, n * n)
            both = safe * maps[:, 2].reshape(b, N_LEGS, n * n)
            s = s + self.safe_gain * safe + self.feasible_gain * both
        pref = self.prefer[0] * self.cx + self.prefer[1] * self.outward[:, None] * self.cy
        s = s - self.dist_cost * self.dist + pref.unsqueeze(0)
        return s.masked_fill(self.outside, -1e4), leg

    def _conv(self, maps: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        """The convolution's score (B*4, K) of each leg's maps (B*4, C, n, n) and common
        channels (B*4, 4), plain or ``factored``."""
        n = self.cell_n
        if not self.factored:
            common = film.reshape(-1, 4, 1, 1).expand(-1, -1, n, n)
            return self.conv(torch.cat([maps, common], dim=1)).reshape(-1, n * n)
        first, mid, last = (cast(nn.Conv2d, self.conv[i]) for i in (0, 2, 4))
        c, w = self.n_channels, first.out_channels
        h = F.conv2d(
            maps.contiguous(memory_format=torch.channels_last),
            first.weight[:, :c],
            first.bias,
            padding=1,
        )
        h = h.permute(0, 2, 3, 1).reshape(-1, n * n, w)  # (B*4, K, w), a view of channels-last
        # the per-cell layers only on the cells within the radius: the others' scores are
        # masked (``scores``), so they reach neither the output nor a gradient
        inside = self.inside_idx
        h = h.index_select(1, inside)
        per_tap = first.weight[:, c:].permute(1, 2, 3, 0).reshape(4, 9 * w)
        h = torch.relu(h + self.taps[inside] @ (film @ per_tap).reshape(-1, 9, w))
        h = torch.relu(F.linear(h, mid.weight.reshape(w, w), mid.bias))
        s = F.linear(h, last.weight.reshape(1, w), last.bias).reshape(-1, inside.numel())
        return s.new_zeros(s.shape[0], n * n).index_copy(1, inside, s)

    def forward_actor(self, x: torch.Tensor) -> torch.Tensor:
        s, leg = self.scores(x)
        if self.categorical and not self.hard:
            z = self.z_head(leg).reshape(x.shape[0], N_LEGS)
            return torch.cat([s.reshape(x.shape[0], -1), z], dim=-1)
        if self.hard:
            xy = self.cell_act[s.argmax(dim=-1)]  # (B, 4, 2)
        else:
            soft = s if self.temperature == 1.0 else s / self.temperature
            xy = torch.softmax(soft, dim=-1) @ self.cell_act  # (B, 4, 2)
        z = self.z_head(leg)
        return torch.cat([xy, z], dim=-1).reshape(x.shape[0], 3 * N_LEGS)

    def forward_critic(self, x: torch.Tensor) -> torch.Tensor:
        return self.value_net(x)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(x), self.forward_critic(x)


class CellPolicy(ActorCriticPolicy):
    """ActorCriticPolicy whose Gaussian mean is the cell extractor's output (a fixed identity
    action net)."""

    _KEYS = ("n_common", "n_channels", "cell_n", "cell_res", "radius", "scale_xy", "deadband")

    def __init__(
        self,
        *args: Any,
        n_common: int = 22,
        n_channels: int = 3,
        cell_n: int = 13,
        cell_res: float = 0.04,
        radius: float = 0.25,
        scale_xy: float = 0.25,
        deadband: float = 0.08,
        width: int = 16,
        factored: bool = False,
        temperature: float = 1.0,
        categorical: bool = False,
        **kwargs: Any,
    ):
        self.cell_kwargs = dict(
            n_common=n_common,
            n_channels=n_channels,
            cell_n=cell_n,
            cell_res=cell_res,
            radius=radius,
            scale_xy=scale_xy,
            deadband=deadband,
            width=width,
            factored=factored,
            temperature=temperature,
            categorical=categorical,
        )
        self.categorical = categorical
        """PPO samples a cell per leg (policies.cellcat.CellCategorical), not a Gaussian
        around the softmax mean."""
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        arch = self.net_arch if isinstance(self.net_arch, dict) else {"vf": self.net_arch}
        self.mlp_extractor = CellExtractor(
            self.features_dim,
            vf_arch=list(arch.get("vf", [])),
            activation_fn=self.activation_fn,
            **self.cell_kwargs,  # type: ignore[arg-type]
        )

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        with torch.no_grad():
            self.action_net.weight.copy_(torch.eye(3 * N_LEGS))
            self.action_net.bias.zero_()
            ex = self.mlp_extractor  # SB3's orthogonal init overwrote these
            for layer in (ex.z_head, ex.conv[-1]):
                layer.weight.zero_()
                layer.bias.zero_()
        self.action_net.requires_grad_(False)
        self.gaussian = self.action_dist
        """The Gaussian around the actor's output: the distribution of the plain form, and of
        the categorical form's ``hard`` output (its mode, 12-D)."""
        if self.categorical:
            ex = self.mlp_extractor
            self.action_dist = CellCategorical(ex.cell_act, ~ex.outside)

    def _get_action_dist_from_latent(
        self, latent_pi: torch.Tensor, temperature: float | None = None
    ) -> Any:
        """The Gaussian around the actor's output, or (categorical, not ``hard``) the cells'
        categorical at ``temperature`` (None: the extractor's)."""
        if not self.categorical or latent_pi.shape[-1] == 3 * N_LEGS:
            mean = self.action_net(latent_pi)
            return self.gaussian.proba_distribution(mean, self.log_std)  # type: ignore[attr-defined]
        ex = self.mlp_extractor
        k = ex.cell_n**2
        scores = latent_pi[:, : N_LEGS * k].reshape(-1, N_LEGS, k)
        dist = self.action_dist
        assert isinstance(dist, CellCategorical)
        t = ex.temperature if temperature is None else temperature
        return dist.proba_distribution(scores, latent_pi[:, N_LEGS * k :], self.log_std[2::3], t)

    def imitation_loss(
        self, obs: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor
    ) -> torch.Tensor:
        """DAgger's loss of the categorical form (policies.imitation.fit): the labels' cells'
        cross-entropy (policies.cellcat.imitation_loss) at the scores' own scale (temperature
        1), whatever the temperature PPO samples at: the fit is of the deployed choice (at a
        high temperature the cross-entropy wants the scores' gains multiplied, which Adam's
        steps on gains of 50-450 do not give, and fitting the rest reorders cells)."""
        if not self.categorical:
            raise TypeError("CellPolicy.imitation_loss is the categorical form's")
        features = self.extract_features(obs, self.pi_features_extractor)
        latent = self.mlp_extractor.forward_actor(features)
        dist = self._get_action_dist_from_latent(latent, temperature=1.0)
        return cell_imitation_loss(dist, labels, weights)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(self.cell_kwargs)
        return data


__all__ = ["CellExtractor", "CellPolicy", "annealed_temperature", "cell_actions"]
