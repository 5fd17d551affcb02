"""Figures and notes that show a CMFBO study in optuna-dashboard (and as PNG files).

A curriculum study mixes values measured at different difficulties z; Optuna's own plots and the
dashboard's "best trial" compare them as if they were one scale. The figures here are z-aware:

* :func:`answer_figure`: a text panel naming the answer at full difficulty, and saying why the
  dashboard's "Best Trial" (Optuna's, over every z) may not be it;
* :func:`best_at_full_difficulty_figure`: the best value at z_max against the cumulative cost
  spent (the answer of paper Algorithm 2 as the study went on);
* :func:`fidelity_figure`: z of each trial against its number, coloured by phase (start-up,
  climb below z_max, z_max query, confirmation), with the z path Algorithm 1 climbed;
* :func:`lineage_figure`: which trial warm-started from which (policy transfer, paper 3.4),
  laid out by z;
* :func:`lengthscale_figure`: the fitted GP length scales (the sensitivity report), a length scale
  at a bound of its fit range shown as "not determined by the data".

:func:`save_study_figures` stores them in the study with
``optuna_dashboard.save_plotly_graph_object`` under the stable ids of :data:`FIGURE_IDS` (a new
call replaces them), and writes a study note that names the answer at full difficulty and says
why Optuna's best trial may not be it (:func:`answer_note`). :class:`DashboardFigures` is a study
callback that does this as trials finish, and adds a note to each finished trial
(:func:`trial_note`). :func:`write_pngs` writes the same figures as PNG files with matplotlib.

Everything reads the documented trial attributes (docs/attributes.md), so it works for any
objective that reports them. optuna-dashboard is imported only to save into a study.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import optuna
from optuna.distributions import FloatDistribution, IntDistribution
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo import _optuna_private
from optuna_cmfbo import attributes as attrs

if TYPE_CHECKING:
    import plotly.graph_objects as go

    from optuna_cmfbo.analysis import LengthScaleFit

__all__ = [
    "FIGURE_IDS",
    "DashboardFigures",
    "TrialRow",
    "answer_figure",
    "answer_note",
    "answer_summary",
    "best_at_full_difficulty_figure",
    "build_figures",
    "fidelity_figure",
    "lengthscale_figure",
    "lineage_figure",
    "save_study_figures",
    "save_trial_notes",
    "study_rows",
    "trial_note",
    "write_pngs",
]

_logger = logging.getLogger(__name__)

#: Stable ``graph_object_id`` of each figure saved into a study (a new save replaces it).
FIGURE_IDS = {
    "answer": "cmfbo-answer",
    "best": "cmfbo-best-at-full-difficulty",
    "fidelity": "cmfbo-difficulty-per-trial",
    "lineage": "cmfbo-warm-start-lineage",
    "lengthscales": "cmfbo-length-scales",
}

# Phases of the fidelity figure, in legend order, with their colours.
PHASE_STARTUP = "start-up (random, z_min)"
PHASE_CLIMB = "GP query, climb stopped below z_max"
PHASE_ZMAX = "z_max query"
PHASE_CONFIRMATION = "confirmation at z_max"
PHASE_OTHER = "other (no sampler phase)"
_PHASE_COLOURS = {
    PHASE_STARTUP: "#9e9e9e",
    PHASE_CLIMB: "#1f77b4",
    PHASE_ZMAX: "#d62728",
    PHASE_CONFIRMATION: "#ff7f0e",
    PHASE_OTHER: "#8c564b",
}
_STATE_SYMBOLS = {
    "COMPLETE": "circle",
    "PRUNED": "triangle-down",
    "FAIL": "x",
    "RUNNING": "circle-open",
}
_FULL_Z = 1.0 - 1e-9


@dataclass(frozen=True)
class TrialRow:
    """What the figures need of one trial, read from its documented attributes.

    ``z`` is normalised to [0, 1] (``cmfbo_z``, or the fidelity parameter mapped by its
    distribution); ``None`` when the trial has no fidelity (it ran the original task).
    ``source`` is the trial whose checkpoint it loaded (``warm_started_from``), else the one the
    sampler named (``warm_start_trial``). ``cumulative_cost`` is the summed cost of the finished
    trials up to and including this one, in order of completion (``None`` while it runs).
    """

    number: int
    state: str
    value: float | None
    z: float | None
    phase: str
    cost: float | None
    cumulative_cost: float | None
    source: int | None
    source_loaded: bool
    z_path: tuple[float, ...]
    stop_reason: str | None
    n_reports: int = 0
    """Intermediate values the trial reported (``trial.report``)."""

    @property
    def full_difficulty(self) -> bool:
        """Ran the original task (z = z_max, or no fidelity at all)."""
        return self.z is None or self.z >= _FULL_Z


def _normalised_z(trial: FrozenTrial, fidelity_param: str) -> float | None:
    z = trial.user_attrs.get(attrs.Z)
    if isinstance(z, (int, float)) and math.isfinite(z):
        return float(z)
    if fidelity_param not in trial.params:
        return None
    dist = trial.distributions[fidelity_param]
    if not isinstance(dist, (FloatDistribution, IntDistribution)) or dist.high <= dist.low:
        return None
    value, low, high = float(trial.params[fidelity_param]), float(dist.low), float(dist.high)
    if dist.log:
        value, low, high = math.log(value), math.log(low), math.log(high)
    return min(1.0, max(0.0, (value - low) / (high - low)))


def _phase(trial: FrozenTrial, z: float | None) -> str:
    if attrs.CONFIRMATION_OF in trial.user_attrs:
        return PHASE_CONFIRMATION
    phase = trial.user_attrs.get(attrs.PHASE)
    if phase == "startup":
        return PHASE_STARTUP
    if phase is None:
        return PHASE_OTHER
    return PHASE_ZMAX if z is None or z >= _FULL_Z else PHASE_CLIMB


def _int_or_none(value: Any) -> int | None:
    return int(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _float_or_none(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def study_rows(study: optuna.Study, *, fidelity_param: str = "z") -> list[TrialRow]:
    """One :class:`TrialRow` per trial of ``study`` (WAITING trials left out), by number."""
    trials = [t for t in study.get_trials(deepcopy=False) if t.state != TrialState.WAITING]
    finished = sorted(
        (t for t in trials if t.state.is_finished() and t.datetime_complete is not None),
        key=lambda t: (t.datetime_complete, t.number),
    )
    cumulative: dict[int, float] = {}
    spent = 0.0
    for t in finished:
        spent += _float_or_none(t.user_attrs.get(attrs.COST)) or 0.0
        cumulative[t.number] = spent
    rows = []
    for t in sorted(trials, key=lambda t: t.number):
        z = _normalised_z(t, fidelity_param)
        loaded = _int_or_none(t.user_attrs.get(attrs.WARM_STARTED_FROM))
        named = _int_or_none(t.user_attrs.get(attrs.WARM_START_TRIAL))
        path = t.user_attrs.get(attrs.Z_PATH)
        z_path = tuple(float(v) for v in path) if isinstance(path, list) else ()
        value = t.value if t.state == TrialState.COMPLETE else None
        rows.append(
            TrialRow(
                number=t.number,
                state=t.state.name,
                value=_float_or_none(value),
                z=z,
                phase=_phase(t, z),
                cost=_float_or_none(t.user_attrs.get(attrs.COST)),
                cumulative_cost=cumulative.get(t.number),
                source=loaded if loaded is not None else named,
                source_loaded=loaded is not None,
                z_path=z_path,
                stop_reason=(
                    str(t.user_attrs[attrs.STOP_REASON])
                    if attrs.STOP_REASON in t.user_attrs
                    else None
                ),
                n_reports=len(t.intermediate_values),
            )
        )
    return rows


def _better(direction: StudyDirection) -> Callable[[float, float], bool]:
    if direction == StudyDirection.MINIMIZE:
        return lambda a, b: a < b
    return lambda a, b: a > b


def _answer(rows: Sequence[TrialRow], direction: StudyDirection) -> TrialRow | None:
    better = _better(direction)
    best: TrialRow | None = None
    for row in rows:
        if (
            row.full_difficulty
            and row.value is not None
            and (
                best is None or better(row.value, best.value)  # type: ignore[arg-type]
            )
        ):
            best = row
    return best


def _fmt(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _z_text(z: float | None) -> str:
    return "1 (no fidelity)" if z is None else f"{z:.3g}"


def _hover(row: TrialRow) -> str:
    lines = [
        f"trial {row.number} ({row.state})",
        f"z = {_z_text(row.z)}",
        f"value = {_fmt(row.value)}",
        f"cost = {_fmt(row.cost)}",
        f"phase: {row.phase}",
    ]
    if row.z_path and len(row.z_path) > 1:
        lines.append("z path: " + " > ".join(f"{v:.2f}" for v in row.z_path))
    if row.source is not None:
        verb = "warm-started from" if row.source_loaded else "source named"
        lines.append(f"{verb} trial {row.source}")
    if row.stop_reason:
        lines.append(f"stop: {row.stop_reason}")
    return "<br>".join(lines)


def _empty(fig: go.Figure, text: str) -> go.Figure:
    fig.add_annotation(
        text=text, x=0.5, y=0.5, xref="paper", yref="paper", showarrow=False, font={"size": 14}
    )
    return fig


def _new_figure(title: str, xlabel: str, ylabel: str) -> go.Figure:
    import plotly.graph_objects as go

    fig = go.Figure()
    fig.update_layout(
        title={"text": title},
        xaxis_title=xlabel,
        yaxis_title=ylabel,
        template="plotly_white",
        legend={"orientation": "h", "y": -0.2},
        margin={"l": 60, "r": 20, "t": 70, "b": 80},
    )
    return fig


def best_at_full_difficulty_figure(
    study: optuna.Study, rows: Sequence[TrialRow] | None = None, *, cost_unit: str = "samples"
) -> go.Figure:
    """Best value at z_max against the cumulative cost of the finished trials (a step line).

    Each trial at z_max is a marker; the answer (the best of them) is labelled. Trials at lower
    z spend budget but do not enter the line: their values are of easier tasks. The cost axis
    starts at 0 and ends at the cost spent so far, so the spending before the first trial at
    z_max shows.
    """
    import plotly.graph_objects as go

    rows = study_rows(study) if rows is None else rows
    direction = study.direction
    better = _better(direction)
    done = sorted(
        (r for r in rows if r.cumulative_cost is not None),
        key=lambda r: r.cumulative_cost,  # type: ignore[arg-type, return-value]
    )
    answer = _answer(rows, direction)
    title = "Best value at full difficulty (z = 1) against cost spent"
    if answer is not None:
        title += f"<br><sup>answer: trial {answer.number}, value {_fmt(answer.value)}</sup>"
    fig = _new_figure(
        title,
        f"cost spent: summed cost of the finished trials ({cost_unit})",
        "best value at z = 1",
    )
    xs: list[float] = []
    ys: list[float] = []
    best: float | None = None
    for r in done:
        if r.full_difficulty and r.value is not None and (best is None or better(r.value, best)):
            best = r.value
        if best is not None:
            xs.append(r.cumulative_cost)  # type: ignore[arg-type]
            ys.append(best)
    full = [r for r in done if r.full_difficulty and r.value is not None]
    if done:
        spent = done[-1].cumulative_cost or 0.0
        fig.update_xaxes(range=[0.0, spent * 1.03 if spent > 0 else 1.0])
    if not full:
        n_low = sum(r.value is not None for r in done)
        return _empty(fig, f"no trial has finished at full difficulty yet ({n_low} at lower z)")
    fig.add_trace(
        go.Scatter(
            x=xs,
            y=ys,
            mode="lines",
            line={"shape": "hv", "color": "#d62728"},
            name="best at z = 1 so far",
            hoverinfo="skip",
        )
    )
    fig.add_trace(
        go.Scatter(
            x=[r.cumulative_cost for r in full],
            y=[r.value for r in full],
            mode="markers",
            marker={"color": "#d62728", "size": 9},
            name="trials at z = 1",
            text=[_hover(r) for r in full],
            hovertemplate="%{text}<extra></extra>",
        )
    )
    if answer is not None and answer.cumulative_cost is not None:
        fig.add_annotation(
            x=answer.cumulative_cost,
            y=answer.value,
            text=f"answer: trial {answer.number}",
            showarrow=True,
            arrowhead=2,
            ax=-40,
            ay=40,
        )
    return fig


def fidelity_figure(study: optuna.Study, rows: Sequence[TrialRow] | None = None) -> go.Figure:
    """z of each trial against its number, one colour per phase, the climbed z path as a bar."""
    import plotly.graph_objects as go

    rows = study_rows(study) if rows is None else rows
    fig = _new_figure(
        "Difficulty z of each trial (1 = the original task)", "trial number", "z (normalised)"
    )
    fig.update_yaxes(range=[-0.05, 1.05])
    if not rows:
        return _empty(fig, "no trials yet")
    seg_x: list[float | None] = []
    seg_y: list[float | None] = []
    for r in rows:
        if r.z is not None and len(r.z_path) > 1:
            seg_x += [r.number, r.number, None]
            seg_y += [min(r.z_path), r.z, None]
    if seg_x:
        fig.add_trace(
            go.Scatter(
                x=seg_x,
                y=seg_y,
                mode="lines",
                line={"color": "#c5d8ec", "width": 5},
                name="z path climbed by Algorithm 1",
                hoverinfo="skip",
            )
        )
    for phase, colour in _PHASE_COLOURS.items():
        members = [r for r in rows if r.phase == phase]
        if not members:
            continue
        fig.add_trace(
            go.Scatter(
                x=[r.number for r in members],
                y=[1.0 if r.z is None else r.z for r in members],
                mode="markers",
                marker={
                    "color": colour,
                    "size": 10,
                    "symbol": [_STATE_SYMBOLS.get(r.state, "circle") for r in members],
                },
                name=phase,
                text=[_hover(r) for r in members],
                hovertemplate="%{text}<extra></extra>",
            )
        )
    return fig


def lineage_figure(study: optuna.Study, rows: Sequence[TrialRow] | None = None) -> go.Figure:
    """Warm-start lineage: an arrow from each source trial to the trial that started from it."""
    import plotly.graph_objects as go

    rows = study_rows(study) if rows is None else rows
    fig = _new_figure(
        "Warm-start lineage (arrow: source trial -> trial trained from its checkpoint)",
        "trial number",
        "z (normalised)",
    )
    fig.update_yaxes(range=[-0.05, 1.05])
    if not rows:
        return _empty(fig, "no trials yet")
    by_number = {r.number: r for r in rows}
    edges = [(by_number[r.source], r) for r in rows if r.source in by_number]
    roots = [r for r in rows if r.source is None]
    children = [r for r in rows if r.source is not None]
    for members, name, colour in (
        (roots, "trained from scratch", "#7f7f7f"),
        (children, "warm-started", "#2ca02c"),
    ):
        if members:
            fig.add_trace(
                go.Scatter(
                    x=[r.number for r in members],
                    y=[1.0 if r.z is None else r.z for r in members],
                    mode="markers+text",
                    text=[str(r.number) for r in members],
                    textposition="top center",
                    marker={"color": colour, "size": 10},
                    name=name,
                    customdata=[_hover(r) for r in members],
                    hovertemplate="%{customdata}<extra></extra>",
                )
            )
    for source, target in edges:
        fig.add_annotation(
            x=target.number,
            y=1.0 if target.z is None else target.z,
            ax=source.number,
            ay=1.0 if source.z is None else source.z,
            xref="x",
            yref="y",
            axref="x",
            ayref="y",
            showarrow=True,
            arrowhead=2,
            arrowsize=1,
            arrowwidth=1.2,
            arrowcolor="#2ca02c" if target.source_loaded else "#98df8a",
            standoff=6,
            text="",
        )
    if not edges:
        fig.add_annotation(
            text="no trial was warm-started yet",
            x=0.5,
            y=1.02,
            xref="paper",
            yref="paper",
            showarrow=False,
        )
    return fig


def lengthscale_figure(fits: Sequence[LengthScaleFit] | None) -> go.Figure:
    """Fitted length scales per parameter (short = sensitive); bound-stuck ones greyed out."""
    import plotly.graph_objects as go

    fig = _new_figure(
        "Fitted GP length scales (short = sensitive; unit-cube units, log scale)",
        "length scale",
        "",
    )
    fig.update_xaxes(type="log")
    if not fits:
        return _empty(fig, "too few finished trials to fit the GP")
    ordered = list(reversed(fits))  # plotly draws the first bar at the bottom
    for determined, name, colour in (
        (True, "fitted", "#1f77b4"),
        (False, "not determined by the data (at a bound of the fit)", "#d9d9d9"),
    ):
        members = [f for f in ordered if (f.at_bound is None) == determined]
        if not members:
            continue
        fig.add_trace(
            go.Bar(
                x=[f.lengthscale for f in members],
                y=[f.name for f in members],
                orientation="h",
                marker={"color": colour, "line": {"color": "#555555", "width": 0.5}},
                name=name,
                text=[f"{f.lengthscale:.3g}" if determined else "not determined" for f in members],
                textposition="auto",
                customdata=[f.reading for f in members],
                hovertemplate="%{y}: %{x:.3g}<br>%{customdata}<extra></extra>",
            )
        )
    fig.update_yaxes(categoryorder="array", categoryarray=[f.name for f in ordered])
    lower, upper = fits[0].lower, fits[0].upper
    for bound in (lower, upper):
        fig.add_vline(x=bound, line={"dash": "dash", "color": "#999999"})
    ticks = sorted({lower, upper, *(10.0**k for k in range(-3, 4) if lower < 10.0**k < upper)})
    fig.update_xaxes(
        range=[math.log10(lower) - 0.2, math.log10(upper) + 0.2],
        tickvals=ticks,
        ticktext=[f"{t:g}" for t in ticks],
    )
    fig.update_layout(height=max(350, 28 * len(fits) + 160), barmode="overlay")
    return fig


def answer_summary(study: optuna.Study, rows: Sequence[TrialRow] | None = None) -> str:
    """One line: the answer at full difficulty, and whether Optuna's best trial is another one."""
    rows = study_rows(study) if rows is None else rows
    answer = _answer(rows, study.direction)
    complete = [r for r in rows if r.value is not None]
    optuna_best = _optuna_best(study, complete)
    if answer is None:
        text = f"no trial at full difficulty (z = 1) yet; {len(complete)} COMPLETE at lower z"
    else:
        text = f"trial {answer.number}, value {_fmt(answer.value, 6)} at z = 1"
    if optuna_best is not None and (answer is None or optuna_best.number != answer.number):
        text += (
            f"; Optuna's Best Trial {optuna_best.number} ran at z = {_z_text(optuna_best.z)} "
            f"(an easier task): not comparable"
        )
    return text


