"""The losses of PPO: Gaussian log-likelihood, mirror symmetry, GAE advantages and targets.

Notations as in :mod:`objectives.rl.trainer`.

GAE        delta_t = r_t + gamma V(s_{t+1}) (1 - term_t) - V(s_t)
           A_t = delta_t + gamma lam (1 - end_t) A_{t+1}      (Schulman et al. 2016, eq. 16)
TD(lam)    G_t = A_t + V(s_t) = r_t + gamma (1 - term_t) [(1 - lam) V(s_{t+1}) + lam G'_{t+1}],
           G'_{t+1} = G_{t+1} within an episode and V(s_{t+1}) at its end,
           where end_t = term_t or trunc_t. On truncation s_{t+1} is the final observation of the
           episode, so the value is bootstrapped; on termination (a fall) it is not.
Mirror     L_m = w mean_s sum_j (mu(s) - M_a(mu(M_o(s))))_j^2      (SPEC 4.1, Yu et al. 2018)

The clipped surrogate and the value loss are computed in the trainer's update.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from objectives.rl.mirror import MirrorSpec

__all__ = ["LOG_2PI", "gae_advantages", "gaussian_log_prob", "mirror_symmetry_loss"]

#: log(2 pi), the constant of the Gaussian log-likelihood.
LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_prob(
    mean: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor
) -> torch.Tensor:
    """log pi(a|s) of a diagonal Gaussian; mean, action (B, act_dim), log_std (act_dim,) -> (B,)."""
    z = (action - mean) * torch.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * LOG_2PI).sum(-1)


def mirror_symmetry_loss(
    mean: torch.Tensor, mirrored_input_mean: torch.Tensor, mirror: MirrorSpec
) -> torch.Tensor:
    """Mirror-symmetry loss mean_s sum_j (mu(s) - M_a(mu(M_o(s))))_j^2 (SPEC 4.1, Yu et al. 2018).

    Args:
        mean: (B, act_dim) policy means mu(s).
        mirrored_input_mean: (B, act_dim) policy means of the mirrored observations mu(M_o(s)).
        mirror: the environment's ``MirrorSpec`` (its action part gives M_a).

    Returns:
        A scalar tensor, zero exactly when the policy commutes with the mirror on the batch.
    """
    perm = torch.as_tensor(mirror.act_perm, dtype=torch.long)
    sign = torch.as_tensor(mirror.act_sign, dtype=mean.dtype)
    diff = mean - mirrored_input_mean[..., perm] * sign
    return diff.pow(2).sum(-1).mean()


def gae_advantages(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    episode_end: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """GAE(lambda) advantages and TD(lambda) value targets (module docstring).

    Args:
        rewards: (T, N) r_t.
        values: (T, N) V(s_t).
        next_values: (T, N) V(s_{t+1}); at an episode end, the value of that episode's final
            observation (ignored where terminated).
        terminated: (T, N) bool, the episode ended by a failure at step t (no bootstrap).
        episode_end: (T, N) bool, terminated or truncated at step t (advantages do not flow back
            across it).
        gamma, lam: discount and lambda.

    Returns:
        (advantages, returns), both (T, N) float64; returns = advantages + values are the
        TD(lambda) targets.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    not_term = 1.0 - np.asarray(terminated, dtype=np.float64)
    not_end = 1.0 - np.asarray(episode_end, dtype=np.float64)
    delta = rewards + gamma * np.asarray(next_values, dtype=np.float64) * not_term - values
    advantages = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in reversed(range(rewards.shape[0])):
        running = delta[t] + gamma * lam * not_end[t] * running
        advantages[t] = running
    return advantages, advantages + values
