"""Tests of optuna_cmfbo.core.transfer: policy-transfer source selection (paper 3.4)."""

from __future__ import annotations

import numpy as np
import pytest

from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.core.transfer import select_source, transfer_correlations

# Observation 0: same x as the query, far in z. Observation 1: x a little off, same z.
# Observation 2: far in both.
X_OBS = np.array([[0.5, 0.5], [0.6, 0.5], [0.0, 1.0]])
Z_OBS = np.array([0.0, 0.6, 0.0])
X_QUERY = np.array([0.5, 0.5])
Z_QUERY = 0.6


def _gp(l_x: float, l_z: float) -> FidelityGP:
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([l_x, l_x]), l_z, 1.0, 1e-4))
    return gp


def test_source_is_the_most_correlated_pair() -> None:
    eligible = np.ones(3, dtype=bool)
    # Short fidelity length scale: the same z matters most.
    assert select_source(_gp(0.5, 0.1), X_QUERY, Z_QUERY, X_OBS, Z_OBS, eligible) == 1
    # Long fidelity length scale, short x length scale: the same x matters most.
    assert select_source(_gp(0.05, 5.0), X_QUERY, Z_QUERY, X_OBS, Z_OBS, eligible) == 0


def test_ineligible_pairs_are_skipped() -> None:
    gp = _gp(0.5, 0.1)
    assert select_source(gp, X_QUERY, Z_QUERY, X_OBS, Z_OBS, np.array([True, False, True])) == 0
    assert select_source(gp, X_QUERY, Z_QUERY, X_OBS, Z_OBS, np.array([False, False, True])) == 2
    assert select_source(gp, X_QUERY, Z_QUERY, X_OBS, Z_OBS, np.zeros(3, dtype=bool)) is None


def test_correlations_are_the_normalised_kernel() -> None:
    gp = _gp(0.5, 0.1)
    corr = transfer_correlations(gp, X_QUERY, Z_QUERY, X_OBS, Z_OBS)
    expected_1 = np.exp(-0.5 * (0.1 / 0.5) ** 2)
    assert corr[1] == pytest.approx(expected_1)
    assert np.all((corr > 0) & (corr <= 1))


def test_single_fidelity_selection() -> None:
    gp = FidelityGP(2, has_fidelity=False)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.3]), np.inf, 1.0, 1e-4))
    assert select_source(gp, X_QUERY, None, X_OBS, None, np.ones(3, dtype=bool)) == 0


def test_eligible_shape_must_match() -> None:
    with pytest.raises(ValueError, match="eligible"):
        select_source(_gp(0.5, 0.1), X_QUERY, Z_QUERY, X_OBS, Z_OBS, np.ones(2, dtype=bool))
