"""``cmfbo compare {morphology,deepmimic}``: the paper's sampler comparison, resumable.

One study per sampler and seed in one storage, every study with the same sample budget
(``CostBudget(N_total)`` of the preset, or ``--budget``), then the outputs of the paper's
comparison (Yang & Yin 2021, Fig. 8/9 and Table 4) in ``--out`` (docs/compare.md):

* ``best_curve.png`` / ``best_curve.csv``: best f(x, 1) so far against cumulative samples,
  median and interquartile band over seeds, one line per sampler
  (:func:`optuna_cmfbo.comparison.best_curve`, :func:`~optuna_cmfbo.comparison.curve_band`);
* ``fidelity_spread.md`` / ``.csv``: how each sampler's samples spread over fidelity bins
  (:func:`optuna_cmfbo.comparison.fidelity_spread`);
* ``trials.csv``: every trial of every study;
* ``final_check.png`` / ``.csv`` and ``final_check/*.json``: each sampler's best configuration
  (best f(x, 1) over its seeds; the GP's pick at z = 1 if it never ran there) re-trained at
  z = 1 from scratch for the preset's per-trial sample cap, the same for every sampler, with
  its learning curve (paper Fig. 8, right);
* ``answer_retrain.csv`` and ``answer_retrain/*.json`` (with ``--retrain-answers K``): each
  study's answer, its best f(x, 1) within the budget, trained K more times as it ran (same x,
  same warm-start checkpoint, other training seeds). A study's answer is the best of its noisy
  trainings at z = 1, so it flatters a sampler that trains many configurations there (the
  winner's curse); the re-trained mean does not;
* ``summary.md``: the command, machine, load, wall time, the final medians and the targets of
  docs/compare.md.

Samplers (``--samplers``): ``cmfbo`` (:class:`~optuna_cmfbo.CMFBOSampler`, curriculum fidelity,
policy transfer), ``boca`` (:class:`~optuna_cmfbo.BOCASampler` on training iterations
N(z) = a + b z at full difficulty, as in the paper's comparison), and three single-fidelity
samplers that only ever run the original task, z = 1: ``gp-ucb``
(:class:`~optuna_cmfbo.GPUCBSampler`), ``gp`` (Optuna's ``GPSampler``) and ``tpe`` (Optuna's
``TPESampler``), the latter two wrapped in :class:`~optuna_cmfbo.single_fidelity.
FixedFidelitySampler`; and, only when named, ``cmfbo-observed``: CMFBO with
``ei_threshold="observed"`` (what ``cmfbo optimize`` uses for new RL studies), and
``cmfbo-reserve``: CMFBO that keeps one trial's worth of the budget for its confirmation trial
(:class:`ConfirmationReserve`), so that its answer at z = 1 lands within the budget. The
objective is the same for all.

Resuming: rerun the same command. Finished studies (budget spent, and for the multi-fidelity
samplers a trial at z = 1, see the confirmation trial of ``cmfbo optimize``) get no new trial;
an unfinished one continues (a trial left RUNNING by a kill is failed by Optuna's heartbeat as
in ``cmfbo optimize``); finished final-check and answer re-training runs are kept. Studies run
seed by seed, each seed through every sampler, so a comparison stopped early has whole seeds.
One progress bar counts the samples spent of the whole comparison (studies, final check,
answers re-trained).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import platform
import shlex
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cmfbo_cli import arguments
from cmfbo_cli._common import (
    OBJECTIVES,
    PRUNERS,
    add_objective_arguments,
    make_pruner,
    quiet_libraries,
    reporting_errors,
    resolve_skill,
)
from cmfbo_cli.optimize import ConfirmationReserve, reserve_stopped

if TYPE_CHECKING:
    import numpy as np
    import optuna

__all__ = ["SAMPLERS", "register", "run_compare", "study_name"]

_logger = logging.getLogger(__name__)

#: What ``--samplers`` runs when not given: every sampler but CMFBO's variants.
DEFAULT_SAMPLERS = ("cmfbo", "gp", "tpe", "boca", "gp-ucb")
SAMPLERS = (*DEFAULT_SAMPLERS, "cmfbo-observed", "cmfbo-reserve")
#: CMFBO and its variants: the samplers whose answer is confirmed with policy transfer.
CMFBO_SAMPLERS = frozenset({"cmfbo", "cmfbo-observed", "cmfbo-reserve"})
#: Samplers that run the original task only (z = 1).
SINGLE_FIDELITY = frozenset({"gp", "tpe", "gp-ucb"})
#: Line colours of the figures, one per sampler (the same in every figure).
COLOURS = {
    "cmfbo": "tab:red",
    "gp": "tab:blue",
    "tpe": "tab:green",
    "boca": "tab:purple",
    "gp-ucb": "tab:orange",
    "cmfbo-observed": "tab:brown",
    "cmfbo-reserve": "tab:pink",
}
#: Study attribute set when :class:`ConfirmationReserve` ended the search: the budget it kept
#: room in (a rerun with that budget does not resume it; see ``reserve_stopped``).
RESERVE_STOP = "compare_reserve_stop"


def register(subparsers: Any) -> None:
    """Add ``compare`` to the ``cmfbo`` subcommands."""
    from objectives.tasks.presets import PRESET_NAMES

    cmp = subparsers.add_parser(
        "compare",
        help="compare samplers on an RL objective (the paper's Fig. 8/9, Table 4), resumable",
        description=(
            "One study per sampler and seed in one storage with the same sample budget, then "
            "figures and tables in --out. Rerun the same command to resume."
        ),
    )
    add_objective_arguments(cmp, OBJECTIVES, help="what to optimise")
    cmp.add_argument("--preset", choices=PRESET_NAMES, default="bench", help="budget preset")
    cmp.add_argument(
        "--samplers",
        type=arguments.comma_choices(SAMPLERS, "sampler"),
        default=DEFAULT_SAMPLERS,
        help="comma-separated samplers to compare (default: all but cmfbo-observed, CMFBO with "
        "ei_threshold='observed', the choice of cmfbo optimize for new RL studies, and "
        "cmfbo-reserve, CMFBO keeping one trial of the budget for its confirmation)",
    )
    cmp.add_argument(
        "--seeds",
        type=arguments.positive_int,
        default=3,
        help="seeds per sampler: first..first+N-1 (see --first-seed)",
    )
    cmp.add_argument(
        "--first-seed",
        type=arguments.nonnegative_int,
        default=0,
        help="the first seed (several processes can then run the seeds of one sampler apart)",
    )
    cmp.add_argument(
        "--storage",
        type=arguments.storage_url,
        default="sqlite:///compare.db",
        help="Optuna storage URL (one for all the studies)",
    )
    cmp.add_argument(
        "--out", type=arguments.output_folder, default=Path("compare"), help="figures and tables"
    )
    cmp.add_argument("--pruner", choices=PRUNERS, default="none", help="trial pruner")
    cmp.add_argument(
        "--budget",
        type=arguments.positive_float,
        default=None,
        help="N_total per study in samples (default: the preset's)",
    )
    cmp.add_argument(
        "--checkpoint-dir",
        type=arguments.output_folder,
        default=None,
        help="where trial checkpoints go (default: next to the storage)",
    )
    cmp.add_argument(
        "--final-check-seeds",
        type=arguments.nonnegative_int,
        default=1,
        help="re-training runs of each sampler's best configuration (0: no final check)",
    )
    cmp.add_argument(
        "--retrain-answers",
        type=arguments.nonnegative_int,
        default=0,
        metavar="K",
        help="train each study's answer (its best f(x, 1) within the budget) K more times, as "
        "it ran but with other training seeds, and report the mean beside it (default 0: not)",
    )
    cmp.add_argument(
        "--report-only",
        action="store_true",
        help="write the outputs from what the storage holds; run nothing",
    )
    cmp.add_argument(
        "--rollout-workers",
        type=arguments.nonnegative_int,
        default=None,
        help="processes stepping one trial's environments (default: the cores available, at "
        "most the preset's environments; 0 or 1: in the trial's process, e.g. when several "
        "comparisons share the machine)",
    )
    cmp.add_argument("--no-progress", action="store_true", help="no progress bar")
    cmp.set_defaults(func=reporting_errors(run_compare, "compare"))


# ------------------------------------------------------------------------------------------------
# Arguments and the objective.
# ------------------------------------------------------------------------------------------------


def parse_samplers(text: str) -> list[str]:
    """``"cmfbo,gp"`` -> ``["cmfbo", "gp"]``; ``ValueError`` for an unknown or repeated name."""
    names = [part.strip() for part in text.split(",") if part.strip()]
    if not names:
        raise ValueError(f"--samplers needs at least one of {','.join(SAMPLERS)}, got {text!r}")
    for name in names:
        if name not in SAMPLERS:
            raise ValueError(f"--samplers: unknown sampler {name!r}; known: {','.join(SAMPLERS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"--samplers: a sampler is named twice in {text!r}")
    return names


def _validate(args: argparse.Namespace) -> list[str]:
    """Checks argparse cannot make (nothing is created before them); the samplers, in order."""
    resolve_skill(args)
    if isinstance(args.samplers, str):  # a Namespace built by hand
        return parse_samplers(args.samplers)
    return list(args.samplers)


def first_seed(args: argparse.Namespace) -> int:
    """``--first-seed`` (0 for a Namespace built by hand without it)."""
    return int(getattr(args, "first_seed", 0))


def study_name(args: argparse.Namespace, sampler: str, seed: int) -> str:
    """``compare-<objective>[-<skill>]-<preset>-<sampler>[-pruned]-s<seed>``."""
    parts = ["compare", args.objective]
    if args.objective == "deepmimic":
        parts.append(args.skill)
    parts += [args.preset, sampler]
    if args.pruner != "none":
        parts.append("pruned")
    return "-".join([*parts, f"s{seed}"])


def fidelity_mode(sampler: str) -> str:
    """BOCA's fidelity is training iterations (paper 4.1.3, 4.2.3); the others' the curriculum."""
    return "iterations" if sampler == "boca" else "curriculum"


@dataclass(frozen=True)
class Curve:
    """A learning curve: training samples and the normalised return after each iteration."""

    samples: list[int]
    values: list[float]


@dataclass
class Task:
    """What ``compare`` needs of an objective: its preset, objectives and a plain training run."""

    label: str
    preset: Any
    objective: Callable[[str, str | None, int, bool], Callable[[optuna.Trial], float]]
    """``objective(fidelity_mode, checkpoint_dir, seed, prune)``."""
    retrain: Callable[[dict[str, Any], int], tuple[float, Curve, int]]
    """``retrain(params, seed)`` at z = 1 from scratch -> (f(x, 1), curve, samples spent)."""
    rerun: Callable[[dict[str, Any], int, str | None], tuple[float, int]]
    """``rerun(params, seed, warm_start)``: one trial's training at z = 1 as the objective runs
    it (early stop; warm-started from the checkpoint ``warm_start`` unless ``None``) ->
    (f(x, 1), samples spent)."""


def _curve(history: Sequence[Any], value: Callable[[Any], float]) -> Curve:
    return Curve([int(s.samples) for s in history], [float(value(s)) for s in history])


def make_task(args: argparse.Namespace) -> Task:
    """The :class:`Task` of ``args.objective`` at ``args.preset``."""
    from objectives.tasks.presets import deepmimic_preset, morphology_preset

    workers = getattr(args, "rollout_workers", None)
    if args.objective == "morphology":
        from objectives.envs.morphology.geometry import MORPHOLOGY_NAMES
        from objectives.tasks.morphology import make_morphology_objective, train_morphology

        mp = morphology_preset(args.preset)

        def morphology_objective(
            mode: str, folder: str | None, seed: int, prune: bool
        ) -> Callable[[optuna.Trial], float]:
            return make_morphology_objective(
                mp, mode, folder, seed, prune=prune, num_workers=workers
            )

        def morphology_train(
            params: dict[str, Any], seed: int, warm_start: str | None, early_stop: bool
        ) -> Any:
            x = [float(params[name]) for name in MORPHOLOGY_NAMES]
            return train_morphology(
                x,
                z=1.0,
                preset=mp,
                seed=seed,
                warm_start=warm_start,
                early_stop=early_stop,
                num_workers=workers,
            )

        def morphology_retrain(params: dict[str, Any], seed: int) -> tuple[float, Curve, int]:
            result = morphology_train(params, seed, None, False)
            curve = _curve(result.history, lambda s: s.mean_return / mp.episode_steps)
            return result.value, curve, result.cost

        def morphology_rerun(
            params: dict[str, Any], seed: int, warm_start: str | None
        ) -> tuple[float, int]:
            result = morphology_train(params, seed, warm_start, True)
            return result.value, result.cost

        return Task("morphology", mp, morphology_objective, morphology_retrain, morphology_rerun)

    from objectives.tasks.configs import HYPERPARAMETERS
    from objectives.tasks.deepmimic import make_deepmimic_objective, train_deepmimic

    dp = deepmimic_preset(args.preset, args.skill)
    skill = args.skill

    def deepmimic_objective(
        mode: str, folder: str | None, seed: int, prune: bool
    ) -> Callable[[optuna.Trial], float]:
        return make_deepmimic_objective(
            skill, dp, mode, folder, seed, prune=prune, num_workers=workers
        )

    def deepmimic_train(
        params: dict[str, Any], seed: int, warm_start: str | None, early_stop: bool
    ) -> Any:
        config = {k: v for k, v in params.items() if k in HYPERPARAMETERS}
        return train_deepmimic(
            config,
            skill=skill,
            z=1.0,
            preset=dp,
            seed=seed,
            warm_start=warm_start,
            early_stop=early_stop,
            num_workers=workers,
        )

    def deepmimic_retrain(params: dict[str, Any], seed: int) -> tuple[float, Curve, int]:
        result = deepmimic_train(params, seed, None, False)
        return result.value, _curve(result.history, lambda s: s.mean_step_reward), result.cost

    def deepmimic_rerun(
        params: dict[str, Any], seed: int, warm_start: str | None
    ) -> tuple[float, int]:
        result = deepmimic_train(params, seed, warm_start, True)
        return result.value, result.cost

    return Task(f"deepmimic {skill}", dp, deepmimic_objective, deepmimic_retrain, deepmimic_rerun)


def make_sampler(name: str, seed: int, n_startup: int) -> optuna.samplers.BaseSampler:
    """The sampler ``name`` (one of :data:`SAMPLERS`) with its seed and start-up trials."""
    import optuna

    from optuna_cmfbo import BOCASampler, CMFBOSampler, GPUCBSampler
    from optuna_cmfbo.single_fidelity import FixedFidelitySampler

    if name in CMFBO_SAMPLERS:
        threshold = "observed" if name == "cmfbo-observed" else "mean"
        return CMFBOSampler(
            seed=seed, n_startup_trials=n_startup, transfer=True, ei_threshold=threshold
        )
    if name == "boca":
        return BOCASampler(seed=seed, n_startup_trials=n_startup)
    if name == "gp-ucb":
        return GPUCBSampler(seed=seed, n_startup_trials=n_startup)  # always at z_max
    if name == "gp":
        return FixedFidelitySampler(
            optuna.samplers.GPSampler(seed=seed, n_startup_trials=n_startup)
        )
    if name == "tpe":
        return FixedFidelitySampler(
            optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup)
        )
    raise ValueError(f"unknown sampler={name!r}; known: {', '.join(SAMPLERS)}")


# ------------------------------------------------------------------------------------------------
# Running the studies.
# ------------------------------------------------------------------------------------------------


class Progress:
    """One bar over the whole comparison: samples spent of the total (capped per study)."""

    def __init__(self, total: float, *, enabled: bool) -> None:
        self.total = total
        self._spent: dict[str, float] = {}
        self._bar: Any = None
        if enabled:
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=total,
                desc="compare",
                bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} samples [{elapsed}<{remaining}]",
            )

    def set(self, key: str, spent: float) -> None:
        self._spent[key] = spent
        if self._bar is not None:
            self._bar.n = min(sum(self._spent.values()), self.total)
            self._bar.refresh()

    def describe(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_description_str(text)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


@dataclass
class Comparison:
    """The parsed command: which studies, with what budget, where."""

    args: argparse.Namespace
    samplers: list[str]
    task: Task
    budget: float
    storage: Any
    out: Path
    seeds: list[int] = field(default_factory=list)

    def studies(self) -> Iterator[tuple[str, int, str]]:
        """(sampler, seed, study name), seed by seed."""
        for seed in self.seeds:
            for sampler in self.samplers:
                yield sampler, seed, study_name(self.args, sampler, seed)

    def settings(self, sampler: str, seed: int) -> dict[str, Any]:
        settings: dict[str, Any] = {
            "compare_objective": self.args.objective,
            "compare_preset": self.args.preset,
            "compare_sampler": sampler,
            "compare_seed": seed,
            "compare_pruner": self.args.pruner,
            "compare_budget": self.budget,
            "fidelity_mode": fidelity_mode(sampler),
        }
        if self.args.objective == "deepmimic":
            settings["compare_skill"] = self.args.skill
        return settings


def _load(comparison: Comparison, name: str) -> optuna.Study | None:
    import optuna

    from cmfbo_cli.optimize import _exists

    if not _exists(comparison.storage, name):
        return None
    return optuna.load_study(study_name=name, storage=comparison.storage)


def _capped_cost(study: optuna.Study | None, budget: float) -> float:
    from optuna_cmfbo.callbacks import total_cost

    return 0.0 if study is None else min(total_cost(study), budget)


def _run_study(comparison: Comparison, sampler: str, seed: int, name: str, bar: Progress) -> None:
    import optuna
    from optuna.trial import TrialState

    from cmfbo_cli.optimize import CONFIRMATION, _confirm_at_full_difficulty, confirmation_pick
    from optuna_cmfbo import CostBudget
    from optuna_cmfbo.callbacks import total_cost

    settings = comparison.settings(sampler, seed)
    existing = _load(comparison, name)
    if existing is not None:
        saved = {k: existing.user_attrs.get(k) for k in settings}
        if saved != settings:
            raise ValueError(
                f"study {name!r} in {comparison.args.storage} was created with {saved}, not "
                f"{settings}; use another --storage"
            )
    budget = CostBudget(comparison.budget)
    if (
        existing is not None
        and (
            budget.exhausted(existing) or reserve_stopped(existing, comparison.budget, RESERVE_STOP)
        )
        and (
            sampler in SINGLE_FIDELITY
            or any(
                CONFIRMATION in t.user_attrs and t.state == TrialState.COMPLETE
                for t in existing.trials
            )
            or confirmation_pick(existing) is None
        )
    ):
        return  # finished: nothing to redo (a confirmation, or nothing to confirm)
    n_existing = 0 if existing is None else len(existing.trials)
    preset = comparison.task.preset
    study = optuna.create_study(
        storage=comparison.storage,
        study_name=name,
        direction="maximize",
        sampler=make_sampler(sampler, seed + n_existing, preset.n_startup_trials),
        pruner=make_pruner(comparison.args.pruner, preset),
        load_if_exists=True,
    )
    for key, value in settings.items():
        study.set_user_attr(key, value)
    if n_existing:
        optuna.storages.fail_stale_trials(study)
    mode = fidelity_mode(sampler)
    folder = comparison.args.checkpoint_dir
    prune = comparison.args.pruner != "none"
    objective = comparison.task.objective(mode, folder, seed, prune)

    def progress(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        bar.set(name, min(total_cost(study), comparison.budget))

    bar.describe(f"{sampler} s{seed}")
    callbacks: list[Any] = [budget, progress]
    if sampler == "cmfbo-reserve":
        reserve = ConfirmationReserve(comparison.budget, float(preset.max_samples), RESERVE_STOP)
        callbacks.append(reserve)
    if not budget.exhausted(study) and not reserve_stopped(study, comparison.budget, RESERVE_STOP):
        study.optimize(objective, callbacks=callbacks, catch=(RuntimeError,))
    if sampler not in SINGLE_FIDELITY:
        # The answer must be a value at z = 1 (paper Algorithm 2): one trial there, beyond the
        # budget, if the budget ran out before any (never pruned).
        confirm = comparison.task.objective(mode, folder, seed, False)
        _confirm_at_full_difficulty(
            study, confirm, transfer=sampler in CMFBO_SAMPLERS, reserve_attr=RESERVE_STOP
        )


def _candidate(studies: Sequence[optuna.Study]) -> tuple[optuna.Study, Any, str] | None:
    """The best trial at z = 1 over ``studies`` (one sampler's seeds), or the GP's pick."""
    from optuna_cmfbo.analysis import best_trial, predicted_best_trial

    best: tuple[optuna.Study, Any, str] | None = None
    for study in studies:
        try:
            trial = best_trial(study)
        except ValueError:
            continue
        if best is None or float(trial.value or 0.0) > float(best[1].value):
            best = (study, trial, "best f(x, 1)")
    if best is not None:
        return best
    for study in studies:
        try:
            trial, _ = predicted_best_trial(study)
        except ValueError:
            continue
        return study, trial, "GP's best predicted f(x, 1)"
    return None


def _final_check_path(out: Path, sampler: str, k: int) -> Path:
    return out / "final_check" / f"{sampler}-s{k}.json"


def _run_final_check(
    comparison: Comparison, studies: dict[str, list[optuna.Study]], bar: Progress
) -> None:
    cap = float(comparison.task.preset.max_samples)
    for sampler in comparison.samplers:
        found = _candidate(studies.get(sampler, []))
        for k in range(comparison.args.final_check_seeds):
            path = _final_check_path(comparison.out, sampler, k)
            key = f"final-check-{sampler}-{k}"
            # A check of another configuration than today's best (more seeds, a study resumed
            # with a larger budget) is run again for the best.
            if path.is_file() and (
                found is None or _holds_record_of(path, found[0].study_name, found[1].number)
            ):
                bar.set(key, cap)
                continue
            if found is None:
                continue
            study, trial, why = found
            if path.is_file():
                _logger.info(
                    "final check %s s%d: the best configuration is now %s #%d; re-training it",
                    sampler,
                    k,
                    study.study_name,
                    trial.number,
                )
            params = {p: v for p, v in trial.params.items() if p != "z"}
            bar.describe(f"final check {sampler} s{k}")
            start = time.perf_counter()
            value, curve, cost = comparison.task.retrain(params, 10_000 + k)
            record = {
                "sampler": sampler,
                "seed": k,
                "study": study.study_name,
                "trial": trial.number,
                "chosen_by": why,
                "study_value": trial.value,
                "params": params,
                "value": value,
                "samples": cost,
                "seconds": time.perf_counter() - start,
                "curve": {"samples": curve.samples, "values": curve.values},
            }
            _write_json(path, record)
            bar.set(key, cap)


def _retrain_answers(args: argparse.Namespace) -> int:
    """``--retrain-answers`` (0 for a Namespace built by hand without it)."""
    return int(getattr(args, "retrain_answers", 0))


def _answer_retrain_path(out: Path, sampler: str, seed: int, r: int) -> Path:
    return out / "answer_retrain" / f"{sampler}-s{seed}-r{r}.json"


def answer_retrain_seed(seed: int, trial_number: int, r: int) -> int:
    """The training seed of the ``r``-th re-training of trial ``trial_number`` of the study of
    ``seed``: the trial's own seed (``seed * 1_000_000 + 1000 * n``, the objectives' rule) plus
    ``1 + r``, so never the seed of any trial (those are multiples of 1000) for r < 999."""
    return seed * 1_000_000 + 1000 * trial_number + 1 + r


def _run_answer_retrain(
    comparison: Comparison, studies: dict[str, list[optuna.Study]], bar: Progress
) -> None:
    """``--retrain-answers K``: each study's answer trained K more times, as it ran."""
    from optuna_cmfbo import attributes
    from optuna_cmfbo.comparison import answer_trial

    repeats = _retrain_answers(comparison.args)
    cap = float(comparison.task.preset.max_samples)
    for sampler in comparison.samplers:
        for study in studies.get(sampler, []):
            seed = int(study.user_attrs.get("compare_seed", 0))
            trial = answer_trial(study, comparison.budget)
            warm_start: str | None = None
            if trial is not None and attributes.WARM_START_CHECKPOINT in trial.user_attrs:
                warm_start = str(trial.user_attrs[attributes.WARM_START_CHECKPOINT])
                if not Path(warm_start).is_file():
                    warnings.warn(
                        f"{study.study_name} trial {trial.number} was warm-started from "
                        f"{warm_start}, which is gone: its answer is not re-trained",
                        stacklevel=2,
                    )
                    trial = None
            for r in range(repeats):
                path = _answer_retrain_path(comparison.out, sampler, seed, r)
                key = f"answer-retrain-{sampler}-{seed}-{r}"
                if trial is None or _holds_record_of(path, study.study_name, trial.number):
                    bar.set(key, cap)
                    continue
                params = {p: v for p, v in trial.params.items() if p != "z"}
                training_seed = answer_retrain_seed(seed, trial.number, r)
                bar.describe(f"answer {sampler} s{seed} #{trial.number} r{r}")
                start = time.perf_counter()
                value, cost = comparison.task.rerun(params, training_seed, warm_start)
                record = {
                    "sampler": sampler,
                    "seed": seed,
                    "repeat": r,
                    "study": study.study_name,
                    "trial": trial.number,
                    "study_value": trial.value,
                    "params": params,
                    "warm_start": warm_start,
                    "training_seed": training_seed,
                    "value": value,
                    "samples": cost,
                    "seconds": time.perf_counter() - start,
                }
                _write_json(path, record)
                bar.set(key, cap)


