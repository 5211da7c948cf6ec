"""A categorical cell action for the cell actor (policies.cellnet, ``categorical``): each leg
samples one of its candidate cells from the softmax of its scores at the actor's temperature,
and its z residual from a Gaussian; the 12-D action is the cells' own actions (the ones that
move the feet onto them, through the box and dead zone) with the z entries.

Why: with the Gaussian around the softmax mean (residual_v6's form) PPO explores ±2.5 cm
around the best cell and its gradient reaches the choice of cell only near ties, where the
scores' scale saturates the softmax (docs/training.md: residual_v6 is its initial rule on
99.8 % of its decisions). Here PPO's exploration is over cells, and its log-probability is a
cell's, whose gradient ``(onehot - p) / T`` does not vanish where the softmax is sure of
another cell; DAgger's loss is the teacher's cell's cross-entropy (`imitation_loss`) for
the same reason. The mode (deployed) is each leg's best-scored cell, as the Gaussian form's
``hard`` deployment.

An action's x-y is mapped back to its cell by the nearest cell action (a stored action is
one exactly; a teacher label, which its hysteresis can keep off the grid, the nearest), and
its probability is the sum over the cells with that same action.
"""

from __future__ import annotations

from typing import Any

import torch
from stable_baselines3.common.distributions import Distribution
from torch import nn

from policies.legnet import N_LEGS


class CellCategorical(Distribution):
    """Per leg a categorical over the cells (x-y) and a Gaussian (z); actions (B, 12) leg-major
    (x, y, z per leg)."""

    def __init__(self, cell_act: torch.Tensor, inside: torch.Tensor) -> None:
        super().__init__()
        self.cell_act = cell_act
        """(K, 2) each cell's x-y action."""
        self.inside = inside
        """(K,) the cells a leg can choose (within the search radius)."""
        same = (cell_act[:, None, :] == cell_act[None, :, :]).all(dim=-1)
        self.same = same & inside[None, :] & inside[:, None]
        """(K, K) cells whose actions are equal (a dead zone's cells share one)."""
        self.logits: torch.Tensor | None = None
        self.z: torch.distributions.Normal | None = None

    def proba_distribution_net(self, *args: Any, **kwargs: Any) -> nn.Module:
        raise NotImplementedError("CellCategorical takes its logits from policies.cellnet")

    def proba_distribution(  # type: ignore[override]
        self,
        scores: torch.Tensor,
        z_mean: torch.Tensor,
        z_log_std: torch.Tensor,
        temperature: float,
    ) -> CellCategorical:
        """``scores`` (B, 4, K) at ``temperature``; ``z_mean`` (B, 4); ``z_log_std`` (4,)."""
        self.logits = torch.log_softmax(scores / temperature, dim=-1)
        self.z = torch.distributions.Normal(z_mean, torch.ones_like(z_mean) * z_log_std.exp())
        return self

    def _parts(self) -> tuple[torch.Tensor, torch.distributions.Normal]:
        if self.logits is None or self.z is None:
            raise RuntimeError("CellCategorical used before proba_distribution")
        return self.logits, self.z

    def _assemble(self, cells: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        xy = self.cell_act[cells]  # (B, 4, 2)
        return torch.cat([xy, z.unsqueeze(-1)], dim=-1).reshape(cells.shape[0], 3 * N_LEGS)

    def cells_of(self, actions: torch.Tensor) -> torch.Tensor:
        """(B, 4) the chosen cell of each leg of ``actions`` (B, 12): its nearest x-y action."""
        xy = actions.reshape(-1, N_LEGS, 3)[..., 0:2]
        d = ((xy.unsqueeze(-2) - self.cell_act) ** 2).sum(dim=-1)  # (B, 4, K)
        return d.masked_fill(~self.inside, float("inf")).argmin(dim=-1)

    def cell_log_prob(self, cells: torch.Tensor) -> torch.Tensor:
        """(B, 4) log-probability of each leg's action of ``cells`` (B, 4): the sum over
        the cells with the same action."""
        logits, _ = self._parts()
        same = self.same[cells]  # (B, 4, K)
        return torch.logsumexp(logits.masked_fill(~same, float("-inf")), dim=-1)

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        _, z = self._parts()
        a = actions.reshape(-1, N_LEGS, 3)
        return self.cell_log_prob(self.cells_of(actions)).sum(-1) + z.log_prob(a[..., 2]).sum(-1)

    def entropy(self) -> torch.Tensor:
        logits, z = self._parts()
        p = logits.exp()
        cat = -(p * logits.masked_fill(p == 0, 0.0)).sum(-1)
        return cat.sum(-1) + z.entropy().sum(-1)

    def sample(self) -> torch.Tensor:
        logits, z = self._parts()
        cells = torch.distributions.Categorical(logits=logits).sample()
        return self._assemble(cells, z.rsample())

    def mode(self) -> torch.Tensor:
        logits, z = self._parts()
        return self._assemble(logits.argmax(dim=-1), z.mean)

    def actions_from_params(self, *args: Any, deterministic: bool = False, **kw: Any) -> Any:
        self.proba_distribution(*args, **kw)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, *args: Any, **kw: Any) -> Any:
        actions = self.actions_from_params(*args, **kw)
        return actions, self.log_prob(actions)


def imitation_loss(
    dist: CellCategorical, labels: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """DAgger's loss for a categorical cell actor: per leg the cross-entropy of the label's
    cell (its nearest cell action) weighted by the larger of its x and y weights, plus the
    z entries' weighted squared error, over the weights' sum (as the Gaussian form's weighted
    MSE of the mean: policies.imitation.fit)."""
    _, z = dist._parts()
    w = weights.reshape(-1, N_LEGS, 3)
    w_leg = w[..., 0:2].amax(dim=-1)
    ce = -dist.cell_log_prob(dist.cells_of(labels))
    y_z = labels.reshape(-1, N_LEGS, 3)[..., 2]
    total = torch.sum(w_leg * ce) + torch.sum(w[..., 2] * (z.mean - y_z) ** 2)
    return total / torch.clamp(w_leg.sum() + w[..., 2].sum(), min=1e-6)


__all__ = ["CellCategorical", "imitation_loss"]
