"""Tests for optuna_cmfbo.single_fidelity: a single-fidelity sampler run at z_max."""

from __future__ import annotations

import optuna
import pytest

from optuna_cmfbo.single_fidelity import FixedFidelitySampler

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _objective(trial: optuna.Trial) -> float:
    z = trial.suggest_float("z", 0.0, 2.0)
    x = trial.suggest_float("x", -1.0, 1.0)
    y = trial.suggest_int("n", 1, 4)
    return -(x**2) - 0.1 * y + z


@pytest.mark.parametrize(
    "make",
    [
        lambda: optuna.samplers.TPESampler(seed=0, n_startup_trials=3),
        lambda: optuna.samplers.TPESampler(seed=0, n_startup_trials=3, multivariate=True),
        lambda: optuna.samplers.GPSampler(seed=0, n_startup_trials=3),
        lambda: optuna.samplers.RandomSampler(seed=0),
    ],
)
def test_every_trial_runs_at_the_upper_bound(make: object) -> None:
    base = make()  # type: ignore[operator]
    study = optuna.create_study(direction="maximize", sampler=FixedFidelitySampler(base))
    study.optimize(_objective, n_trials=8)
    assert {t.params["z"] for t in study.trials} == {2.0}
    assert len({t.params["x"] for t in study.trials}) >= 6  # the other parameters still searched


def test_the_wrapped_sampler_never_sees_the_fidelity_in_its_relative_space() -> None:
    seen: list[set[str]] = []

    class Spy(optuna.samplers.RandomSampler):
        def sample_relative(self, study, trial, search_space):  # type: ignore[no-untyped-def]
            seen.append(set(search_space))
            return super().sample_relative(study, trial, search_space)

        def infer_relative_search_space(self, study, trial):  # type: ignore[no-untyped-def]
            return optuna.search_space.intersection_search_space(
                study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            )

    study = optuna.create_study(sampler=FixedFidelitySampler(Spy(seed=1)))
    study.optimize(_objective, n_trials=4)
    assert seen and all("z" not in space for space in seen)
    assert {"x", "n"} <= seen[-1]


def test_an_int_fidelity_and_bad_arguments() -> None:
    study = optuna.create_study(sampler=FixedFidelitySampler(optuna.samplers.RandomSampler()))
    study.optimize(lambda t: float(t.suggest_int("z", 1, 7, step=2)), n_trials=2)
    assert {t.params["z"] for t in study.trials} == {7}
    with pytest.raises(ValueError, match="sampler"):
        FixedFidelitySampler("tpe")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fidelity_param"):
        FixedFidelitySampler(optuna.samplers.RandomSampler(), fidelity_param="")
    categorical = optuna.create_study(sampler=FixedFidelitySampler(optuna.samplers.RandomSampler()))
    with pytest.raises(ValueError, match="float or int"):
        categorical.optimize(lambda t: float(t.suggest_categorical("z", [0, 1])), n_trials=1)