def answer_figure(
    study: optuna.Study, rows: Sequence[TrialRow] | None = None, *, cost_unit: str = "samples"
) -> go.Figure:
    """A text panel for the study page: which trial is the answer, and why not Optuna's best."""
    rows = study_rows(study) if rows is None else rows
    answer = _answer(rows, study.direction)
    complete = [r for r in rows if r.value is not None]
    optuna_best = _optuna_best(study, complete)
    fig = _new_figure("The answer at full difficulty (z = 1)", "", "")
    if answer is None:
        lines = [f"No trial has finished at z = 1 yet ({len(complete)} COMPLETE at lower z)."]
    else:
        lines = [
            f"<b>Trial {answer.number}</b>: value <b>{_fmt(answer.value, 6)}</b> at z = 1,",
            f"cost {_fmt(answer.cost)} {cost_unit}, the best of "
            f"{sum(r.full_difficulty for r in complete)} trials at full difficulty.",
        ]
    if optuna_best is not None and (answer is None or optuna_best.number != answer.number):
        lines += [
            "",
            f"The 'Best Trial' card (Optuna's best, trial {optuna_best.number}, "
            f"value {_fmt(optuna_best.value)}) ran at z = {_z_text(optuna_best.z)}:",
            "an easier task, so its value is not comparable and it is not the answer.",
        ]
    lines += ["", "z of each trial: user attribute cmfbo_z (1 = the original task)."]
    fig.add_annotation(
        text="<br>".join(lines),
        x=0.02,
        y=0.5,
        xref="paper",
        yref="paper",
        xanchor="left",
        align="left",
        showarrow=False,
        font={"size": 15},
    )
    fig.update_xaxes(visible=False)
    fig.update_yaxes(visible=False)
    fig.update_layout(height=320)
    return fig


