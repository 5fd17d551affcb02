"""Tests for optuna_cmfbo.sampler (CMFBOSampler) and the shared glue in optuna_cmfbo._gp_sampler."""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
from optuna.samplers import BaseSampler
from optuna.testing.pytest_samplers import (
    BasicSamplerTestCase,
    RelativeSamplerTestCase,
    SingleOnlySamplerTestCase,
)
from optuna.trial import TrialState

from optuna_cmfbo import _proposals
from optuna_cmfbo import attributes as attrs
from optuna_cmfbo._gp_sampler import DEDUPLICATION_KEY, N_OBSERVATIONS_KEY, N_PENDING_KEY
from optuna_cmfbo.core.gp import FidelityGP
from optuna_cmfbo.sampler import CMFBOSampler
from optuna_cmfbo.search_space import SearchSpace

optuna.logging.set_verbosity(optuna.logging.WARNING)

ROOT = Path(__file__).resolve().parents[1]
FAST: dict[str, Any] = {"n_starts": 2, "n_candidates": 128}


def _sampler(**kwargs: Any) -> CMFBOSampler:
    options: dict[str, Any] = {"seed": 0, "n_startup_trials": 3, **FAST}
    options.update(kwargs)
    return CMFBOSampler(**options)


def curriculum(trial: optuna.Trial) -> float:
    """A tiny curriculum-shaped function: the optimum in x moves and sharpens as z grows."""
    z = trial.suggest_float("z", 0.0, 1.0)
    x = trial.suggest_float("x", 0.0, 1.0)
    y = trial.suggest_float("y", 0.0, 1.0)
    return -((x - 0.3 - 0.2 * (1 - z)) ** 2) * (1 + 3 * z) - (y - 0.6) ** 2 + 0.1 * z


# ---------------------------------------------------------------- Optuna's contract tests
def _contract_sampler() -> BaseSampler:
    return CMFBOSampler(seed=0, n_startup_trials=1, **FAST)


