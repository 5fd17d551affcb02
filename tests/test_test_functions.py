"""Tests for optuna_cmfbo.test_functions: each function's optimum, cost, noise and objective."""

from __future__ import annotations

import numpy as np
import optuna
import pytest
from scipy.optimize import minimize

from optuna_cmfbo.attributes import COST
from optuna_cmfbo.test_functions import (
    FUNCTIONS,
    Curriculum,
    Misleading,
    MultiFidelityFunction,
    get_function,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)

ALL = sorted(FUNCTIONS)


def _uniform(f: MultiFidelityFunction, n: int, rng: np.random.Generator) -> np.ndarray:
    lo, hi = f.bounds[:, 0], f.bounds[:, 1]
    return lo + (hi - lo) * rng.random((n, f.dim))


@pytest.mark.parametrize("name", ALL)
def test_known_optimum_is_the_maximum_at_z_max(name: str) -> None:
    f = get_function(name)
    assert f.optimizers.shape[1] == f.dim and f.bounds.shape == (f.dim, 2)
    np.testing.assert_allclose(f.value(f.optimizers, 1.0), f.optimal_value, atol=1e-9)
    rng = np.random.default_rng(0)
    X = _uniform(f, 20000, rng)
    values = f.value(X, 1.0)
    assert values.max() <= f.optimal_value + 1e-9
    # Polish the best random points with L-BFGS-B: none may climb above the known optimum.
    for x0 in X[np.argsort(values)[-5:]]:
        res = minimize(
            lambda x: -f.value(x[None, :], 1.0)[0], x0, method="L-BFGS-B", bounds=f.bounds
        )
        assert -res.fun <= f.optimal_value + 1e-7
    # The optimum is strict: a small step away from each maximiser lowers the value.
    step = 1e-3 * (f.bounds[:, 1] - f.bounds[:, 0])
    for x_star in f.optimizers:
        moved = np.clip(x_star + step, f.bounds[:, 0], f.bounds[:, 1])
        assert f.value(moved[None, :], 1.0)[0] < f.optimal_value


@pytest.mark.parametrize("name", ALL)
def test_cost_is_positive_and_grows_with_z(name: str) -> None:
    f = get_function(name)
    z = np.linspace(0.0, 1.0, 101)
    cost = f.cost(z)
    assert cost.shape == (101,) and np.all(cost > 0)
    assert np.all(np.diff(cost) > 0)
    assert f.cost(0.0)[0] < 0.2 * f.cost(1.0)[0]  # low fidelities are much cheaper


@pytest.mark.parametrize("name", ALL)
def test_value_broadcasts_z(name: str) -> None:
    f = get_function(name)
    X = _uniform(f, 7, np.random.default_rng(1))
    z = np.linspace(0.0, 1.0, 7)
    per_point = np.array([f.value(X[i : i + 1], z[i])[0] for i in range(7)])
    np.testing.assert_allclose(f.value(X, z), per_point)


def test_noise_is_gaussian_and_seeded() -> None:
    f = Curriculum(noise_std=0.05)
    X = np.tile(f.optimizers, (4000, 1))
    noisy = f.evaluate(X, 1.0, np.random.default_rng(3))
    assert abs(noisy.mean() - f.optimal_value) < 0.005
    assert abs(noisy.std() - 0.05) < 0.005
    np.testing.assert_array_equal(noisy, f.evaluate(X, 1.0, np.random.default_rng(3)))
    assert not np.array_equal(noisy, f.evaluate(X, 1.0, np.random.default_rng(4)))
    np.testing.assert_array_equal(Curriculum().evaluate(X, 1.0), f.value(X, 1.0))


def _run_study(
    f: MultiFidelityFunction, *, noise: float | None, seed: int | None, n: int = 8
) -> optuna.Study:
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.RandomSampler(7))
    study.optimize(f.make_objective(noise=noise, seed=seed), n_trials=n)
    return study