def _lengthscale_fits(study: optuna.Study, fidelity_param: str) -> list[LengthScaleFit] | None:
    from optuna_cmfbo.analysis import lengthscale_fits

    try:
        return lengthscale_fits(study, fidelity_param=fidelity_param)
    except ValueError as exc:
        _logger.debug("no length-scale figure yet: %s", exc)
        return None


def build_figures(
    study: optuna.Study,
    *,
    fidelity_param: str = "z",
    lengthscales: bool = True,
    cost_unit: str = "samples",
) -> dict[str, go.Figure]:
    """The figures of this module for ``study``, keyed as :data:`FIGURE_IDS`.

    ``lengthscales=False`` leaves out the length-scale figure (it fits a GP). ``cost_unit``
    names the unit of the ``cost`` attribute on the cost axis.
    """
    rows = study_rows(study, fidelity_param=fidelity_param)
    figures = {
        "answer": answer_figure(study, rows, cost_unit=cost_unit),
        "best": best_at_full_difficulty_figure(study, rows, cost_unit=cost_unit),
        "fidelity": fidelity_figure(study, rows),
        "lineage": lineage_figure(study, rows),
    }
    if lengthscales:
        figures["lengthscales"] = lengthscale_figure(_lengthscale_fits(study, fidelity_param))
    return figures


