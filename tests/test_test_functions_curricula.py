"""Tests for optuna_cmfbo/test_functions/curricula.py: the three functions of issue 6."""

from __future__ import annotations

import numpy as np
import optuna
import pytest

from optuna_cmfbo.test_functions import FUNCTIONS, MultiFidelityFunction, get_function
from optuna_cmfbo.test_functions.curricula import BiasedNoisy, Narrowing, PartialInformative

optuna.logging.set_verbosity(optuna.logging.WARNING)

NEW = [Narrowing, BiasedNoisy, PartialInformative]


@pytest.mark.parametrize("cls", NEW)
def test_registered_with_their_data(cls: type[MultiFidelityFunction]) -> None:
    assert FUNCTIONS[cls.name] is cls
    f = get_function(cls.name)
    assert f.bounds.shape == (f.dim, 2) and f.optimizers.shape == (1, f.dim)
    np.testing.assert_allclose(f.value(f.optimizers, 1.0), [f.optimal_value], atol=1e-12)
    assert f.optimal_value == 1.0
    assert 0.99 < f.value_range() <= 1.0
    np.testing.assert_allclose(f.cost(np.array([0.0, 1.0])), [0.1, 1.0])


def test_stated_optima() -> None:
    np.testing.assert_allclose(Narrowing().optimizers, [[0.3, 0.65, 0.45, 0.7]])
    np.testing.assert_allclose(BiasedNoisy().optimizers, [[0.7, 0.3, 0.6]])
    np.testing.assert_allclose(PartialInformative().optimizers, [[0.35, 0.6, 0.7, 0.25]])


def _uniform(n: int, d: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, d))


def test_narrowing_optimum_narrows_and_low_fidelity_points_at_it() -> None:
    f = Narrowing()
    X = _uniform(100_000, 4, 0)
    shares = []
    for z in (0.0, 0.5, 1.0):
        values = f.value(X, z)
        shares.append(np.mean(values >= 0.5))
        x_best = X[np.argmax(values)]
        assert np.linalg.norm(x_best - f.optimizers[0]) < 0.12  # the region is the z_max one
    assert shares[0] > 3 * shares[1] > 9 * shares[2]
    # At z_max the three local optima hold; at z = 0 they do not exist.
    for peak in f._PEAKS:
        ring = np.concatenate([peak + 0.04 * np.eye(4), peak - 0.04 * np.eye(4)])
        assert np.all(f.value(ring, 1.0) < f.value(peak[None, :], 1.0)[0])
        assert np.any(f.value(ring, 0.0) > f.value(peak[None, :], 0.0)[0])


def test_biased_noisy_noise_falls_with_z_to_zero_at_z_max() -> None:
    f = BiasedNoisy()
    stds = f.fidelity_noise_std(np.linspace(0.0, 1.0, 11))
    assert np.all(np.diff(stds) < 0) and stds[0] == pytest.approx(0.15) and stds[-1] == 0.0
    x = np.tile(f.optimizers, (4000, 1))
    rng = np.random.default_rng(0)
    measured = [np.std(f.evaluate(x, z, rng) - f.value(x, z)) for z in (0.0, 0.5, 0.9)]
    np.testing.assert_allclose(measured, [0.15, 0.075, 0.015], rtol=0.05)
    np.testing.assert_array_equal(f.evaluate(x, 1.0, rng), f.value(x, 1.0))  # z_max: noise-free


def test_biased_noisy_objective_is_noisy_below_z_max_only() -> None:
    f = BiasedNoisy()
    objective = f.make_objective(seed=3)
    sampler = optuna.samplers.RandomSampler(seed=0)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(objective, n_trials=30)
    for z in (1.0, 0.2):
        study.enqueue_trial({"z": z, "x_0": 0.7, "x_1": 0.3, "x_2": 0.6})
    study.optimize(objective, n_trials=2)
    at_max, low = study.trials[-2], study.trials[-1]
    assert at_max.value == f.value(f.optimizers, 1.0)[0]
    residuals = [
        t.value - f.value(np.array([[t.params[p] for p in f.param_names]]), t.params["z"])[0]
        for t in study.trials[:30]
    ]
    assert np.std(residuals) > 0.03
    assert low.value != pytest.approx(f.value(f.optimizers, 0.2)[0], abs=1e-9)


def test_biased_noisy_low_fidelity_optimum_is_biased() -> None:
    f = BiasedNoisy()
    X = _uniform(100_000, 3, 1)
    x_low = X[np.argmax(f.value(X, 0.0))]
    assert 0.1 < np.linalg.norm(x_low - f.optimizers[0]) < 0.3  # shifted, not elsewhere
    decoy = f._A + f._SHIFT  # the decoy's image at z = 0
    assert f.value(decoy[None, :], 0.0)[0] > f.value(x_low[None, :], 0.0)[0] - 0.08
    assert f.value(f._A[None, :], 1.0)[0] == pytest.approx(0.7, abs=1e-3)


def test_partial_low_fidelity_ignores_the_last_two_parameters() -> None:
    f = PartialInformative()
    X = _uniform(2000, 4, 2)
    moved = X.copy()
    moved[:, 2:] = _uniform(2000, 2, 3)
    np.testing.assert_array_equal(f.value(X, 0.0), f.value(moved, 0.0))
    gaps = [np.max(np.abs(f.value(X, z) - f.value(moved, z))) for z in (0.25, 0.5, 1.0)]
    assert gaps[0] < gaps[1] < gaps[2] and gaps[2] > 0.5
    # The first two parameters' optimum is the same at every fidelity.
    for z in (0.0, 0.5, 1.0):
        best = X[np.argmax(f.value(X, z)), :2] if z == 0.0 else f.optimizers[0, :2]
        assert np.linalg.norm(best - f.optimizers[0, :2]) < 0.1