class TestCMFBOBasic(BasicSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _contract_sampler


class TestCMFBORelative(RelativeSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _contract_sampler


class TestCMFBOSingleOnly(SingleOnlySamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return _contract_sampler


# ---------------------------------------------------------------- the fidelity
def test_sampler_decides_z_from_the_first_trial_and_attributes_are_visible() -> None:
    seen: list[dict[str, Any]] = []

    def objective(trial: optuna.Trial) -> float:
        level = trial.suggest_float("level", 10.0, 30.0)  # any range: z_min = 10
        seen.append(dict(trial.user_attrs))  # what the objective sees right after suggesting z
        x = trial.suggest_float("x", -1.0, 1.0)
        return -(x**2) - 0.01 * (level - 30.0) ** 2

    study = optuna.create_study(
        direction="maximize", sampler=_sampler(fidelity_param="level", transfer=False)
    )
    study.optimize(objective, n_trials=8)
    trials = study.trials
    assert [t.params["level"] for t in trials[:3]] == [10.0, 10.0, 10.0]  # startup at z_min
    for trial, attrs_seen in zip(trials, seen, strict=True):
        expected_z = (trial.params["level"] - 10.0) / 20.0
        assert attrs_seen[attrs.Z] == pytest.approx(expected_z)
        assert trial.user_attrs[attrs.Z] == pytest.approx(expected_z)  # stored too
        assert trial.user_attrs[attrs.Z_PATH][0] == 0.0
        assert trial.user_attrs[attrs.Z_PATH][-1] == pytest.approx(expected_z)
    assert all(s[attrs.PHASE] == "startup" for s in seen[:3])
    for attrs_seen in seen[3:]:
        assert attrs_seen[attrs.PHASE] == "cmfbo"
        assert attrs_seen[attrs.SIGMA] >= 0.0 and math.isfinite(attrs_seen[attrs.ACQUISITION])
        assert np.all(np.diff(attrs_seen[attrs.Z_PATH]) > 0)  # z only rises


def test_epsilon_decides_how_far_z_rises() -> None:
    # sigma < epsilon * range always holds for a huge epsilon: every GP query climbs to z_max
    # in steps of alpha (paper Algorithm 1). (known_surface would count the z_max surface as
    # known after the first z_max observation and go to z_min: the huge epsilon tests the
    # climb, so it is off here and in the tests below that use one.)
    study = optuna.create_study(
        direction="maximize", sampler=_sampler(epsilon=50.0, alpha=0.4, known_surface=False)
    )
    study.optimize(curriculum, n_trials=6)
    for trial in study.trials[3:]:
        assert trial.params["z"] == 1.0
        assert trial.user_attrs[attrs.Z_PATH] == pytest.approx([0.0, 0.4, 0.8, 1.0])


def test_the_trace_records_what_algorithm_1_compared() -> None:
    study = optuna.create_study(direction="maximize", sampler=_sampler(alpha=0.25))
    study.optimize(curriculum, n_trials=12)
    gp_trials = [t for t in study.trials if t.user_attrs[attrs.PHASE] == "cmfbo"]
    assert gp_trials and all(attrs.TRACE not in t.user_attrs for t in study.trials[:3])
    for trial in gp_trials:
        trace = trial.user_attrs[attrs.TRACE]
        path = trial.user_attrs[attrs.Z_PATH]
        sigmas = trace["sigma_path"]
        assert len(sigmas) == len(path)
        assert sigmas[-1] == pytest.approx(trial.user_attrs[attrs.SIGMA])
        assert trace["lengthscale_z"] > 0 and trace["epsilon"] > 0
        noise_z_min, noise_z_max = trace["noise_std"]
        assert noise_z_min >= noise_z_max > 0  # the fitted noise never grows with z
        lengthscales = trace["lengthscales_x"]
        assert len(lengthscales) == len(trial.params) - 1 and min(lengthscales) > 0
        # the default rule (flat_lengthscale 10, no faint component): flat where l_x >= 10
        assert trace["flat"] == [i for i, ls in enumerate(lengthscales) if ls >= 10.0]
        if not trace["redundant"] and "skipped_from" not in trace:
            # Algorithm 1: every level below the last was known (sigma < epsilon), the last
            # was not, or is z_max.
            assert all(s < trace["epsilon"] for s in sigmas[:-1])
            assert sigmas[-1] >= trace["epsilon"] or path[-1] == 1.0


def test_the_trace_names_the_coordinates_counted_as_flat() -> None:
    # every fitted length scale is >= 0.01, so flat_lengthscale=0.01 counts every coordinate
    # as flat, and None counts none
    for flat_lengthscale, expected in ((0.01, [0, 1]), (None, [])):
        sampler = _sampler(flat_lengthscale=flat_lengthscale)
        study = optuna.create_study(direction="maximize", sampler=sampler)
        study.optimize(curriculum, n_trials=5)
        trace = study.trials[-1].user_attrs[attrs.TRACE]
        assert trace["flat"] == expected
        assert min(trace["lengthscales_x"]) >= 0.01


def test_component_lengthscale_max_reaches_the_gp() -> None:
    for cap in (None, 0.3):
        sampler = _sampler(component_lengthscale_max=cap)
        study = optuna.create_study(direction="maximize", sampler=sampler)
        study.optimize(curriculum, n_trials=12)
        assert sampler._gp is not None
        l1 = sampler._gp.hyperparameters.component_lengthscales
        assert l1 is not None
        if cap is None:
            assert sampler._gp._component_ls_bounds == (0.05, 20.0)
        else:
            assert sampler._gp._component_ls_bounds == (0.05, cap)
            assert np.max(l1) <= cap + 1e-9


def test_alpha_none_steps_by_the_fitted_length_scale() -> None:
    sampler = _sampler(epsilon=50.0, known_surface=False)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(curriculum, n_trials=5)
    assert sampler._gp is not None
    l_z = sampler._gp.hyperparameters.lengthscale_z
    path = study.trials[-1].user_attrs[attrs.Z_PATH]
    assert path[1] == pytest.approx(min(l_z, 1.0))


def test_no_fidelity_parameter_runs_as_single_fidelity_gp_ucb() -> None:
    def objective(trial: optuna.Trial) -> float:
        return -((trial.suggest_float("x", 0.0, 1.0) - 0.7) ** 2)

    study = optuna.create_study(direction="maximize", sampler=_sampler())
    study.optimize(objective, n_trials=10)
    assert all(t.state == TrialState.COMPLETE for t in study.trials)
    assert study.trials[-1].user_attrs[attrs.PHASE] == "cmfbo"
    assert all(attrs.Z not in t.user_attrs for t in study.trials)
    assert study.best_params["x"] == pytest.approx(0.7, abs=0.1)


def test_only_the_fidelity_parameter() -> None:
    def objective(trial: optuna.Trial) -> float:
        return trial.suggest_float("z", 0.0, 1.0)

    study = optuna.create_study(direction="maximize", sampler=_sampler())
    study.optimize(objective, n_trials=6)
    assert all(t.state == TrialState.COMPLETE for t in study.trials)
    assert all(0.0 <= t.params["z"] <= 1.0 for t in study.trials)


def test_epsilon_is_relative_to_the_observed_range_of_y() -> None:
    """Scaling and shifting the objective leaves the sequence of queries unchanged."""

    def scaled(trial: optuna.Trial) -> float:
        return 1000.0 * curriculum(trial) - 50.0

    z_sequences = []
    for objective in (curriculum, scaled):
        sampler = _sampler(alpha=0.5, epsilon=0.1)
        study = optuna.create_study(direction="maximize", sampler=sampler)
        study.optimize(objective, n_trials=8)
        z_sequences.append([t.params["z"] for t in study.trials])
    assert z_sequences[0] == pytest.approx(z_sequences[1], abs=1e-6)
    assert max(z_sequences[0][3:]) > 0.0 and min(z_sequences[0][3:]) < 1.0  # a non-trivial path


def test_epsilon_is_floored_at_the_fitted_noise_std() -> None:
    rng = np.random.default_rng(0)
    X, z = rng.random((30, 1)), rng.choice([0.0, 1.0], 30)
    noisy = FidelityGP(1, seed=0)
    noisy.fit(X, z, np.sin(6 * X[:, 0]) + rng.normal(0.0, 0.5, 30))
    noise_std = math.sqrt(noisy.hyperparameters.noise) * noisy.y_scale
    sampler = _sampler()
    assert noise_std > 0.02 * noisy.y_range  # the noise is far above the paper's threshold
    assert sampler.scaled_epsilon(noisy) == pytest.approx(noise_std)
    clean = FidelityGP(1, seed=0)
    clean.fit(X, z, np.sin(6 * X[:, 0]) + z)
    assert sampler.scaled_epsilon(clean) == pytest.approx(0.02 * clean.y_range)


def test_redundant_noise_floor_raises_the_known_threshold_to_a_share_of_the_noise() -> None:
    rng = np.random.default_rng(0)
    X, z = rng.random((30, 1)), rng.choice([0.0, 1.0], 30)
    noisy = FidelityGP(1, seed=0)
    noisy.fit(X, z, np.sin(6 * X[:, 0]) + rng.normal(0.0, 0.5, 30))
    noise_std = math.sqrt(noisy.hyperparameters.noise) * noisy.y_scale
    tenth = 0.1 * 0.02 * noisy.y_range
    assert 0.3 * noise_std > tenth
    off = _sampler(redundant_noise_floor=0.0)
    assert off.redundant_epsilon(noisy) == pytest.approx(tenth)  # 0: no floor
    floored = _sampler()  # the default since the ninth session of issue 6: 0.5
    assert floored.redundant_epsilon(noisy) == pytest.approx(0.5 * noise_std)
    assert _sampler(redundant_noise_floor=0.3).redundant_epsilon(noisy) == pytest.approx(
        0.3 * noise_std
    )
    clean = FidelityGP(1, seed=0)
    clean.fit(X, z, np.sin(6 * X[:, 0]) + z)  # fitted noise near zero: the tenth stays
    assert floored.redundant_epsilon(clean) == pytest.approx(0.1 * 0.02 * clean.y_range)


def test_public_api_is_re_exported_lazily() -> None:
    import optuna_cmfbo

    assert optuna_cmfbo.CMFBOSampler is CMFBOSampler
    for name in optuna_cmfbo.__all__:
        assert getattr(optuna_cmfbo, name) is not None
    code = "import sys, optuna_cmfbo.attributes; assert 'GPy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_mixed_parameter_types_keep_z_moving() -> None:
    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        n = trial.suggest_int("n", 1, 8)
        b = trial.suggest_int("b", 32, 1024, log=True)
        c = trial.suggest_categorical("c", ["tanh", "relu"])
        return -0.01 * (n - 3) ** 2 - (math.log2(b) - 7) ** 2 / 25 + (c == "tanh") * 0.1 + 0.1 * z

    study = optuna.create_study(direction="maximize", sampler=_sampler())
    study.optimize(objective, n_trials=12)
    assert max(t.params["z"] for t in study.trials) > 0.0, "z never left z_min"
    for trial in study.trials:
        assert isinstance(trial.params["n"], int) and isinstance(trial.params["b"], int)
        assert trial.params["c"] in ("tanh", "relu")


# ---------------------------------------------------------------- failed, NaN, pruned
def test_nan_failed_and_pruned_trials_are_left_out_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    def objective(trial: optuna.Trial) -> float:
        value = curriculum(trial)
        if trial.number == 3:
            return float("nan")
        if trial.number == 4:
            return float("inf")
        if trial.number == 5:
            raise optuna.TrialPruned()
        if trial.number == 6:
            trial.set_user_attr(attrs.FAIL_REASON, "interrupted: its run stopped")
            raise RuntimeError("simulation exploded")
        return value

    sampler = _sampler()
    study = optuna.create_study(direction="maximize", sampler=sampler)
    with caplog.at_level(logging.WARNING, logger="optuna_cmfbo._gp_sampler"):
        study.optimize(objective, n_trials=9, catch=(RuntimeError,))
    states = [t.state for t in study.trials]
    assert states[3] == TrialState.FAIL and states[6] == TrialState.FAIL
    assert states[5] == TrialState.PRUNED and states[4] == TrialState.COMPLETE
    assert "trial 3 is left out of the GP: failed (an exception, a NaN" in caplog.text
    assert "trial 4 is left out of the GP: non-finite value inf" in caplog.text
    # The reason written with the trial is quoted (an interrupted run, not an exception).
    assert "trial 6 is left out of the GP: interrupted: its run stopped" in caplog.text
    assert sampler.last_observed_trials == [0, 1, 2, 7]
    assert study.trials[8].system_attrs[N_OBSERVATIONS_KEY] == 4


# ---------------------------------------------------------------- policy transfer
def _with_checkpoint(trial: optuna.Trial) -> float:
    value = curriculum(trial)
    if trial.number % 2 == 0:
        trial.set_user_attr(attrs.CHECKPOINT, f"ckpt/{trial.number}.pt")
    return value


def test_transfer_names_the_most_correlated_trial_with_a_checkpoint() -> None:
    sampler = _sampler(
        epsilon=50.0, alpha=0.5, known_surface=False
    )  # every GP query climbs to z_max
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(_with_checkpoint, n_trials=7)
    for trial in study.trials[:3]:  # startup, at z_min: no warm start
        assert trial.params["z"] == 0.0 and attrs.WARM_START_TRIAL not in trial.user_attrs
    for trial in study.trials[3:]:
        source = study.trials[trial.user_attrs[attrs.WARM_START_TRIAL]]
        assert source.number < trial.number and source.state == TrialState.COMPLETE
        assert trial.user_attrs[attrs.WARM_START_CHECKPOINT] == source.user_attrs[attrs.CHECKPOINT]

    # The last source is the eligible trial of highest kernel correlation under the GP that
    # proposed the last trial (paper 3.4).
    gp, last = sampler._gp, study.trials[-1]
    assert gp is not None
    space = SearchSpace(
        {"x": last.distributions["x"], "y": last.distributions["y"]}, fidelity_param=None
    )
    eligible = [t for t in study.trials[:-1] if attrs.CHECKPOINT in t.user_attrs]
    X_e, _ = space.encode([t.params for t in eligible])
    corr = gp.correlation(
        space.encode_x(last.params)[None, :],
        last.params["z"],
        X_e,
        np.array([t.params["z"] for t in eligible]),
    )[0]
    assert last.user_attrs[attrs.WARM_START_TRIAL] == eligible[int(np.argmax(corr))].number


def test_transfer_false_writes_no_warm_start() -> None:
    sampler = _sampler(epsilon=50.0, alpha=0.5, transfer=False, known_surface=False)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(_with_checkpoint, n_trials=6)
    assert max(t.params["z"] for t in study.trials) > 0.0
    assert all(attrs.WARM_START_TRIAL not in t.user_attrs for t in study.trials)
    assert all(attrs.WARM_START_CHECKPOINT not in t.user_attrs for t in study.trials)


# ---------------------------------------------------------------- reproducibility
def _params_sequence(sampler: BaseSampler, n_trials: int = 6) -> list[dict[str, Any]]:
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(curriculum, n_trials=n_trials)
    return [t.params for t in study.trials]


def test_same_seed_same_sequence_and_reseed_changes_it() -> None:
    first = _params_sequence(_sampler(seed=7))
    assert _params_sequence(_sampler(seed=7)) == first
    assert _params_sequence(_sampler(seed=8)) != first
    reseeded = _sampler(seed=7)
    reseeded.reseed_rng()
    assert _params_sequence(reseeded) != first


# ---------------------------------------------------------------- parallel workers
def test_two_workers_on_one_sqlite_study_get_different_proposals(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    storage = f"sqlite:///{tmp_path / 'workers.db'}"
    seeding = optuna.create_study(storage=storage, study_name="w", direction="maximize")
    seeding.sampler = _sampler(seed=1)
    seeding.optimize(curriculum, n_trials=4)

    def propose(trial: optuna.Trial) -> np.ndarray:
        x = trial.suggest_float("x", 0.0, 1.0)  # runs sample_relative: z, x and y are proposed
        return np.array([trial.suggest_float("z", 0.0, 1.0), x, trial.suggest_float("y", 0.0, 1.0)])

    # Two workers with the same seed: worker b sees worker a's RUNNING trial as pending.
    worker_a = optuna.load_study(storage=storage, study_name="w", sampler=_sampler(seed=3))
    worker_b = optuna.load_study(storage=storage, study_name="w", sampler=_sampler(seed=3))
    trial_a = worker_a.ask()
    p_a = propose(trial_a)
    trial_b = worker_b.ask()
    p_b = propose(trial_b)
    frozen_a, frozen_b = (worker_a._storage.get_trial(t._trial_id) for t in (trial_a, trial_b))
    assert frozen_a.system_attrs[N_PENDING_KEY] == 0
    assert frozen_b.system_attrs[N_PENDING_KEY] == 1
    assert not np.allclose(p_a, p_b, atol=1e-3)

    # The same proposal for trial b (same seed, same trial number, same observations) when
    # it knows nothing of trial a: only the pending point made b go elsewhere. (A FAIL trial
    # would not do: a proposal never repeats a failed point either.)
    fresh = optuna.load_study(storage=storage, study_name="w", sampler=_sampler(seed=3))
    monkeypatch.setattr(CMFBOSampler, "_known_points", lambda *args, **kwargs: [])
    again = fresh.sampler.sample_relative(
        fresh, fresh._storage.get_trial(trial_b._trial_id), dict(frozen_a.distributions)
    )
    p_free = np.array([again["z"], again["x"], again["y"]])
    assert not np.allclose(p_free, p_b, atol=1e-3)
    assert np.linalg.norm(p_free - p_a) < np.linalg.norm(p_b - p_a)


def _simultaneous_proposals(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """Two same-seed workers whose acquisition optimisations overlap: each has read the pending
    points before the other saved its proposal (a barrier at the end of _propose)."""
    import threading

    storage = f"sqlite:///{tmp_path / 'workers.db'}"
    seeding = optuna.create_study(storage=storage, study_name="w", direction="maximize")
    seeding.sampler = _sampler(seed=1)
    seeding.optimize(curriculum, n_trials=4)
    barrier = threading.Barrier(2, timeout=60)
    original = CMFBOSampler._propose
    calls: list[int] = []

    def propose_then_wait(self: CMFBOSampler, *args: Any) -> Any:
        proposal = original(self, *args)
        calls.append(1)
        if len(calls) <= 2:
            barrier.wait()
        return proposal

    monkeypatch.setattr(CMFBOSampler, "_propose", propose_then_wait)
    workers = [
        optuna.load_study(storage=storage, study_name="w", sampler=_sampler(seed=3))
        for _ in range(2)
    ]
    trials = [w.ask() for w in workers]  # numbers 4 and 5, both RUNNING without parameters
    out: list[np.ndarray] = [np.zeros(3), np.zeros(3)]

    def run(i: int) -> None:
        t = trials[i]
        x = t.suggest_float("x", 0.0, 1.0)
        out[i] = np.array([t.suggest_float("z", 0.0, 1.0), x, t.suggest_float("y", 0.0, 1.0)])

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    frozen = [workers[0]._storage.get_trial(t._trial_id).system_attrs for t in trials]
    return out, frozen


def test_simultaneous_workers_do_not_propose_the_same_point(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (p_a, p_b), (attrs_a, attrs_b) = _simultaneous_proposals(tmp_path, monkeypatch)
    assert attrs_a[N_PENDING_KEY] == 0 and attrs_b[N_PENDING_KEY] == 0  # blind to each other
    # One turn at a time: the first to hold it keeps its proposal, the second saw it and moved.
    moves = sorted(a[DEDUPLICATION_KEY]["moves"] for a in (attrs_a, attrs_b))
    assert moves[0] == 0 and moves[1] >= 1
    assert not np.allclose(p_a, p_b, atol=1e-3)
    assert attrs_a[_proposals.TICKET_KEY] == 0 and attrs_b[_proposals.TICKET_KEY] == 0


def test_without_the_check_simultaneous_workers_propose_the_same_point(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from optuna_cmfbo import _gp_sampler

    monkeypatch.setattr(_gp_sampler, "_MAX_REPROPOSALS", 0)
    monkeypatch.setattr(_gp_sampler, "_nudged", lambda *args: None)
    (p_a, p_b), _ = _simultaneous_proposals(tmp_path, monkeypatch)
    assert np.max(np.abs(p_a - p_b)) < 1e-3  # one point (the check's tolerance): what it prevents


def _seeded_workers(tmp_path: Path) -> tuple[optuna.Study, optuna.Study]:
    """Two same-seed workers on one SQLite study of 4 finished trials."""
    storage = f"sqlite:///{tmp_path / 'workers.db'}"
    seeding = optuna.create_study(storage=storage, study_name="w", direction="maximize")
    seeding.sampler = _sampler(seed=1)
    seeding.optimize(curriculum, n_trials=4)
    a, b = (
        optuna.load_study(storage=storage, study_name="w", sampler=_sampler(seed=3))
        for _ in range(2)
    )
    return a, b


def test_a_trial_that_finished_while_this_one_was_fitting_is_not_proposed_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Issue 8's duplicate (seen with 4 workers on PostgreSQL): trial a finished after trial b had
    # read the observations but before b read the RUNNING trials, so b's GP knew nothing of a
    # and b proposed a's point again (two trials 3e-6 apart).
    worker_a, worker_b = _seeded_workers(tmp_path)
    trial_a = worker_a.ask()
    value_a = curriculum(trial_a)
    original = CMFBOSampler._fit

    def finish_a_then_fit(self: CMFBOSampler, *args: Any) -> Any:
        if self is worker_b.sampler and trial_a.number not in _finished:
            _finished.append(trial_a.number)
            worker_a.tell(trial_a, value_a)  # a finishes after b read the observations
        return original(self, *args)

    _finished: list[int] = []
    monkeypatch.setattr(CMFBOSampler, "_fit", finish_a_then_fit)
    trial_b = worker_b.ask()
    curriculum(trial_b)
    assert _finished == [trial_a.number]
    frozen_b = worker_b._storage.get_trial(trial_b._trial_id)
    assert frozen_b.system_attrs[N_OBSERVATIONS_KEY] == 4  # a was not among b's observations
    assert frozen_b.system_attrs[N_PENDING_KEY] == 1  # but b conditioned on it
    gap = max(abs(trial_a.params[k] - frozen_b.params[k]) for k in ("x", "y", "z"))
    assert gap > 1e-3


def test_the_waiting_retry_of_a_killed_trial_is_not_proposed_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Seen in tests/test_cli_optimize_postgres.py (a CI run, 1 of 2 runs under load): a worker
    # killed mid-trial, its trial failed by the heartbeat and its retry added as a WAITING
    # trial with the same parameters; another worker fitted the same observations and proposed
    # that point again (trials 6 and 7, 2e-13 apart): WAITING trials counted only if enqueued.
    from optuna.storages import RetryFailedTrialCallback

    worker_a, worker_b = _seeded_workers(tmp_path)
    trial_a = worker_a.ask()
    curriculum(trial_a)  # its parameters are set; then it is killed
    original = CMFBOSampler._fit
    retries: list[int] = []

    def kill_a_then_fit(self: CMFBOSampler, *args: Any) -> Any:
        if self is worker_b.sampler and not retries:
            worker_a._storage.set_trial_state_values(trial_a._trial_id, TrialState.FAIL)
            RetryFailedTrialCallback()(worker_a, worker_a._storage.get_trial(trial_a._trial_id))
            retries.append(len(worker_a.trials) - 1)
        return original(self, *args)

    monkeypatch.setattr(CMFBOSampler, "_fit", kill_a_then_fit)
    trial_b = worker_b.ask()
    curriculum(trial_b)
    retry = worker_b._storage.get_trial(worker_b.trials[retries[0]]._trial_id)
    assert retry.state == TrialState.WAITING and retry.params == trial_a.params
    frozen_b = worker_b._storage.get_trial(trial_b._trial_id)
    assert frozen_b.system_attrs[N_OBSERVATIONS_KEY] == 4
    assert frozen_b.system_attrs[N_PENDING_KEY] == 1  # conditioned on the waiting retry
    gap = max(abs(trial_a.params[k] - frozen_b.params[k]) for k in ("x", "y", "z"))
    assert gap > 1e-3


def test_a_failed_point_is_not_proposed_again() -> None:
    # The GP leaves FAIL trials out, so the next proposal saw the same data and went back to the
    # failed point: an objective that fails there would fail on every later trial too.
    study = optuna.create_study(direction="maximize", sampler=_sampler(seed=1))
    study.optimize(curriculum, n_trials=4)
    failed = study.ask()
    curriculum(failed)
    study.tell(failed, state=TrialState.FAIL)
    following = study.ask()
    curriculum(following)
    gap = max(abs(failed.params[k] - following.params[k]) for k in ("x", "y", "z"))
    assert gap > 1e-3


def test_an_argmax_stuck_on_an_observed_corner_is_nudged_off_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Seen once in 10 runs of 4 workers: trial 11 at the corner (1, 0, 1), z = 1, which trial 8
    # had evaluated, after 3 new proposals that all went back to that corner.
    from optuna_cmfbo import _gp_sampler
    from optuna_cmfbo._gp_sampler import Proposal

    study = optuna.create_study(direction="maximize", sampler=_sampler(seed=1))
    study.optimize(curriculum, n_trials=4)
    corner = {"z": 1.0, "x": 1.0, "y": 0.0}
    study.enqueue_trial(corner)
    study.optimize(curriculum, n_trials=1)
    calls: list[int] = []

    def always_the_corner(self: CMFBOSampler, *args: Any) -> Proposal:
        calls.append(1)
        return Proposal(np.array([1.0, 0.0]), 1.0, [1.0], 0.1, 0.5)

    monkeypatch.setattr(CMFBOSampler, "_propose", always_the_corner)
    trial = study.ask()
    curriculum(trial)
    record = study._storage.get_trial(trial._trial_id).system_attrs[DEDUPLICATION_KEY]
    assert record["moves"] == _gp_sampler._MAX_REPROPOSALS and record["nudged"] is True
    assert len(calls) == 1 + _gp_sampler._MAX_REPROPOSALS
    assert trial.params["z"] == 1.0  # still at full difficulty
    assert trial.params["x"] == pytest.approx(1.0 - 2e-3)
    assert trial.params["y"] == pytest.approx(2e-3)


def test_a_space_of_few_values_is_not_nudged() -> None:
    from optuna.distributions import IntDistribution

    from optuna_cmfbo._gp_sampler import _nudged

    space = SearchSpace(
        {"n": IntDistribution(0, 3), "z": optuna.distributions.FloatDistribution(0.0, 1.0)},
        fidelity_param="z",
    )
    params = {"n": 3, "z": 0.5}
    assert _nudged(space, ["n", "z"], params, [dict(params)]) is None


def test_a_failed_trial_is_no_longer_a_pending_point(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'workers.db'}"
    study = optuna.create_study(storage=storage, study_name="w", direction="maximize")
    study.sampler = _sampler(seed=1)
    study.optimize(curriculum, n_trials=4)
    dead = study.ask()
    dead.suggest_float("x", 0.0, 1.0)  # proposes and saves the proposal, then its worker dies
    nxt = study.ask()
    nxt.suggest_float("x", 0.0, 1.0)
    assert study._storage.get_trial(nxt._trial_id).system_attrs[N_PENDING_KEY] == 1
    study._storage.set_trial_state_values(dead._trial_id, TrialState.FAIL)  # the heartbeat
    later = study.ask()
    later.suggest_float("x", 0.0, 1.0)
    assert study._storage.get_trial(later._trial_id).system_attrs[N_PENDING_KEY] == 1  # nxt only


# ---------------------------------------------------------------- crash and resume
_CHILD = textwrap.dedent(
    """
    import json, sys, time
    import optuna
    from optuna_cmfbo.sampler import CMFBOSampler
    sys.path.insert(0, {tests!r})
    from test_sampler import curriculum

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    log = open({log!r}, "a")

    def objective(trial):
        value = curriculum(trial)
        if trial.number == {hang}:
            time.sleep(120)  # killed here, mid-trial
        return value

    def record(study, trial):
        log.write(json.dumps([trial.number, trial.value]) + "\\n")
        log.flush()

    study = optuna.create_study(storage={storage!r}, study_name="crash", direction="maximize",
                                load_if_exists=True,
                                sampler=CMFBOSampler(seed=0, n_startup_trials=3, n_starts=2,
                                                     n_candidates=128))
    study.optimize(objective, n_trials=100, callbacks=[record])
    """
)


def test_killed_sqlite_study_resumes_with_every_finished_trial(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'crash.db'}"
    log = tmp_path / "finished.jsonl"
    hang = 6
    code = _CHILD.format(tests=str(ROOT / "tests"), log=str(log), hang=hang, storage=storage)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    child = subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            if log.exists() and len(log.read_text().splitlines()) >= hang:
                break
            if child.poll() is not None:
                raise AssertionError(child.stderr.read().decode() if child.stderr else "died")
            time.sleep(0.1)
        time.sleep(0.5)  # trial `hang` is running now
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
        if child.stderr is not None:
            child.stderr.close()

    finished = {n: v for n, v in (json.loads(line) for line in log.read_text().splitlines())}
    assert len(finished) == hang
    sampler = _sampler(seed=0)
    study = optuna.load_study(storage=storage, study_name="crash", sampler=sampler)
    stored = {t.number: t.value for t in study.trials if t.state == TrialState.COMPLETE}
    assert stored == finished  # no finished trial lost
    assert study.trials[hang].state == TrialState.RUNNING  # the killed one

    study.optimize(curriculum, n_trials=1)
    assert sampler.last_observed_trials == sorted(finished)  # the proposal used all of them
    new = study.trials[-1]
    assert new.state == TrialState.COMPLETE and new.system_attrs[N_OBSERVATIONS_KEY] == hang


# ---------------------------------------------------------------- sample efficiency guards
def test_no_known_point_is_re_evaluated_at_z_max() -> None:
    # Without the redundancy fallback, this study re-queries its best z_max point (distance
    # 1e-4, sigma 1e-4) trial after trial; with it, every z_max query is a new point.
    study = optuna.create_study(direction="maximize", sampler=_sampler())
    study.optimize(curriculum, n_trials=30)
    top = np.array([[t.params["x"], t.params["y"]] for t in study.trials if t.params["z"] == 1.0])
    assert len(top) >= 5
    for i in range(1, len(top)):
        assert np.min(np.linalg.norm(top[:i] - top[i], axis=1)) > 0.01


def test_redundant_epsilon_is_a_tenth_of_the_range_scaled_epsilon() -> None:
    sampler = _sampler(epsilon=0.05, redundant_noise_floor=0.0)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(curriculum, n_trials=5)
    gp = sampler._gp
    assert gp is not None
    tenth = 0.1 * 0.05 * gp.y_range
    assert sampler.redundant_epsilon(gp) == pytest.approx(tenth)
    # the default noise floor only raises it, to half the fitted noise std at z_max
    floored = _sampler(epsilon=0.05)
    assert floored.redundant_epsilon(gp) == pytest.approx(max(tenth, 0.5 * gp.noise_std(1.0)))


def test_max_lengthscale_z_bounds_the_fit() -> None:
    sampler = _sampler(max_lengthscale_z=0.2)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(curriculum, n_trials=8)
    assert sampler._gp is not None
    assert sampler._gp.hyperparameters.lengthscale_z <= 0.2


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("epsilon", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_epsilon(epsilon: float) -> None:
    with pytest.raises(ValueError, match="epsilon"):
        CMFBOSampler(epsilon=epsilon)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": -1.0}, "alpha"),
        ({"n_startup_trials": -1}, "n_startup_trials"),
        ({"n_starts": 0}, "n_starts"),
        ({"n_candidates": 0}, "n_candidates"),
        ({"fidelity_param": ""}, "fidelity_param"),
        ({"local_radius": 0.0}, "local_radius"),
        ({"max_lengthscale_z": 0.01}, "max_lengthscale_z"),
        ({"beta_scale": 0.0}, "beta_scale"),
        ({"beta_scale": float("nan")}, "beta_scale"),
        ({"skip_levels": "top"}, "skip_levels"),
        ({"promising_start": True}, "promising_start"),
        ({"promising_start": "best"}, "promising_start"),
        ({"promising_smoothing": -0.01}, "promising_smoothing"),
        ({"promising_smoothing": float("nan")}, "promising_smoothing"),
        ({"promising_smoothing": "0.01"}, "promising_smoothing"),
        ({"promising_offset": float("inf")}, "promising_offset"),
        ({"promising_offset": "3"}, "promising_offset"),
        ({"promising_method": "slsqp"}, "promising_method"),
        ({"z_max_step_model": "yes"}, "z_max_step_model"),
        ({"snap_to_z_max": 1}, "snap_to_z_max"),
        ({"jump_keeps_x": "no"}, "jump_keeps_x"),
        ({"faint_component": -0.1}, "faint_component"),
        ({"faint_component": 1.0}, "faint_component"),
        ({"faint_component": True}, "faint_component"),
        ({"known_surface_prior": 0.0}, "known_surface_prior"),
        ({"known_surface_prior": 1.5}, "known_surface_prior"),
        ({"known_surface_prior": True}, "known_surface_prior"),
        ({"promising_method": "constraint", "promising_smoothing": 0.02}, "promising_smoothing"),
        ({"z_max_model": "ei"}, "z_max_model"),
        ({"redundant_noise_floor": -0.1}, "redundant_noise_floor"),
        ({"redundant_noise_floor": float("inf")}, "redundant_noise_floor"),
        ({"flat_lengthscale": 0.0}, "flat_lengthscale"),
        ({"flat_lengthscale": float("inf")}, "flat_lengthscale"),
        ({"fidelity_component": True, "fidelity_warp": True}, "fidelity_component"),
        ({"fidelity_component": True, "fidelity_lengthscales": True}, "fidelity_component"),
        ({"component_lengthscale_max": 0.0}, "component_lengthscale_max"),
        ({"component_lengthscale_max": "1"}, "component_lengthscale_max"),
    ],
)
def test_bad_arguments(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        CMFBOSampler(**kwargs)


def test_the_default_has_the_component_unless_an_option_excludes_it() -> None:
    assert CMFBOSampler()._gp_options["fidelity_component"] is True
    assert CMFBOSampler()._z_max_acquisition == "logei"
    # asking for an option the component excludes turns the default component off, no error
    assert CMFBOSampler(fidelity_warp=True)._gp_options["fidelity_component"] is False
    assert CMFBOSampler(fidelity_lengthscales=True)._gp_options["fidelity_component"] is False
    assert CMFBOSampler(fidelity_component=False)._gp_options["fidelity_component"] is False


def _spy_on_algorithm_1(
    monkeypatch: pytest.MonkeyPatch, record: Callable[[FidelityGP, dict[str, Any]], Any]
) -> list[Any]:
    """Patch the sampler's ``progressive_acquisition`` so that each call first appends
    ``record(gp, keyword arguments)`` to the returned list, then runs as before."""
    import optuna_cmfbo.sampler as sampler_module

    seen: list[Any] = []
    original = sampler_module.progressive_acquisition

    def spy(gp: FidelityGP, **kwargs: Any) -> Any:
        seen.append(record(gp, kwargs))
        return original(gp, **kwargs)

    monkeypatch.setattr(sampler_module, "progressive_acquisition", spy)
    return seen


def _reaching_algorithm_1(
    monkeypatch: pytest.MonkeyPatch, names: tuple[str, ...], options: dict[str, Any]
) -> list[tuple[Any, ...]]:
    """The values of ``progressive_acquisition``'s keyword arguments ``names`` at each GP
    trial of a five-trial study with a sampler of these options."""
    with monkeypatch.context() as patch:
        seen = _spy_on_algorithm_1(patch, lambda _, kwargs: tuple(kwargs[n] for n in names))
        optuna.create_study(direction="maximize", sampler=_sampler(**options)).optimize(
            curriculum, n_trials=5
        )
    return seen


def test_the_default_keeps_the_kinked_promising_shortfall(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the z_min step's shortfall penalty is the kink max(0, m* - UCB) by default (fifteenth
    # session of issue 6); a softplus width and its bend reach Algorithm 1 as given
    names = ("promising_smoothing", "promising_offset", "promising_method")
    cases: tuple[tuple[dict[str, Any], tuple[float, float, str]], ...] = (
        ({}, (0.0, 0.0, "penalty")),
        ({"promising_smoothing": 0.02, "promising_offset": 2.2}, (0.02, 2.2, "penalty")),
        ({"promising_smoothing": 0.05}, (0.05, 0.0, "penalty")),
        ({"promising_method": "constraint"}, (0.0, 0.0, "constraint")),
    )
    for options, expected in cases:
        seen = _reaching_algorithm_1(monkeypatch, names, options)
        assert seen and all(value == expected for value in seen)


def test_faint_component_and_spread_flat_reach_algorithm_1_with_their_defaults(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # on by default since the nineteenth session of issue 6; 0 and False give the eighteenth's
    cases: tuple[tuple[dict[str, Any], tuple[float, bool]], ...] = (
        ({}, (0.01, True)),
        ({"faint_component": 0.0, "spread_flat": False}, (0.0, False)),
        ({"faint_component": 0.05}, (0.05, True)),
    )
    for options, expected in cases:
        seen = _reaching_algorithm_1(monkeypatch, ("faint_component", "spread_flat"), options)
        assert seen and all(value == expected for value in seen)


def test_known_surface_prior_reaches_algorithm_1_and_is_off_by_default(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for options, expected in (({}, None), ({"known_surface_prior": 0.5}, 0.5)):
        seen = _reaching_algorithm_1(monkeypatch, ("known_surface_prior",), options)
        assert seen and all(value == (expected,) for value in seen)


def test_empty_fidelity_range_is_a_clear_error() -> None:
    def objective(trial: optuna.Trial) -> float:
        trial.suggest_float("z", 1.0, 1.0)
        return trial.suggest_float("x", 0.0, 1.0)

    study = optuna.create_study(sampler=_sampler())
    with pytest.raises(ValueError, match="non-empty range low < high.*z"):
        study.optimize(objective, n_trials=3)
    assert study.trials[0].state == TrialState.COMPLETE  # nothing lost


def test_categorical_fidelity_is_a_clear_error() -> None:
    def objective(trial: optuna.Trial) -> float:
        trial.suggest_categorical("z", [0.0, 1.0])
        return trial.suggest_float("x", 0.0, 1.0)

    study = optuna.create_study(sampler=_sampler())
    with pytest.raises(ValueError, match="fidelity parameter must be a float or int"):
        study.optimize(objective, n_trials=2)


@pytest.mark.parametrize("policy", ["exclude", "last_value"])
def test_a_pruned_trial_and_the_next_proposal(policy: str) -> None:
    """A PRUNED trial at x = 0.7 whose curve fell to -1: left out of the GP ("exclude"), or
    observed there with its last reported value ("last_value"), which steers the next query
    away from it."""
    from optuna.distributions import BaseDistribution, FloatDistribution
    from optuna.trial import TrialState, create_trial

    dists: dict[str, BaseDistribution] = {
        "z": FloatDistribution(0.0, 1.0),
        "x": FloatDistribution(0.0, 1.0),
    }

    def next_query(pruned_trials: str | None) -> tuple[list[int], float]:
        options: dict[str, Any] = {} if pruned_trials is None else {"pruned_trials": pruned_trials}
        # without the noise floor of the redundancy fallback: with it (the default), the
        # fitted noise of these five points makes the z_max query count as known, and the
        # fallback's global argmax (x = 1) replaces the query whose place this test checks
        sampler = CMFBOSampler(seed=0, n_startup_trials=1, redundant_noise_floor=0.0, **options)
        study = optuna.create_study(direction="maximize", sampler=sampler)
        for x, value in [(0.1, 0.2), (0.3, 0.4), (0.5, 0.5), (0.9, 0.3)]:
            study.add_trial(
                create_trial(params={"z": 1.0, "x": x}, distributions=dists, value=value)
            )
        study.add_trial(
            create_trial(
                params={"z": 1.0, "x": 0.7},
                distributions=dists,
                state=TrialState.PRUNED,
                intermediate_values={2048: -0.5, 4096: -1.0},
            )
        )
        trial = study.ask()
        trial.suggest_float("z", 0.0, 1.0)
        return sampler.last_observed_trials, trial.suggest_float("x", 0.0, 1.0)

    observed, x = next_query(policy)
    if policy == "exclude":
        assert observed == [0, 1, 2, 3]
    else:
        assert observed == [0, 1, 2, 3, 4]
        _, x_excluded = next_query("exclude")
        assert abs(x - 0.7) > abs(x_excluded - 0.7) + 0.05
        assert next_query(None) == (observed, x)  # the default
    with pytest.raises(ValueError, match="pruned_trials"):
        CMFBOSampler(pruned_trials="mean")


def moving_quadratic(trial: optuna.Trial) -> float:
    """1 - |x - c(z)|^2, c(z) = (0.3 + 0.4 z, 0.6 - 0.2 z): the optimum moves with z; max 1."""
    z = trial.suggest_float("z", 0.0, 1.0)
    x = np.array([trial.suggest_float("x0", 0.0, 1.0), trial.suggest_float("x1", 0.0, 1.0)])
    c = np.array([0.3 + 0.4 * z, 0.6 - 0.2 * z])
    trial.set_user_attr(attrs.COST, 0.1 + z * z)
    return float(1.0 - np.sum((x - c) ** 2))


def _cost_after_the_optimum(sampler: CMFBOSampler) -> tuple[float, float, float, float]:
    """After the optimum was found: z_max cost, total cost, the final best, and the largest
    distance of a z_max query from the optimum (0.7, 0.4) (0 without one)."""
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(moving_quadratic, n_trials=60)
    z = np.array([t.params["z"] for t in study.trials])
    x = np.array([[t.params["x0"], t.params["x1"]] for t in study.trials])
    value = np.array([t.value for t in study.trials])
    cost = 0.1 + z**2
    best = np.maximum.accumulate(np.where(z == 1.0, value, -np.inf))
    found = int(np.nonzero(best >= 0.99)[0][0])  # raises if the optimum was never found
    assert found < 40
    later = np.arange(len(z)) > found
    top = later & (z == 1.0)
    far = float(np.max(np.linalg.norm(x[top] - [0.7, 0.4], axis=1))) if top.any() else 0.0
    return float(cost[top].sum()), float(cost[later].sum()), float(best[-1]), far


def test_after_convergence_the_budget_buys_cheap_fidelities() -> None:
    # NOTE (issue 6): the optimum (1.0 at (0.7, 0.4)) is found within ~20 trials; with the
    # fallback's climb alone (known_surface=False, the default before the seventh session) the
    # remaining ~40 trials went to z_max at corners and far points whose answer the model knew:
    # 47.3 of the 47.5 cost units after the optimum (seed 0). With known_surface (the default)
    # a handful of z_max queries where sigma(x, z_max) >= epsilon, then cheap ones: 6.6 of 10.7.
    at_z_max, total, best, _ = _cost_after_the_optimum(CMFBOSampler(seed=0, known_surface=False))
    assert at_z_max >= 0.9 * total
    at_z_max, total, best, _ = _cost_after_the_optimum(CMFBOSampler(seed=0))
    assert at_z_max <= 12.0  # of about 45 trials: at most about 11 full evaluations
    assert total <= 20.0
    assert best >= 0.99
    at_z_max, total, best, _ = _cost_after_the_optimum(CMFBOSampler(seed=0, cheap_fallback=True))
    assert at_z_max <= 0.5 * total
    assert best >= 0.99
    # min_gain: no full evaluation once no x can beat the incumbent by 2% of the range.
    # NOTE (seventh session): with fidelity_noise (the default since) a few z_max queries
    # follow the optimum, near it: refinements whose UCB beat the incumbent by min_gain.
    at_z_max, total, best, far = _cost_after_the_optimum(CMFBOSampler(seed=0, min_gain=0.02))
    assert at_z_max <= 0.5 * total
    assert far <= 0.15  # no corner or far-off point at z_max
    assert best >= 0.99


def test_fidelity_dependent_gp_and_log_ei_options_run_a_study() -> None:
    sampler = CMFBOSampler(
        seed=0, fidelity_lengthscales=True, fidelity_noise=True, z_max_acquisition="logei"
    )
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(moving_quadratic, n_trials=14)
    z = np.array([t.params["z"] for t in study.trials])
    assert np.all((z >= 0.0) & (z <= 1.0)) and np.any(z > 0.0)
    assert all(t.user_attrs[attrs.PHASE] == "cmfbo" for t in study.trials[5:])
    with pytest.raises(ValueError, match="z_max_acquisition"):
        CMFBOSampler(z_max_acquisition="ei")


def test_warped_fidelity_option_runs_a_study_and_fits_the_warping(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    warps = _spy_on_algorithm_1(
        monkeypatch, lambda gp, _: (gp.hyperparameters.warp_a, gp.hyperparameters.warp_b)
    )
    study = optuna.create_study(
        direction="maximize", sampler=CMFBOSampler(seed=0, fidelity_warp=True)
    )
    study.optimize(moving_quadratic, n_trials=14)
    z = np.array([t.params["z"] for t in study.trials])
    assert np.all((z >= 0.0) & (z <= 1.0)) and np.any(z > 0.0)
    assert all(t.user_attrs[attrs.PHASE] == "cmfbo" for t in study.trials[5:])
    assert len(warps) == 9 and any(w != (1.0, 1.0) for w in warps)  # fitted, not the identity


def test_beta_scale_scales_the_ucb_beta(monkeypatch: pytest.MonkeyPatch) -> None:
    from optuna_cmfbo.core.acquisition import ucb_beta

    betas = _spy_on_algorithm_1(monkeypatch, lambda _, kwargs: (kwargs["t"], kwargs["beta"]))
    for scale in (1.0, 0.25):
        betas.clear()
        study = optuna.create_study(
            direction="maximize", sampler=CMFBOSampler(seed=0, beta_scale=scale)
        )
        study.optimize(moving_quadratic, n_trials=7)
        assert len(betas) == 2
        for t, beta in betas:
            if scale == 1.0:
                assert beta is None  # the paper's beta_t, computed by progressive_acquisition
            else:
                assert beta == pytest.approx(0.25 * ucb_beta(t, 2))


def test_skip_levels_gets_the_cost_model_of_the_trials(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _spy_on_algorithm_1(monkeypatch, lambda _, kwargs: kwargs)
    study = optuna.create_study(
        direction="maximize", sampler=CMFBOSampler(seed=0, skip_levels="z_max")
    )
    study.optimize(moving_quadratic, n_trials=14)
    assert seen and all(k["skip_levels"] == "z_max" for k in seen)
    # Before two fidelities are costed (startup at z_min only) there is no cost model, and
    # Algorithm 1's stop is kept; afterwards lambda(z) / lambda(z_max) from the trials' cost.
    assert seen[0]["cost_ratio"] is None
    ratios = [k["cost_ratio"] for k in seen if k["cost_ratio"] is not None]
    assert ratios, "no trial above z_min was costed"
    ratio = ratios[-1]
    assert ratio(1.0) == pytest.approx(1.0)
    assert 0.0 < ratio(0.0) < ratio(0.5) < 1.0
    with pytest.raises(ValueError, match="skip_levels"):
        CMFBOSampler(skip_levels="top")


def test_z_trend_gives_the_gp_a_prior_mean_that_falls_with_z(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    slopes: dict[bool, list[float]] = {}
    seen = _spy_on_algorithm_1(monkeypatch, lambda gp, _: gp.z_trend_slope)

    def objective(trial: optuna.Trial) -> float:
        x = trial.suggest_float("x", 0.0, 1.0)
        z = trial.suggest_float("z", 0.0, 1.0)
        return float(np.exp(-((x - 0.4) ** 2) / 0.02) + 1.0 - z)  # easier tasks score higher

    for on in (False, True):
        seen.clear()
        study = optuna.create_study(direction="maximize", sampler=CMFBOSampler(seed=0, z_trend=on))
        study.enqueue_trial({"x": 0.9, "z": 1.0})  # two fidelities among the startup trials
        study.optimize(objective, n_trials=10)
        slopes[on] = list(seen)
    assert slopes[False] and all(s == 0.0 for s in slopes[False])
    assert slopes[True] and all(s < -0.5 for s in slopes[True])


def test_the_sampler_fits_the_z_weighted_component_and_keeps_flat_coordinates(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen = _spy_on_algorithm_1(
        monkeypatch,
        lambda gp, kwargs: (gp.hyperparameters.component_variance, kwargs["flat_lengthscale"]),
    )

    def objective(trial: optuna.Trial) -> float:
        x = trial.suggest_float("x", 0.0, 1.0)
        w = trial.suggest_float("w", 0.0, 1.0)
        z = trial.suggest_float("z", 0.0, 1.0)
        return float(
            np.exp(-((x - 0.4) ** 2) / 0.02) * (1.0 - z + z * np.exp(-((w - 0.7) ** 2) / 0.02))
        )

    sampler = CMFBOSampler(seed=0, fidelity_component=True, flat_lengthscale=10.0)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(objective, n_trials=10)
    assert len(seen) == 5  # after the 5 startup trials
    assert all(variance > 0 and flat == 10.0 for variance, flat in seen)


def _misleading_study(**kwargs: Any) -> optuna.Study:
    from optuna_cmfbo.test_functions import get_function

    study = optuna.create_study(direction="maximize", sampler=_sampler(**kwargs))
    study.optimize(get_function("misleading").make_objective(), n_trials=30)
    return study


@pytest.mark.parametrize("z_max_model", [True, "logei"])
def test_z_max_model_queries_the_x_of_a_gp_on_the_z_max_trials_alone(
    z_max_model: bool | str,
) -> None:
    study = _misleading_study(z_max_model=z_max_model)
    chosen = [t for t in study.trials if t.user_attrs.get(attrs.TRACE, {}).get("z_max_model")]
    assert chosen, "no redundant query went to the z_max model in 30 trials"
    for trial in chosen:
        assert trial.params["z"] == 1.0 and trial.user_attrs[attrs.TRACE]["redundant"]
        before = [t for t in study.trials[: trial.number] if t.params["z"] == 1.0]
        assert len(before) >= 2
    plain = _misleading_study()
    assert not any(t.user_attrs.get(attrs.TRACE, {}).get("z_max_model") for t in plain.trials)


def test_z_max_step_model_takes_the_z_max_query_s_x_from_the_z_max_trials_gp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # z_max_step_model: where Algorithm 1 ends at z_max (not redundant), the x is log EI's on a
    # GP of the z_max trials alone: the x the z_max model proposes, evaluated at z_max
    import optuna_cmfbo.sampler as sampler_module

    proposed: list[np.ndarray] = []
    original = sampler_module.CMFBOSampler._z_max_fallback

    def recording(self: Any, *args: Any) -> Any:
        propose = original(self, *args)

        def wrapped() -> Any:
            x = propose()
            if x is not None:
                proposed.append(np.array(x))
            return x

        return wrapped

    monkeypatch.setattr(sampler_module.CMFBOSampler, "_z_max_fallback", recording)
    study = _misleading_study(z_max_step_model=True)
    chosen = [t for t in study.trials if t.user_attrs.get(attrs.TRACE, {}).get("z_max_step_model")]
    assert chosen, "no z_max query took the z_max model's x in 30 trials"
    for trial in chosen:
        assert trial.params["z"] == 1.0 and not trial.user_attrs[attrs.TRACE]["redundant"]
        x = np.array([trial.params["x_0"], trial.params["x_1"]])
        assert any(np.allclose(x, p, atol=1e-9) for p in proposed)
    proposed.clear()
    plain = _misleading_study()
    assert not any(t.user_attrs.get(attrs.TRACE, {}).get("z_max_step_model") for t in plain.trials)


def test_jump_cost_sends_a_dear_intermediate_stop_to_z_max() -> None:
    from optuna_cmfbo.test_functions import get_function

    study = optuna.create_study(direction="maximize", sampler=_sampler(jump_cost=0.3))
    study.optimize(get_function("curriculum").make_objective(), n_trials=30)
    jumped = [t for t in study.trials if "jumped_from" in t.user_attrs.get(attrs.TRACE, {})]
    assert jumped, "no intermediate stop jumped to z_max in 30 trials"
    for trial in jumped:
        stop = trial.user_attrs[attrs.TRACE]["jumped_from"]
        path = trial.user_attrs[attrs.Z_PATH]
        assert trial.params["z"] == 1.0 and 0.0 < stop < 1.0
        assert path[-1] == 1.0 and path[-2] == pytest.approx(stop)
    plain = optuna.create_study(direction="maximize", sampler=_sampler())
    plain.optimize(get_function("curriculum").make_objective(), n_trials=30)
    assert not any("jumped_from" in t.user_attrs.get(attrs.TRACE, {}) for t in plain.trials)
    assert any(0.3 < t.params["z"] < 1.0 for t in plain.trials)  # the default stops between


def test_confirm_sends_an_observed_x_to_z_max() -> None:
    study = _misleading_study(confirm=True)
    chosen = [t for t in study.trials if t.user_attrs.get(attrs.TRACE, {}).get("confirmed")]
    assert chosen, "confirm never fired in 30 trials"
    for trial in chosen:
        assert trial.params["z"] == 1.0
        x = (trial.params["x_0"], trial.params["x_1"])
        seen = [(t.params["x_0"], t.params["x_1"]) for t in study.trials[: trial.number]]
        assert x in seen  # an observed x, evaluated again at z_max


def test_ei_threshold_and_global_z_max_step_reach_algorithm_1_and_are_checked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from optuna_cmfbo.test_functions import get_function

    seen = _spy_on_algorithm_1(
        monkeypatch, lambda _, kwargs: (kwargs["ei_threshold"], kwargs["global_z_max_step"])
    )
    sampler = _sampler(ei_threshold="observed", global_z_max_step=True)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(get_function("misleading", noise_std=0.05).make_objective(seed=0), n_trials=6)
    assert seen and set(seen) == {("observed", True)}
    with pytest.raises(ValueError, match="ei_threshold"):
        CMFBOSampler(ei_threshold="max")
    with pytest.raises(ValueError, match="global_z_max_step"):
        CMFBOSampler(global_z_max_step=1)  # type: ignore[arg-type]


def test_known_start_and_augmented_ei_reach_algorithm_1_and_are_checked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from optuna_cmfbo.test_functions import get_function

    seen = _spy_on_algorithm_1(
        monkeypatch,
        lambda gp, kwargs: (
            kwargs["known_start"],
            gp.noise_std(1.0),
            kwargs["known_start_step"],
            kwargs["augmented_ei"],
        ),
    )
    sampler = _sampler(known_start=2.0, known_start_step="climb", augmented_ei=True)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(get_function("misleading", noise_std=0.05).make_objective(seed=0), n_trials=8)
    assert seen
    for threshold, noise_std, step, augmented in seen:
        assert threshold == pytest.approx(2.0 * noise_std) and step == "climb" and augmented
    seen.clear()
    off = optuna.create_study(direction="maximize", sampler=_sampler())
    off.optimize(get_function("misleading").make_objective(), n_trials=6)
    assert seen and all(row[0] is None and row[3] is False for row in seen)
    with pytest.raises(ValueError, match="known_start"):
        CMFBOSampler(known_start=-0.5)
    with pytest.raises(ValueError, match="known_start_step"):
        CMFBOSampler(known_start=1.0, known_start_step="global")
    with pytest.raises(ValueError, match="augmented_ei"):
        CMFBOSampler(augmented_ei=1)  # type: ignore[arg-type]


def test_z_max_startup_queries_random_x_at_z_max_until_enough_are_observed() -> None:
    from optuna_cmfbo.test_functions import get_function

    study = optuna.create_study(direction="maximize", sampler=_sampler(z_max_startup=2))
    study.optimize(get_function("curriculum").make_objective(), n_trials=9)
    traced = [t for t in study.trials if attrs.TRACE in t.user_attrs]
    first, second = traced[0], traced[1]  # the first two model-based proposals
    for trial in (first, second):
        assert trial.user_attrs[attrs.TRACE]["z_max_startup"] is True
        assert trial.params["z"] == 1.0
    assert first.params["x_0"] != second.params["x_0"]
    assert not any(t.user_attrs[attrs.TRACE].get("z_max_startup") for t in traced[2:])
    startup = [t for t in study.trials if attrs.TRACE not in t.user_attrs]
    assert len(startup) == 3 and all(t.params["z"] == 0.0 for t in startup)  # _sampler's
    with pytest.raises(ValueError, match="z_max_startup"):
        CMFBOSampler(z_max_startup=-1)
    with pytest.raises(ValueError, match="z_max_startup"):
        CMFBOSampler(z_max_startup=True)


def test_z_max_every_takes_every_k_th_query_at_z_max_from_the_z_max_trials_alone() -> None:
    from optuna_cmfbo.test_functions import get_function

    k = 3
    study = optuna.create_study(direction="maximize", sampler=_sampler(z_max_every=k))
    study.optimize(get_function("misleading", noise_std=0.05).make_objective(seed=0), n_trials=24)
    flagged = [t for t in study.trials if t.user_attrs.get(attrs.TRACE, {}).get("z_max_every")]
    assert flagged, "no z_max_every query in 24 trials"
    for trial in flagged:
        assert trial.params["z"] == 1.0 and (trial.number + 1) % k == 0
        earlier_top = [t for t in study.trials[: trial.number] if t.params["z"] == 1.0]
        assert len(earlier_top) >= 2  # the z_max-only GP needs two z_max trials
    # every model-based k-th query once two z_max trials exist is one
    first = flagged[0].number
    due = [
        t.number
        for t in study.trials[first:]
        if (t.number + 1) % k == 0 and t.user_attrs.get(attrs.PHASE) == "cmfbo"
    ]
    assert due == [t.number for t in flagged]
    for bad in (1, 2.5, True):
        with pytest.raises(ValueError, match="z_max_every"):
            CMFBOSampler(z_max_every=bad)  # type: ignore[arg-type]