def answer_note(study: optuna.Study, *, fidelity_param: str = "z") -> str:
    """Markdown for the study note: which trial is the answer, and why others do not compare."""
    rows = study_rows(study, fidelity_param=fidelity_param)
    answer = _answer(rows, study.direction)
    complete = [r for r in rows if r.value is not None]
    n_full = sum(r.full_difficulty for r in complete)
    lines = ["## The answer at full difficulty", ""]
    if answer is None:
        lines.append(
            f"No trial has finished at full difficulty (z = 1) yet: {len(complete)} COMPLETE "
            f"trials, all at lower difficulty. Their values are of easier tasks; none is an answer."
        )
    else:
        lines.append(
            f"**Trial {answer.number}**, value **{_fmt(answer.value, 6)}** at z = 1, the best of "
            f"{n_full} COMPLETE trials at full difficulty (`optuna_cmfbo.best_trial(study)`)."
        )
    optuna_best = _optuna_best(study, complete)
    if optuna_best is not None and (answer is None or optuna_best.number != answer.number):
        lines += [
            "",
            f"Optuna's best trial (the dashboard's *Best Trial*, `study.best_trial`) is trial "
            f"{optuna_best.number}, value {_fmt(optuna_best.value, 6)} at z = "
            f"{_z_text(optuna_best.z)}: **not the answer**. It ran an easier task, and values "
            f"at different z measure different tasks, so they are not comparable; Optuna "
            f"compares every COMPLETE trial whatever its z.",
        ]
    lines += [
        "",
        "Each trial's difficulty is the user attribute `cmfbo_z` (0 = easiest, 1 = the original "
        "task); its cost is `cost`, its warm-start source `warm_started_from`. The figures "
        f"`{FIGURE_IDS['best']}` and `{FIGURE_IDS['fidelity']}` below show the best value at "
        "z = 1 against cost spent and the difficulty of every trial.",
    ]
    return "\n".join(lines)


