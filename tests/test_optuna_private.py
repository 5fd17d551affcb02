"""Tests for optuna_cmfbo/_optuna_private.py: each private call does what the package relies on.

They run at both ends of the supported Optuna range in CI (.ci/run), which is what they guard.
"""

from __future__ import annotations

from pathlib import Path

import optuna
import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from optuna_cmfbo import _optuna_private

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _study(storage: str | optuna.storages.BaseStorage | None = None) -> optuna.Study:
    study = optuna.create_study(storage=storage)
    study.optimize(lambda t: t.suggest_float("x", 0.0, 1.0), n_trials=3)
    return study


def test_cached_trials_are_the_study_trials() -> None:
    study = _study()
    study.enqueue_trial({"x": 0.5})
    study.ask()
    cached = _optuna_private.cached_trials(study)
    assert [t.number for t in cached] == [t.number for t in study.get_trials(deepcopy=False)]
    complete = _optuna_private.cached_trials(study, states=(TrialState.COMPLETE,))
    assert [t.number for t in complete] == [0, 1, 2]


@pytest.mark.parametrize(
    ("distribution", "inside", "outside"),
    [
        (FloatDistribution(0.0, 1.0), 0.25, 1.5),
        (FloatDistribution(0.0, 1.0, step=0.25), 0.75, 0.3),
        (FloatDistribution(1e-3, 1.0, log=True), 0.01, 2.0),
        (IntDistribution(1, 9, step=2), 5, 4),
        (CategoricalDistribution(["a", "b"]), "b", "c"),
    ],
)
def test_contains(
    distribution: optuna.distributions.BaseDistribution, inside: object, outside: object
) -> None:
    assert _optuna_private.contains(distribution, inside)
    if isinstance(distribution, CategoricalDistribution):
        with pytest.raises(ValueError):  # not a choice: no internal representation
            _optuna_private.contains(distribution, outside)
    else:
        assert not _optuna_private.contains(distribution, outside)


def test_attributes_written_from_a_frozen_trial_reach_the_storage() -> None:
    study = _study()
    study.ask()  # a running trial, as a sampler sees it: a FrozenTrial
    (frozen,) = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    _optuna_private.set_trial_user_attr(study, frozen, "note", "kept")
    _optuna_private.set_trial_system_attr(study, frozen, "cmfbo_note", 3)
    assert study.trials[3].user_attrs["note"] == "kept"
    assert study.trials[3].system_attrs["cmfbo_note"] == 3


def test_storage_url_and_journal_path(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'a.db'}"
    assert _optuna_private.storage_url(_study(url)) == url
    assert _optuna_private.journal_path(_study(url)) is None
    log = str(tmp_path / "log.jsonl")
    journal = optuna.storages.JournalStorage(JournalFileBackend(log))
    assert _optuna_private.journal_path(_study(journal)) == log
    assert _optuna_private.storage_url(_study(journal)) is None
    assert _optuna_private.storage_url(_study()) is None
    assert _optuna_private.journal_path(_study()) is None


def test_live_trial_handles_a_finished_trial() -> None:
    study = _study()
    live = _optuna_private.live_trial(study, study.trials[2])
    assert isinstance(live, optuna.Trial) and live.number == 2
    assert live.params == {"x": study.trials[2].params["x"]}


def test_fail_trial_fails_a_running_and_a_waiting_trial(tmp_path: Path) -> None:
    study = _study(f"sqlite:///{tmp_path / 'fail.db'}")
    study.ask()
    study.enqueue_trial({"x": 0.5})
    left = study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    assert {t.state for t in left} == {TrialState.RUNNING, TrialState.WAITING}
    for trial in left:
        _optuna_private.fail_trial(study, trial)
    assert [t.state for t in study.trials[3:]] == [TrialState.FAIL, TrialState.FAIL]
    assert [t.state for t in study.trials[:3]] == [TrialState.COMPLETE] * 3
