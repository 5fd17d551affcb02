"""Policy-transfer source selection of CMFBO (paper section 3.4).

For a query (x_t, z_t) the new training run starts from the checkpoint of the evaluated pair
(x_i, z_i) with the highest kernel correlation k((x_t, z_t), (x_i, z_i)) (the normalised product
kernel of paper eq. 7 with the fitted length scales), among those that left a checkpoint.

Notations: n observed pairs; d = dim x; X_obs (n, d), z_obs (n,), eligible (n,) bool.
"""

from __future__ import annotations

import numpy as np

from optuna_cmfbo.core.gp import FidelityGP


def transfer_correlations(
    gp: FidelityGP,
    x: np.ndarray,
    z: float | None,
    X_obs: np.ndarray,
    z_obs: np.ndarray | None,
) -> np.ndarray:
    """k((x, z), (x_i, z_i)) / s^2 for every observed pair, shape (n,)."""
    X_obs = np.asarray(X_obs, dtype=float).reshape(-1, gp.dim_x)
    if X_obs.shape[0] == 0:
        return np.zeros(0)
    x = np.asarray(x, dtype=float).reshape(1, -1)
    return gp.correlation(x, z, X_obs, z_obs)[0]


def select_source(
    gp: FidelityGP,
    x: np.ndarray,
    z: float | None,
    X_obs: np.ndarray,
    z_obs: np.ndarray | None,
    eligible: np.ndarray,
) -> int | None:
    """Index of the eligible observation most correlated with (x, z); None if none is eligible.

    Ties go to the lowest index. z and z_obs may be None for a GP without fidelity.
    """
    eligible = np.asarray(eligible, dtype=bool).reshape(-1)
    X_obs = np.asarray(X_obs, dtype=float).reshape(-1, gp.dim_x)
    if eligible.shape != (X_obs.shape[0],):
        raise ValueError(
            f"eligible must have shape ({X_obs.shape[0]},), got eligible.shape={eligible.shape}"
        )
    candidates = np.flatnonzero(eligible)
    if candidates.size == 0:
        return None
    z_sel = None if z_obs is None else np.asarray(z_obs, dtype=float).reshape(-1)[candidates]
    corr = transfer_correlations(gp, x, z, X_obs[candidates], z_sel)
    return int(candidates[int(np.argmax(corr))])