def _optuna_best(study: optuna.Study, complete: Sequence[TrialRow]) -> TrialRow | None:
    better = _better(study.direction)
    best: TrialRow | None = None
    for row in complete:
        if best is None or better(row.value, best.value):  # type: ignore[arg-type]
            best = row
    return best


def trial_note(
    row: TrialRow, *, cost_unit: str = "samples", intermediate_values: str | None = None
) -> str:
    """Markdown for a finished trial's note: z, cost, stop reason and warm start, in words.

    ``intermediate_values``: what the objective's ``trial.report`` values are, said in the note
    of a trial that reported some (they are often on another scale than the value).
    """
    if row.z is None:
        difficulty = "the original task (no fidelity parameter)"
    elif row.z >= _FULL_Z:
        difficulty = "full difficulty, z = 1 (the original task)"
    else:
        difficulty = (
            f"z = {row.z:.3g} of 1 (an easier task; its value is not comparable with z = 1)"
        )
    lines = [f"## Trial {row.number}: {row.state}", "", f"- Difficulty: {difficulty}."]
    if row.value is not None:
        lines.append(f"- Value: {_fmt(row.value, 6)}.")
    lines.append(
        "- Cost: unknown (no `cost` attribute)."
        if row.cost is None
        else f"- Cost: {row.cost:,.6g} {cost_unit}."
    )
    lines.append(f"- Chosen by: {row.phase}.")
    if row.z_path and len(row.z_path) > 1:
        lines.append("- Algorithm 1 climbed z " + " -> ".join(f"{v:.2f}" for v in row.z_path) + ".")
    if row.stop_reason:
        lines.append(f"- Training stopped: {row.stop_reason}.")
    if intermediate_values and row.n_reports:
        lines.append(f"- Intermediate values ({row.n_reports}): {intermediate_values}.")
    if row.source is None:
        lines.append("- Trained from scratch (no warm start).")
    elif row.source_loaded:
        lines.append(f"- Warm-started from the checkpoint of trial {row.source}.")
    else:
        lines.append(
            f"- The sampler named trial {row.source} as warm-start source; the objective did "
            f"not report loading it."
        )
    return "\n".join(lines)


