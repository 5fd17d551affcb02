"""Tests of paper Algorithm 1 (optuna_cmfbo.core.progressive) on hand-made posteriors.

The GP has fixed hyperparameters and data on a dense x grid at chosen fidelities only, so the
posterior std is tiny at those fidelities and large above them: where z must stop is known.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from optuna_cmfbo.core.acquisition import Acquisition, maximize
from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.core.progressive import (
    ProgressiveResult,
    _maximize_promising,
    _Promising,
    _spread_flat,
    epsilon_in_objective_units,
    progressive_acquisition,
)

L_Z = 0.25


def _gp_with_data_at(fidelities: list[float], l_z: float = L_Z) -> FidelityGP:
    x_grid = np.linspace(0.0, 1.0, 21)
    X = np.concatenate([x_grid for _ in fidelities])[:, None]
    z = np.repeat(fidelities, x_grid.size)
    y = np.sin(2 * np.pi * X[:, 0]) * (1.0 + 0.2 * z)
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), l_z, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    return gp


def _run(gp: FidelityGP, epsilon: float, **kwargs: Any) -> ProgressiveResult:
    return progressive_acquisition(
        gp, t=10, epsilon=epsilon, rng=np.random.default_rng(0), n_candidates=200, **kwargs
    )


def _assert_rule_holds(gp: FidelityGP, result: ProgressiveResult, epsilon: float) -> None:
    """Every visited step but the last had sigma < epsilon; the last has sigma >= epsilon or
    is z_max."""
    sigmas = [
        float(gp.predict(x[None], z)[1][0])
        for x, z in zip(result.x_path, result.z_path, strict=True)
    ]
    assert all(s < epsilon for s in sigmas[:-1])
    assert sigmas[-1] >= epsilon or result.z_path[-1] == 1.0
    assert result.sigma == pytest.approx(sigmas[-1])
    assert result.z == result.z_path[-1]
    np.testing.assert_array_equal(result.x, result.x_path[-1])


def test_z_stops_at_first_fidelity_with_large_std() -> None:
    gp = _gp_with_data_at([0.0, 0.25])
    epsilon = 0.1 * gp.y_range
    result = _run(gp, epsilon)
    assert result.z_path == pytest.approx([0.0, 0.25, 0.5])  # default alpha = l_z
    assert result.sigma >= epsilon
    _assert_rule_holds(gp, result, epsilon)


def test_z_stays_at_z_min_when_low_fidelity_is_unknown() -> None:
    gp = _gp_with_data_at([0.75, 1.0])
    result = _run(gp, 0.1 * gp.y_range)
    assert result.z_path == [0.0]
    assert result.z == 0.0


def test_z_stops_at_z_max_with_capped_last_step() -> None:
    gp = _gp_with_data_at([0.0, 0.4, 0.8, 1.0], l_z=0.3)
    epsilon = 0.1 * gp.y_range
    result = _run(gp, epsilon, alpha=0.4)
    assert result.z_path == pytest.approx([0.0, 0.4, 0.8, 1.0])
    assert np.diff(result.z_path)[:-1] == pytest.approx([0.4, 0.4])
    assert result.z == 1.0
    assert result.sigma < epsilon  # stopped by z_max, not by the std
    _assert_rule_holds(gp, result, epsilon)


def test_raised_steps_start_from_previous_x() -> None:
    gp = _gp_with_data_at([0.0, 0.25, 0.5])
    starts: list[np.ndarray] = []

    def recording_local(acquisition: Acquisition, x0: np.ndarray) -> tuple[np.ndarray, float]:
        starts.append(x0.copy())
        return maximize(acquisition, x0[None, :])

    result = _run(gp, 0.1 * gp.y_range, local_optimizer=recording_local)
    assert result.z_path == pytest.approx([0.0, 0.25, 0.5, 0.75])
    assert len(starts) == len(result.z_path) - 1
    for start, previous_x in zip(starts, result.x_path[:-1], strict=True):
        np.testing.assert_array_equal(start, previous_x)


def test_raised_step_is_local() -> None:
    # The acquisition at z_min is bimodal in x; the raised steps refine the chosen mode only.
    gp = _gp_with_data_at([0.0, 0.25])
    result = _run(gp, 0.1 * gp.y_range, beta=0.0)
    x0 = result.x_path[0][0]
    assert x0 == pytest.approx(0.25, abs=0.05)  # argmax of sin(2 pi x)
    assert all(abs(x[0] - x0) < 0.1 for x in result.x_path)


def test_projection_is_applied_before_the_std_test() -> None:
    # Data only on the grid x = k/10 at z = 0 and 0.25, with a short x length scale: between
    # grid points sigma is large, on them tiny. Projected onto the grid, z rises like above.
    x_grid = np.linspace(0.0, 1.0, 11)
    X = np.concatenate([x_grid, x_grid])[:, None]
    z = np.repeat([0.0, 0.25], x_grid.size)
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.04]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]), optimize=False)
    epsilon = 0.05 * gp.y_range

    def to_grid(x: np.ndarray) -> np.ndarray:
        return np.round(x * 10.0) / 10.0

    result = _run(gp, epsilon, project=to_grid)
    assert result.z_path == pytest.approx([0.0, 0.25, 0.5])
    for x in result.x_path:
        np.testing.assert_allclose(x, to_grid(x))
    _assert_rule_holds(gp, result, epsilon)


def test_epsilon_zero_stays_at_z_min() -> None:
    gp = _gp_with_data_at([0.0, 0.25, 0.5, 0.75, 1.0])
    assert _run(gp, 0.0).z_path == [0.0]


def test_epsilon_infinite_goes_to_z_max() -> None:
    gp = _gp_with_data_at([0.0])
    result = _run(gp, np.inf)
    assert result.z_path == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0])


def test_epsilon_in_objective_units() -> None:
    assert epsilon_in_objective_units(0.02, 50.0) == pytest.approx(1.0)
    assert epsilon_in_objective_units(0.02, 0.0) == 0.0
    with pytest.raises(ValueError, match="epsilon"):
        epsilon_in_objective_units(-1.0, 1.0)


def test_bad_arguments_raise() -> None:
    gp = _gp_with_data_at([0.0])
    with pytest.raises(ValueError, match="epsilon"):
        _run(gp, -1.0)
    with pytest.raises(ValueError, match="alpha"):
        _run(gp, 1.0, alpha=0.0)
    single = FidelityGP(1, has_fidelity=False)
    single.fit(np.zeros((2, 1)), None, np.array([0.0, 1.0]), optimize=False)
    with pytest.raises(ValueError, match="has_fidelity"):
        _run(single, 1.0)


def test_redundant_query_at_z_max_falls_back_to_global_ucb() -> None:
    # Data on x in [0, 0.5] only, at every fidelity, y = 3 (1 - z) sin(2 pi x): the z_min
    # argmax is the known top x = 0.25 (3 beats the unknown half's mean plus exploration);
    # Algorithm 1 climbs there to z_max, where sigma is ~0 (a known answer, y = 0). With the
    # fallback the query is the global argmax of a(x; z_max), in the unknown half.
    x_known = np.linspace(0.0, 0.5, 11)
    fidelities = [0.0, 0.25, 0.5, 0.75, 1.0]
    X = np.concatenate([x_known for _ in fidelities])[:, None]
    z = np.repeat(fidelities, x_known.size)
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.1]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, 3.0 * (1.0 - z) * np.sin(2 * np.pi * X[:, 0]), optimize=False)
    epsilon = 0.02 * gp.y_range
    plain = _run(gp, epsilon, beta=1.0)
    assert plain.z == 1.0 and plain.sigma < epsilon and not plain.redundant
    assert plain.x[0] == pytest.approx(0.25, abs=0.05)
    strict = _run(gp, epsilon, beta=1.0, redundant_fallback=True, redundant_epsilon=1e-12)
    assert not strict.redundant and strict.z == 1.0  # known, but not below 1e-12
    result = _run(gp, epsilon, beta=1.0, redundant_fallback=True)
    assert result.redundant
    assert result.sigma >= epsilon
    assert result.x[0] > 0.5
    assert result.sigma == pytest.approx(float(gp.predict(result.x[None], result.z)[1][0]))


def test_no_fallback_when_the_z_max_query_is_informative() -> None:
    gp = _gp_with_data_at([0.0, 0.25])
    epsilon = 0.1 * gp.y_range
    plain, with_fallback = _run(gp, epsilon), _run(gp, epsilon, redundant_fallback=True)
    assert not with_fallback.redundant
    assert with_fallback.z_path == plain.z_path
    np.testing.assert_array_equal(with_fallback.x, plain.x)


def test_fallback_climbs_at_the_most_uncertain_x_when_everything_is_known() -> None:
    # Data on the x grid at every fidelity, except that z = 0.5 has x <= 0.5 only: Algorithm 1
    # climbs to z_max at the top x = 0.25, where everything is known, and so is the UCB argmax at
    # z_max. The fallback climbs again from z_min at the most uncertain x of z_max (x > 0.5,
    # below the gap) and stops at the first fidelity it does not know, 0.5.
    x_grid = np.linspace(0.0, 1.0, 21)
    X = np.concatenate([x_grid, x_grid, x_grid[x_grid <= 0.5], x_grid, x_grid])[:, None]
    z = np.concatenate(
        [np.full(21, 0.0), np.full(21, 0.25), np.full(11, 0.5), np.full(21, 0.75), np.ones(21)]
    )
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]) * (1.0 + 0.2 * z), optimize=False)
    epsilon = 0.1 * gp.y_range
    plain = _run(gp, epsilon)
    assert plain.z == 1.0 and plain.sigma < epsilon
    result = _run(gp, epsilon, redundant_fallback=True)
    assert result.redundant
    assert result.x[0] > 0.5
    assert result.z_path == pytest.approx([0.0, 0.25, 0.5])
    assert all(np.array_equal(x, result.x) for x in result.x_path)
    _assert_rule_holds(gp, result, epsilon)


def test_raised_steps_stay_within_local_radius() -> None:
    gp = _gp_with_data_at([0.0, 0.25, 0.5, 0.75])
    result = _run(gp, np.inf, local_radius=0.01)
    for previous, x in zip(result.x_path, result.x_path[1:], strict=False):
        assert np.all(np.abs(x - previous) <= 0.01 + 1e-12)
    with pytest.raises(ValueError, match="local_radius"):
        _run(gp, 1.0, local_radius=0.0)


def test_step_landing_just_below_z_max_is_z_max() -> None:
    # l_z clipped just inside an upper bound of 0.5: 0 -> 0.49999 -> 0.99998 must be z_max.
    gp = _gp_with_data_at([0.0], l_z=0.5 - 1e-5)
    result = _run(gp, np.inf)
    assert result.z_path[-1] == 1.0
    assert len(result.z_path) == 3


def _gp_known_top_unknown_half() -> FidelityGP:
    # y = (2 - z) sin(2 pi x) on x in [0, 0.5] at every fidelity (top 1 at x = 0.25, known at
    # z_max, where Algorithm 1 climbs); nothing observed on x > 0.5, at any fidelity.
    x_known = np.linspace(0.0, 0.5, 11)
    fidelities = [0.0, 0.25, 0.5, 0.75, 1.0]
    X = np.concatenate([x_known for _ in fidelities])[:, None]
    z = np.repeat(fidelities, x_known.size)
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.1]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, (2.0 - z) * np.sin(2 * np.pi * X[:, 0]), optimize=False)
    return gp


def test_min_gain_sends_a_query_that_cannot_beat_the_incumbent_to_a_cheap_fidelity() -> None:
    gp = _gp_known_top_unknown_half()
    epsilon = 0.02 * gp.y_range
    # Without min_gain the fallback queries the global UCB argmax (the unknown half) at z_max.
    old = _run(gp, epsilon, beta=1.0, redundant_fallback=True)
    assert old.redundant and old.z == 1.0 and old.x[0] > 0.5
    incumbent = float(gp.predict(np.array([[0.25]]), 1.0)[0][0])
    assert old.acquisition > incumbent  # it may still beat the incumbent: kept with a small gain
    kept = _run(gp, epsilon, beta=1.0, redundant_fallback=True, min_gain=0.01 * gp.y_range)
    assert kept.z == 1.0 and kept.x[0] > 0.5
    # A gain it cannot reach: the model has converged; the UCB argmax is looked at where cheap.
    gain = old.acquisition - incumbent + 0.1
    result = _run(gp, epsilon, beta=1.0, redundant_fallback=True, min_gain=gain)
    assert result.redundant
    assert result.z == 0.0 and result.z_path == [0.0]
    assert result.x[0] > 0.5
    assert result.sigma >= epsilon


def test_min_gain_leaves_an_informative_climb_alone() -> None:
    # Algorithm 1 does not reach z_max here: min_gain (a rule for z_max queries) changes nothing.
    gp = _gp_with_data_at([0.0, 0.25])
    epsilon = 0.1 * gp.y_range
    plain = _run(gp, epsilon, redundant_fallback=True)
    assert plain.z < 1.0
    gained = _run(gp, epsilon, redundant_fallback=True, min_gain=10.0 * gp.y_range)
    assert gained.z == plain.z and not gained.redundant
    np.testing.assert_array_equal(gained.x, plain.x)


def test_cheap_fallback_queries_the_cheapest_unknown_fidelity_below_z_max() -> None:
    # As in the climb test above, but the step is alpha = 1: the climb at the most uncertain x
    # jumps from z_min straight to z_max (a full evaluation); cheap_fallback instead takes the
    # lowest fidelity of the grid 0, 0.05, ..., 0.95 that the model does not know at that x.
    x_grid = np.linspace(0.0, 1.0, 21)
    X = np.concatenate([x_grid, x_grid, x_grid[x_grid <= 0.5], x_grid, x_grid])[:, None]
    z = np.concatenate(
        [np.full(21, 0.0), np.full(21, 0.25), np.full(11, 0.5), np.full(21, 0.75), np.ones(21)]
    )
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]) * (1.0 + 0.2 * z), optimize=False)
    epsilon = 0.1 * gp.y_range
    climb = _run(gp, epsilon, alpha=1.0, redundant_fallback=True)
    assert climb.redundant and climb.z == 1.0
    result = _run(gp, epsilon, alpha=1.0, redundant_fallback=True, cheap_fallback=True)
    assert result.redundant
    assert 0.25 < result.z < 1.0  # inside the gap at z = 0.5, below z_max
    assert result.x[0] > 0.5
    assert result.sigma >= epsilon
    below = gp.predict(np.repeat(result.x[None], 1, axis=0), result.z - 0.05)[1][0]
    assert below < epsilon  # the grid point below is known: the cheapest unknown one


def _gp_with_a_gap_at_half(z_max_up_to: float = 1.0) -> FidelityGP:
    """Data at z = 0, 0.25, 0.75 (every x), 0.5 (x <= 0.5) and z_max (x <= z_max_up_to)."""
    x_grid = np.linspace(0.0, 1.0, 21)
    top = x_grid[x_grid <= z_max_up_to + 1e-9]
    X = np.concatenate([x_grid, x_grid, x_grid[x_grid <= 0.5], x_grid, top])[:, None]
    z = np.concatenate(
        [
            np.full(21, 0.0),
            np.full(21, 0.25),
            np.full(11, 0.5),
            np.full(21, 0.75),
            np.ones(top.size),
        ]
    )
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]) * (1.0 + 0.2 * z), optimize=False)
    return gp


def test_known_surface_sends_a_known_z_max_to_the_cheapest_unknown_fidelity() -> None:
    # Every x of z_max is known (data on the whole grid): the climb of the fallback (alpha = 1)
    # would query z_max anyway; known_surface takes the cheapest fidelity it does not know.
    gp = _gp_with_a_gap_at_half()
    epsilon = 0.1 * gp.y_range
    assert _run(gp, epsilon, alpha=1.0, redundant_fallback=True).z == 1.0
    result = _run(gp, epsilon, alpha=1.0, redundant_fallback=True, known_surface=True)
    assert result.redundant
    assert 0.25 < result.z < 1.0  # inside the gap at z = 0.5, below z_max
    assert result.sigma >= epsilon


def test_known_surface_prior_asks_the_data_to_have_explained_the_surface() -> None:
    # the surface of the test above counts as known: its widest sigma at z_max is below
    # epsilon and below the prior std there, so share 1 changes nothing; a share that the
    # widest sigma does not reach keeps the climb, which ends at z_max
    gp = _gp_with_a_gap_at_half()
    epsilon = 0.1 * gp.y_range
    options: dict[str, Any] = {"alpha": 1.0, "redundant_fallback": True, "known_surface": True}
    widest = float(np.max(gp.predict(np.linspace(0.0, 1.0, 201)[:, None], 1.0)[1]))
    assert 0.0 < widest < gp.prior_std(1.0)
    assert _run(gp, epsilon, known_surface_prior=1.0, **options).z < 1.0
    share = 0.5 * widest / gp.prior_std(1.0)
    kept = _run(gp, epsilon, known_surface_prior=share, **options)
    assert kept.redundant and kept.z == 1.0
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match="known_surface_prior"):
            _run(gp, epsilon, known_surface_prior=bad, **options)


def test_known_surface_keeps_the_climb_while_some_x_of_z_max_is_uncertain() -> None:
    # z_max has no data above x = 0.7 (where f is low, so the UCB argmax near x = 0.25 is still
    # known): the most uncertain x of z_max is not known, and the climb goes there as before.
    gp = _gp_with_a_gap_at_half(z_max_up_to=0.7)
    epsilon = 0.1 * gp.y_range
    result = _run(gp, epsilon, alpha=1.0, redundant_fallback=True, known_surface=True)
    assert result.redundant
    assert result.z == 1.0 and result.x[0] > 0.7
    assert result.sigma >= epsilon


def test_known_surface_keeps_the_climb_before_any_z_max_observation() -> None:
    # No data at z_max, and an epsilon so large that the model counts as sure of it anyway:
    # without one z_max observation the study would have no answer, so the climb is kept.
    gp = _gp_with_data_at([0.0, 0.25, 0.5, 0.75])
    result = _run(gp, 1e9, alpha=1.0, redundant_fallback=True, known_surface=True)
    assert result.redundant and result.z == 1.0


def test_a_fallback_that_knows_every_fidelity_queries_the_most_uncertain_cheap_x() -> None:
    # epsilon so large that every point counts as known: the most uncertain x of z_max (x near
    # 1: z_max has data on x <= 0.8 only) is known at z_min too, and querying it there would
    # repeat what the model knows; instead the most uncertain x at z_min (x near 0: z_min has
    # data on x >= 0.2 only).
    x_grid = np.linspace(0.0, 1.0, 21)
    parts = [
        (x_grid[x_grid >= 0.2 - 1e-9], 0.0),
        (x_grid, 0.5),
        (x_grid[x_grid <= 0.8 + 1e-9], 1.0),
    ]
    X = np.concatenate([xs for xs, _ in parts])[:, None]
    z = np.concatenate([np.full(xs.size, level) for xs, level in parts])
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]) * (1.0 + 0.2 * z), optimize=False)
    result = _run(gp, 1e9, alpha=1.0, redundant_fallback=True, known_surface=True)
    assert result.redundant and result.z == 0.0
    assert result.x[0] < 0.1
    sigma_cheap = gp.predict(np.linspace(0, 1, 201)[:, None], 0.0)[1]
    assert result.sigma == pytest.approx(float(np.max(sigma_cheap)), rel=0.05)


def test_epsilon_floor_raises_the_threshold_per_fidelity() -> None:
    # Data at z = 0 and 0.25: with epsilon = 0.1 range z stops at 0.5 (first test). A floor
    # above sigma at 0.5 only lets it climb further, a floor of 0 changes nothing.
    gp = _gp_with_data_at([0.0, 0.25])
    epsilon = 0.1 * gp.y_range
    assert _run(gp, epsilon, epsilon_floor=lambda z: 0.0).z_path == pytest.approx([0, 0.25, 0.5])
    high = _run(gp, epsilon, epsilon_floor=lambda z: 1e9 if z >= 0.5 else 0.0)
    assert high.z_path[-1] > 0.5


def test_log_ei_chooses_the_z_max_step() -> None:
    from optuna_cmfbo.core.acquisition import LogEI

    gp = _gp_with_data_at([0.0, 0.25, 0.5, 0.75, 1.0])
    epsilon = 1e9  # everything known: climb to z_max, then the z_max step decides x
    ucb = _run(gp, epsilon, local_radius=np.inf)
    ei = _run(gp, epsilon, local_radius=np.inf, z_max_acquisition="logei")
    assert ucb.z == ei.z == 1.0
    best = float(np.max(gp.predict(gp.X_train[gp.z_train == 1.0], 1.0)[0]))
    log_ei = LogEI(gp, 1.0, best)
    assert log_ei(ei.x[None])[0] >= log_ei(ucb.x[None])[0] - 1e-9
    with pytest.raises(ValueError, match="z_max_acquisition"):
        _run(gp, epsilon, z_max_acquisition="ei")


def test_ei_threshold_observed_improves_on_the_best_value_observed_at_z_max(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import optuna_cmfbo.core.progressive as progressive
    from optuna_cmfbo.core.acquisition import LogEI

    # noisy z_max values: the GP smooths them, so the best observed lies above the best mean
    x_grid = np.linspace(0.0, 1.0, 21)
    X = np.concatenate([x_grid, x_grid])[:, None]
    z = np.repeat([0.0, 1.0], 21)
    noise = np.random.default_rng(0).normal(0.0, 0.3, 42)
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), L_Z, 1.0, 0.1))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]) + noise, optimize=False)
    at_top = gp.z_train == 1.0
    best_mean = float(np.max(gp.predict(gp.X_train[at_top], 1.0)[0]))
    best_seen = float(np.max(gp.y_train[at_top]))
    assert best_seen > best_mean + 0.1
    thresholds: list[float] = []

    def spy(gp: FidelityGP, z_max: float, best: float, noise_std: float = 0.0) -> LogEI:
        thresholds.append(best)
        assert noise_std == 0.0  # augmented_ei is off
        return LogEI(gp, z_max, best, noise_std)

    monkeypatch.setattr(progressive, "LogEI", spy)
    for threshold, expected in (("mean", best_mean), ("observed", best_seen)):
        thresholds.clear()
        result = _run(gp, 1e9, z_max_acquisition="logei", ei_threshold=threshold)
        assert result.z == 1.0 and thresholds
        assert thresholds == pytest.approx([expected] * len(thresholds))
    with pytest.raises(ValueError, match="ei_threshold"):
        _run(gp, 1e9, z_max_acquisition="logei", ei_threshold="best")


def _gp_with_a_decoy() -> FidelityGP:
    """z = 0 peaks at x = 0.2 (the decoy), where z_max was seen low (0.3); z_max is high at 0.8."""
    x_low = np.linspace(0.0, 1.0, 21)
    X = np.concatenate([x_low, [0.2, 0.8]])[:, None]
    z = np.concatenate([np.zeros(21), [1.0, 1.0]])
    y = np.concatenate([np.exp(-((x_low - 0.2) ** 2) / 0.02), [0.3, 0.9]])
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.15]), 0.5, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    return gp


def test_global_z_max_step_leaves_the_z_min_start_s_neighbourhood_when_it_scores_higher() -> None:
    from optuna_cmfbo.core.acquisition import LogEI

    gp = _gp_with_a_decoy()
    kwargs: dict[str, Any] = {"z_max_acquisition": "logei", "local_radius": 0.05}
    local = _run(gp, 1e9, **kwargs)  # everything known: the climb reaches z_max
    wide = _run(gp, 1e9, global_z_max_step=True, **kwargs)
    assert local.z == wide.z == 1.0
    assert abs(local.x[0] - 0.2) <= 0.2  # the local step stays near the z_min argmax
    assert abs(wide.x[0] - 0.8) < 0.15
    best = float(np.max(gp.predict(np.array([[0.2], [0.8]]), 1.0)[0]))
    log_ei = LogEI(gp, 1.0, best)
    assert log_ei(wide.x[None])[0] > log_ei(local.x[None])[0]
    # the option never takes an x that scores lower than the local step's
    gp_all = _gp_with_data_at([0.0, 0.25, 0.5, 0.75, 1.0])
    same = _run(gp_all, 1e9, z_max_acquisition="logei")
    again = _run(gp_all, 1e9, z_max_acquisition="logei", global_z_max_step=True)
    best_all = float(np.max(gp_all.predict(gp_all.X_train[gp_all.z_train == 1.0], 1.0)[0]))
    score = LogEI(gp_all, 1.0, best_all)
    assert score(again.x[None])[0] >= score(same.x[None])[0] - 1e-9


def test_a_z_min_start_known_at_z_max_is_replaced_by_the_global_z_max_step() -> None:
    gp = _gp_with_a_decoy()
    kwargs: dict[str, Any] = {"z_max_acquisition": "logei", "local_radius": 0.05}
    climb = _run(gp, 1e9, **kwargs)  # everything known: the climb from the decoy to z_max
    assert abs(climb.x_path[0][0] - 0.2) < 0.1 and abs(climb.x[0] - 0.2) <= 0.2
    assert not climb.known_start
    start_std = float(gp.predict(climb.x_path[0][None], 1.0)[1][0])
    # a threshold above the start's z_max std: the query is the global z_max step
    known = _run(gp, 1e9, known_start=2.0 * start_std, **kwargs)
    assert known.known_start and known.z == 1.0 and known.z_path == [1.0]
    assert abs(known.x[0] - 0.8) < 0.15
    np.testing.assert_array_equal(known.x_path[-1], known.x)
    # below it: the rule does not fire and the result is Algorithm 1's
    unknown = _run(gp, 1e9, known_start=0.5 * start_std, **kwargs)
    assert not unknown.known_start
    np.testing.assert_array_equal(unknown.x, climb.x)
    assert unknown.z_path == climb.z_path


def test_a_known_start_s_climb_step_climbs_at_the_global_z_max_argmax() -> None:
    gp = _gp_with_a_decoy()
    epsilon = 0.05 * gp.y_range
    kwargs: dict[str, Any] = {"z_max_acquisition": "logei", "local_radius": 0.05}
    top = _run(gp, 1e9, known_start=1.0, **kwargs)  # the global z_max step's x
    result = _run(gp, epsilon, known_start=1.0, known_start_step="climb", **kwargs)
    assert result.known_start and result.z_path[0] == 0.0
    np.testing.assert_allclose(result.x, top.x, atol=1e-6)
    for x in result.x_path:  # the climb keeps that x at every level
        np.testing.assert_array_equal(x, result.x)
    _assert_rule_holds(gp, result, epsilon)


def test_known_start_arguments_are_checked() -> None:
    gp = _gp_with_a_decoy()
    with pytest.raises(ValueError, match="known_start"):
        _run(gp, 1e9, known_start=-1.0)
    with pytest.raises(ValueError, match="known_start"):
        _run(gp, 1e9, known_start=float("nan"))
    with pytest.raises(ValueError, match="known_start_step"):
        _run(gp, 1e9, known_start=1.0, known_start_step="jump")


def test_augmented_ei_takes_the_z_max_step_by_augmented_ei_with_the_noise_at_z_max() -> None:
    from optuna_cmfbo.core.acquisition import LogEI

    # a noisy decoy at x = 0.2: six z_max evaluations there, one at 0.8
    x_low = np.linspace(0.0, 1.0, 21)
    X = np.concatenate([x_low, [0.2] * 6, [0.8]])[:, None]
    z = np.concatenate([np.zeros(21), np.ones(7)])
    noise = 0.1 * np.random.default_rng(0).standard_normal(6)
    y = np.concatenate([np.exp(-((x_low - 0.2) ** 2) / 0.02), 0.6 + noise, [0.5]])
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.15]), 0.5, 1.0, 0.05))
    gp.fit(X, z, y, optimize=False)
    kwargs: dict[str, Any] = {"z_max_acquisition": "logei", "local_radius": np.inf}
    plain = _run(gp, 1e9, **kwargs)
    augmented = _run(gp, 1e9, augmented_ei=True, **kwargs)
    assert plain.z == augmented.z == 1.0
    assert abs(float(plain.x[0] - augmented.x[0])) > 0.01
    best = float(np.max(gp.predict(gp.X_train[gp.z_train == 1.0], 1.0)[0]))
    log_ei = LogEI(gp, 1.0, best)
    log_aei = LogEI(gp, 1.0, best, noise_std=gp.noise_std(1.0))
    both = np.stack([plain.x, augmented.x])
    assert log_ei(both)[0] >= log_ei(both)[1] - 1e-9  # each is its own acquisition's argmax
    assert log_aei(both)[1] >= log_aei(both)[0] - 1e-9


def test_a_stop_that_costs_nearly_a_full_evaluation_jumps_to_z_max() -> None:
    gp = _gp_with_data_at([0.0, 0.25])  # Algorithm 1 stops at z = 0.5 (first test)
    epsilon = 0.1 * gp.y_range
    ratio = lambda z: z  # noqa: E731  (cost(z) / cost(z_max))
    jumped = _run(gp, epsilon, cost_ratio=ratio, jump_cost=0.4)
    assert jumped.z == 1.0 and jumped.z_path == pytest.approx([0.0, 0.25, 0.5, 1.0])
    assert jumped.jumped_from == pytest.approx(0.5)
    stop = _run(gp, epsilon, cost_ratio=ratio, jump_cost=0.6)
    assert stop.z == 0.5 and stop.jumped_from is None
    assert _run(gp, epsilon, jump_cost=0.4).z == 0.5  # no cost model: no jump
    kept = _run(gp, epsilon, cost_ratio=ratio, jump_cost=0.4, jump_keeps_x=True)
    assert kept.z == 1.0 and kept.jumped_from == pytest.approx(0.5)
    np.testing.assert_array_equal(kept.x, stop.x)  # the stop's own x, at z_max
    assert kept.sigma == pytest.approx(float(gp.predict(stop.x[None], 1.0)[1][0]))


def test_a_climb_that_reaches_z_max_keeps_its_last_lower_x_with_climb_keeps_x() -> None:
    gp = _gp_with_data_at([0.0, 0.25, 0.5, 0.75, 1.0])
    epsilon = 1e9  # everything known: climb to z_max, where a z_max step would move x
    moved = _run(gp, epsilon, local_radius=np.inf)
    kept = _run(gp, epsilon, local_radius=np.inf, climb_keeps_x=True)
    assert moved.z == kept.z == 1.0 and kept.z_path == moved.z_path
    below = kept.x_path[-2]  # the x of the last level below z_max
    np.testing.assert_array_equal(kept.x, below)
    np.testing.assert_array_equal(kept.x_path[-1], below)
    assert not np.array_equal(moved.x, moved.x_path[-2])  # the z_max step moved it
    assert kept.sigma == pytest.approx(float(gp.predict(below[None], 1.0)[1][0]))
    stop = _gp_with_data_at([0.0, 0.25])  # a climb that stops below z_max: unchanged
    one = _run(stop, 0.1 * stop.y_range)
    other = _run(stop, 0.1 * stop.y_range, climb_keeps_x=True)
    assert one.z == other.z == 0.5
    np.testing.assert_array_equal(one.x, other.x)


def test_the_anchored_acquisition_is_penalised_below_the_floor_with_its_gradient() -> None:
    from optuna_cmfbo.core.acquisition import UCB
    from optuna_cmfbo.core.progressive import _Anchored

    gp = _gp_with_data_at([0.0, 0.25, 0.5])
    base = UCB(gp, 1.0, 2.0, 1.0)
    X = np.linspace(0.02, 0.98, 9)[:, None]
    mean = gp.predict(X, 0.5)[0]
    floor = float(np.mean(mean)) + 1e-3  # between the means: no point on the kink
    anchored = _Anchored(base, gp, 0.5, floor, 7.0)
    expected = base(X) - 7.0 * np.maximum(floor - mean, 0.0)
    np.testing.assert_allclose(anchored(X), expected)
    assert np.any(anchored(X) < base(X)) and np.any(anchored(X) == base(X))
    value, grad = anchored.value_and_grad(X)
    np.testing.assert_allclose(value, expected)
    h = 1e-6
    numeric = (anchored(X + h) - anchored(X - h)) / (2 * h)
    np.testing.assert_allclose(grad[:, 0], numeric, rtol=1e-4, atol=1e-4)


def test_an_anchored_z_max_step_keeps_the_lower_levels_mean_within_its_threshold() -> None:
    gp = _gp_with_data_at([0.0, 0.25, 0.5, 0.75])
    epsilon = 0.1 * gp.y_range
    free = _run(gp, 1e9, local_radius=np.inf)
    assert free.z == 1.0
    for eps in (1e9, epsilon):
        result = _run(gp, eps, local_radius=np.inf, anchor_z_max_step=True)
        if result.z < 1.0:
            continue
        below, start = result.z_path[-2], result.x_path[-2]
        floor = float(gp.predict(start[None], below)[0][0]) - min(eps, 1e9)
        assert float(gp.predict(result.x[None], below)[0][0]) >= floor - 1e-6


def test_posterior_covariance_matches_the_direct_formula() -> None:
    from optuna_cmfbo.core.kernel import product_kernel

    gp = _gp_with_data_at([0.0, 0.25])
    hp = gp.hyperparameters
    X, z = gp.X_train, gp.z_train
    assert z is not None

    def k(X1: np.ndarray, z1: Any, X2: np.ndarray, z2: Any) -> np.ndarray:
        z1, z2 = np.atleast_1d(z1), np.atleast_1d(z2)
        return product_kernel(X1, z1, X2, z2, hp.lengthscales_x, hp.lengthscale_z, hp.variance)

    K = k(X, z, X, z) + hp.noise * np.eye(z.size)
    x = np.array([[0.37]])
    for z1, z2 in ((0.5, 1.0), (0.25, 0.75), (1.0, 1.0)):
        direct = k(x, z1, x, z2) - k(X, z, x, z1).T @ np.linalg.solve(K, k(X, z, x, z2))
        got = gp.posterior_covariance(x, z1, z2)
        np.testing.assert_allclose(got, direct[0] * gp.y_scale**2, rtol=1e-6, atol=1e-12)
    assert gp.posterior_covariance(x, 1.0, 1.0)[0] == pytest.approx(gp.predict(x, 1.0)[1][0] ** 2)


def test_skip_levels_queries_z_max_when_it_removes_more_variance_per_cost() -> None:
    from optuna_cmfbo.core.progressive import variance_reduction

    gp = _gp_with_data_at([0.0, 0.25])  # Algorithm 1 stops at z = 0.5 (first test)
    epsilon = 0.1 * gp.y_range
    stop = _run(gp, epsilon)
    assert stop.z == 0.5 and stop.skipped_from is None
    # At that x an observation at 0.5 removes far less variance at z_max than one at z_max.
    at_half = variance_reduction(gp, stop.x, 0.5, 1.0)
    at_top = variance_reduction(gp, stop.x, 1.0, 1.0)
    assert at_half < 0.1 * at_top
    ratio = lambda z: z  # noqa: E731  cost(z) / cost(z_max): z = 0.5 costs half, not a tenth
    for mode in ("z_max", "any"):
        skipped = _run(gp, epsilon, cost_ratio=ratio, skip_levels=mode)
        assert skipped.z == 1.0 and skipped.skipped_from == 0.5
        assert skipped.z_path == pytest.approx([0.0, 0.25, 0.5, 1.0])
    assert _run(gp, epsilon, skip_levels="z_max").z == 0.5  # no cost model: the stop is kept


def test_skip_levels_keeps_a_stop_that_is_cheap_enough() -> None:
    gp = _gp_with_data_at([0.0, 0.25])
    epsilon = 0.1 * gp.y_range
    cheap_below_top = lambda z: 1.0 if z >= 1.0 else 0.01  # noqa: E731
    kept = _run(gp, epsilon, cost_ratio=cheap_below_top, skip_levels="z_max")
    assert kept.z == 0.5 and kept.skipped_from is None
    # "any" also weighs 0.75, as cheap as 0.5 and far more correlated with z_max.
    higher = _run(gp, epsilon, cost_ratio=cheap_below_top, skip_levels="any")
    assert higher.z == 0.75 and higher.skipped_from == 0.5
    with pytest.raises(ValueError, match="skip_levels"):
        _run(gp, epsilon, cost_ratio=cheap_below_top, skip_levels="top")


def test_skip_levels_never_skips_a_stop_at_z_min() -> None:
    from optuna_cmfbo.core.progressive import variance_reduction

    gp = _gp_with_data_at([0.75, 1.0])  # Algorithm 1 stops at z_min
    epsilon = 0.1 * gp.y_range
    same_cost = lambda z: 1.0  # noqa: E731
    result = _run(gp, epsilon, cost_ratio=same_cost, skip_levels="any")
    # z_max (known there) would not be the choice anyway; 0.25 would: z_min stays.
    assert variance_reduction(gp, result.x, 0.25, 1.0) > variance_reduction(gp, result.x, 0.0, 1.0)
    assert result.z == 0.0 and result.z_path == [0.0] and result.skipped_from is None


def test_steps_of_l_z_are_taken_in_the_warped_fidelity() -> None:
    from optuna_cmfbo.core.kernel import kumaraswamy_unwarp

    x_grid = np.linspace(0.0, 1.0, 21)
    X = np.tile(x_grid, 2)[:, None]
    z = np.repeat([0.0, 1.0], x_grid.size)
    y = np.sin(2 * np.pi * X[:, 0])
    gp = FidelityGP(1, fidelity_warp=True)
    a, b = 0.5, 2.0
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2]), 0.3, 1.0, 1e-6, 0.0, 0.0, a, b))
    gp.fit(X, z, y, optimize=False)
    climbed = _run(gp, 1e9)  # everything counts as known: climb to z_max
    # w = 0, 0.3, 0.6, then 0.9 is less than half a step below 1: z_max
    expected = list(kumaraswamy_unwarp(np.array([0.0, 0.3, 0.6]), a, b)) + [1.0]
    assert climbed.z_path == pytest.approx(expected)
    assert _run(gp, 1e9, alpha=None).z_path == pytest.approx(expected)
    assert expected[1] < 0.1  # a = 0.5, b = 2 stretches low z: the first step is short in z
    # An explicit alpha is a step in z itself.
    assert _run(gp, 1e9, alpha=0.3).z_path == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0])


def test_promising_skips_only_where_a_full_evaluation_could_be_the_answer() -> None:
    # y = sin(2 pi x) (1 + 0.2 z): top at x = 0.25, bottom at 0.75; with l_z = 0.6 Algorithm 1
    # stops at z = 0.6 at either x, and z_max is correlated enough to tell them apart.
    gp = _gp_with_data_at([0.0, 0.25], l_z=0.6)
    epsilon = 0.1 * gp.y_range
    dear = lambda z: 1.0 if z >= 1.0 else 0.9  # noqa: E731  z = 0.6 costs nearly a full one
    for x_stop, skips in ((0.25, True), (0.75, False)):
        pinned = lambda x, v=x_stop: np.array([v])  # noqa: E731  every argmax is x_stop
        kept = _run(gp, epsilon, project=pinned)
        assert kept.z == pytest.approx(0.6) and kept.x == pytest.approx([x_stop])
        # "z_max" skips at both x; "promising" only at the top.
        assert _run(gp, epsilon, project=pinned, cost_ratio=dear, skip_levels="z_max").z == 1.0
        result = _run(gp, epsilon, project=pinned, cost_ratio=dear, skip_levels="promising")
        assert (result.z == 1.0) is skips
        assert (result.skipped_from is not None) is skips


def test_refocus_replaces_an_unpromising_intermediate_stop_by_the_ucb_argmax_at_z_max() -> None:
    from optuna_cmfbo.core.acquisition import UCB, ucb_beta

    gp = _gp_with_data_at([0.0, 0.25], l_z=0.6)  # y = sin(2 pi x) (1 + 0.2 z); stops at 0.6
    epsilon = 0.1 * gp.y_range

    def to_bottom(acquisition: Acquisition, x0: np.ndarray) -> tuple[np.ndarray, float]:
        x = np.array([0.75])  # every raised step moves to the bottom of sin(2 pi x)
        return x, float(acquisition(x[None])[0])

    kept = _run(gp, epsilon, local_optimizer=to_bottom)
    assert kept.z == pytest.approx(0.6) and kept.x == pytest.approx([0.75])
    assert kept.refocused_from is None
    refocused = _run(gp, epsilon, local_optimizer=to_bottom, refocus=True)
    assert refocused.refocused_from == pytest.approx(0.6)
    ucb = UCB(gp, 1.0, ucb_beta(10, 1), 1.0)  # t = 10 as in _run
    assert abs(refocused.x[0] - 0.25) < 0.1  # the UCB argmax at z_max: near the top
    assert ucb(refocused.x[None])[0] > ucb(np.array([[0.75]]))[0]
    assert refocused.z_path[0] == 0.0 and all(
        np.array_equal(x, refocused.x) for x in refocused.x_path
    )
    # A stop at a promising x (the top) is kept.
    top = lambda x: np.array([0.25])  # noqa: E731
    assert _run(gp, epsilon, project=top, refocus=True).refocused_from is None


def test_a_flat_coordinate_is_kept_along_the_climb_and_off_the_bounds() -> None:
    # x_1 has length scale 20 (the fit's bound): the data never showed it matter
    x_grid = np.linspace(0.0, 1.0, 11)
    X = np.column_stack([np.tile(x_grid, 3), np.random.default_rng(0).random(33)])
    z = np.repeat([0.0, 0.25, 0.5], 11)
    y = np.sin(2 * np.pi * X[:, 0])
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2, 20.0]), L_Z, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    free = [_run_seeded(gp, s) for s in range(4)]
    kept = [_run_seeded(gp, s, flat_lengthscale=10.0) for s in range(4)]
    assert all(r.x[1] in (0.0, 1.0) for r in free)
    for result in kept:
        assert 0.0 < result.x[1] < 1.0
        assert len(result.z_path) > 1  # it climbed, and every step kept x_1
        assert all(x[1] == result.x_path[0][1] for x in result.x_path)


def _gp_flat_x1(X: np.ndarray, z: np.ndarray, l_z: float = L_Z) -> FidelityGP:
    """sin(2 pi x_0) at the given rows; x_1 has length scale 20 (flat)."""
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.2, 20.0]), l_z, 1.0, 1e-6))
    gp.fit(X, z, np.sin(2 * np.pi * X[:, 0]), optimize=False)
    return gp


def test_spread_flat_moves_a_flat_coordinate_away_from_the_rows_seen() -> None:
    # every row has x_1 in [0, 0.2]: the farthest value is near 1
    rng = np.random.default_rng(0)
    x_grid = np.linspace(0.0, 1.0, 11)
    X = np.column_stack([np.tile(x_grid, 3), 0.2 * rng.random(33)])
    gp = _gp_flat_x1(X, np.repeat([0.0, 0.25, 0.5], 11))
    for seed in range(4):
        kept = _run_seeded(gp, seed, flat_lengthscale=10.0)
        spread = _run_seeded(gp, seed, flat_lengthscale=10.0, spread_flat=True)
        assert spread.x[1] > 0.9
        assert spread.x[0] == kept.x[0] and spread.z == kept.z  # only the flat coordinate
        assert np.array_equal(spread.x_path[-1], spread.x)
    # without flat coordinates nothing moves
    for seed in range(2):
        plain = _run_seeded(gp, seed, spread_flat=False)
        assert np.array_equal(_run_seeded(gp, seed, spread_flat=True).x, plain.x)


def test_spread_flat_counts_only_the_rows_that_inform_the_query_fidelity() -> None:
    # z = 0 rows hold x_1 in [0.8, 1]; z_max rows x_1 in [0, 0.2]; l_z short: z = 0 says
    # nothing of z_max, so a z_max query goes near x_1 = 1 and a z = 0 query near x_1 = 0
    rng = np.random.default_rng(1)
    X = np.vstack(
        [
            np.column_stack([rng.random(8), 0.8 + 0.2 * rng.random(8)]),
            np.column_stack([rng.random(8), 0.2 * rng.random(8)]),
        ]
    )
    z = np.repeat([0.0, 1.0], 8)
    gp = _gp_flat_x1(X, z, l_z=0.1)
    fixed = np.array([False, True])
    x = np.array([0.3, 0.5])
    at_top = _spread_flat(gp, x, 1.0, fixed)
    at_bottom = _spread_flat(gp, x, 0.0, fixed)
    assert at_top[0] == 0.3 and at_top[1] > 0.9
    assert at_bottom[0] == 0.3 and at_bottom[1] < 0.1
    assert _spread_flat(gp, x, 1.0, None) is x


def test_promising_start_leaves_a_z_min_top_that_z_max_has_shown_poor() -> None:
    # z = 0 peaks at x = 0.9, where three z_max trials are 0; the z_max incumbent (0.5) is at
    # x = 0.2. l_z = 0.1: z = 0 says nothing of z_max, and with explore_correlation the z_min
    # step is mu(x, 0) alone: it goes back to x = 0.9 on every query.
    x_grid = np.linspace(0.0, 1.0, 11)
    X = np.concatenate([x_grid, [0.85, 0.9, 0.95, 0.2]])[:, None]
    z = np.concatenate([np.zeros(11), np.ones(4)])
    y = np.concatenate([np.exp(-((x_grid - 0.9) ** 2) / (2 * 0.2**2)), [0.0, 0.0, 0.0, 0.5]])
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.15]), 0.1, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    from optuna_cmfbo.core.acquisition import UCB, ucb_beta

    options: dict[str, Any] = {"explore_correlation": True, "redundant_fallback": True}
    top = UCB(gp, 1.0, ucb_beta(10, 1), 1.0)  # t = 10 as in _run_seeded
    incumbent = float(gp.predict(np.array([[0.2]]), 1.0)[0][0])
    for seed in range(3):
        plain = _run_seeded(gp, seed, **options)
        start = _run_seeded(gp, seed, promising_start="incumbent", **options).x_path[0]
        assert abs(plain.x_path[0][0] - 0.9) < 0.02
        assert top(plain.x_path[0][None])[0] < incumbent - 0.1
        assert abs(start[0] - 0.9) > 0.2
        assert top(start[None])[0] >= incumbent - 1e-3
        # "observed": the reference is the best z_max mean of any observed x (never below the
        # incumbent's; here the same 0.5, at x = 0.2)
        reference = float(np.max(gp.predict(X, 1.0)[0]))
        observed = _run_seeded(gp, seed, promising_start="observed", **options).x_path[0]
        assert top(observed[None])[0] >= reference - 1e-3
    # before any z_max trial there is no incumbent: the z_min step is eq. 8 as written
    low = np.arange(11)
    gp_low = FidelityGP(1)
    gp_low.set_hyperparameters(GPHyperparameters(np.array([0.15]), 0.1, 1.0, 1e-6))
    gp_low.fit(X[low], z[low], y[low], optimize=False)
    assert np.array_equal(
        _run_seeded(gp_low, 0, promising_start="incumbent", **options).x_path[0],
        _run_seeded(gp_low, 0, **options).x_path[0],
    )


def _run_seeded(gp: FidelityGP, seed: int, **kwargs: Any) -> ProgressiveResult:
    return progressive_acquisition(
        gp,
        t=10,
        epsilon=0.1 * gp.y_range,
        rng=np.random.default_rng(seed),
        n_candidates=200,
        **kwargs,
    )


def _gp_known_left_half(l_z: float) -> FidelityGP:
    """A bump at x = 0.25 observed at z = 0 and z_max on x <= 0.5; nothing on x > 0.5."""
    x_left = np.linspace(0.0, 0.5, 11)
    X = np.concatenate([x_left, x_left])[:, None]
    z = np.concatenate([np.zeros(11), np.ones(11)])
    y = np.exp(-0.5 * ((X[:, 0] - 0.25) / 0.1) ** 2)
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.1]), l_z, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    return gp


def test_explore_correlation_keeps_an_uncorrelated_level_on_its_own_mean() -> None:
    # l_z = 0.25: z_min and z_max are nearly uncorrelated (rho = exp(-8)). Eq. 8 at z_min
    # chooses the unexplored right half for its sigma at z_max; weighted by rho, the z_min step
    # follows the mean at z_min, the bump at 0.25.
    gp = _gp_known_left_half(0.25)
    plain = _run(gp, 0.0, beta=25.0)
    weighted = _run(gp, 0.0, beta=25.0, explore_correlation=True)
    assert plain.x_path[0][0] > 0.5
    assert abs(weighted.x_path[0][0] - 0.25) < 0.05


def test_explore_correlation_changes_nothing_when_the_levels_are_correlated() -> None:
    gp = _gp_known_left_half(20.0)  # rho(z_min) = exp(-1 / 800): nearly 1
    plain = _run(gp, 0.0, beta=25.0)
    weighted = _run(gp, 0.0, beta=25.0, explore_correlation=True)
    np.testing.assert_allclose(weighted.x_path[0], plain.x_path[0], atol=1e-3)


def _gp_best_seen_below_z_max(y_high: float) -> FidelityGP:
    """Low values observed at z_max on x <= 0.3; one point x = 0.7 at z = 0.8 worth y_high."""
    x_top = np.linspace(0.0, 0.3, 4)
    X = np.concatenate([x_top, [0.7]])[:, None]
    z = np.concatenate([np.ones(4), [0.8]])
    y = np.concatenate([np.full(4, 0.2), [y_high]])
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.15]), 1.0, 1.0, 1e-6))
    gp.fit(X, z, y, optimize=False)
    return gp


def test_confirm_evaluates_the_best_point_seen_below_z_max_at_z_max() -> None:
    gp = _gp_best_seen_below_z_max(1.0)
    plain = _run(gp, 0.05 * gp.y_range)
    confirmed = _run(gp, 0.05 * gp.y_range, confirm=True)
    assert plain.z < 1.0  # Algorithm 1 stays low: sigma(x, z_min) is not below epsilon there
    assert confirmed.confirmed
    assert confirmed.z == 1.0 and confirmed.z_path == [1.0]
    np.testing.assert_allclose(confirmed.x, [0.7])
    assert confirmed.sigma >= 0.05 * gp.y_range


def test_confirm_leaves_algorithm_1_alone_when_the_best_point_is_no_better() -> None:
    # the z = 0.8 point is worth no more than the z_max points: nothing to confirm
    gp = _gp_best_seen_below_z_max(0.2)
    plain = _run(gp, 0.05 * gp.y_range)
    confirmed = _run(gp, 0.05 * gp.y_range, confirm=True)
    assert not confirmed.confirmed
    np.testing.assert_allclose(confirmed.x, plain.x)
    assert confirmed.z == plain.z


def test_confirm_does_not_repeat_a_point_known_at_z_max() -> None:
    # the best point has been evaluated at z_max: its sigma there is below the threshold
    x = np.array([[0.2], [0.7], [0.7]])
    gp = FidelityGP(1)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.15]), 1.0, 1.0, 1e-6))
    gp.fit(x, np.array([1.0, 0.8, 1.0]), np.array([0.2, 1.0, 1.0]), optimize=False)
    assert not _run(gp, 0.05 * gp.y_range, confirm=True).confirmed


def test_z_max_fallback_replaces_the_global_argmax_of_a_redundant_query() -> None:
    gp = _gp_known_top_unknown_half()
    epsilon = 0.02 * gp.y_range
    old = _run(gp, epsilon, beta=1.0, redundant_fallback=True)
    assert old.redundant and old.x[0] > 0.5  # the global UCB argmax: the unknown half
    calls: list[int] = []

    def other() -> np.ndarray:
        calls.append(1)
        return np.array([0.7])

    result = _run(gp, epsilon, beta=1.0, redundant_fallback=True, z_max_fallback=other)
    assert calls and result.redundant and result.from_z_max_fallback and result.z == 1.0
    np.testing.assert_allclose(result.x, [0.7])
    assert result.sigma == pytest.approx(float(gp.predict(np.array([[0.7]]), 1.0)[1][0]))


def test_z_max_fallback_is_ignored_where_this_gp_knows_z_max_or_it_has_no_query() -> None:
    gp = _gp_known_top_unknown_half()
    epsilon = 0.02 * gp.y_range
    old = _run(gp, epsilon, beta=1.0, redundant_fallback=True)
    # x = 0.25 is observed at z_max: a repeat, so the GP's own fallback is kept
    known = _run(
        gp, epsilon, beta=1.0, redundant_fallback=True, z_max_fallback=lambda: np.array([0.25])
    )
    none = _run(gp, epsilon, beta=1.0, redundant_fallback=True, z_max_fallback=lambda: None)
    for result in (known, none):
        assert not result.from_z_max_fallback
        np.testing.assert_allclose(result.x, old.x)
        assert result.z == old.z

    # no redundant query: the callable is not asked
    def fail() -> np.ndarray:
        raise AssertionError("asked without a redundant query")

    _run(gp, epsilon, beta=1.0, z_max_fallback=fail)


def test_promising_penalty_from_one_joint_evaluation() -> None:
    # _Promising takes both UCBs from one GP evaluation: the same values and gradients as the
    # two UCBs evaluated apart, with the penalty binding at some of the points and not others
    from optuna_cmfbo.core.acquisition import UCB

    rng = np.random.default_rng(5)
    gp = _gp_with_data_at([0.0, 1.0])
    acquisition, top = UCB(gp, 0.0, 4.0, 1.0), UCB(gp, 1.0, 2.0, 1.0)
    X = rng.random((40, 1))
    best = float(np.median(top(X)))
    chooser = _Promising(acquisition, top, best, 10.0)
    value, grad = chooser.value_and_grad(X)
    a, da = acquisition.value_and_grad(X)
    t, dt = top.value_and_grad(X)
    short = t < best
    assert 0 < short.sum() < X.shape[0]
    np.testing.assert_allclose(value, a - 10.0 * np.maximum(best - t, 0.0), rtol=1e-12)
    np.testing.assert_allclose(grad, da + 10.0 * short[:, None] * dt, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(chooser(X), value, rtol=1e-12)
    with pytest.raises(ValueError, match="share"):
        _Promising(acquisition, UCB(gp, 1.0, 2.0, 0.5), best, 10.0)


def test_smoothed_promising_penalty_is_the_softplus_of_the_shortfall_with_its_gradient() -> None:
    # with smoothing, the shortfall max(best - top, 0) becomes tau log(1 + exp((best - top) /
    # tau)), tau = smoothing * y scale: close to the kink far from it, smooth across it, and
    # its gradient the logistic weight of the top UCB's
    from optuna_cmfbo.core.acquisition import UCB

    rng = np.random.default_rng(6)
    gp = _gp_with_data_at([0.0, 1.0])
    acquisition, top = UCB(gp, 0.0, 4.0, 1.0), UCB(gp, 1.0, 2.0, 1.0)
    X = rng.random((40, 1))
    best = float(np.median(top(X)))
    smooth = _Promising(acquisition, top, best, 10.0, 0.01)
    tau = 0.01 * gp.y_scale
    a, da = acquisition.value_and_grad(X)
    t, dt = top.value_and_grad(X)
    value, grad = smooth.value_and_grad(X)
    shortfall = tau * np.log1p(np.exp((best - t) / tau))
    np.testing.assert_allclose(value, a - 10.0 * shortfall, rtol=1e-10)
    np.testing.assert_allclose(smooth(X), value, rtol=1e-12)
    weight = 1.0 / (1.0 + np.exp(-(best - t) / tau))
    np.testing.assert_allclose(grad, da + 10.0 * weight[:, None] * dt, rtol=1e-9, atol=1e-12)
    # within tau log 2 of the kinked penalty everywhere, the same far from the kink
    kinked = _Promising(acquisition, top, best, 10.0)(X)
    assert np.all(np.abs(value - kinked) <= 10.0 * tau * np.log(2.0) + 1e-12)
    far = np.abs(best - t) > 20 * tau
    assert far.any()
    np.testing.assert_allclose(value[far], kinked[far], rtol=1e-7, atol=1e-9 * gp.y_scale)
    # the gradient against central differences of the value, points off the kink included
    h = 1e-6
    numeric = (smooth(X + h) - smooth(X - h)) / (2 * h)
    inside = (X[:, 0] > h) & (X[:, 0] < 1 - h)
    np.testing.assert_allclose(grad[inside, 0], numeric[inside], rtol=1e-4, atol=1e-6)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="smoothing"):
            _Promising(acquisition, top, best, 10.0, bad)


def test_promising_offset_moves_the_softplus_bend_to_a_shortfall_of_offset_widths() -> None:
    # offset c: tau log(1 + exp((best - top) / tau - c)); where UCB reaches the best the
    # penalty is 10 tau log(1 + e^-c) and its slope 10 sigmoid(-c), both small for c = 3;
    # gradient as before with the shifted logistic weight
    from optuna_cmfbo.core.acquisition import UCB

    rng = np.random.default_rng(7)
    gp = _gp_with_data_at([0.0, 1.0])
    acquisition, top = UCB(gp, 0.0, 4.0, 1.0), UCB(gp, 1.0, 2.0, 1.0)
    X = rng.random((40, 1))
    best = float(np.median(top(X)))
    tau = 0.05 * gp.y_scale
    shifted = _Promising(acquisition, top, best, 10.0, 0.05, 3.0)
    a, da = acquisition.value_and_grad(X)
    t, dt = top.value_and_grad(X)
    value, grad = shifted.value_and_grad(X)
    np.testing.assert_allclose(
        value, a - 10.0 * tau * np.log1p(np.exp((best - t) / tau - 3.0)), rtol=1e-10
    )
    weight = 1.0 / (1.0 + np.exp(-((best - t) / tau - 3.0)))
    np.testing.assert_allclose(grad, da + 10.0 * weight[:, None] * dt, rtol=1e-9, atol=1e-12)
    # at the boundary best = top: a twentieth of the unshifted softplus's penalty
    at = _Promising(acquisition, top, float(t[0]), 10.0, 0.05, 3.0)
    plain = _Promising(acquisition, top, float(t[0]), 10.0, 0.05)
    penalty = a[0] - at(X[:1])[0]
    np.testing.assert_allclose(penalty, 10.0 * tau * np.log1p(np.exp(-3.0)), rtol=1e-9)
    assert penalty < (a[0] - plain(X[:1])[0]) / 14
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="offset"):
            _Promising(acquisition, top, best, 10.0, 0.05, bad)
    with pytest.raises(ValueError, match="promising_offset"):
        _run(
            _gp_best_seen_below_z_max(0.9),
            0.01,
            beta=1.0,
            promising_start="observed",
            promising_smoothing=0.05,
            promising_offset=float("nan"),
        )


def test_promising_smoothing_is_checked_and_zero_keeps_the_kinked_penalty() -> None:
    gp = _gp_best_seen_below_z_max(0.9)
    epsilon = 0.02 * gp.y_range
    with pytest.raises(ValueError, match="promising_smoothing"):
        _run(gp, epsilon, beta=1.0, promising_start="observed", promising_smoothing=-1.0)
    kinked = _run(gp, epsilon, beta=1.0, promising_start="observed")
    zero = _run(gp, epsilon, beta=1.0, promising_start="observed", promising_smoothing=0.0)
    np.testing.assert_array_equal(kinked.x, zero.x)
    assert kinked.z == zero.z


def _gp_2d() -> FidelityGP:
    """A 2-D GP with data at z = 0 (a broad bump) and a few points at z = 1."""
    rng = np.random.default_rng(11)
    X = rng.random((30, 2))
    z = np.concatenate([np.zeros(24), np.ones(6)])
    y = np.exp(-4 * np.sum((X - 0.6) ** 2, axis=1)) + 0.1 * z * X[:, 0]
    gp = FidelityGP(2)
    gp.set_hyperparameters(GPHyperparameters(np.array([0.3, 0.3]), 0.5, 1.0, 1e-4))
    gp.fit(X, z, y, optimize=False)
    return gp


def test_the_constrained_z_min_step_reaches_the_kinked_penalty_s_optimum_or_beyond() -> None:
    # promising_method="constraint": SLSQP from each start on max a(x) s.t. UCB(x, 1) >= best
    # finds a penalised value at least L-BFGS-B's on the kinked penalty from the same starts,
    # at a point that meets the constraint; here the constraint binds (a's own maximum
    # violates it), so the optimum lies on UCB(x, 1) = best
    from optuna_cmfbo.core.acquisition import UCB

    gp = _gp_2d()
    acquisition, top = UCB(gp, 0.0, 4.0, 1.0), UCB(gp, 1.0, 1.0, 1.0)
    grid = np.stack(np.meshgrid(np.linspace(0, 1, 41), np.linspace(0, 1, 41)), -1).reshape(-1, 2)
    free = grid[int(np.argmax(acquisition(grid)))]
    best = float(top(free[None, :])[0]) + 0.05 * gp.y_scale
    chooser = _Promising(acquisition, top, best, 10.0)
    assert (top(grid) >= best).any()  # feasible somewhere
    starts = np.random.default_rng(3).random((6, 2))
    x_kink, v_kink = maximize(chooser, starts)
    x_con, v_con = _maximize_promising(chooser, starts, max_iters=100, fixed=None)
    assert v_con >= v_kink - 1e-9 * gp.y_scale
    assert v_con == pytest.approx(float(chooser(x_con[None, :])[0]))
    t_con = float(top(x_con[None, :])[0])
    assert t_con >= best - 1e-6 * gp.y_scale
    assert t_con == pytest.approx(best, abs=1e-4 * gp.y_scale)  # on the constraint
    # a fixed coordinate keeps every start's value
    fixed = np.array([False, True])
    x_fixed, _ = _maximize_promising(chooser, starts, max_iters=100, fixed=fixed)
    assert np.any(np.isclose(x_fixed[1], starts[:, 1], rtol=0, atol=1e-12))


def test_promising_method_is_checked_and_the_constraint_gives_algorithm_1_s_rule() -> None:
    gp = _gp_best_seen_below_z_max(0.9)
    epsilon = 0.02 * gp.y_range
    with pytest.raises(ValueError, match="promising_method"):
        _run(gp, epsilon, beta=1.0, promising_start="observed", promising_method="slsqp")
    with pytest.raises(ValueError, match="promising_smoothing"):
        _run(
            gp,
            epsilon,
            beta=1.0,
            promising_start="observed",
            promising_method="constraint",
            promising_smoothing=0.05,
        )
    result = _run(gp, epsilon, beta=1.0, promising_start="observed", promising_method="constraint")
    _assert_rule_holds(gp, result, epsilon)


def test_snap_to_z_max_sends_a_step_that_lands_near_z_max_to_z_max() -> None:
    from optuna_cmfbo.core.progressive import _raised

    assert _raised(0.3, 0.5, 1.0) == pytest.approx(0.8)
    assert _raised(0.3, 0.5, 1.0, snap=0.5) == 1.0  # 0.2 below z_max: less than half a step
    assert _raised(0.2, 0.5, 1.0, snap=0.5) == pytest.approx(0.7)  # 0.3: kept
    gp = _gp_with_data_at([0.0, 0.45])  # known at 0 and 0.45; the next step lands at 0.9
    epsilon = 0.1 * gp.y_range
    stop = _run(gp, epsilon, alpha=0.45)
    assert stop.z == pytest.approx(0.9) and stop.z_path == pytest.approx([0.0, 0.45, 0.9])
    snapped = _run(gp, epsilon, alpha=0.45, snap_to_z_max=True)
    assert snapped.z == 1.0 and snapped.z_path == pytest.approx([0.0, 0.45, 1.0])
