"""Tests for optuna_cmfbo.pruner: percentile pruning among trials at the same fidelity."""

from __future__ import annotations

import math

import optuna
import pytest
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.trial import create_trial

from optuna_cmfbo.pruner import FidelityAwarePruner

optuna.logging.set_verbosity(optuna.logging.WARNING)

Z = FloatDistribution(0.0, 2.0)  # any range: normalised to [0, 1]
X = FloatDistribution(0.0, 1.0)


def _add(study: optuna.Study, z: float | None, curve: list[float]) -> None:
    params: dict[str, float] = {"x": 0.5}
    dists: dict[str, BaseDistribution] = {"x": X}
    if z is not None:
        params["z"], dists["z"] = z, Z
    study.add_trial(
        create_trial(
            params=params,
            distributions=dists,
            value=curve[-1],
            intermediate_values=dict(enumerate(curve)),
        )
    )


def _running(study: optuna.Study, z: float | None, curve: list[float]) -> optuna.Trial:
    trial = study.ask({"x": X})
    if z is not None:  # the fidelity a sampler would have chosen
        study._storage.set_trial_param(trial._trial_id, "z", z, Z)
        trial._cached_frozen_trial.params["z"] = z
        trial._cached_frozen_trial.distributions["z"] = Z
    for step, value in enumerate(curve):
        trial.report(value, step)
    return trial


def _mixed_fidelity_study(pruner: optuna.pruners.BasePruner) -> optuna.Study:
    """Easy tasks (z=0) score about 10, the original task (z=2) about 1."""
    study = optuna.create_study(direction="maximize", pruner=pruner)
    for level in (9.0, 10.0, 11.0, 10.5):
        _add(study, 0.0, [level - 1, level])
    for level in (0.8, 1.0, 1.2):
        _add(study, 2.0, [level - 0.5, level])
    return study


def test_median_pruner_is_fooled_by_the_fidelity_shift_but_this_one_is_not() -> None:
    curve = [0.6, 1.1]  # a good trial at z_max (above the z_max median of 1.0 at step 1)
    median = _mixed_fidelity_study(optuna.pruners.MedianPruner(n_startup_trials=1))
    assert _running(median, 2.0, curve).should_prune()  # compared with the easy tasks

    aware = _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=1))
    assert not _running(aware, 2.0, curve).should_prune()


def test_prunes_a_trial_worse_than_its_peers_at_the_same_fidelity() -> None:
    study = _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=1))
    assert _running(study, 2.0, [0.1, 0.2]).should_prune()
    assert _running(study, 0.0, [5.0, 6.0]).should_prune()
    assert not _running(study, 0.0, [10.0, 10.9]).should_prune()


def test_tolerance_chooses_the_peers() -> None:
    study = _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=1))
    # z = 1.98 of [0, 2] is 0.99 normalised: within the default tolerance 0.05 of z_max.
    near = _running(study, 1.98, [0.1, 0.2])
    assert near.should_prune()
    strict = FidelityAwarePruner(n_startup_trials=1, fidelity_tolerance=0.0)
    assert strict.peers(study, study._storage.get_trial(near._trial_id)) == []


def test_startup_warmup_and_min_trials() -> None:
    bad = [0.1, 0.2, 0.3]
    assert not _running(
        _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=4)), 2.0, bad
    ).should_prune()  # only 3 peers at z_max
    assert not _running(
        _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=1, n_warmup_steps=5)), 2.0, bad
    ).should_prune()
    assert not _running(
        _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=1, n_min_trials=4)), 2.0, bad
    ).should_prune()  # no peer reported step 2 anyway


def test_interval_steps_checks_only_on_the_grid() -> None:
    pruner = FidelityAwarePruner(n_startup_trials=1, interval_steps=2)
    study = _mixed_fidelity_study(pruner)
    assert not _running(study, 2.0, [0.1, 0.2]).should_prune()  # step 1 is off the grid
    assert _running(study, 2.0, [0.1]).should_prune()  # step 0 is on it