def _save_trial_note(study: optuna.Study, trial: FrozenTrial, body: str) -> bool:
    from optuna_dashboard import get_note, save_note

    live = _optuna_private.live_trial(study, trial)
    if get_note(live) == body:
        return False
    save_note(live, body)
    return True


def save_trial_notes(
    study: optuna.Study,
    *,
    fidelity_param: str = "z",
    cost_unit: str = "samples",
    intermediate_values: str | None = None,
) -> int:
    """Write :func:`trial_note` on every finished trial whose note differs; how many were written.

    Raises:
        ImportError: when optuna-dashboard is not installed.
    """
    trials = {t.number: t for t in study.get_trials(deepcopy=False)}
    written = 0
    for row in study_rows(study, fidelity_param=fidelity_param):
        trial = trials[row.number]
        if trial.state.is_finished():
            body = trial_note(row, cost_unit=cost_unit, intermediate_values=intermediate_values)
            written += _save_trial_note(study, trial, body)
    return written


def save_study_figures(
    study: optuna.Study,
    *,
    fidelity_param: str = "z",
    lengthscales: bool = True,
    note: bool = True,
    cost_unit: str = "samples",
) -> dict[str, go.Figure]:
    """Save (or replace) the figures and the answer note in ``study`` for optuna-dashboard.

    Each figure goes under its id in :data:`FIGURE_IDS`; saving again replaces it. The study user
    attribute ``cmfbo_answer`` (shown beside the dashboard's Best Trial card) gets
    :func:`answer_summary`. The study note is rewritten only when its text changed (a note edited
    in the dashboard is replaced).

    Raises:
        ImportError: when optuna-dashboard is not installed (``pip install optuna-dashboard``).
    """
    from optuna_dashboard import get_note, save_note, save_plotly_graph_object

    figures = build_figures(
        study, fidelity_param=fidelity_param, lengthscales=lengthscales, cost_unit=cost_unit
    )
    for key, figure in figures.items():
        save_plotly_graph_object(study, figure, graph_object_id=FIGURE_IDS[key])
    summary = answer_summary(study, study_rows(study, fidelity_param=fidelity_param))
    if study.user_attrs.get(attrs.ANSWER) != summary:
        study.set_user_attr(attrs.ANSWER, summary)
    if note:
        body = answer_note(study, fidelity_param=fidelity_param)
        if get_note(study) != body:
            save_note(study, body)
    return figures


