"""The mirror spec: how an environment maps observations and actions to their sagittal mirror."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MirrorSpec"]


@dataclass(frozen=True)
class MirrorSpec:
    """Sagittal mirror of an environment's observations and actions (Yu et al. 2018).

    ``mirrored_obs = obs[..., obs_perm] * obs_sign`` and ``mirrored_act = act[..., act_perm] *
    act_sign``. An environment declares it as its ``mirror`` attribute; the PPO trainer then adds
    the mirror-symmetry loss of SPEC 4.1. Defined in a module of its own that imports neither torch
    nor pybullet, so that environment modules can use it without loading torch in every worker.

    Attributes:
        obs_perm: (obs_dim,) int, a permutation of ``range(obs_dim)``.
        obs_sign: (obs_dim,) float, usually +1 or -1.
        act_perm: (act_dim,) int, a permutation of ``range(act_dim)``.
        act_sign: (act_dim,) float, usually +1 or -1.
    """

    obs_perm: np.ndarray
    obs_sign: np.ndarray
    act_perm: np.ndarray
    act_sign: np.ndarray

    def __post_init__(self) -> None:
        for perm_name, sign_name in (("obs_perm", "obs_sign"), ("act_perm", "act_sign")):
            perm = np.asarray(getattr(self, perm_name))
            sign = np.asarray(getattr(self, sign_name), dtype=np.float64)
            if perm.ndim != 1 or not np.array_equal(np.sort(perm), np.arange(perm.size)):
                raise ValueError(f"{perm_name} must be a permutation of range(n), got {perm!r}")
            if sign.shape != perm.shape:
                raise ValueError(
                    f"{sign_name} must have the shape of {perm_name} {perm.shape}, "
                    f"got {sign_name} of shape {sign.shape}"
                )
            object.__setattr__(self, perm_name, perm.astype(np.int64))
            object.__setattr__(self, sign_name, sign)

    def mirror_obs(self, obs: np.ndarray) -> np.ndarray:
        """Mirrored observations, same shape as ``obs`` (..., obs_dim)."""
        return obs[..., self.obs_perm] * self.obs_sign

    def mirror_act(self, act: np.ndarray) -> np.ndarray:
        """Mirrored actions, same shape as ``act`` (..., act_dim)."""
        return act[..., self.act_perm] * self.act_sign