def test_minimize_direction() -> None:
    study = optuna.create_study(
        direction="minimize", pruner=FidelityAwarePruner(n_startup_trials=1)
    )
    for level in (1.0, 2.0, 3.0):
        _add(study, 2.0, [level])
    assert _running(study, 2.0, [2.5]).should_prune()
    assert not _running(study, 2.0, [1.5]).should_prune()


def test_trials_without_fidelity_compare_among_themselves() -> None:
    study = optuna.create_study(
        direction="maximize", pruner=FidelityAwarePruner(n_startup_trials=1)
    )
    for level in (1.0, 2.0, 3.0):
        _add(study, None, [level])
    _add(study, 1.0, [100.0])  # a fidelity trial is no peer of a trial without one
    assert _running(study, None, [1.5]).should_prune()
    assert not _running(study, None, [2.5]).should_prune()


def test_all_nan_reports_are_pruned() -> None:
    study = _mixed_fidelity_study(FidelityAwarePruner(n_startup_trials=1))
    assert _running(study, 2.0, [math.nan]).should_prune()


def test_inside_optimize_with_a_shifting_objective() -> None:
    pruner = FidelityAwarePruner(n_startup_trials=2, percentile=50.0)
    study = optuna.create_study(
        direction="maximize", pruner=pruner, sampler=optuna.samplers.RandomSampler(seed=3)
    )

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0, step=1.0)  # two fidelities, values 10x apart
        x = trial.suggest_float("x", 0.0, 1.0)
        for step in range(3):
            value = (10.0 if z == 0.0 else 1.0) * x * (step + 1)
            trial.report(value, step)
            if trial.should_prune():
                raise optuna.TrialPruned()
        return value

    study.optimize(objective, n_trials=30)
    pruned = [t for t in study.trials if t.state == optuna.trial.TrialState.PRUNED]
    assert pruned, "a median pruner should prune some trials"
    complete_hard = [t for t in study.trials if t.state.name == "COMPLETE" and t.params["z"] == 1.0]
    assert complete_hard, "trials at the hard fidelity must not all be pruned by the easy ones"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"percentile": 101.0},
        {"n_startup_trials": -1},
        {"n_warmup_steps": -1},
        {"interval_steps": 0},
        {"n_min_trials": 0},
        {"fidelity_tolerance": -0.1},
        {"step_tolerance": 1.0},
        {"margin": -1.0},
    ],
)
def test_bad_arguments(kwargs: dict[str, float]) -> None:
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=name):
        FidelityAwarePruner(**kwargs)  # type: ignore[arg-type]


# Learning curves as the RL objectives report them: the step is the trial's training samples.
BATCH = 2048


def _curve_trial(
    study: optuna.Study, z: float, values: list[float], *, warm: bool = False, offset: int = 0
) -> None:
    attrs = {"warm_start_trial": 0} if warm else {}
    study.add_trial(
        create_trial(
            params={"x": 0.5, "z": z},
            distributions={"x": X, "z": Z},
            value=values[-1],
            intermediate_values={BATCH * (i + 1) + offset: v for i, v in enumerate(values)},
            user_attrs=attrs,
        )
    )


def _running_curve(
    study: optuna.Study, z: float, values: list[float], *, warm: bool = False, offset: int = 0
) -> optuna.Trial:
    trial = study.ask({"x": X})
    study._storage.set_trial_param(trial._trial_id, "z", z, Z)
    trial._cached_frozen_trial.params["z"] = z
    trial._cached_frozen_trial.distributions["z"] = Z
    if warm:
        trial.set_user_attr("warm_start_trial", 0)
    for i, value in enumerate(values):
        trial.report(value, BATCH * (i + 1) + offset)
    return trial