@pytest.mark.parametrize("name", ["curriculum", "branin"])
def test_objective_reads_z_sets_cost_and_returns_the_value(name: str) -> None:
    f = get_function(name)
    study = _run_study(f, noise=None, seed=None)
    for trial in study.trials:
        assert trial.distributions["z"] == optuna.distributions.FloatDistribution(0.0, 1.0)
        for (lo, hi), pname in zip(f.bounds, f.param_names, strict=True):
            assert trial.distributions[pname] == optuna.distributions.FloatDistribution(lo, hi)
        x = np.array([[trial.params[p] for p in f.param_names]])
        z = trial.params["z"]
        assert trial.user_attrs[COST] == pytest.approx(f.cost(z)[0])
        assert trial.value == pytest.approx(f.value(x, z)[0])


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")
def test_objective_uses_the_z_the_sampler_fixes() -> None:
    f = Misleading()
    sampler = optuna.samplers.PartialFixedSampler({"z": 1.0}, optuna.samplers.RandomSampler(seed=0))
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(f.make_objective(), n_trials=4)
    assert all(t.params["z"] == 1.0 for t in study.trials)
    assert all(t.user_attrs[COST] == pytest.approx(f.cost(1.0)[0]) for t in study.trials)


def test_objective_noise_is_seeded_per_trial() -> None:
    f = Curriculum()
    clean = [t.value for t in _run_study(f, noise=0.0, seed=None).trials]
    first = [t.value for t in _run_study(f, noise=0.1, seed=5).trials]
    again = [t.value for t in _run_study(f, noise=0.1, seed=5).trials]
    other = [t.value for t in _run_study(f, noise=0.1, seed=6).trials]
    assert first == again
    assert first != other
    assert first != clean
    residuals = np.array(first) - np.array(clean)
    assert np.all(np.abs(residuals) < 0.6)  # 6 sigma: noise added to the value, not replacing it


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: Curriculum(noise_std=-1.0), "noise_std=-1.0"),
        (lambda: Curriculum(dim=0), "dim=0"),
        (lambda: get_function("nope"), "function='nope'"),
        (lambda: Curriculum().value(np.zeros((2, 2)), 1.0), r"X.shape=\(2, 2\)"),
        (lambda: Curriculum().value(np.zeros((2, 3)), 1.5), "z must lie in"),
        (lambda: Curriculum().cost(-0.1), "z must lie in"),
        (lambda: Curriculum().value(np.zeros((2, 3)), np.zeros(3)), r"z.shape=\(3,\)"),
        (lambda: Curriculum().make_objective(noise=-0.5), "noise=-0.5"),
    ],
)
def test_bad_arguments_raise_value_error(call: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()  # type: ignore[operator]


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("branin", 308.12909601160663 - 5 / (4 * np.pi)),  # max of Branin minus its min
        ("currin", 13.798722044728432 - 1.1804),
        ("curriculum", 1.0),
        ("hartmann3", 3.8627),
    ],
)
def test_value_range_is_the_span_at_z_max(name: str, expected: float) -> None:
    f = get_function(name)
    assert f.value_range() == pytest.approx(expected, rel=2e-4)
    X = _uniform(f, 5000, np.random.default_rng(8))
    assert np.all(f.value(X, 1.0) >= f.optimal_value - f.value_range() - 1e-9)


@pytest.mark.parametrize("name", ["misleading", "biased-noisy"])
def test_decoys_are_local_optima_at_z_max_that_the_low_fidelity_rates_as_high(name: str) -> None:
    f = get_function(name)
    (decoy,) = f.decoys
    top = f.value(decoy[None, :], 1.0)[0]
    assert top < f.optimal_value - 0.2
    steps = 0.02 * np.vstack([np.eye(f.dim), -np.eye(f.dim)])
    assert np.all(f.value(decoy + steps, 1.0) <= top)  # a local maximum at z_max
    assert f.value(decoy[None, :], 0.0)[0] >= f.value(f.optimizers, 0.0)[0]


@pytest.mark.parametrize("name", ["curriculum", "narrowing", "partial", "branin"])
def test_functions_without_a_decoy_have_none(name: str) -> None:
    f = get_function(name)
    assert f.decoys.shape == (0, f.dim)
