"""Tests for optuna_cmfbo.baselines: GPUCBSampler and BOCASampler."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import optuna
import pytest
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.samplers import BaseSampler
from optuna.testing.pytest_samplers import (
    BasicSamplerTestCase,
    RelativeSamplerTestCase,
    SingleOnlySamplerTestCase,
)
from optuna.trial import create_trial

from optuna_cmfbo import attributes as attrs
from optuna_cmfbo.baselines import BOCASampler, GPUCBSampler
from optuna_cmfbo.core.boca import ThresholdAdapter

optuna.logging.set_verbosity(optuna.logging.WARNING)

FAST: dict[str, Any] = {"n_starts": 2, "n_candidates": 128}


def objective_with_cost(trial: optuna.Trial) -> float:
    """f(x, z): optimum near x = 0.35 at every z; the cost grows steeply with z."""
    z = trial.suggest_float("z", 0.0, 1.0)
    x = trial.suggest_float("x", 0.0, 1.0)
    trial.set_user_attr(attrs.COST, 10.0 * np.exp(3.0 * z))
    return float(-((x - 0.35) ** 2) + 0.05 * z)


def _gpucb() -> BaseSampler:
    return GPUCBSampler(seed=0, n_startup_trials=1, **FAST)


def _boca() -> BaseSampler:
    return BOCASampler(seed=0, n_startup_trials=1, **FAST)


# ---------------------------------------------------------------- Optuna's contract tests
class TestGPUCBBasic(BasicSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _gpucb


class TestGPUCBRelative(RelativeSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _gpucb


class TestGPUCBSingleOnly(SingleOnlySamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _gpucb


class TestBOCABasic(BasicSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _boca


class TestBOCARelative(RelativeSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _boca


class TestBOCASingleOnly(SingleOnlySamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _boca


# ---------------------------------------------------------------- GP-UCB
def test_gpucb_queries_every_trial_at_z_max() -> None:
    study = optuna.create_study(
        direction="maximize", sampler=GPUCBSampler(seed=0, n_startup_trials=3, **FAST)
    )
    study.optimize(objective_with_cost, n_trials=10)
    assert all(t.params["z"] == 1.0 for t in study.trials)
    assert [t.user_attrs[attrs.PHASE] for t in study.trials] == ["startup"] * 3 + ["gp-ucb"] * 7
    assert all(t.user_attrs[attrs.Z] == 1.0 for t in study.trials)
    assert all(t.user_attrs[attrs.Z_PATH] == [1.0] for t in study.trials[3:])
    assert all(attrs.WARM_START_TRIAL not in t.user_attrs for t in study.trials)  # no transfer
    assert study.best_params["x"] == pytest.approx(0.35, abs=0.1)


def test_gpucb_same_seed_same_sequence() -> None:
    def run() -> list[float]:
        study = optuna.create_study(
            direction="maximize", sampler=GPUCBSampler(seed=4, n_startup_trials=2, **FAST)
        )
        study.optimize(objective_with_cost, n_trials=5)
        return [t.params["x"] for t in study.trials]

    assert run() == run()


@pytest.mark.parametrize("value", [0.0, -1.0, float("inf"), float("nan")])
def test_gpucb_bad_flat_lengthscale(value: float) -> None:
    with pytest.raises(ValueError, match="flat_lengthscale"):
        GPUCBSampler(flat_lengthscale=value)


def test_gpucb_does_not_optimise_a_coordinate_that_does_not_matter(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import optuna_cmfbo._gp_sampler as gp_sampler

    masks: list[list[bool] | None] = []
    original = gp_sampler.optimize_acquisition

    def spy(acquisition: Any, **kwargs: Any) -> Any:
        fixed = kwargs.get("fixed")
        masks.append(None if fixed is None else [bool(v) for v in fixed])
        return original(acquisition, **kwargs)

    def objective(trial: optuna.Trial) -> float:
        trial.suggest_float("w", 0.0, 1.0)  # no effect: its length scale is fitted long
        x = trial.suggest_float("x", 0.0, 1.0)
        trial.suggest_float("z", 0.0, 1.0)
        return float(np.exp(-((x - 0.35) ** 2) / 0.02))

    monkeypatch.setattr(gp_sampler, "optimize_acquisition", spy)
    for flat in (None, 1.5):
        masks.clear()
        sampler = GPUCBSampler(seed=0, n_startup_trials=4, flat_lengthscale=flat, **FAST)
        study = optuna.create_study(direction="maximize", sampler=sampler)
        study.optimize(objective, n_trials=12)
        assert len(masks) >= 8  # one per GP trial, more where a proposal repeated a trial
        if flat is None:
            assert all(m is None for m in masks)
        else:  # w (the GP's first column) once its length scale is > 1.5, x never
            assert [True, False] in masks
            assert all(m in (None, [True, False]) for m in masks)


# ---------------------------------------------------------------- BOCA
def test_boca_uses_grid_fidelities_and_learns_the_cost_model() -> None:
    sampler = BOCASampler(seed=0, n_startup_trials=3, n_fidelities=11, **FAST)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(objective_with_cost, n_trials=12)
    zs = [t.params["z"] for t in study.trials]
    assert zs[:3] == [0.0, 0.0, 0.0]  # startup at z_min
    grid = np.linspace(0.0, 1.0, 11)
    assert all(np.min(np.abs(grid - z)) < 1e-9 for z in zs)
    # Right after the startup only z_min has a cost: a flat cost model sends BOCA to z_max.
    assert zs[3] == 1.0
    assert all(t.user_attrs[attrs.PHASE] == "boca" for t in study.trials[3:])
    model = sampler.cost_model(study)
    np.testing.assert_allclose(model.predict(np.array([0.0, 1.0])), [10.0, 10.0 * np.e**3])


def test_boca_without_costs_warns_and_stays_at_z_max(caplog: pytest.LogCaptureFixture) -> None:
    def no_cost(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        return -((trial.suggest_float("x", 0.0, 1.0) - 0.5) ** 2) + z

    study = optuna.create_study(
        direction="maximize", sampler=BOCASampler(seed=0, n_startup_trials=2, **FAST)
    )
    with caplog.at_level(logging.WARNING, logger="optuna_cmfbo.baselines"):
        study.optimize(no_cost, n_trials=5)
    assert "learns its cost model from the 'cost' user attribute" in caplog.text
    assert [t.params["z"] for t in study.trials] == [0.0, 0.0, 1.0, 1.0, 1.0]


def _boca_history(z_values: list[float]) -> optuna.Study:
    study = optuna.create_study(direction="maximize")
    dists: dict[str, BaseDistribution] = {
        "z": FloatDistribution(0.0, 1.0),
        "x": FloatDistribution(0.0, 1.0),
    }
    for i, z in enumerate(z_values):
        study.add_trial(
            create_trial(
                params={"z": z, "x": 0.1 * (i % 10)},
                distributions=dists,
                value=float(i),
                user_attrs={attrs.PHASE: "boca", attrs.Z: z, attrs.COST: 1.0 + z},
            )
        )
    return study


def test_boca_threshold_is_replayed_from_the_history() -> None:
    history = [1.0] * 12 + [0.2] * 3
    study = _boca_history(history)
    expected = ThresholdAdapter(initial=0.01)
    for z in history:
        expected.update(z == 1.0)
    # Any sampler instance (another worker, a resumed process) reads the same coefficient.
    for seed in (0, 1):
        assert BOCASampler(seed=seed).threshold_adapter(study).coefficient == pytest.approx(
            expected.coefficient
        )
    assert expected.coefficient < 0.01  # mostly z_max: the threshold was lowered


def test_boca_resumed_study_continues_the_adaptation() -> None:
    history = [0.0, 0.1, 0.2, 0.1]  # few z_max queries: the coefficient grew
    study = _boca_history(history)
    sampler = BOCASampler(seed=0, n_startup_trials=2, **FAST)
    assert sampler.threshold_adapter(study).coefficient > 0.01
    study.sampler = sampler
    study.optimize(objective_with_cost, n_trials=1)
    new_z = study.trials[-1].user_attrs[attrs.Z]
    expected = ThresholdAdapter(initial=0.01)
    for z in [*history, new_z]:
        expected.update(z == 1.0)
    assert sampler.threshold_adapter(study).coefficient == pytest.approx(expected.coefficient)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"q": -0.5}, "q"),
        ({"threshold_coefficient": 0.0}, "threshold_coefficient"),
        ({"n_fidelities": 1}, "n_fidelities"),
        ({"n_startup_trials": -2}, "n_startup_trials"),
    ],
)
def test_boca_bad_arguments(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        BOCASampler(**kwargs)
