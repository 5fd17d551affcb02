"""Tests of optuna_cmfbo.core.acquisition: UCB (paper eq. 8), beta_t, L-BFGS-B maximisation."""

from __future__ import annotations

import numpy as np
import pytest

from optuna_cmfbo.core.acquisition import (
    PRESCREEN_ROWS,
    UCB,
    Acquisition,
    Ask,
    batched_calls,
    flat_dimensions,
    maximize,
    optimize_acquisition,
    prescreen,
    ucb,
    ucb_beta,
)
from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters


def _gp() -> FidelityGP:
    rng = np.random.default_rng(0)
    X, z = rng.random((8, 2)), rng.random(8)
    y = -np.sum((X - 0.6) ** 2, axis=1) + 0.1 * z
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.4, 0.4]), 0.5, 1.0, 1e-4))
    gp.fit(X, z, y, optimize=False)
    return gp


class _Quadratic:
    """a(x) = -sum((x - c)^2), maximum at c (clipped to the box)."""

    def __init__(self, centre: np.ndarray) -> None:
        self.centre = centre
        self.n_grad_calls = 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return -np.sum((X - self.centre) ** 2, axis=1)

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.n_grad_calls += 1
        return self(X), -2.0 * (X - self.centre)


class _TwoPeaks:
    """Peaks of height 1 at 0.2 and 2 at 0.8 (1-d), narrow enough to have two basins."""

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.value_and_grad(X)[0]

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g1 = np.exp(-((X[:, 0] - 0.2) ** 2) / 0.005)
        g2 = 2.0 * np.exp(-((X[:, 0] - 0.8) ** 2) / 0.005)
        grad = g1 * (-2 * (X[:, 0] - 0.2) / 0.005) + g2 * (-2 * (X[:, 0] - 0.8) / 0.005)
        return g1 + g2, grad[:, None]


def test_ucb_beta_formula() -> None:
    assert ucb_beta(1, 3) == pytest.approx(0.2 * 3 * np.log(2))
    assert ucb_beta(50, 7) == pytest.approx(0.2 * 7 * np.log(100))
    with pytest.raises(ValueError, match="t"):
        ucb_beta(0, 3)
    with pytest.raises(ValueError, match="dim"):
        ucb_beta(1, 0)


def test_ucb_is_mean_at_z_t_plus_std_at_z_max() -> None:
    gp = _gp()
    X = np.random.default_rng(1).random((5, 2))
    beta = 2.5
    mean_low, _ = gp.predict(X, 0.2)
    _, std_max = gp.predict(X, 1.0)
    np.testing.assert_allclose(ucb(gp, X, 0.2, beta, 1.0), mean_low + np.sqrt(beta) * std_max)
    # GP-UCB: both at z_max.
    mean_max, _ = gp.predict(X, 1.0)
    np.testing.assert_allclose(ucb(gp, X, 1.0, beta), mean_max + np.sqrt(beta) * std_max)


def test_ucb_gradient_matches_finite_differences() -> None:
    gp = _gp()
    acq = UCB(gp, 0.3, 1.7, 1.0)
    X = np.random.default_rng(2).random((3, 2))
    _, grad = acq.value_and_grad(X)
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        np.testing.assert_allclose(grad[:, j], (acq(X + e) - acq(X - e)) / (2 * h), rtol=1e-5)


def test_maximize_finds_interior_and_boundary_optima() -> None:
    x, value = maximize(_Quadratic(np.array([0.3, 0.7])), np.array([[0.9, 0.1], [0.5, 0.5]]))
    np.testing.assert_allclose(x, [0.3, 0.7], atol=1e-5)
    assert value == pytest.approx(0.0, abs=1e-9)
    x, _ = maximize(_Quadratic(np.array([1.5, -0.2])), np.array([[0.5, 0.5]]))
    np.testing.assert_allclose(x, [1.0, 0.0])


def test_maximize_returns_best_of_local_optima() -> None:
    two_peaks = _TwoPeaks()
    x, value = maximize(two_peaks, np.array([[0.15], [0.85]]))
    assert x[0] == pytest.approx(0.8, abs=1e-4)
    assert value == pytest.approx(2.0, rel=1e-6)
    x_local, _ = maximize(two_peaks, np.array([[0.15]]))
    assert x_local[0] == pytest.approx(0.2, abs=1e-4)  # a single start stays in its basin