def _is_record_of(record: dict[str, Any], study: str, trial: int) -> bool:
    """Whether a final check's or re-training's ``record`` trained trial ``trial`` of ``study``
    (one of an earlier answer or best, before more seeds or a resumed study found a better
    one, does not count)."""
    return bool(record.get("study") == study and record.get("trial") == trial)


def _holds_record_of(path: Path, study: str, trial: int) -> bool:
    """Whether ``path`` holds a record (:func:`_is_record_of`) of trial ``trial`` of ``study``."""
    return path.is_file() and _is_record_of(json.loads(path.read_text()), study, trial)


def _write_json(path: Path, record: dict[str, Any]) -> None:
    """``record`` to ``path`` so that a killed run leaves no half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)


def _make_comparison(args: argparse.Namespace, samplers: list[str]) -> Comparison:
    from cmfbo_cli.optimize import _storage

    task = make_task(args)
    budget = float(task.preset.n_total if args.budget is None else args.budget)
    return Comparison(
        args=args,
        samplers=samplers,
        task=task,
        budget=budget,
        storage=_storage(args.storage),
        out=Path(args.out),
        seeds=list(range(first_seed(args), first_seed(args) + args.seeds)),
    )


def command_line(args: argparse.Namespace) -> str:
    """The ``cmfbo compare`` command that reruns (resumes) this comparison."""
    parts = ["cmfbo", "compare", args.objective]
    if args.objective == "deepmimic":
        parts += ["--skill", args.skill]
    samplers = args.samplers if isinstance(args.samplers, str) else ",".join(args.samplers)
    parts += ["--preset", args.preset, "--samplers", samplers, "--seeds", str(args.seeds)]
    if first_seed(args):
        parts += ["--first-seed", str(first_seed(args))]
    parts += ["--storage", args.storage, "--out", str(args.out), "--pruner", args.pruner]
    if args.budget is not None:
        parts += ["--budget", f"{args.budget:g}"]
    if args.checkpoint_dir is not None:
        parts += ["--checkpoint-dir", str(args.checkpoint_dir)]
    if args.final_check_seeds != 1:
        parts += ["--final-check-seeds", str(args.final_check_seeds)]
    if _retrain_answers(args):
        parts += ["--retrain-answers", str(_retrain_answers(args))]
    if getattr(args, "rollout_workers", None) is not None:
        parts += ["--rollout-workers", str(args.rollout_workers)]
    return shlex.join(parts)


def run_compare(args: argparse.Namespace) -> int:
    samplers = _validate(args)
    comparison = _make_comparison(args, samplers)
    quiet_libraries(args)
    load_start = os.getloadavg()
    start = time.perf_counter()
    n_studies = len(samplers) * len(comparison.seeds)
    total = n_studies * comparison.budget
    cap = float(comparison.task.preset.max_samples)
    total += len(samplers) * args.final_check_seeds * cap
    total += n_studies * _retrain_answers(args) * cap
    print(
        f"compare {comparison.task.label}, preset {args.preset}: {len(samplers)} samplers x "
        f"{len(comparison.seeds)} seeds, budget {comparison.budget:.3g} samples each, "
        f"pruner {args.pruner}, storage {args.storage}",
        flush=True,
    )
    bar = Progress(total, enabled=not (args.no_progress or args.report_only))
    try:
        for _, _, name in comparison.studies():
            bar.set(name, _capped_cost(_load(comparison, name), comparison.budget))
        if not args.report_only:
            for sampler, seed, name in comparison.studies():
                _run_study(comparison, sampler, seed, name, bar)
            studies = _studies_by_sampler(comparison)  # once: neither adds a trial
            _run_final_check(comparison, studies, bar)
            _run_answer_retrain(comparison, studies, bar)
    except KeyboardInterrupt:
        bar.close()
        print("interrupted: rerun the same command to resume", file=sys.stderr)
        return 130
    bar.close()
    wall = time.perf_counter() - start
    written = write_outputs(comparison, load_start=load_start, wall_seconds=wall)
    print(f"wall time this run: {wall:.0f} s; outputs in {comparison.out}:")
    for path in written:
        print(f"  {path}")
    return 0


def _studies_by_sampler(comparison: Comparison) -> dict[str, list[optuna.Study]]:
    result: dict[str, list[optuna.Study]] = {s: [] for s in comparison.samplers}
    for sampler, _, name in comparison.studies():
        study = _load(comparison, name)
        if study is not None:
            result[sampler].append(study)
    return result


# ------------------------------------------------------------------------------------------------
# Outputs.
# ------------------------------------------------------------------------------------------------


def write_outputs(
    comparison: Comparison, *, load_start: tuple[float, float, float], wall_seconds: float
) -> list[Path]:
    """Write every output file of the module docstring from the storage; returns their paths."""
    import numpy as np

    from optuna_cmfbo.comparison import best_curve

    out = comparison.out
    out.mkdir(parents=True, exist_ok=True)
    studies = _studies_by_sampler(comparison)
    curves = {s: [best_curve(study) for study in studies[s]] for s in comparison.samplers}
    grid = np.linspace(0.0, _grid_end(comparison, curves), 201)
    written = [
        _write_trials_csv(comparison, studies, out / "trials.csv"),
        *_write_best_curve(comparison, curves, grid, out),
        *_write_fidelity_spread(comparison, studies, out),
        *_write_final_check(comparison, out),
        *_write_answer_retrain(comparison, out),
    ]
    written.append(_write_summary(comparison, studies, curves, grid, out, load_start, wall_seconds))
    return written


def _grid_end(comparison: Comparison, curves: dict[str, list[Any]]) -> float:
    ends = [float(c.cost[-1]) for cs in curves.values() for c in cs if len(c.cost)]
    return max([comparison.budget, *ends])


def _write_trials_csv(
    comparison: Comparison, studies: dict[str, list[optuna.Study]], path: Path
) -> Path:
    from cmfbo_cli.optimize import CONFIRMATION
    from optuna_cmfbo import attributes
    from optuna_cmfbo.analysis import full_fidelity_trials
    from optuna_cmfbo.callbacks import trial_cost
    from optuna_cmfbo.comparison import finished_trials
    from optuna_cmfbo.fidelity import normalized_fidelity

    rows: list[dict[str, Any]] = []
    param_names: list[str] = []
    for sampler in comparison.samplers:
        for study in studies[sampler]:
            full = {t.number for t in full_fidelity_trials(study)}
            spent = 0.0
            seed = study.user_attrs.get("compare_seed")
            finished = finished_trials(study)
            others = [t for t in study.get_trials(deepcopy=False) if t not in finished]
            for trial in [*finished, *others]:
                cost = trial_cost(trial)
                if trial in finished:
                    spent += 0.0 if cost is None else cost
                for name in trial.params:
                    if name != "z" and name not in param_names:
                        param_names.append(name)
                duration = trial.duration.total_seconds() if trial.duration else None
                rows.append(
                    {
                        "study": study.study_name,
                        "sampler": sampler,
                        "seed": seed,
                        "trial": trial.number,
                        "state": trial.state.name,
                        "z": normalized_fidelity(trial, "z"),
                        "value": trial.value,
                        "at_z1": trial.number in full,
                        "cost": cost,
                        "cumulative_cost": spent if trial in finished else None,
                        "warm_started_from": trial.user_attrs.get(attributes.WARM_STARTED_FROM),
                        "stop_reason": trial.user_attrs.get("stop_reason"),
                        "confirmation_of": trial.user_attrs.get(CONFIRMATION),
                        "last_step": trial.last_step,
                        "datetime_start": trial.datetime_start,
                        "datetime_complete": trial.datetime_complete,
                        "duration_s": duration,
                        **{f"param_{k}": v for k, v in trial.params.items() if k != "z"},
                    }
                )
    columns = [
        "study",
        "sampler",
        "seed",
        "trial",
        "state",
        "z",
        "value",
        "at_z1",
        "cost",
        "cumulative_cost",
        "warm_started_from",
        "stop_reason",
        "confirmation_of",
        "last_step",
        "datetime_start",
        "datetime_complete",
        "duration_s",
        *(f"param_{n}" for n in param_names),
    ]
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return path


def _write_best_curve(
    comparison: Comparison, curves: dict[str, list[Any]], grid: np.ndarray, out: Path
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from optuna_cmfbo.comparison import curve_band

    csv_path = out / "best_curve.csv"
    png_path = out / "best_curve.png"
    bands = {s: curve_band(cs, grid) for s, cs in curves.items() if cs}
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["samples", *(f"{s}_{q}" for s in bands for q in ("median", "q25", "q75"))])
        for i, g in enumerate(grid):
            row: list[Any] = [f"{g:.6g}"]
            for median, low, high in bands.values():
                row += [_cell(v[i]) for v in (median, low, high)]
            writer.writerow(row)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for sampler, (median, low, high) in bands.items():
        colour = COLOURS.get(sampler)
        n = len(curves[sampler])
        ax.plot(grid, median, color=colour, label=f"{sampler} ({n} seed{'s' if n != 1 else ''})")
        ax.fill_between(grid, low, high, color=colour, alpha=0.2, linewidth=0)
        finite = np.flatnonzero(np.isfinite(median))
        if len(finite):  # the end of the line as a dot (a curve of one grid point shows too)
            ax.plot(grid[finite[-1]], median[finite[-1]], "o", color=colour, markersize=4)
    ax.axvline(comparison.budget, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("cumulative simulation samples")
    ax.set_ylabel("best f(x, 1) so far")
    ax.set_title(
        f"{comparison.task.label}, preset {comparison.args.preset}: median and IQR over seeds"
    )
    if bands:
        ax.legend(loc="lower right", fontsize="small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return [png_path, csv_path]


def _cell(value: float) -> str:
    return f"{value:.6g}" if math.isfinite(value) else ""


def _write_fidelity_spread(
    comparison: Comparison, studies: dict[str, list[optuna.Study]], out: Path
) -> list[Path]:
    from optuna_cmfbo.comparison import DEFAULT_BINS, fidelity_spread

    rows = []
    labels: list[str] = []
    for sampler in comparison.samplers:
        spreads = [fidelity_spread(s) for s in studies[sampler]]
        if not spreads:
            continue
        labels = spreads[0].labels
        cost = [sum(sp.cost[i] for sp in spreads) for i in range(len(labels))]
        trials = [sum(sp.trials[i] for sp in spreads) for i in range(len(labels))]
        total = sum(cost)
        rows.append((sampler, len(spreads), trials, cost, total))
    if not labels:
        labels = [*(f"< {b:g}" for b in DEFAULT_BINS[:-1]), "1"]
    csv_path = out / "fidelity_spread.csv"
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                "sampler",
                "studies",
                "trials",
                "samples",
                "samples_z_below_1",
                "fraction_z_below_1",
                *(f"samples {label}" for label in labels),
                *(f"trials {label}" for label in labels),
            ]
        )
        for sampler, n, trials, cost, total in rows:
            low = total - cost[-1]
            writer.writerow(
                [
                    sampler,
                    n,
                    sum(trials),
                    f"{total:.6g}",
                    f"{low:.6g}",
                    f"{low / total:.4f}" if total else "",
                    *(f"{c:.6g}" for c in cost),
                    *trials,
                ]
            )
    md_path = out / "fidelity_spread.md"
    lines = [
        f"Samples per fidelity bin, summed over each sampler's studies ({comparison.task.label}, "
        f"preset {comparison.args.preset}); z normalised, 1 = the original task. "
        "Cells: share of the samples (trials).",
        "",
        "| sampler | studies | trials | samples | at z < 1 | " + " | ".join(labels) + " |",
        "|---|---:|---:|---:|---:|" + "---:|" * len(labels),
    ]
    for sampler, n, trials, cost, total in rows:
        low = total - cost[-1]
        pairs = zip(cost, trials, strict=True)
        share = [f"{c / total:.0%} ({t})" if total else "-" for c, t in pairs]
        lines.append(
            f"| {sampler} | {n} | {sum(trials)} | {total:.3g} | "
            f"{f'{low / total:.0%}' if total else '-'} | " + " | ".join(share) + " |"
        )
    md_path.write_text("\n".join(lines) + "\n")
    return [md_path, csv_path]


def _read_final_checks(comparison: Comparison) -> list[dict[str, Any]]:
    records = []
    for sampler in comparison.samplers:
        for k in range(max(comparison.args.final_check_seeds, 0)):
            path = _final_check_path(comparison.out, sampler, k)
            if path.is_file():
                records.append(json.loads(path.read_text()))
    return records


def _write_final_check(comparison: Comparison, out: Path) -> list[Path]:
    records = _read_final_checks(comparison)
    if not records:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    csv_path = out / "final_check.csv"
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["sampler", "seed", "study", "trial", "chosen_by", "study_value", "value", "samples"]
        )
        for r in records:
            writer.writerow(
                [
                    r["sampler"],
                    r["seed"],
                    r["study"],
                    r["trial"],
                    r["chosen_by"],
                    r["study_value"],
                    f"{r['value']:.6g}",
                    r["samples"],
                ]
            )
    png_path = out / "final_check.png"
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for r in records:
        colour = COLOURS.get(r["sampler"])
        label = f"{r['sampler']} (trial {r['trial']}), f(x, 1) = {r['value']:.3f}"
        ax.plot(r["curve"]["samples"], r["curve"]["values"], color=colour, label=label)
    ax.set_xlabel("training samples (from scratch, z = 1)")
    ax.set_ylabel("normalised training return")
    ax.set_title(f"{comparison.task.label}: each sampler's best configuration re-trained")
    ax.legend(loc="lower right", fontsize="small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return [png_path, csv_path]


def _read_answer_retrains(comparison: Comparison) -> dict[tuple[str, int], list[dict[str, Any]]]:
    """The ``answer_retrain/*.json`` records of this comparison, by (sampler, seed)."""
    records: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for sampler in comparison.samplers:
        for seed in comparison.seeds:
            for r in range(_retrain_answers(comparison.args)):
                path = _answer_retrain_path(comparison.out, sampler, seed, r)
                if path.is_file():
                    records.setdefault((sampler, seed), []).append(json.loads(path.read_text()))
    return records


def _write_answer_retrain(comparison: Comparison, out: Path) -> list[Path]:
    records = _read_answer_retrains(comparison)
    if not records:
        return []
    path = out / "answer_retrain.csv"
    columns = ["sampler", "seed", "repeat", "study", "trial", "study_value", "warm_start"]
    columns += ["training_seed", "value", "samples", "seconds"]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for rs in records.values():
            for r in rs:
                writer.writerow([r[c] for c in columns])
    return [path]


def _answer_retrain_section(comparison: Comparison) -> list[str]:
    """The summary's section on the answers re-trained (``--retrain-answers``)."""
    import statistics

    repeats = _retrain_answers(comparison.args)
    if not repeats:
        return [
            "",
            "The answers above are not re-trained: each is the best of its study's noisy "
            "trainings at z = 1, which flatters the samplers that train many configurations "
            "there; `--retrain-answers 3` trains each answer three more times and reports "
            "their mean beside it.",
        ]
    records = _read_answer_retrains(comparison)
    if not records:
        return [
            "",
            f"## Each study's answer re-trained {repeats} times",
            "",
            "No answer is re-trained yet (rerun the command without `--report-only`).",
        ]
    lines = [
        "",
        f"## Each study's answer re-trained {repeats} times",
        "",
        "A study's answer (its best f(x, 1) within the budget) is the best of its noisy "
        "trainings at z = 1, so it flatters a sampler that trains many configurations there. "
        f"Here each answer was trained {repeats} more times as it ran (same x, same warm-start "
        "checkpoint, other training seeds; answer_retrain.csv). Median over seeds of the "
        "answers and of their re-trained means; the last column is the median of (answer - "
        "re-trained mean) / answer.",
        "",
        "| sampler | seeds | answer | re-trained mean, median [IQR] | answer's excess |",
        "|---|---:|---|---|---:|",
    ]
    means: dict[str, float] = {}
    cells: dict[str, dict[int, str]] = {}
    for sampler in comparison.samplers:
        answers, reruns, excess = [], [], []
        cells[sampler] = {}
        for seed in comparison.seeds:
            rs = records.get((sampler, seed), [])
            if len(rs) < repeats:
                continue
            answer = float(rs[0]["study_value"])
            mean = statistics.fmean(float(r["value"]) for r in rs)
            answers.append(answer)
            reruns.append(mean)
            if answer:
                excess.append((answer - mean) / abs(answer))
            cells[sampler][seed] = f"{_fmt(answer)} / {_fmt(mean)}"
        means[sampler] = _nanmedian(reruns)
        lines.append(
            f"| {sampler} | {len(reruns)}/{len(comparison.seeds)} | {_fmt(_nanmedian(answers))} "
            f"| {_quartiles(reruns)} | {_fmt(100 * _nanmedian(excess), '+.0f')} % |"
        )
    lines += [
        "",
        "Per seed: answer / re-trained mean (empty: no answer within the budget, or not all "
        "its re-trainings done).",
        "",
        "| sampler | " + " | ".join(f"seed {k}" for k in comparison.seeds) + " |",
        "|---|" + "---:|" * len(comparison.seeds),
    ]
    for sampler in comparison.samplers:
        row = " | ".join(cells[sampler].get(k, "") for k in comparison.seeds)
        lines.append(f"| {sampler} | {row} |")
    others = {s: v for s, v in means.items() if s not in CMFBO_SAMPLERS}
    for variant in (s for s in means if s in CMFBO_SAMPLERS):
        label = "CMFBO" if variant == "cmfbo" else f"CMFBO ({variant})"
        value = means[variant]
        beaten = [s for s, v in others.items() if math.isfinite(v) and not v <= value]
        met = math.isfinite(value) and not beaten
        measured = math.isfinite(value) and any(math.isfinite(v) for v in others.values())
        verdict = ("met" if met else "NOT met") if measured else "not evaluated"
        lines += [
            "",
            f"- {label}'s median re-trained answer >= every other sampler's: {verdict} "
            f"({variant} {_fmt(value)}"
            + "".join(f", {s} {_fmt(v)}" for s, v in others.items())
            + ")",
        ]
    return lines


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores ({cpu}), {platform.system()} {platform.release()}"


def _fmt(value: float, spec: str = ".4g") -> str:
    return "-" if not math.isfinite(value) else format(value, spec)


def _per_seed(
    comparison: Comparison, studies: dict[str, list[optuna.Study]], curves: dict[str, list[Any]]
) -> list[str]:
    """The table above, seed by seed: a median hides a lost seed (losses as plainly as wins)."""
    import numpy as np

    seeds = sorted(
        {int(s.user_attrs.get("compare_seed", -1)) for ss in studies.values() for s in ss}
    )
    if not seeds:
        return []
    lines = [
        "",
        'Per seed: best f(x, 1) within the budget / with the trials beyond it ("-": no trial '
        "at z = 1 there).",
        "",
        "| sampler | " + " | ".join(f"seed {k}" for k in seeds) + " |",
        "|---|" + "---:|" * len(seeds),
    ]
    for sampler in comparison.samplers:
        cells = {
            int(study.user_attrs.get("compare_seed", -1)): (
                f"{_fmt(float(curve.at(np.array([comparison.budget]))[0]))} / {_fmt(curve.final)}"
            )
            for study, curve in zip(studies[sampler], curves[sampler], strict=True)
        }
        lines.append(f"| {sampler} | " + " | ".join(cells.get(k, "") for k in seeds) + " |")
    return lines


def _write_summary(
    comparison: Comparison,
    studies: dict[str, list[optuna.Study]],
    curves: dict[str, list[Any]],
    grid: np.ndarray,
    out: Path,
    load_start: tuple[float, float, float],
    wall_seconds: float,
) -> Path:
    import numpy as np
    from optuna.trial import TrialState

    from optuna_cmfbo.callbacks import total_cost
    from optuna_cmfbo.comparison import BestCurve

    args = comparison.args
    load_end = os.getloadavg()
    lines = [
        f"# Sampler comparison: {comparison.task.label}, preset {args.preset}",
        "",
        "Command (rerun it to resume; `python -m cmfbo_cli` from a checkout):",
        "",
        "    " + command_line(args),
        "",
        f"- machine: {_machine()}",
        "- load (1, 5, 15 min) at the start of this run: "
        + ", ".join(f"{v:.2f}" for v in load_start)
        + "; at the end: "
        + ", ".join(f"{v:.2f}" for v in load_end),
        f"- wall time of this run: {wall_seconds:.0f} s; summed trial time over all runs: "
        f"{_trial_seconds(studies):.0f} s",
        f"- budget per study: {comparison.budget:.4g} samples; pruner: {args.pruner}",
        f"- written {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        "",
        "## Best f(x, 1) at the end of the budget",
        "",
        "Median [25th, 75th percentile] over seeds of the best value observed at z = 1 among "
        "the trials finished within the budget (best_curve.png); trials beyond it (a "
        "confirmation trial at z = 1) are counted in the last column.",
        "",
        "| sampler | seeds done | trials | pruned | samples spent | best f(x, 1) at budget "
        "| incl. confirmation |",
        "|---|---:|---:|---:|---:|---|---|",
    ]
    finals: dict[str, float] = {}
    for sampler in comparison.samplers:
        cs: list[BestCurve] = curves[sampler]
        ss = studies[sampler]
        done = sum(
            1
            for s in ss
            if total_cost(s) >= comparison.budget
            or reserve_stopped(s, comparison.budget, RESERVE_STOP)
        )
        n_trials = sum(len(s.trials) for s in ss)
        n_pruned = sum(len(s.get_trials(deepcopy=False, states=(TrialState.PRUNED,))) for s in ss)
        spent = sum(total_cost(s) for s in ss)
        at_budget = [float(c.at(np.array([comparison.budget]))[0]) for c in cs]
        finals[sampler] = _nanmedian(at_budget)
        lines.append(
            f"| {sampler} | {done}/{len(comparison.seeds)} | {n_trials} | {n_pruned} | "
            f"{spent:.4g} | {_quartiles(at_budget)} | {_quartiles([c.final for c in cs])} |"
        )
    lines += _per_seed(comparison, studies, curves)
    lines += ["", "## Targets (docs/compare.md)", ""]
    lines += _targets(comparison, studies, curves, grid, finals)
    lines += _random_spread(comparison, studies)
    lines += _answer_retrain_section(comparison)
    checks = _read_final_checks(comparison)
    if checks:
        lines += [
            "",
            "## Final check: best configurations re-trained at z = 1 from scratch",
            "",
            "| sampler | from | chosen by | value in study | f(x, 1) re-trained | samples |",
            "|---|---|---|---|---|---:|",
        ]
        for r in checks:
            found = _candidate(studies.get(r["sampler"], []))
            source = f"{r['study']} #{r['trial']}"
            if found is not None and not _is_record_of(r, found[0].study_name, found[1].number):
                source += (
                    f" (the best is now {found[0].study_name} #{found[1].number}: rerun "
                    "without --report-only to re-train it)"
                )
            lines.append(
                f"| {r['sampler']} | {source} | {r['chosen_by']} | "
                f"{_fmt(float(r['study_value']) if r['study_value'] is not None else math.nan)}"
                f" | {r['value']:.4g} | {r['samples']} |"
            )
    path = out / "summary.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def random_configurations(
    studies: dict[str, list[optuna.Study]], n_startup: int
) -> list[tuple[tuple[tuple[str, Any], ...], float]]:
    """(parameters, f(x, 1)) of the random start-up trials of the single-fidelity samplers'
    studies: their first ``n_startup`` trials, complete, at z = 1; one entry per distinct
    parameter set (two samplers with one seed draw the same start)."""
    seen: dict[tuple[tuple[str, Any], ...], float] = {}
    for sampler in sorted(SINGLE_FIDELITY & set(studies)):
        for study in studies[sampler]:
            for trial in study.trials[:n_startup]:
                if trial.value is None or trial.state.name != "COMPLETE":
                    continue
                if abs(float(trial.params.get("z", 1.0)) - 1.0) > 1e-9:
                    continue
                key = tuple(sorted((k, v) for k, v in trial.params.items() if k != "z"))
                seen.setdefault(key, float(trial.value))
    return list(seen.items())


def _random_spread(comparison: Comparison, studies: dict[str, list[optuna.Study]]) -> list[str]:
    """The summary's section on how far f(x, 1) spreads over random configurations."""
    import numpy as np

    n_startup = comparison.task.preset.n_startup_trials
    values = np.array([v for _, v in random_configurations(studies, n_startup)], dtype=float)
    lines = [
        "",
        "## Spread of f(x, 1) over random configurations",
        "",
        f"The random start-up trials (the first {n_startup} of each study of "
        f"{', '.join(sorted(SINGLE_FIDELITY & set(studies)))}), one per distinct configuration: "
        "does f separate settings at this preset, or is it one capped value for most trials?",
        "",
    ]
    if not SINGLE_FIDELITY & set(studies):
        return [*lines[:3], "Not evaluated: no single-fidelity sampler in this comparison."]
    if values.size == 0:
        return [*lines, "No such trial yet."]
    q = np.percentile(values, [0, 25, 50, 75, 100])
    lines.append(
        f"{values.size} configurations: min {q[0]:.4g}, 25th {q[1]:.4g}, median {q[2]:.4g}, "
        f"75th {q[3]:.4g}, max {q[4]:.4g}"
        + (f"; max / min {q[4] / q[0]:.2g}" if q[0] > 0 else "")
        + f"; {np.unique(np.round(values, 6)).size} distinct values."
    )
    return lines


def _nanmedian(values: Sequence[float]) -> float:
    import numpy as np

    finite = [v for v in values if math.isfinite(v)]
    return float(np.median(finite)) if finite else math.nan


def _quartiles(values: Sequence[float]) -> str:
    import numpy as np

    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "none at z = 1"
    q25, q50, q75 = np.percentile(finite, [25, 50, 75])
    missing = len(values) - len(finite)
    note = f" ({missing} seed{'s' if missing != 1 else ''} without)" if missing else ""
    return f"{q50:.4f} [{q25:.4f}, {q75:.4f}]{note}"


def _trial_seconds(studies: dict[str, list[optuna.Study]]) -> float:
    total = 0.0
    for ss in studies.values():
        for s in ss:
            for t in s.get_trials(deepcopy=False):
                if t.duration is not None:
                    total += t.duration.total_seconds()
    return total


def _targets(
    comparison: Comparison,
    studies: dict[str, list[optuna.Study]],
    curves: dict[str, list[Any]],
    grid: np.ndarray,
    finals: dict[str, float],
) -> list[str]:
    import numpy as np

    from optuna_cmfbo.comparison import curve_band, fidelity_spread

    variants = [s for s in finals if s in CMFBO_SAMPLERS]
    if not variants:
        return ["Not evaluated: the comparison has no cmfbo studies."]
    lines = []
    # Each CMFBO variant is judged against the samplers that are not CMFBO (a variant is not
    # the competition of another).
    others = {s: v for s, v in finals.items() if s not in CMFBO_SAMPLERS}
    for variant in variants:
        label = "CMFBO" if variant == "cmfbo" else f"CMFBO ({variant})"
        cmfbo = finals[variant]
        beaten = [s for s, v in others.items() if math.isfinite(v) and not v <= cmfbo]
        met = math.isfinite(cmfbo) and not beaten
        if others:
            lines.append(
                f"- {label}'s median best f(x, 1) at the budget >= every other sampler's: "
                f"{'met' if met else 'NOT met'} ({variant} {_fmt(cmfbo)}; "
                + ", ".join(f"{s} {_fmt(v)}" for s, v in others.items())
                + ")"
            )
        else:
            lines.append(
                f"- {label}'s median best f(x, 1) at the budget >= every other sampler's: not "
                f"evaluated, no other sampler in this comparison ({variant} {_fmt(cmfbo)})"
            )
        if "gp" in finals and curves[variant]:
            target = finals["gp"]
            median, _, _ = curve_band(curves[variant], grid)
            reached = math.inf
            if math.isfinite(target):
                ok = np.isfinite(median) & (median >= target)
                if ok.any():
                    reached = float(grid[int(np.argmax(ok))])
            ratio = reached / comparison.budget
            lines.append(
                f"- samples {label}'s median curve needs to reach GPSampler's final median "
                f"({_fmt(target)}) <= 0.5 x budget: "
                f"{'met' if ratio <= 0.5 else 'NOT met'} ({_fmt(reached, '.4g')} samples, "
                f"{_fmt(ratio, '.2f')} x budget)"
            )
        spreads = [fidelity_spread(s) for s in studies[variant]]
        total = sum(sp.total_cost for sp in spreads)
        low = sum(sp.total_cost - sp.cost[-1] for sp in spreads)
        fraction = low / total if total else math.nan
        lines.append(
            f"- >= 60 % of {label}'s samples at z < 1: "
            f"{'met' if math.isfinite(fraction) and fraction >= 0.6 else 'NOT met'} "
            f"({_fmt(100 * fraction, '.0f')} %)"
        )
    return lines
