"""Tests for optuna_cmfbo/peers/mfkg.py: BoTorch's MFKG as an Optuna sampler (the peers extra)."""

from __future__ import annotations

import subprocess
import sys
from typing import Any, Literal

import numpy as np
import optuna
import pytest

from optuna_cmfbo import race
from optuna_cmfbo.attributes import COST
from optuna_cmfbo.peers import MFKGSampler
from optuna_cmfbo.test_functions import get_function

optuna.logging.set_verbosity(optuna.logging.WARNING)

# Tiny sizes: the test checks the protocol, not MFKG's quality.
TINY: dict[str, Any] = {
    "num_fantasies": 2,
    "num_restarts": 1,
    "raw_samples": 8,
    "maxiter": 5,
    "fit_maxiter": 20,
}


def _study(
    seed: int, n_trials: int, direction: Literal["minimize", "maximize"] = "maximize"
) -> optuna.Study:
    f = get_function("misleading")
    sampler = MFKGSampler(
        seed=seed, fidelity_cost=f.cost, n_startup_trials=3, recommend_every=2, **TINY
    )
    study = optuna.create_study(direction=direction, sampler=sampler)
    objective = f.make_objective()
    if direction == "minimize":
        study.optimize(lambda t: -objective(t), n_trials=n_trials)
    else:
        study.optimize(objective, n_trials=n_trials)
    return study


def test_runs_on_a_2d_function_and_queries_z_max_at_the_recommendation_steps() -> None:
    f = get_function("misleading")
    study = _study(seed=0, n_trials=8)
    trials = study.trials
    assert len(trials) == 8 and all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    for t in trials:
        assert 0.0 <= t.params["z"] <= 1.0
        for name, (lo, hi) in zip(f.param_names, f.bounds, strict=True):
            assert lo <= t.params[name] <= hi
        assert t.user_attrs[COST] == pytest.approx(f.cost(t.params["z"])[0])
    # Startup trials 0-2; model trials 3-7, every 2nd of which (4, 6) is the recommendation.
    z = [t.params["z"] for t in trials]
    assert z[4] == 1.0 and z[6] == 1.0
    assert all(z[i] < 1.0 for i in (3, 5, 7))  # MFKG itself prefers cheaper fidelities here
    assert len({round(v, 12) for v in z[:3]}) == 3  # random startup fidelities


@pytest.fixture(scope="module")
def seeded() -> list[dict[str, float]]:
    return [t.params for t in _study(seed=1, n_trials=5).trials]


def test_same_seed_same_trials(seeded: list[dict[str, float]]) -> None:
    assert [t.params for t in _study(seed=1, n_trials=5).trials] == seeded


def test_minimize_sees_the_negated_values(seeded: list[dict[str, float]]) -> None:
    # Minimising -f is maximising f: the same seed gives the same trials.
    minimized = _study(seed=1, n_trials=5, direction="minimize")
    assert [t.params for t in minimized.trials] == seeded
    assert minimized.trials[4].params["z"] == 1.0  # the recommendation step


def test_cost_model_follows_the_function_cost() -> None:
    import torch

    f = get_function("curriculum")
    sampler = MFKGSampler(fidelity_cost=f.cost, **TINY)
    model = sampler._cost_model([], optuna.distributions.FloatDistribution(0.0, 1.0), d=3)
    u = torch.linspace(0, 1, 11, dtype=torch.double)
    X = torch.zeros(11, 1, 4, dtype=torch.double)
    X[..., 3] = u[:, None]
    cost = model(X).detach().numpy().reshape(-1)
    np.testing.assert_allclose(cost, f.cost(u.numpy()), atol=1e-9)
    # Learnt from the trials' cost attribute when no cost function is given.
    learnt = MFKGSampler(**TINY)._cost_model(
        [(z, float(f.cost(z)[0])) for z in (0.0, 0.3, 0.6, 1.0)],
        optuna.distributions.FloatDistribution(0.0, 1.0),
        d=3,
    )
    np.testing.assert_allclose(learnt(X).detach().numpy().reshape(-1), f.cost(u.numpy()), atol=1e-9)


def test_race_knows_mfkg_and_keeps_it_out_of_the_default_set() -> None:
    assert "mfkg" in race.SAMPLERS and "mfkg" not in race.DEFAULT_SAMPLERS
    sampler = race.make_sampler("mfkg", 3, cost=get_function("partial").cost)
    assert isinstance(sampler, MFKGSampler)


def test_importing_the_package_does_not_import_botorch() -> None:
    code = "import sys, optuna_cmfbo, optuna_cmfbo.peers; sys.exit('botorch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_fantasies": 0}, "num_fantasies=0"),
        ({"recommend_every": 0}, "recommend_every=0"),
        ({"n_startup_trials": 1.5}, "n_startup_trials=1.5"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MFKGSampler(**kwargs)


def test_a_failed_knowledge_gradient_step_queries_the_recommendation(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # A NotPSDError of a fantasy model's Cholesky ended 4 of 10 race runs on `curriculum`;
    # the sampler now logs it and queries the posterior-mean argmax at z_max instead.
    import botorch.acquisition
    from linear_operator.utils.errors import NotPSDError

    class Failing:
        def __init__(self, *args: object, **kwargs: object) -> None:
            raise NotPSDError("Matrix not positive definite after repeatedly adding jitter")

    monkeypatch.setattr(botorch.acquisition, "qMultiFidelityKnowledgeGradient", Failing)
    with caplog.at_level("WARNING", logger="optuna_cmfbo.peers.mfkg"):
        study = _study(seed=0, n_trials=5)
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    assert [t.params["z"] for t in study.trials[3:]] == [1.0, 1.0]
    assert "knowledge-gradient step failed" in caplog.text