def test_maximize_validates_arguments() -> None:
    with pytest.raises(ValueError, match="bounds"):
        maximize(_Quadratic(np.zeros(2)), np.zeros((1, 2)), bounds=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="max_iters"):
        maximize(_Quadratic(np.zeros(2)), np.zeros((1, 2)), max_iters=0)


def test_optimize_acquisition_prescreens_then_refines() -> None:
    rng = np.random.default_rng(3)
    x, value = optimize_acquisition(_TwoPeaks(), dim=1, rng=rng, n_starts=5, n_candidates=200)
    assert x[0] == pytest.approx(0.8, abs=1e-4)
    assert value == pytest.approx(2.0, rel=1e-6)


class _RowCounting:
    """A UCB that records the number of rows of each call."""

    def __init__(self, acquisition: UCB) -> None:
        self.acquisition = acquisition
        self.rows: list[int] = []

    def __call__(self, X: np.ndarray) -> np.ndarray:
        self.rows.append(X.shape[0])
        return self.acquisition(X)

    def value_and_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.acquisition.value_and_grad(X)


def test_prescreen_scores_every_row_in_blocks_with_the_values_of_one_call() -> None:
    acq = _RowCounting(UCB(_gp(), 0.0, 2.0, 1.0))
    X = np.random.default_rng(5).random((2 * PRESCREEN_ROWS + 7, 2))
    values = prescreen(acq, X)
    assert acq.rows == [PRESCREEN_ROWS, PRESCREEN_ROWS, 7]
    np.testing.assert_allclose(values, acq.acquisition(X), rtol=1e-12, atol=1e-12)
    small = X[:5]
    np.testing.assert_array_equal(prescreen(acq, small), acq.acquisition(small))
    assert acq.rows[3] == 5  # one call when the rows fit in one block


def test_optimize_acquisition_on_gp_mean_finds_peak() -> None:
    # beta = 0: the acquisition is the posterior mean, peaked near x = 0.6.
    x_grid = np.linspace(0, 1, 11)
    X = np.array([[a, b] for a in x_grid for b in x_grid])
    y = -np.sum((X - 0.6) ** 2, axis=1)
    gp = FidelityGP(2, has_fidelity=False)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.5, 0.5]), np.inf, 1.0, 1e-6))
    gp.fit(X, None, y, optimize=False)
    acq = UCB(gp, None, 0.0, None)
    x, _ = optimize_acquisition(acq, dim=2, rng=np.random.default_rng(4), n_candidates=100)
    np.testing.assert_allclose(x, [0.6, 0.6], atol=0.02)


def test_log_ei_is_stable_and_its_gradient_is_right() -> None:
    from scipy.stats import norm

    from optuna_cmfbo.core.acquisition import LogEI, log_h

    u = np.array([-3.0, -1.0, 0.0, 0.5, 4.0])
    np.testing.assert_allclose(log_h(u)[0], np.log(u * norm.cdf(u) + norm.pdf(u)), rtol=1e-10)
    far = log_h(np.array([-40.0, -5.0 - 1e-9, -5.0]))[0]
    assert np.all(np.isfinite(far)) and far[1] == pytest.approx(far[2], abs=1e-6)
    rng = np.random.default_rng(0)
    X, z, y = rng.random((10, 2)), rng.random(10), rng.standard_normal(10)
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.4]), 0.5, 1.0, 0.01))
    gp.fit(X, z, y, optimize=False)
    acq = LogEI(gp, 1.0, float(y.max()) + 1.0)
    _assert_gradient_matches_differences(acq, rng.random((4, 2)))


def _assert_gradient_matches_differences(acq: Acquisition, Xq: np.ndarray) -> None:
    """value_and_grad's gradient against central differences of the value, per coordinate."""
    _, grad = acq.value_and_grad(Xq)
    h = 1e-6
    for j in range(Xq.shape[1]):
        e = np.zeros(Xq.shape[1])
        e[j] = h
        np.testing.assert_allclose(
            grad[:, j], (acq(Xq + e) - acq(Xq - e)) / (2 * h), rtol=1e-5, atol=1e-6
        )


