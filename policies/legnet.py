"""A per-leg actor for the residual policy: one MLP shared by the four legs.

Each leg's 3-D residual is the output of the same network applied to the leg's own input:
the observation's body block (velocity, heading, goal, feet, gait phase), a one-hot of the
leg, and the leg's own heightmap patch. The map from a patch to a foothold shift is the same
for every leg, so sharing it gives the network four samples of it per observation (the
4-leg MLP learned it poorly from 64 k DAgger samples: correlation 0.76 with the teacher's
large labels). The critic is a plain MLP on the whole observation.

``PerLegPolicy`` is an SB3 ``ActorCriticPolicy``; PPO saves and loads it by import path with
its ``policy_kwargs`` (``n_common``, ``patch_size``, ``net_arch`` as {"pi": [...], "vf": [...]}).
"""

from __future__ import annotations

from typing import Any

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

N_LEGS = 4


def _mlp(sizes: list[int], activation: type[nn.Module]) -> list[nn.Module]:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b), activation()]
    return layers


class PerLegExtractor(nn.Module):
    """Actor latent (B, 12) from the shared per-leg MLP; critic latent from an MLP."""

    def __init__(
        self,
        feature_dim: int,
        n_common: int,
        patch_size: int,
        pi_arch: list[int],
        vf_arch: list[int],
        activation_fn: type[nn.Module],
    ) -> None:
        super().__init__()
        if n_common + N_LEGS * patch_size != feature_dim:
            raise ValueError(
                f"PerLegExtractor: {n_common} + 4 x {patch_size} != observation {feature_dim}"
            )
        self.n_common = n_common
        self.patch_size = patch_size
        leg_in = n_common + N_LEGS + patch_size
        sizes = [leg_in, *pi_arch]
        self.policy_net = nn.Sequential(*_mlp(sizes, activation_fn), nn.Linear(sizes[-1], 3))
        self.value_net = nn.Sequential(*_mlp([feature_dim, *vf_arch], activation_fn))
        self.latent_dim_pi = 3 * N_LEGS
        self.latent_dim_vf = vf_arch[-1] if vf_arch else feature_dim
        self.register_buffer("leg_id", torch.eye(N_LEGS))

    def leg_inputs(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4, n_common + 4 + patch_size) per-leg inputs of observations (B, obs)."""
        b = x.shape[0]
        common = x[:, : self.n_common].unsqueeze(1).expand(b, N_LEGS, self.n_common)
        parts = [common, self.leg_id.unsqueeze(0).expand(b, N_LEGS, N_LEGS)]
        if self.patch_size:
            parts.append(x[:, self.n_common :].reshape(b, N_LEGS, self.patch_size))
        return torch.cat(parts, dim=-1)

    def forward_actor(self, x: torch.Tensor) -> torch.Tensor:
        return self.policy_net(self.leg_inputs(x)).reshape(x.shape[0], 3 * N_LEGS)

    def forward_critic(self, x: torch.Tensor) -> torch.Tensor:
        return self.value_net(x)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(x), self.forward_critic(x)


class PerLegPolicy(ActorCriticPolicy):
    """ActorCriticPolicy whose Gaussian mean is the per-leg MLP's output (the action net is
    a fixed identity, so no weight mixes legs)."""

    def __init__(self, *args: Any, n_common: int = 22, patch_size: int = 81, **kwargs: Any):
        self.n_common = n_common
        self.patch_size = patch_size
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        arch = self.net_arch if isinstance(self.net_arch, dict) else {"pi": self.net_arch}
        self.mlp_extractor = PerLegExtractor(
            self.features_dim,
            self.n_common,
            self.patch_size,
            list(arch.get("pi", [])),
            list(arch.get("vf", [])),
            self.activation_fn,
        )

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        with torch.no_grad():
            self.action_net.weight.copy_(torch.eye(3 * N_LEGS))
            self.action_net.bias.zero_()
        self.action_net.requires_grad_(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_common=self.n_common, patch_size=self.patch_size)
        return data


__all__ = ["PerLegExtractor", "PerLegPolicy"]