def _peers(pruner: FidelityAwarePruner) -> optuna.Study:
    """Three peers at z = 1 (raw 2.0) learning to about 0.5, three at z = 0 learning to 0.9."""
    study = optuna.create_study(direction="maximize", pruner=pruner)
    for top in (0.45, 0.5, 0.55):
        _curve_trial(study, 2.0, [0.1, 0.3, top])
    for top in (0.85, 0.9, 0.95):
        _curve_trial(study, 0.0, [0.5, 0.8, top])
    return study


def test_a_dominated_curve_at_the_same_z_and_samples_is_pruned() -> None:
    pruner = FidelityAwarePruner(n_startup_trials=3, percentile=75.0)
    assert _running_curve(_peers(pruner), 2.0, [0.05, 0.1]).should_prune()
    assert not _running_curve(_peers(pruner), 2.0, [0.1, 0.35]).should_prune()  # keeps up
    # The same curve at z = 0 is far below its peers there: pruned.
    assert _running_curve(_peers(pruner), 0.0, [0.1, 0.35]).should_prune()


def test_curves_at_another_z_are_never_compared() -> None:
    pruner = FidelityAwarePruner(n_startup_trials=1, percentile=75.0)
    study = _peers(pruner)
    # z = 0.5 (raw 1.0): no peer within the tolerance, so even a flat curve is not pruned,
    # however far below the z = 0 and z = 1 curves it lies.
    trial = _running_curve(study, 1.0, [0.0, 0.0, 0.0])
    assert not trial.should_prune()
    assert pruner.peers(study, study._storage.get_trial(trial._trial_id)) == []


def test_peers_count_only_at_about_the_same_samples() -> None:
    exact = FidelityAwarePruner(n_startup_trials=3, percentile=75.0)
    # Reported 100 samples off the peers' grid: with step_tolerance 0 no peer has the step.
    assert not _running_curve(_peers(exact), 2.0, [0.05, 0.1], offset=100).should_prune()
    near = FidelityAwarePruner(n_startup_trials=3, percentile=75.0, step_tolerance=0.1)
    assert _running_curve(_peers(near), 2.0, [0.05, 0.1], offset=100).should_prune()
    # Beyond every peer's curve (more samples than they trained): nothing to compare with.
    late = _running_curve(_peers(near), 2.0, [0.0, 0.0, 0.0, 0.0, 0.0])
    assert not late.should_prune()


def test_warm_started_curves_compare_with_warm_started_peers() -> None:
    pruner = FidelityAwarePruner(n_startup_trials=1, percentile=75.0, match_warm_start=True)
    study = _peers(pruner)
    _curve_trial(study, 2.0, [0.6, 0.7, 0.8], warm=True)  # a transferred policy starts high
    # From scratch: compared with the from-scratch peers only, and keeping up with them.
    assert not _running_curve(study, 2.0, [0.1, 0.35]).should_prune()
    # Warm-started but far below the warm-started peer: pruned.
    assert _running_curve(study, 2.0, [0.2, 0.3], warm=True).should_prune()
    mixed = _peers(FidelityAwarePruner(n_startup_trials=1, percentile=50.0))
    for _ in range(3):
        _curve_trial(mixed, 2.0, [0.6, 0.7, 0.8], warm=True)
    # Without matching, the warm-started curves raise the bar for a from-scratch trial.
    assert _running_curve(mixed, 2.0, [0.1, 0.32]).should_prune()


def test_margin_spares_a_curve_only_slightly_below() -> None:
    plain = FidelityAwarePruner(n_startup_trials=3, percentile=75.0)
    assert _running_curve(_peers(plain), 2.0, [0.1, 0.2]).should_prune()
    lenient = FidelityAwarePruner(n_startup_trials=3, percentile=75.0, margin=0.1)
    assert not _running_curve(_peers(lenient), 2.0, [0.1, 0.2]).should_prune()
    assert _running_curve(_peers(lenient), 2.0, [0.05, 0.1]).should_prune()