def test_augmented_log_ei_is_ei_times_the_noise_factor_with_the_right_gradient() -> None:
    from optuna_cmfbo.core.acquisition import LogEI

    rng = np.random.default_rng(0)
    X, z, y = rng.random((10, 2)), rng.random(10), rng.standard_normal(10)
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.4]), 0.5, 1.0, 0.01))
    gp.fit(X, z, y, optimize=False)
    best, noise = float(y.max()), 0.3
    plain, augmented = LogEI(gp, 1.0, best), LogEI(gp, 1.0, best, noise_std=noise)
    Xq = np.concatenate([rng.random((4, 2)), X[:2]])  # two observed points: small sigma
    std = gp.predict(Xq, 1.0)[1]
    factor = 1.0 - noise / np.sqrt(std**2 + noise**2)
    np.testing.assert_allclose(augmented(Xq), plain(Xq) + np.log(factor), rtol=1e-9, atol=1e-9)
    # the factor costs a point of small sigma more than one of large sigma
    assert np.all(factor < 1.0) and factor[np.argmin(std)] < factor[np.argmax(std)]
    np.testing.assert_array_equal(LogEI(gp, 1.0, best, noise_std=0.0)(Xq), plain(Xq))
    _assert_gradient_matches_differences(augmented, Xq)
    with pytest.raises(ValueError, match="noise_std"):
        LogEI(gp, 1.0, best, noise_std=-1.0)


def test_maximize_keeps_fixed_coordinates_at_each_start() -> None:
    starts = np.array([[0.1, 0.2], [0.9, 0.7]])
    x, value = maximize(_Quadratic(np.array([0.5, 0.5])), starts, fixed=np.array([False, True]))
    # the free coordinate reaches the optimum, the fixed one stays at the better start's
    assert x[0] == pytest.approx(0.5, abs=1e-5)
    assert x[1] in (0.2, 0.7)
    assert x[1] == pytest.approx(0.7)  # (0.5, 0.7) beats (0.5, 0.2)
    with pytest.raises(ValueError, match="fixed"):
        maximize(_Quadratic(np.zeros(2)), starts, fixed=np.array([True]))


def _gp_flat_in_x1() -> FidelityGP:
    rng = np.random.default_rng(1)
    X, z = rng.random((12, 2)), rng.random(12)
    y = -((X[:, 0] - 0.6) ** 2)
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.3, 20.0]), 0.5, 1.0, 1e-4))
    gp.fit(X, z, y, optimize=False)
    return gp


def test_flat_dimensions_are_those_with_long_length_scales() -> None:
    gp = _gp_flat_in_x1()
    np.testing.assert_array_equal(flat_dimensions(gp, 10.0), [False, True])
    assert flat_dimensions(gp, 25.0) is None
    assert flat_dimensions(gp, None) is None
    with pytest.raises(ValueError, match="lengthscale"):
        flat_dimensions(gp, 0.0)
    # a short length scale of the z-weighted component makes the coordinate count
    assert flat_dimensions(_gp_with_component(np.array([20.0, 0.2]), 0.5), 10.0) is None


def _gp_with_component(lengthscales: np.ndarray, variance: float) -> FidelityGP:
    """A GP flat in x_1 (length scale 20) with a z-weighted component of these length
    scales and variance."""
    gp = FidelityGP(2, fidelity_component=True)
    gp.set_hyperparameters(
        GPHyperparameters(
            np.array([0.3, 20.0]),
            0.5,
            1.0,
            1e-4,
            component_lengthscales=lengthscales,
            component_variance=variance,
        )
    )
    return gp


def test_a_faint_component_does_not_keep_a_coordinate_from_being_flat() -> None:
    # a component with 0.2 % of the prior variance at z_max: its short length scale in x_1
    # counts only while faint_component is 0 or below that share
    comp = _gp_with_component(np.array([20.0, 4.0]), 0.002)
    assert flat_dimensions(comp, 10.0) is None
    assert flat_dimensions(comp, 10.0, faint_component=0.001) is None
    np.testing.assert_array_equal(flat_dimensions(comp, 10.0, faint_component=0.01), [False, True])
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="faint_component"):
            flat_dimensions(comp, 10.0, faint_component=bad)


