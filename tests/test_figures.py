"""Tests for optuna_cmfbo.figures: z-aware figures and notes saved into a study."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.trial import TrialState, create_trial

from optuna_cmfbo import CMFBOSampler
from optuna_cmfbo.analysis import LENGTHSCALE_BOUNDS, LengthScaleFit
from optuna_cmfbo.figures import (
    FIGURE_IDS,
    PHASE_CLIMB,
    PHASE_CONFIRMATION,
    PHASE_STARTUP,
    PHASE_ZMAX,
    DashboardFigures,
    answer_figure,
    answer_note,
    answer_summary,
    best_at_full_difficulty_figure,
    build_figures,
    fidelity_figure,
    lengthscale_figure,
    lineage_figure,
    save_study_figures,
    study_rows,
    trial_note,
    write_pngs,
)

pytest.importorskip("optuna_dashboard")
from optuna_dashboard import get_note  # noqa: E402
from optuna_dashboard._custom_plot_data import (  # noqa: E402
    get_plotly_graph_objects,
    list_graph_object_ids,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)

DISTS: dict[str, BaseDistribution] = {
    "z": FloatDistribution(0.0, 1.0),
    "x": FloatDistribution(0.0, 1.0),
}


def _add(
    study: optuna.Study,
    z: float,
    value: float | None,
    *,
    cost: float = 1.0,
    phase: str | None = "cmfbo",
    source: int | None = None,
    state: TrialState = TrialState.COMPLETE,
    **extra: Any,
) -> None:
    user_attrs: dict[str, Any] = {"cost": cost, "cmfbo_z": z, **extra}
    if phase is not None:
        user_attrs["cmfbo_phase"] = phase
    if source is not None:
        user_attrs["warm_started_from"] = source
    study.add_trial(
        create_trial(
            params={"z": z, "x": 0.1 + 0.8 * z},
            distributions=DISTS,
            value=value,
            state=state,
            user_attrs=user_attrs,
        )
    )


def _curriculum_study(storage: str | None = None) -> optuna.Study:
    """Startup at z = 0 (the best value overall, 0.9, at z = 0), a climb, two trials at z = 1."""
    study = optuna.create_study(direction="maximize", storage=storage)
    _add(study, 0.0, 0.9, cost=1.0, phase="startup")  # 0: Optuna's best, an easy task
    _add(study, 0.0, 0.5, cost=1.0, phase="startup")  # 1
    _add(study, 0.5, 0.6, cost=2.0, source=0, cmfbo_z_path=[0.0, 0.25, 0.5])  # 2
    _add(study, 1.0, 0.3, cost=4.0, source=2)  # 3
    _add(study, 0.5, None, cost=2.0, state=TrialState.FAIL)  # 4
    _add(study, 1.0, 0.4, cost=4.0, source=3, stop_reason="patience")  # 5: the answer
    return study


def test_rows_read_z_phase_source_and_cumulative_cost() -> None:
    rows = study_rows(_curriculum_study())
    assert [r.phase for r in rows] == [PHASE_STARTUP] * 2 + [PHASE_CLIMB, PHASE_ZMAX] * 2
    assert [r.cumulative_cost for r in rows] == [1.0, 2.0, 4.0, 8.0, 10.0, 14.0]
    assert [r.source for r in rows] == [None, None, 0, 2, None, 3]
    assert rows[2].z_path == (0.0, 0.25, 0.5)
    assert rows[4].value is None and rows[4].state == "FAIL"
    assert [r.full_difficulty for r in rows] == [False, False, False, True, False, True]


def test_z_falls_back_to_the_fidelity_parameter_mapped_by_its_distribution() -> None:
    study = optuna.create_study()
    study.add_trial(
        create_trial(
            params={"level": 3.0},
            distributions={"level": FloatDistribution(1.0, 5.0)},
            value=1.0,
        )
    )
    assert study_rows(study, fidelity_param="level")[0].z == pytest.approx(0.5)
    assert study_rows(study)[0].z is None  # no parameter "z": the original task


def test_a_confirmation_trial_has_its_own_phase() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 1.0, 0.2, cmfbo_confirmation_of=3)
    assert study_rows(study)[0].phase == PHASE_CONFIRMATION


def test_best_figure_follows_the_best_at_full_difficulty_not_optunas_best() -> None:
    study = _curriculum_study()
    assert study.best_trial.number == 0  # Optuna's best ran at z = 0
    fig = best_at_full_difficulty_figure(study)
    line, markers = fig.data
    # The line starts at the first z = 1 trial (cost 8) and steps up at the answer (cost 14).
    assert list(line.x) == [8.0, 10.0, 14.0] and list(line.y) == [0.3, 0.3, 0.4]
    assert list(markers.y) == [0.3, 0.4]  # only trials at z = 1 are drawn
    assert "answer: trial 5" in fig.layout.title.text
    assert fig.layout.xaxis.range[0] == 0.0 and fig.layout.xaxis.range[1] >= 14.0


def test_best_figure_minimize() -> None:
    study = optuna.create_study(direction="minimize")
    _add(study, 1.0, 3.0)
    _add(study, 1.0, 1.0)
    _add(study, 1.0, 2.0)
    assert list(best_at_full_difficulty_figure(study).data[0].y) == [3.0, 1.0, 1.0]


def test_best_figure_without_a_full_difficulty_trial_says_so() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 0.0, 1.0, phase="startup")
    fig = best_at_full_difficulty_figure(study)
    assert len(fig.data) == 0
    assert (
        "no trial has finished at full difficulty yet (1 at lower z)"
        in fig.layout.annotations[0].text
    )


def test_fidelity_figure_has_one_trace_per_phase_and_the_climbed_path() -> None:
    fig = fidelity_figure(_curriculum_study())
    names = [trace.name for trace in fig.data]
    assert names == ["z path climbed by Algorithm 1", PHASE_STARTUP, PHASE_CLIMB, PHASE_ZMAX]
    path = fig.data[0]
    assert list(path.x) == [2, 2, None] and list(path.y) == [0.0, 0.5, None]
    climb = fig.data[2]
    assert list(climb.x) == [2, 4] and list(climb.marker.symbol) == ["circle", "x"]
    assert "z = 0.5" in climb.text[0] and "warm-started from trial 0" in climb.text[0]


def test_lineage_figure_draws_an_arrow_per_warm_start() -> None:
    fig = lineage_figure(_curriculum_study())
    arrows = [(a.ax, a.ay, a.x, a.y) for a in fig.layout.annotations if a.axref == "x"]
    assert arrows == [(0, 0.0, 2, 0.5), (2, 0.5, 3, 1.0), (3, 1.0, 5, 1.0)]
    assert {trace.name for trace in fig.data} == {"trained from scratch", "warm-started"}


def test_lengthscale_figure_shows_bound_stuck_scales_as_not_determined() -> None:
    low, high = LENGTHSCALE_BOUNDS
    fits = [
        LengthScaleFit("lr", 0.3, low, high),
        LengthScaleFit("z", 0.9, low, high),
        LengthScaleFit("clip", 19.99, low, high),
    ]
    fig = lengthscale_figure(fits)
    fitted, undetermined = fig.data
    assert set(fitted.y) == {"lr", "z"} and list(undetermined.y) == ["clip"]
    assert "not determined by the data" in undetermined.name
    assert list(undetermined.text) == ["not determined"]
    assert "upper bound 20" in undetermined.customdata[0]
    # shortest length scale (most sensitive) at the top of the chart
    assert list(fig.layout.yaxis.categoryarray) == ["clip", "z", "lr"]
    assert "too few finished trials" in lengthscale_figure(None).layout.annotations[0].text


def test_answer_panel_and_summary_name_the_answer_on_the_study_page() -> None:
    study = _curriculum_study()
    panel = answer_figure(study).layout.annotations[0].text
    assert "<b>Trial 5</b>: value <b>0.4</b> at z = 1" in panel
    assert "Optuna's best, trial 0, value 0.9) ran at z = 0" in panel
    assert answer_summary(study) == (
        "trial 5, value 0.4 at z = 1; Optuna's Best Trial 0 ran at z = 0 (an easier task): "
        "not comparable"
    )
    save_study_figures(study)
    assert study.user_attrs["cmfbo_answer"] == answer_summary(study)


def test_answer_note_names_the_answer_and_why_optunas_best_is_not_it() -> None:
    note = answer_note(_curriculum_study())
    assert "**Trial 5**, value **0.4** at z = 1" in note
    assert "the best of 2 COMPLETE trials at full difficulty" in note
    assert "trial 0, value 0.9 at z = 0: **not the answer**" in note


def test_answer_note_when_optuna_agrees_and_when_there_is_no_answer() -> None:
    study = optuna.create_study(direction="maximize")
    _add(study, 0.0, 0.1, phase="startup")
    assert "No trial has finished at full difficulty" in answer_note(study)
    _add(study, 1.0, 0.5)
    note = answer_note(study)
    assert "**Trial 1**" in note and "not the answer" not in note


def test_trial_note_says_z_cost_stop_reason_and_source_in_words() -> None:
    rows = study_rows(_curriculum_study())
    low = trial_note(rows[2])
    assert "z = 0.5 of 1 (an easier task" in low
    assert "Cost: 2 samples." in low
    assert "Algorithm 1 climbed z 0.00 -> 0.25 -> 0.50." in low
    assert "Warm-started from the checkpoint of trial 0." in low
    answer = trial_note(rows[5])
    assert "full difficulty, z = 1" in answer and "Training stopped: patience." in answer
    assert "Trained from scratch" in trial_note(rows[0])
    assert "Intermediate values" not in trial_note(rows[0], intermediate_values="returns")


def _system_attrs(study: optuna.Study) -> dict[str, Any]:
    # where optuna-dashboard keeps figures and notes (Optuna 5 has no public reader)
    return study._storage.get_study_system_attrs(study._study_id)


def _graph_keys(study: optuna.Study) -> list[str]:
    return [k for k in _system_attrs(study) if k.startswith("dashboard:plot_data:")]


def test_saving_twice_replaces_the_figures_instead_of_adding_new_ones() -> None:
    study = _curriculum_study()
    save_study_figures(study)
    ids = sorted(list_graph_object_ids(_system_attrs(study)))
    assert ids == sorted(FIGURE_IDS.values())
    first = get_plotly_graph_objects(_system_attrs(study))[FIGURE_IDS["best"]]
    n_keys = len(_graph_keys(study))
    _add(study, 1.0, 0.8, source=5)  # a new answer
    save_study_figures(study)
    assert sorted(list_graph_object_ids(_system_attrs(study))) == ids
    second = get_plotly_graph_objects(_system_attrs(study))[FIGURE_IDS["best"]]
    assert second != first and "answer: trial 6" in second
    assert len(_graph_keys(study)) <= n_keys + len(FIGURE_IDS)  # the chunks of slightly larger JSON
    assert "**Trial 6**" in get_note(study)


def test_dashboard_figures_callback_on_a_cmfbo_study(tmp_path: Path) -> None:
    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        x = trial.suggest_float("x", 0.0, 1.0)
        trial.set_user_attr("cost", 0.1 + z**2)
        trial.set_user_attr("checkpoint", f"ckpt_{trial.number}")
        if "warm_start_trial" in trial.user_attrs:
            trial.set_user_attr("warm_started_from", trial.user_attrs["warm_start_trial"])
        value = float(np.exp(-8 * (x - 0.3) ** 2) * (1 - 0.5 * z))
        trial.report(value, 0)
        return value

    storage = f"sqlite:///{tmp_path / 's.db'}"
    study = optuna.create_study(
        direction="maximize", sampler=CMFBOSampler(seed=0, n_startup_trials=3), storage=storage
    )
    callback = DashboardFigures(cost_unit="cost units", intermediate_values="f at step 0")
    study.optimize(objective, n_trials=8, callbacks=[callback])
    reloaded = optuna.load_study(study_name=study.study_name, storage=storage)
    assert sorted(list_graph_object_ids(_system_attrs(reloaded))) == sorted(FIGURE_IDS.values())
    for trial in reloaded.trials:
        note = get_note(optuna.Trial(reloaded, trial._trial_id))
        assert note.startswith(f"## Trial {trial.number}: COMPLETE") and "cost units" in note
        assert "- Intermediate values (1): f at step 0." in note
    assert "## The answer at full difficulty" in get_note(reloaded)


def test_the_callback_logs_a_failure_and_never_stops_the_study(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import optuna_cmfbo.figures as figures

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("storage went away")

    monkeypatch.setattr(figures, "save_study_figures", broken)
    study = optuna.create_study()
    with caplog.at_level(logging.WARNING, logger="optuna_cmfbo.figures"):
        study.optimize(
            lambda t: t.suggest_float("z", 0, 1), n_trials=2, callbacks=[DashboardFigures()]
        )
    assert len(study.trials) == 2
    assert "could not save the dashboard figures" in caplog.text


def test_the_callback_throttles_by_interval(monkeypatch: pytest.MonkeyPatch) -> None:
    import optuna_cmfbo.figures as figures

    calls: list[bool] = []
    monkeypatch.setattr(
        figures, "save_study_figures", lambda study, **kw: calls.append(kw["lengthscales"])
    )
    study = optuna.create_study()
    callback = DashboardFigures(min_interval_s=3600.0, trial_notes=False)
    study.optimize(lambda t: t.suggest_float("z", 0, 1), n_trials=3, callbacks=[callback])
    assert calls == [True]  # the first trial saves, the next two fall inside the interval
    callback.refresh(study)
    assert calls == [True, True]


@pytest.mark.parametrize("name", ["min_interval_s", "lengthscale_interval_s"])
def test_bad_intervals_are_rejected(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        kwargs: dict[str, Any] = {name: -1.0}
        DashboardFigures(**kwargs)


def test_write_pngs_draws_every_figure(tmp_path: Path) -> None:
    figures = build_figures(_curriculum_study())
    paths = write_pngs(figures, tmp_path / "png")
    assert [p.name for p in paths] == [f"{FIGURE_IDS[k]}.png" for k in figures]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5_000