class DashboardFigures:
    """Study callback: keep the figures, the answer note and trial notes current in the study.

    ``study.optimize(objective, callbacks=[DashboardFigures()])`` after each finished trial
    writes that trial's note (:func:`trial_note`, once) and refreshes the figures and the study
    note (:func:`save_study_figures`), at most once per ``min_interval_s`` seconds; the
    length-scale figure, which fits a GP, at most once per ``lengthscale_interval_s``.
    ``cost_unit`` names the unit of the ``cost`` attribute in the figures and notes;
    ``intermediate_values`` says in the trial notes what the reported values are. Call
    :meth:`refresh` after ``optimize`` to save the final state. An error while saving is logged
    as a warning and never stops the study.

    Raises:
        ValueError: for a negative interval.
        ImportError: when optuna-dashboard is not installed.
    """

    def __init__(
        self,
        *,
        fidelity_param: str = "z",
        min_interval_s: float = 0.0,
        lengthscale_interval_s: float = 60.0,
        trial_notes: bool = True,
        cost_unit: str = "samples",
        intermediate_values: str | None = None,
    ) -> None:
        for name, value in (
            ("min_interval_s", min_interval_s),
            ("lengthscale_interval_s", lengthscale_interval_s),
        ):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {name}={value!r}")
        import optuna_dashboard  # noqa: F401  (fail at construction, not after the first trial)

        self.fidelity_param = fidelity_param
        self.min_interval_s = float(min_interval_s)
        self.lengthscale_interval_s = float(lengthscale_interval_s)
        self.trial_notes = trial_notes
        self.cost_unit = cost_unit
        self.intermediate_values = intermediate_values
        self._last_save = -math.inf
        self._last_lengthscales = -math.inf

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        try:
            if self.trial_notes:
                self._note_trial(study, trial)
            now = time.monotonic()
            if now - self._last_save >= self.min_interval_s:
                lengthscales = now - self._last_lengthscales >= self.lengthscale_interval_s
                self._save(study, lengthscales=lengthscales)
        except Exception as exc:  # a figure must never stop a study
            _logger.warning(
                "could not save the dashboard figures of trial %d: %r", trial.number, exc
            )

    def refresh(self, study: optuna.Study) -> None:
        """Save every figure, the study note and any missing or stale trial note now.

        Call it after ``optimize`` (or for a stored study): trials run without the callback, or
        finished by another worker, get their notes too.
        """
        self._save(study, lengthscales=True)
        if self.trial_notes:
            save_trial_notes(
                study,
                fidelity_param=self.fidelity_param,
                cost_unit=self.cost_unit,
                intermediate_values=self.intermediate_values,
            )

    def _save(self, study: optuna.Study, *, lengthscales: bool) -> None:
        save_study_figures(
            study,
            fidelity_param=self.fidelity_param,
            lengthscales=lengthscales,
            cost_unit=self.cost_unit,
        )
        if lengthscales:
            self._last_lengthscales = time.monotonic()
        self._last_save = time.monotonic()

    def _note_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        rows = study_rows(study, fidelity_param=self.fidelity_param)
        row = next((r for r in rows if r.number == trial.number), None)
        if row is not None:
            body = trial_note(
                row, cost_unit=self.cost_unit, intermediate_values=self.intermediate_values
            )
            _save_trial_note(study, trial, body)