def test_a_flat_coordinate_keeps_a_random_value_instead_of_a_bound() -> None:
    gp = _gp_flat_in_x1()
    acquisition = UCB(gp, 1.0, 4.0, 1.0)
    free = [
        optimize_acquisition(acquisition, dim=2, rng=np.random.default_rng(s), n_candidates=200)[0]
        for s in range(6)
    ]
    fixed = [
        optimize_acquisition(
            acquisition,
            dim=2,
            rng=np.random.default_rng(s),
            n_candidates=200,
            fixed=flat_dimensions(gp, 10.0),
        )[0]
        for s in range(6)
    ]
    # optimised, the flat coordinate runs to a bound; kept, it takes values inside the box
    assert all(x[1] in (0.0, 1.0) for x in free)
    assert all(0.0 < x[1] < 1.0 for x in fixed)
    assert np.ptp([x[1] for x in fixed]) > 0.1
    assert all(abs(x[0] - y[0]) < 0.1 for x, y in zip(free, fixed, strict=True))


def _gp_of_scaled(scale: float, shift: float) -> FidelityGP:
    rng = np.random.default_rng(0)
    X, z = rng.random((8, 2)), rng.random(8)
    y = -np.sum((X - 0.6) ** 2, axis=1) + 0.1 * z
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.4, 0.4]), 0.5, 1.0, 1e-4))
    gp.fit(X, z, scale * y + shift, optimize=False)
    return gp


def test_maximize_finds_the_same_point_whatever_the_unit_of_the_objective() -> None:
    # The acquisition is in objective units; L-BFGS-B's gradient tolerance is absolute, so
    # without dividing by the GP's y scale an objective 1e-4 times as large (returns that differ
    # by 1e-4, as on the morphology task) stopped its starts short of the optimum.
    starts = np.array([[0.1, 0.2], [0.9, 0.3]])
    found = []
    for scale, shift in ((1.0, 0.0), (1e-4, 0.3), (1e3, -50.0)):
        acquisition = UCB(_gp_of_scaled(scale, shift), 1.0, beta=1.0)
        assert acquisition.value_scale == pytest.approx(acquisition.gp.y_scale)
        found.append(maximize(acquisition, starts)[0])
    assert found[1] == pytest.approx(found[0], abs=1e-6)
    assert found[2] == pytest.approx(found[0], abs=1e-6)


def test_batched_calls_answers_every_running_task_in_one_evaluation() -> None:
    # three tasks ask 1, 3 and 5 times: five evaluations of 3, 2, 2, 1 and 1 rows, and each
    # task gets the answer to its own point
    batches: list[int] = []
    received: dict[int, list[float]] = {0: [], 1: [], 2: []}

    def evaluate(X: np.ndarray) -> list[float]:
        batches.append(X.shape[0])
        return list(10.0 * X[:, 0] + X[:, 1])

    def task(i: int, asks: int):  # type: ignore[no-untyped-def]
        def run(ask: Ask) -> None:
            for j in range(asks):
                received[i].append(ask(np.array([i, j], dtype=float)))

        return run

    batched_calls([task(0, 1), task(1, 3), task(2, 5)], evaluate)
    assert batches == [3, 2, 2, 1, 1]
    assert received == {0: [0.0], 1: [10.0, 11.0, 12.0], 2: [20.0, 21.0, 22.0, 23.0, 24.0]}


def test_batched_calls_passes_a_task_error_to_the_caller() -> None:
    def failing(ask: Ask) -> None:
        ask(np.zeros(1))
        raise RuntimeError("task failed")

    def fine(ask: Ask) -> None:
        for _ in range(3):
            ask(np.ones(1))

    with pytest.raises(RuntimeError, match="task failed"):
        batched_calls([fine, failing], lambda X: list(X[:, 0]))
    # a task that never asks ends at once and costs no evaluation
    calls: list[int] = []

    def counted(X: np.ndarray) -> list[float]:
        calls.append(X.shape[0])
        return list(X[:, 0])

    batched_calls([lambda ask: None], counted)
    assert calls == []
