"""The rollout policy: a numpy copy of the actor that each rollout process runs on its own slice.

``PPOTrainer`` hands a :class:`GaussianMlpPolicy` to ``VecEnv.rollout`` once per iteration. Each
process stepping environments (the trainer's own and every spawned worker) receives the part for
its environments (``select``) and runs all T steps of its slice without talking to the others:
normalise the observation, run the actor mean network, add the iteration's pre-drawn Gaussian
noise, clip and rescale to the action bounds. The processes meet once per iteration instead of
once per step (see :mod:`objectives.rl.vec_env`).

This module imports numpy only (no torch), so that workers do not load torch.

Design decisions
----------------
- Each environment's row goes through its own matrix-vector product (``np.matmul`` on a
  (k, 1, in) stack): the arithmetic of environment i does not depend on how many environments
  share its process, so the same seed gives the same run bit for bit with any number of workers.
  A (k, in) matrix product would not: BLAS picks kernels by the matrix size (measured here: a
  1-row product differs in the last bits from the same row inside a larger product).
- Noise is drawn by the trainer for the whole iteration (T, N, act_dim) from its one generator;
  ``select`` cuts each process's columns, so the stream is the same for any worker count.

Notations as in :mod:`objectives.rl.trainer`; k is the number of environments of one process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GaussianMlpPolicy", "normalize_obs", "to_env_action"]


def normalize_obs(
    obs: np.ndarray, mean32: np.ndarray, inv_std32: np.ndarray, clip: float
) -> np.ndarray:
    """``clip((s - mean) * inv_std, -clip, clip)`` in float32 (``ObsNormalizer.normalize``)."""
    z = (np.asarray(obs, dtype=np.float32) - mean32) * inv_std32
    return np.clip(z, -clip, clip, out=z)


def to_env_action(
    action: np.ndarray, low: np.ndarray, high: np.ndarray, rescale: bool
) -> np.ndarray:
    """Clip policy actions to [-1, 1] and, if ``rescale``, map them onto [low, high] (float32)."""
    a = np.clip(action, -1.0, 1.0)
    if rescale:
        a = low + (a + 1.0) * 0.5 * (high - low)
    return np.asarray(a, dtype=np.float32)


@dataclass(frozen=True)
class GaussianMlpPolicy:
    """The actor of one iteration, frozen: tanh MLP mean plus pre-drawn noise times the std.

    Attributes:
        weights_t: per linear layer the transposed weight (in, out) float32.
        biases: per linear layer the bias (out,) float32.
        obs_mean32, obs_inv_std32, obs_clip: the observation normaliser (float32 arrays).
        std: (act_dim,) float32 standard deviation exp(log_std).
        noise: (T, k, act_dim) float32 standard normal draws of this process's environments.
        act_low, act_high: (act_dim,) float64 action space bounds; ``rescale`` maps onto them.
    """

    weights_t: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    obs_mean32: np.ndarray
    obs_inv_std32: np.ndarray
    obs_clip: float
    std: np.ndarray
    noise: np.ndarray
    act_low: np.ndarray
    act_high: np.ndarray
    rescale: bool

    def select(self, envs: slice) -> GaussianMlpPolicy:
        """The policy of the environments ``envs`` (the noise columns of those environments)."""
        return GaussianMlpPolicy(
            self.weights_t,
            self.biases,
            self.obs_mean32,
            self.obs_inv_std32,
            self.obs_clip,
            self.std,
            np.ascontiguousarray(self.noise[:, envs]),
            self.act_low,
            self.act_high,
            self.rescale,
        )

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """Policy mean (k, act_dim) float32 of raw observations (k, obs_dim), row by row."""
        x = normalize_obs(obs, self.obs_mean32, self.obs_inv_std32, self.obs_clip)[:, None, :]
        last = len(self.weights_t) - 1
        for j, (w_t, b) in enumerate(zip(self.weights_t, self.biases, strict=True)):
            x = np.matmul(x, w_t)
            x += b
            if j < last:
                np.tanh(x, out=x)
        return x[:, 0, :]

    def __call__(self, t: int, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Gaussian sample (k, act_dim) float32, the environment action) at step ``t``."""
        action = self.mean(obs) + self.std * self.noise[t]
        return action, to_env_action(action, self.act_low, self.act_high, self.rescale)