def write_pngs(figures: dict[str, go.Figure], out_dir: str | Path, *, dpi: int = 100) -> list[Path]:
    """Write each figure as ``<out_dir>/<FIGURE_IDS[key]>.png``, drawn with matplotlib.

    plotly's own PNG export needs kaleido and a browser; matplotlib redraws the figures of this
    module from their traces (scatter, lines, horizontal bars, arrows), which is all they use.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for key, figure in figures.items():
        path = out / f"{FIGURE_IDS.get(key, key)}.png"
        with plt.style.context("default"):  # not a style another library left set
            fig = _to_matplotlib(figure, plt)
            fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths


_MPL_MARKERS = {"circle": "o", "triangle-down": "v", "x": "x", "circle-open": "o"}


def _plain(text: str | None) -> str:
    return "" if not text else text.replace("<br>", "\n").replace("<sup>", "").replace("</sup>", "")


def _to_matplotlib(figure: go.Figure, plt: Any) -> Any:
    layout = figure.layout
    height = (layout.height or 450) / 100
    fig, ax = plt.subplots(figsize=(8, max(3.5, height * 0.9)))
    ax.set_title(_plain(layout.title.text), fontsize=10)
    ax.set_xlabel(layout.xaxis.title.text or "")
    ax.set_ylabel(layout.yaxis.title.text or "")
    for trace in figure.data:
        if trace.type == "bar":
            ax.barh(
                list(trace.y),
                list(trace.x),
                color=trace.marker.color,
                label=trace.name,
                edgecolor="#555555",
                linewidth=0.5,
            )
            continue
        xs, ys = list(trace.x or ()), list(trace.y or ())
        mode = trace.mode or "markers"
        if "lines" in mode:
            line_x = [math.nan if v is None else v for v in xs]
            line_y = [math.nan if v is None else v for v in ys]
            style = "-"
            if trace.line.shape == "hv":
                ax.step(line_x, line_y, where="post", color=trace.line.color, label=trace.name)
            else:
                width = (trace.line.width or 2) * 0.8
                ax.plot(line_x, line_y, style, color=trace.line.color, lw=width, label=trace.name)
        if "markers" in mode:
            symbols = trace.marker.symbol
            symbol_list = (
                list(symbols) if isinstance(symbols, (list, tuple)) else [symbols] * len(xs)
            )
            labelled = False
            for symbol in dict.fromkeys(symbol_list):
                idx = [i for i, s in enumerate(symbol_list) if s == symbol]
                marker = _MPL_MARKERS.get(symbol or "circle", "o")
                face = "none" if symbol == "circle-open" else trace.marker.color
                edge = None if marker == "x" else trace.marker.color
                ax.scatter(
                    [xs[i] for i in idx],
                    [ys[i] for i in idx],
                    marker=marker,
                    facecolors=face,
                    edgecolors=edge,
                    s=40,
                    label=None if labelled else trace.name,
                    zorder=3,
                )
                labelled = True
        if "text" in mode and trace.text is not None:
            for x, y, label in zip(xs, ys, trace.text, strict=False):
                ax.annotate(
                    str(label),
                    (x, y),
                    textcoords="offset points",
                    xytext=(0, 6),
                    ha="center",
                    fontsize=7,
                )
    for annotation in layout.annotations:
        if annotation.axref == "x" and annotation.showarrow:
            ax.annotate(
                "",
                xy=(annotation.x, annotation.y),
                xytext=(annotation.ax, annotation.ay),
                arrowprops={"arrowstyle": "->", "color": annotation.arrowcolor or "k"},
            )
        elif annotation.xref == "paper":
            ax.text(
                annotation.x,
                annotation.y,
                _plain(annotation.text).replace("<b>", "").replace("</b>", ""),
                transform=ax.transAxes,
                ha="left" if annotation.xanchor == "left" else "center",
                va="center",
            )
        elif annotation.showarrow:
            ax.annotate(
                _plain(annotation.text),
                xy=(annotation.x, annotation.y),
                xytext=(annotation.ax or 0, -(annotation.ay or 0)),
                textcoords="offset points",
                ha="center",
                arrowprops={"arrowstyle": "->"},
            )
    for shape in layout.shapes:
        if shape.type == "line" and shape.x0 == shape.x1:
            ax.axvline(shape.x0, ls="--", color="#999999", lw=0.8)
    if layout.xaxis.visible is False:
        ax.set_axis_off()
    if layout.xaxis.type == "log":
        ax.set_xscale("log")
    if layout.yaxis.range is not None:
        ax.set_ylim(*layout.yaxis.range)
    if layout.xaxis.tickvals is not None:
        ax.set_xticks(list(layout.xaxis.tickvals), list(layout.xaxis.ticktext or ()))
        ax.minorticks_off()
    if layout.xaxis.range is not None:
        low, high = layout.xaxis.range
        log = layout.xaxis.type == "log"
        ax.set_xlim(10**low if log else low, 10**high if log else high)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
