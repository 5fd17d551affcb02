"""``cmfbo optimize {morphology,deepmimic}``: a whole resumable study of an RL objective.

A whole study on an Optuna storage, stopped by ``CostBudget(N_total)`` of the preset (or
``--budget``) with a progress bar over the budget, then a report: the best trial at full
difficulty (``best_trial``) and the fitted length scales (``sensitivity_report``). No pruner
by default (the paper's loop trains every query to its end; ``--pruner fidelity`` prunes a
learning curve dominated by its peers at the same z and samples, docs/compare.md);
``RuntimeError`` in a trial (a crashed rollout worker) marks that trial FAIL and the study
goes on.

Resuming: rerun the same command. The study name is derived from the arguments
(``morphology-study``, ``deepmimic-walk-study-boca-iterations``, ...) unless
``--study-name`` is given, the study is opened with ``load_if_exists=True``, and the budget
left is what the finished trials have not spent. A trial left RUNNING by a crash is marked
FAIL, not retried: with an RDB storage (SQLite, PostgreSQL, MySQL) the command runs Optuna's
heartbeat (``heartbeat_interval=30`` s, ``grace_period=120`` s), and a RUNNING trial whose
worker has not beaten for the grace period is failed at the next trial start (and at
startup). A live worker's trial is never touched, so several workers may run the same
command on one storage. The sampler then proposes afresh from what was observed; a retry of
the same point would have to redo the lost training anyway. If the budget runs out before
any trial ran at z = 1, one confirmation trial evaluates at z = 1 the evaluated point the
GP predicts best there (``--no-confirm`` skips it). A ``Ctrl-C`` marks the running
trial FAIL at once (Optuna's behaviour) and the command exits with status 130. The sampler's
seed is ``--seed`` on every run: the samplers draw trial n's random numbers from
``(seed, n)``, so a resumed study proposes what an uninterrupted one would, given the same
finished trials.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cmfbo_cli import arguments, resume
from cmfbo_cli._common import (
    OBJECTIVES,
    PRUNERS,
    hide_failed_trial_warnings,
    make_pruner,
    quiet_libraries,
    reporting_errors,
    resolve_skill,
)
from cmfbo_cli.progress import StudyProgress, format_samples, sample_cap_of
from optuna_cmfbo import attributes

if TYPE_CHECKING:
    import optuna

__all__ = ["confirmation_candidate", "default_study_name", "register", "run_optimize"]

SAMPLERS = ("cmfbo", "gp-ucb", "boca")
#: The fidelity parameter the RL objectives ask for (``trial.suggest_float("z", 0.0, 1.0)``).
FIDELITY = "z"
HEARTBEAT_INTERVAL = 30
GRACE_PERIOD = 120


def register(subparsers: Any) -> None:
    """Add ``optimize`` to the ``cmfbo`` subcommands."""
    from objectives.tasks.presets import DEEPMIMIC_SKILLS, FIDELITY_MODES, PRESET_NAMES

    opt = subparsers.add_parser(
        "optimize",
        help="run a CMFBO (or baseline) study of an RL objective, resumable",
        description="Run a study end to end on an Optuna storage; rerun to resume.",
    )
    opt.add_argument("objective", choices=OBJECTIVES, help="what to optimise")
    opt.add_argument(
        "--skill", choices=DEEPMIMIC_SKILLS, default=None, help="DeepMimic clip (default: walk)"
    )
    opt.add_argument("--preset", choices=PRESET_NAMES, default="study", help="budget preset")
    opt.add_argument(
        "--storage",
        type=arguments.storage_url,
        default="sqlite:///cmfbo.db",
        help="Optuna storage URL",
    )
    opt.add_argument(
        "--study-name",
        type=arguments.nonempty_text,
        default=None,
        help="default: derived from the arguments, e.g. morphology-study",
    )
    opt.add_argument("--sampler", choices=SAMPLERS, default="cmfbo", help="sampler")
    opt.add_argument(
        "--seed", type=arguments.nonnegative_int, default=0, help="sampler and training seed"
    )
    opt.add_argument(
        "--no-transfer", action="store_true", help="CMFBO without policy transfer (ablation)"
    )
    opt.add_argument(
        "--fidelity-mode",
        choices=FIDELITY_MODES,
        default="curriculum",
        help="what z means: curriculum difficulty, or training iterations (BOCA)",
    )
    opt.add_argument(
        "--budget",
        type=arguments.positive_float,
        default=None,
        help="N_total in samples (default: the preset's)",
    )
    opt.add_argument(
        "--checkpoint-dir",
        type=arguments.output_folder,
        default=None,
        help="where trial checkpoints go (default: next to the storage)",
    )
    opt.add_argument(
        "--pruner",
        choices=PRUNERS,
        default="none",
        help="fidelity: prune curves dominated by peers at the same z and samples",
    )
    opt.add_argument("--no-progress", action="store_true", help="no progress bar")
    opt.add_argument(
        "--no-confirm",
        action="store_true",
        help="do not run the final full-difficulty trial when the budget ran out before any",
    )
    opt.set_defaults(func=reporting_errors(run_optimize, "optimize"))


def default_study_name(args: argparse.Namespace) -> str:
    """``<objective>[-<skill>]-<preset>[-<sampler>][-no-transfer][-iterations][-pruned]``."""
    parts = [args.objective]
    if args.objective == "deepmimic":
        parts.append(args.skill)
    parts.append(args.preset)
    if args.sampler != "cmfbo":
        parts.append(args.sampler)
    if args.no_transfer:
        parts.append("no-transfer")
    if args.fidelity_mode != "curriculum":
        parts.append(args.fidelity_mode)
    if getattr(args, "pruner", "none") != "none":
        parts.append("pruned")
    return "-".join(parts)


def _storage(url: str, on_stale: Callable[[optuna.Study, Any], None] | None = None) -> Any:
    """The RDB storage of ``url``, with Optuna's heartbeat (a stopped run's trials fail)."""
    import optuna

    return optuna.storages.RDBStorage(
        url,
        heartbeat_interval=HEARTBEAT_INTERVAL,
        grace_period=GRACE_PERIOD,
        heartbeat_stale_trial_callback=on_stale,
    )


def _sampler(args: argparse.Namespace, seed: int, n_startup: int) -> optuna.samplers.BaseSampler:
    from optuna_cmfbo import BOCASampler, CMFBOSampler, GPUCBSampler

    if args.sampler == "cmfbo":
        return CMFBOSampler(seed=seed, n_startup_trials=n_startup, transfer=not args.no_transfer)
    if args.sampler == "gp-ucb":
        return GPUCBSampler(seed=seed, n_startup_trials=n_startup)
    return BOCASampler(seed=seed, n_startup_trials=n_startup)


def _study_settings(args: argparse.Namespace) -> dict[str, Any]:
    settings: dict[str, Any] = {
        "objective": args.objective,
        "preset": args.preset,
        "sampler": args.sampler,
        "transfer": not args.no_transfer,
        "fidelity_mode": args.fidelity_mode,
    }
    if args.objective == "deepmimic":
        settings["skill"] = args.skill
    if args.pruner != "none":  # studies made before --pruner existed have no such attribute
        settings["pruner"] = args.pruner
    return settings


def run_optimize(args: argparse.Namespace) -> int:
    resolve_skill(args)
    from objectives.tasks.presets import deepmimic_preset, morphology_preset

    preset: Any = (
        morphology_preset(args.preset)
        if args.objective == "morphology"
        else deepmimic_preset(args.preset, args.skill)
    )
    start = time.perf_counter()
    budget = preset.n_total if args.budget is None else args.budget
    name = args.study_name or default_study_name(args)
    settings = _study_settings(args)
    print(
        f"study {name!r} in {args.storage}: {args.objective}"
        + (f" ({args.skill})" if args.objective == "deepmimic" else "")
        + f", preset {args.preset}, sampler {args.sampler}, fidelity {args.fidelity_mode}, "
        f"budget {format_samples(budget)} samples",
        flush=True,
    )
    progress = StudyProgress(
        budget,
        sample_cap=sample_cap_of(preset, args.fidelity_mode),
        workers=preset.num_workers,
        enabled=not args.no_progress,
    )
    progress.start(f"starting: opening {args.storage}")
    try:
        return _optimize(args, preset, budget, name, settings, progress, start)
    finally:
        progress.close()


def _optimize(
    args: argparse.Namespace,
    preset: Any,
    budget: float,
    name: str,
    settings: dict[str, Any],
    progress: StudyProgress,
    start: float,
) -> int:
    import optuna

    from optuna_cmfbo import CostBudget
    from optuna_cmfbo.callbacks import total_cost

    quiet_libraries(args)
    hide_failed_trial_warnings(args)
    starting = True

    def on_stale(study: optuna.Study, trial: Any) -> None:
        if not starting:  # at start-up the resume line counts them
            progress.write(resume.stale_trial_line(trial, GRACE_PERIOD))

    storage = _storage(args.storage, on_stale)
    study = optuna.load_study(study_name=name, storage=storage) if _exists(storage, name) else None
    if study is not None:
        saved = {k: study.user_attrs.get(k) for k in settings}
        if saved != settings:
            progress.close()
            print(
                f"cmfbo optimize: error: study {name!r} in {args.storage} was created with "
                f"{saved}, not {settings}; pass another --study-name",
                file=sys.stderr,
            )
            return 2
    n_existing = 0 if study is None else len(study.trials)
    study = optuna.create_study(
        storage=storage,
        study_name=name,
        direction="maximize",
        pruner=make_pruner(args.pruner, preset),
        sampler=_sampler(args, args.seed, preset.n_startup_trials),
        load_if_exists=True,
    )
    for key, value in settings.items():
        study.set_user_attr(key, value)
    if n_existing:
        resumed = resume.fail_trials_of_stopped_runs(study, storage)
        progress.write(resume.describe(name, resumed, total_cost(study), budget))
    else:
        progress.write(f"new study {name!r}")
    starting = False
    store, artifact_dir = _artifact_store(args.storage)
    if artifact_dir is not None:
        artifact_dir.mkdir(parents=True, exist_ok=True)
    progress.write(f"look at it while it runs: {dashboard_command(args.storage, artifact_dir)}")
    progress.spent = total_cost(study)
    progress.status("starting: loading PyTorch, PyBullet and the objective")
    objective = _objective(
        args, preset, progress, prune=args.pruner != "none", artifact_store=store
    )
    callback = CostBudget(budget)
    figures = _dashboard_figures()
    with progress.redirect_logging():
        if not callback.exhausted(study):
            progress.choosing(len(study.trials))
            try:
                study.optimize(
                    objective,
                    callbacks=[progress.trial_finished, callback, *figures],
                    catch=(RuntimeError,),
                )
            except KeyboardInterrupt:
                progress.close()
                print("interrupted: rerun the same command to resume", file=sys.stderr)
                return 130
        if not args.no_confirm:
            try:
                confirm = _objective(  # never pruned
                    args, preset, progress, prune=False, artifact_store=store
                )
                _confirm_at_full_difficulty(
                    study, confirm, transfer=settings["transfer"], progress=progress
                )
            except KeyboardInterrupt:
                progress.close()
                print("interrupted: rerun the same command to resume", file=sys.stderr)
                return 130
    progress.close()
    print(f"wall time this run: {time.perf_counter() - start:.0f} s")
    for refresh in figures:
        refresh.refresh(study)
    _print_report(study)
    return 0


def _objective(
    args: argparse.Namespace,
    preset: Any,
    progress: StudyProgress,
    *,
    prune: bool,
    artifact_store: Any = None,
) -> Callable[[optuna.trial.Trial], float]:
    """The objective, recording which process runs each trial and why a trial failed
    (``prune``: ask the study's pruner)."""
    import optuna

    if args.objective == "morphology":
        from objectives.tasks.morphology import make_morphology_objective

        inner = make_morphology_objective(
            preset,
            args.fidelity_mode,
            args.checkpoint_dir,
            args.seed,
            prune=prune,
            progress=progress.trial_event,
            artifact_store=artifact_store,
        )
    else:
        from objectives.tasks.deepmimic import make_deepmimic_objective

        inner = make_deepmimic_objective(
            args.skill,
            preset,
            args.fidelity_mode,
            args.checkpoint_dir,
            args.seed,
            prune=prune,
            progress=progress.trial_event,
            artifact_store=artifact_store,
        )

    def objective(trial: optuna.trial.Trial) -> float:
        progress.status(f"trial {trial.number}: the sampler chooses z and x")
        try:
            trial.set_user_attr(resume.WORKER, resume.this_worker())
            value = inner(trial)
        except KeyboardInterrupt:
            _record_failure(trial, "interrupted: Ctrl-C")
            raise
        except optuna.TrialPruned:
            raise
        except Exception as exc:
            _record_failure(trial, f"raised {type(exc).__name__}: {exc}")
            raise
        if not math.isfinite(value):
            _record_failure(trial, f"returned {value}")
        return value

    return objective


def _record_failure(trial: optuna.trial.Trial, reason: str) -> None:
    """Write ``fail_reason`` (one line, at most 300 characters) if the storage still answers."""
    with contextlib.suppress(Exception):  # an interrupted storage call: the trial fails anyway
        trial.set_user_attr(resume.FAIL_REASON, " ".join(reason.split())[:300])


CONFIRMATION = "cmfbo_confirmation_of"


def _artifact_store(storage_url: str) -> tuple[Any, Path | None]:
    """The study's artifact store and its folder: ``<name>_artifacts/`` next to a SQLite file.

    NOTE: a stand-in until the scale-out work's artifact store lands (issue 8); other storages
    get no store (no per-trial files). The folder is created only once the study is open.
    """
    prefix = "sqlite:///"
    if not storage_url.startswith(prefix):
        return None, None
    from optuna.artifacts import FileSystemArtifactStore

    db = Path(storage_url[len(prefix) :])
    folder = db.parent / f"{db.stem}_artifacts"
    return FileSystemArtifactStore(str(folder)), folder


def dashboard_command(storage_url: str, artifact_dir: str | os.PathLike[str] | None) -> str:
    """The optuna-dashboard command that shows the study, its figures and its trials' files."""
    command = f"optuna-dashboard {shlex.quote(storage_url)}"
    if artifact_dir is not None:
        command += f" --artifact-dir {shlex.quote(os.fspath(artifact_dir))}"
    return command


#: What the RL objectives report as intermediate values (objectives.tasks.checkpoints.run_trial).
INTERMEDIATE_VALUES = (
    "the reward per step of each PPO iteration while training, with the training curriculum's "
    "help; not on the scale of the value, which evaluates the trained policy at z"
)


def _dashboard_figures() -> list[Any]:
    """The study callback that keeps the dashboard figures current, if optuna-dashboard is here."""
    try:
        from optuna_cmfbo.figures import DashboardFigures

        return [DashboardFigures(cost_unit="samples", intermediate_values=INTERMEDIATE_VALUES)]
    except ImportError:  # optuna-dashboard is optional (the dashboard extra)
        return []


def _confirm_at_full_difficulty(
    study: optuna.Study,
    objective: Callable[[optuna.trial.Trial], float],
    *,
    transfer: bool,
    progress: StudyProgress | None = None,
) -> None:
    """If no trial ran at z = 1, evaluate the most promising point there (one more trial).

    A small budget can end while the progressive search is still at low fidelities, and the
    answer must be a full-difficulty value (paper Algorithm 2). The candidate is the evaluated
    x with the highest GP posterior mean at z = 1 (:func:`optuna_cmfbo.analysis.
    predicted_best_trial`: the model's prediction at the target task, since values observed at
    different z are not comparable); with a single COMPLETE trial, that trial. It is enqueued
    at z = 1, warm-started from its own checkpoint unless transfer is off, and marked with the
    ``cmfbo_confirmation_of`` user attribute. This spends one evaluation beyond the budget; the
    report says so.
    """
    from optuna.trial import TrialState

    from optuna_cmfbo.analysis import full_fidelity_trials

    if full_fidelity_trials(study):
        return
    waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
    if not any(CONFIRMATION in t.user_attrs for t in waiting):
        complete = [
            t
            for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if t.value is not None and math.isfinite(t.value) and FIDELITY in t.params
        ]
        if not complete:
            return
        candidate, predicted = confirmation_candidate(study, complete)
        attrs: dict[str, Any] = {CONFIRMATION: candidate.number}
        checkpoint = candidate.user_attrs.get(attributes.CHECKPOINT)
        if transfer and checkpoint:
            attrs |= {
                attributes.WARM_START_TRIAL: candidate.number,
                attributes.WARM_START_CHECKPOINT: checkpoint,
            }
        study.enqueue_trial(candidate.params | {FIDELITY: 1.0}, user_attrs=attrs)
        (print if progress is None else progress.write)(
            f"no trial at full difficulty yet: evaluating trial #{candidate.number} "
            f"(z = {float(candidate.params[FIDELITY]):.3f}; predicted f(x, 1) = {predicted:.4g}) "
            "at z = 1, beyond the budget"
        )
    callbacks = [] if progress is None else [progress.trial_finished]
    study.optimize(objective, n_trials=1, callbacks=callbacks, catch=(RuntimeError,))


def confirmation_candidate(
    study: optuna.Study, complete: list[optuna.trial.FrozenTrial]
) -> tuple[optuna.trial.FrozenTrial, float]:
    """The trial whose x the GP predicts best at z = 1, and the prediction (NaN: no model).

    With nothing to model (one COMPLETE trial), the latest COMPLETE trial.
    """
    from optuna_cmfbo.analysis import predicted_best_trial

    if len(complete) >= 2:
        try:
            return predicted_best_trial(study)
        except ValueError:  # fewer than 2 trials share the search space: nothing to model
            pass
    return complete[-1], math.nan


def _exists(storage: Any, name: str) -> bool:
    import optuna

    try:
        summaries = optuna.get_all_study_summaries(storage, include_best_trial=False)
    except Exception:  # a fresh storage URL that cannot list yet
        return False
    return any(s.study_name == name for s in summaries)


def _print_report(study: optuna.Study) -> None:
    from optuna.trial import TrialState

    from optuna_cmfbo.analysis import best_trial, sensitivity_report
    from optuna_cmfbo.callbacks import total_cost
    from optuna_cmfbo.fidelity import at_full_fidelity

    states: dict[str, int] = {}
    for trial in study.trials:
        states[trial.state.name] = states.get(trial.state.name, 0) + 1
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    at_full = [t for t in complete if at_full_fidelity(t, FIDELITY)]
    print(f"trials: {states}; cost spent: {total_cost(study):.4g} samples")
    confirmations = [t.number for t in study.trials if CONFIRMATION in t.user_attrs]
    if confirmations:
        print(f"confirmation trials at z = 1 run after the budget: {confirmations}")
    print(f"complete trials at full difficulty (z = 1): {len(at_full)} of {len(complete)}")
    try:
        best = best_trial(study)
    except ValueError as exc:
        print(f"best trial at full difficulty: none yet ({exc})")
    else:
        print(f"best trial at full difficulty: #{best.number}, value {best.value:.4f}")
        for key, value in best.params.items():
            print(f"  {key} = {value:.6g}" if isinstance(value, float) else f"  {key} = {value}")
        checkpoint = best.user_attrs.get(attributes.CHECKPOINT)
        if checkpoint:
            print(f"  checkpoint: {checkpoint}")
            print(f"  picture:    cmfbo render {checkpoint} --out best.gif")
    try:
        report = sensitivity_report(study)
    except ValueError as exc:
        print(f"sensitivities: not available ({exc})")
    else:
        print("fitted length scales (short = sensitive):")
        print(report)
