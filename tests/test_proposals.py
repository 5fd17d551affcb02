"""optuna_cmfbo._proposals: the proposal turn (bakery algorithm) and the known points of a study."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import optuna
import pytest
from optuna.distributions import FloatDistribution
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo import _proposals
from optuna_cmfbo.search_space import SearchSpace

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _frozen(study: optuna.Study, trial: optuna.Trial) -> FrozenTrial:
    return study._storage.get_trial(trial._trial_id)


def _params(t: FrozenTrial) -> dict[str, float]:
    return dict(t.params) | dict(t.system_attrs.get("fixed_params") or {})


def test_turns_of_many_workers_never_overlap(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'turns.db'}"
    optuna.create_study(storage=storage, study_name="t")
    studies = [optuna.load_study(storage=storage, study_name="t") for _ in range(4)]
    trials = [s.ask() for s in studies]  # RUNNING, one per worker
    held: list[tuple[float, float, int]] = []
    start = threading.Barrier(4, timeout=30)

    def work(i: int) -> None:
        frozen = _frozen(studies[i], trials[i])
        start.wait()
        for _ in range(3):
            with _proposals.turn(studies[i], frozen, timeout=30.0, poll=0.005):
                entered = time.monotonic()
                time.sleep(0.03)  # a check and a save
                held.append((entered, time.monotonic(), i))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    held.sort()
    assert len(held) == 12
    for (_, left, a), (entered, _, b) in zip(held, held[1:], strict=False):
        assert left <= entered, f"workers {a} and {b} held the turn at the same time"
    for s, t in zip(studies, trials, strict=True):
        assert _frozen(s, t).system_attrs[_proposals.TICKET_KEY] == 0  # given up


def test_a_holder_that_is_no_longer_running_stops_blocking() -> None:
    study = optuna.create_study()
    dead, live = study.ask(), study.ask()
    study._storage.set_trial_system_attr(dead._trial_id, _proposals.TICKET_KEY, 1)  # it died
    timer = threading.Timer(
        0.3, lambda: study._storage.set_trial_state_values(dead._trial_id, TrialState.FAIL)
    )
    timer.start()
    with _proposals.turn(study, _frozen(study, live), timeout=30.0) as waited:
        pass
    timer.join()
    assert 0.25 <= waited < 5.0  # waited for the holder until the heartbeat failed its trial


def test_a_turn_not_given_up_is_waited_for_at_most_the_timeout(
    caplog: pytest.LogCaptureFixture,
) -> None:
    study = optuna.create_study()
    stuck, live = study.ask(), study.ask()
    study._storage.set_trial_system_attr(stuck._trial_id, _proposals.TICKET_KEY, 1)
    with (
        caplog.at_level(logging.WARNING),
        _proposals.turn(study, _frozen(study, live), timeout=0.2) as waited,
    ):
        pass
    assert 0.2 <= waited < 2.0
    assert f"trials [{stuck.number}] kept the proposal turn" in caplog.text


def test_a_lower_ticket_goes_first_and_a_later_one_waits() -> None:
    study = optuna.create_study()
    first, second = study.ask(), study.ask()
    order: list[str] = []
    inside = threading.Event()

    def hold_first() -> None:
        with _proposals.turn(study, _frozen(study, first), timeout=30.0):
            inside.set()
            time.sleep(0.3)
            order.append("first")

    thread = threading.Thread(target=hold_first)
    thread.start()
    inside.wait(10)
    with _proposals.turn(study, _frozen(study, second), timeout=30.0) as waited:
        order.append("second")
    thread.join()
    assert order == ["first", "second"]
    assert waited >= 0.2


def test_known_proposals_are_running_waiting_and_finished_trials_and_failed_ones_if_asked() -> None:
    study = optuna.create_study()
    x = FloatDistribution(0.0, 1.0)
    values: dict[str, float] = {}
    for name, state in (("excluded", None), ("complete", None), ("pruned", TrialState.PRUNED)):
        t = study.ask({"x": x})
        values[name] = float(t.params["x"])
        study.tell(t, 0.0) if state is None else study.tell(t, state=state)
    failed = study.ask({"x": x})
    values["failed"] = float(failed.params["x"])
    study.tell(failed, state=TrialState.FAIL)
    running = study.ask({"x": x})  # RUNNING with its parameter set
    values["running"] = float(running.params["x"])
    study.ask()  # RUNNING, nothing known yet
    me = study.ask({"x": x})
    study.enqueue_trial({"x": 0.5})  # WAITING with fixed parameters
    # WAITING with parameters, as RetryFailedTrialCallback adds the retry of a failed trial
    study.add_trial(
        optuna.trial.create_trial(
            state=TrialState.WAITING,
            params={"x": 0.25},
            distributions={"x": x},
            system_attrs={"failed_trial": failed.number},
        )
    )
    study.add_trial(optuna.trial.create_trial(state=TrialState.WAITING))  # nothing known

    found = _proposals.known_proposals(
        study, _frozen(study, me), _params, lambda t: False, exclude={0}
    )
    got = sorted(p["x"] for p in found)
    wanted = sorted([values["complete"], values["pruned"], 0.5, 0.25, values["running"]])
    assert got == pytest.approx(wanted)
    with_failed = _proposals.known_proposals(
        study, _frozen(study, me), _params, lambda t: False, exclude={0}, failed=True
    )
    assert sorted(p["x"] for p in with_failed) == pytest.approx(sorted([*wanted, values["failed"]]))


def test_close_proposals_uses_the_max_norm_in_the_unit_cube() -> None:
    space = SearchSpace(
        {"x": FloatDistribution(0.0, 10.0), "z": FloatDistribution(0.0, 1.0)},
        fidelity_param="z",
    )
    names = ["x", "z"]
    others = [{"x": 5.005, "z": 0.5}, {"x": 5.0, "z": 0.502}, {"x": 5.0}]
    close = _proposals.close_proposals(space, names, {"x": 5.0, "z": 0.5}, others, 1e-3)
    assert close == [{"x": 5.005, "z": 0.5}]  # 5e-4 of the span; z is 2e-3 off; incomplete out
