"""The networks of PPO: the running observation normaliser, the Gaussian actor and the critic.

Policy pi(a | s) = Normal(mu(norm(s)), diag(exp(2 log_std))) with log_std (act_dim,) state
independent; V the critic. Both are tanh MLPs with orthogonal initialisation. Notations as in
:mod:`objectives.rl.trainer`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from objectives.rl.rollout import normalize_obs

__all__ = ["Actor", "Critic", "ObsNormalizer", "linear_layers", "mlp_apply"]


class ObsNormalizer:
    """Running mean and variance of observations (Chan et al. parallel update, float64).

    ``normalize(s) = clip((s - mean) / sqrt(var + 1e-8), -clip, clip)``, computed in float32 from
    the float64 statistics; before any update it is the identity (mean 0, var 1). The trainer
    updates it once per iteration, after the PPO update, so that the normalisation is constant
    within an iteration (rollout and update see the same inputs).
    """

    def __init__(self, size: int, clip: float = 10.0) -> None:
        self.mean = np.zeros(size, dtype=np.float64)
        self.var = np.ones(size, dtype=np.float64)
        self.count = 0.0
        self.clip = float(clip)
        self._refresh()

    def _refresh(self) -> None:
        self.mean32 = self.mean.astype(np.float32)
        """float32 mean used by ``normalize``."""
        self.inv_std32 = (1.0 / np.sqrt(self.var + 1e-8)).astype(np.float32)
        """float32 1 / sqrt(var + 1e-8) used by ``normalize``."""

    def update(self, obs: np.ndarray) -> None:
        """Fold a batch (B, obs_dim) into the running statistics."""
        batch = np.asarray(obs, dtype=np.float64).reshape(-1, self.mean.size)
        n = batch.shape[0]
        if n == 0:
            return
        b_mean, b_var = batch.mean(axis=0), batch.var(axis=0)
        if self.count == 0:
            self.mean, self.var, self.count = b_mean, b_var, float(n)
        else:
            total = self.count + n
            delta = b_mean - self.mean
            m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
            self.mean = self.mean + delta * n / total
            self.var = m2 / total
            self.count = total
        self._refresh()

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Normalised float32 observations, same shape as ``obs`` (..., obs_dim)."""
        return normalize_obs(obs, self.mean32, self.inv_std32, self.clip)

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        mean = np.asarray(state["mean"], dtype=np.float64)
        if mean.shape != self.mean.shape:
            raise ValueError(
                f"normaliser state has obs size {mean.shape}, expected {self.mean.shape}"
            )
        self.mean = mean.copy()
        self.var = np.asarray(state["var"], dtype=np.float64).copy()
        self.count = float(state["count"])
        self._refresh()


def _mlp(in_size: int, hidden: tuple[int, ...], out_size: int, out_gain: float) -> nn.Sequential:
    """tanh MLP, orthogonal initialisation (gain sqrt(2) hidden, ``out_gain`` last), zero bias."""
    layers: list[nn.Module] = []
    sizes = (in_size, *hidden)
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b), nn.Tanh()]
    layers.append(nn.Linear(sizes[-1], out_size))
    for layer in layers:
        if isinstance(layer, nn.Linear):
            gain = out_gain if layer.out_features == out_size and layer is layers[-1] else 2**0.5
            nn.init.orthogonal_(layer.weight, gain=gain)
            nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Gaussian policy: mean network mu (obs_dim -> act_dim) and a state-independent log std."""

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], init_log_std: float
    ) -> None:
        super().__init__()
        self.mean_net = _mlp(obs_dim, hidden, act_dim, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Policy mean (B, act_dim) of normalised observations (B, obs_dim)."""
        out: torch.Tensor = self.mean_net(obs)
        return out


class Critic(nn.Module):
    """Value network V (obs_dim -> 1)."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.value_net = _mlp(obs_dim, hidden, 1, out_gain=1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Values (B,) of normalised observations (B, obs_dim)."""
        out: torch.Tensor = self.value_net(obs).squeeze(-1)
        return out


def linear_layers(net: nn.Sequential) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(weight, bias) of each Linear of an MLP built here, detached (inference without modules)."""
    return [(m.weight.detach(), m.bias.detach()) for m in net if isinstance(m, nn.Linear)]


def mlp_apply(layers: list[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor) -> torch.Tensor:
    """The MLP forward with the same kernels (bitwise equal) minus nn.Module overhead."""
    for weight, bias in layers[:-1]:
        x = torch.tanh(nn.functional.linear(x, weight, bias))
    weight, bias = layers[-1]
    return nn.functional.linear(x, weight, bias)
