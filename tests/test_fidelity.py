"""Tests for optuna_cmfbo/fidelity.py: normalised fidelity and the one z_max test."""

from __future__ import annotations

import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.trial import FrozenTrial, create_trial

from optuna_cmfbo.fidelity import (
    FULL_FIDELITY_TOLERANCE,
    at_full_fidelity,
    is_z_max,
    normalized_fidelity,
)

Z = FloatDistribution(0.0, 2.0)


def test_normalized_fidelity_uses_each_trials_distribution() -> None:
    trial = create_trial(params={"z": 1.5}, distributions={"z": Z}, value=0.0)
    assert normalized_fidelity(trial, "z") == pytest.approx(0.75)
    assert normalized_fidelity(trial, "level") is None


def test_normalized_fidelity_on_a_log_range() -> None:
    log = FloatDistribution(1.0, 100.0, log=True)
    trial = create_trial(params={"z": 10.0}, distributions={"z": log}, value=0.0)
    assert normalized_fidelity(trial, "z") == pytest.approx(0.5)


def test_z_max_allows_the_tolerance_and_no_more() -> None:
    assert is_z_max(1.0) and is_z_max(1.0 - 1e-12)
    assert not is_z_max(1.0 - 10 * FULL_FIDELITY_TOLERANCE)
    assert is_z_max(200.0 - 1e-8, high=200.0)  # relative to |high| above 1
    with pytest.raises(ValueError, match="tolerance"):
        is_z_max(1.0, tolerance=-1.0)


def test_at_full_fidelity_reads_the_trials_own_range() -> None:
    def trial(z: float) -> FrozenTrial:
        return create_trial(params={"z": z}, distributions={"z": Z}, value=0.0)

    assert at_full_fidelity(trial(2.0)) and at_full_fidelity(trial(2.0 - 1e-12))
    assert not at_full_fidelity(trial(1.0))
    assert at_full_fidelity(create_trial(params={}, distributions={}, value=0.0))  # no fidelity
    choice = CategoricalDistribution(["low", "high"])
    other = create_trial(params={"z": "high"}, distributions={"z": choice}, value=0.0)
    assert not at_full_fidelity(other)
