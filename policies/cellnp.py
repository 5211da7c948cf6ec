"""The cell actor's Gaussian policy for one observation in NumPy, for the rollout workers.

An asynchronous worker (policies.async_ppo) asks its policy copy for one action per
environment step. Through torch that forward pass costs ~0.9 ms for one observation (some
fifty operator dispatches and the Gaussian's sampling and log-probability, each a few
microseconds of overhead on arrays of a few hundred entries), about a fifth of the worker's
whole step. Here the same function of the same parameters, read from
the policy's modules, is a dozen NumPy operations in float64:

- each leg's maps (height, safe, feasible over its n x n cells) through the 3 x 3 layer as
  one product of the cells' gathered neighbourhoods (``im2col``: a cell's 9 taps of each
  channel, the taps outside the grid reading 0, as the convolution's zero padding) with the
  kernel;
- the leg's four common channels (constant over its cells, zero outside the grid) as the
  factored form computes them (policies.cellnet: a per-tap vector summed over the taps inside);
- the 1 x 1 layers as matrix products (on the cells within the radius only, as the factored
  form), the prior terms, the mask of cells beyond the radius, then the softmax mean at the
  extractor's temperature (or, ``hard``, the best cell's action);
- the fixed identity action head, the Gaussian's sample and its log-probability (SB3's
  DiagGaussianDistribution: the sum over the 12 entries of the normal's log-density).

The float rounding is not torch's (float64 here, float32 there): the means agree to ~1e-6
(tests/policies/test_cellnp.py), and a worker's stored log-probability is this function's,
the policy that acted. Only the Gaussian form (``categorical`` False) is covered.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from policies.legnet import N_LEGS

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def im2col_index(n: int, channels: int) -> np.ndarray:
    """(n*n, channels*9) indices into a leg's maps flattened channel-major (channels*n*n)
    plus one trailing zero: entry [cell, ch*9 + tap] is the map value the 3 x 3 kernel's tap
    (row-major) reads for that cell, or the zero past the end where the tap is outside."""
    k = n * n
    ch = np.arange(channels)
    idx = np.full((k, channels * 9), channels * k, dtype=np.intp)
    for i in range(n):
        for j in range(n):
            for t in range(9):
                r, c = i + t // 3 - 1, j + t % 3 - 1
                if 0 <= r < n and 0 <= c < n:
                    idx[i * n + j, ch * 9 + t] = ch * k + r * n + c
    return idx


class NumpyCellActor:
    """The Gaussian policy of a ``policies.cellnet.CellPolicy`` (Gaussian form) for one raw
    observation: ``mean``, and ``act`` (a sample and its log-probability)."""

    def __init__(self, policy: Any) -> None:
        if getattr(policy, "categorical", False):
            raise TypeError("NumpyCellActor: the Gaussian form only (categorical is torch's)")
        ex = policy.mlp_extractor

        def arr(t: Any) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float64)

        self.n_common, self.n_channels, n = ex.n_common, ex.n_channels, ex.cell_n
        self.k = n * n
        first, mid, last = ex.conv[0], ex.conv[2], ex.conv[4]
        c, w = self.n_channels, first.out_channels
        self.w_maps = arr(first.weight[:, :c]).reshape(w, c * 9).T  # (c*9, w), (ch, tap) order
        self.w_common = arr(first.weight[:, c:]).transpose(1, 2, 3, 0).reshape(4, 9 * w)
        self.b1 = arr(first.bias)
        self.w_mid, self.b_mid = arr(mid.weight).reshape(w, w).T, arr(mid.bias)
        self.w_last, self.b_last = arr(last.weight).reshape(w), float(last.bias.item())
        self.w_film, self.b_film = arr(ex.film.weight).T, arr(ex.film.bias)
        self.w_z, self.b_z = arr(ex.z_head.weight).reshape(-1), float(ex.z_head.bias.item())
        self.outside = ex.outside.detach().cpu().numpy().astype(bool)
        self.inside = ~self.outside
        self.taps = arr(ex.taps)[self.inside]  # (K_in, 9): the per-cell layers run on these
        self.idx = im2col_index(n, c)[self.inside]
        self.leg_id = np.eye(N_LEGS)
        prefer = arr(ex.prefer)
        outward = arr(ex.outward)
        self.prior = (
            -float(ex.dist_cost.item()) * arr(ex.dist)[None, :]
            + prefer[0] * arr(ex.cx)[None, :]
            + prefer[1] * outward[:, None] * arr(ex.cy)[None, :]
        )  # (4, K)
        self.has_masks = bool(ex.has_masks)
        self.safe_gain = float(ex.safe_gain.item())
        self.feasible_gain = float(ex.feasible_gain.item())
        self.cell_act = arr(ex.cell_act)  # (K, 2)
        self.hard = bool(ex.hard)
        self.temperature = float(ex.temperature)
        self.w_action, self.b_action = arr(policy.action_net.weight), arr(policy.action_net.bias)
        self.log_std = arr(policy.log_std)
        self.std = np.exp(self.log_std)

    def scores(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each leg's cell scores (4, K) for one observation (obs,), and the legs' common
        inputs (4, n_common + 4)."""
        x = np.asarray(obs, dtype=np.float64).reshape(-1)
        common = x[: self.n_common]
        leg = np.concatenate([np.broadcast_to(common, (N_LEGS, self.n_common)), self.leg_id], 1)
        maps = x[self.n_common :].reshape(N_LEGS, self.n_channels * self.k)
        padded = np.concatenate([maps, np.zeros((N_LEGS, 1))], axis=1)
        film = leg @ self.w_film + self.b_film  # (4, 4)
        per_tap = (film @ self.w_common).reshape(N_LEGS, 9, -1)  # (4, 9, w)
        k_in = self.idx.shape[0]
        cols = np.take(padded, self.idx, axis=1).reshape(N_LEGS * k_in, -1)
        h = (cols @ self.w_maps).reshape(N_LEGS, k_in, -1) + self.taps @ per_tap + self.b1
        np.maximum(h, 0.0, out=h)
        h = h @ self.w_mid + self.b_mid
        np.maximum(h, 0.0, out=h)
        s = np.zeros((N_LEGS, self.k))
        s[:, self.inside] = h @ self.w_last + self.b_last
        s += self.prior  # (4, K)
        if self.has_masks:
            m = maps.reshape(N_LEGS, self.n_channels, self.k)
            s += self.safe_gain * m[:, 1] + self.feasible_gain * m[:, 1] * m[:, 2]
        s[:, self.outside] = -1e4
        return s, leg

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """(12,) the Gaussian's mean (the actor's output through the identity head)."""
        s, leg = self.scores(obs)
        if self.hard:
            xy = self.cell_act[s.argmax(axis=1)]
        else:
            z = s / self.temperature
            p = np.exp(z - z.max(axis=1, keepdims=True))
            xy = (p / p.sum(axis=1, keepdims=True)) @ self.cell_act  # (4, 2)
        zs = leg @ self.w_z + self.b_z  # (4,)
        latent = np.concatenate([xy, zs[:, None]], axis=1).reshape(3 * N_LEGS)
        return self.w_action @ latent + self.b_action

    def act(self, obs: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """A sampled action (12,) float32 and its log-probability under the Gaussian."""
        mu = self.mean(obs)
        a = (mu + self.std * rng.standard_normal(mu.shape[0])).astype(np.float32)
        u = (a - mu) / self.std
        log_prob = float(np.sum(-0.5 * u * u - self.log_std) - mu.shape[0] * _LOG_SQRT_2PI)
        return a, log_prob


__all__ = ["NumpyCellActor", "im2col_index"]
