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
left is what the finished trials have not spent.

Several workers (docs/cluster.md): ``--workers N`` starts N worker processes on the study, and
the same command on other machines (same ``--storage``, a PostgreSQL URL) joins it. With an RDB
storage (SQLite, PostgreSQL, MySQL) the command runs Optuna's heartbeat
(``--heartbeat-interval`` 30 s, ``--grace-period`` 120 s): a RUNNING trial whose worker has not
beaten for the grace period (a crash, a dead machine) is set to FAIL at the next trial start
(and at startup) and enqueued once more with the same parameters (one retry). A live worker's
trial is never touched. A database server that cannot be reached is retried for
``--db-retry-timeout`` seconds (300) before the command stops with status 3 (rerun it to
resume). Checkpoints go to the study's artifact store (``--artifact-store DIR`` or
``s3://bucket/prefix``; by default a folder next to a SQLite file), where warm starts on any
machine find them.

When the budget is spent, the command waits for the trials still running elsewhere; then, if
no trial ran at z = 1, one confirmation trial evaluates at z = 1 the evaluated point the GP
predicts best there (``--no-confirm`` skips it), once for the whole study whatever the number
of workers and machines. A ``Ctrl-C`` marks the running trials FAIL at once (Optuna's
behaviour) and the command exits with status 130. The sampler's seed is ``--seed`` on every run:
the samplers draw trial n's random numbers from ``(seed, n)``, so a resumed study proposes
what an uninterrupted one would, given the same finished trials.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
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
    add_objective_arguments,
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

OPTIMIZE_OBJECTIVES = (*OBJECTIVES, "synthetic")

__all__ = ["confirmation_candidate", "default_study_name", "register", "run_optimize"]

_logger = logging.getLogger(__name__)

SAMPLERS = ("cmfbo", "gp-ucb", "boca")
#: The fidelity parameter the RL objectives ask for (``trial.suggest_float("z", 0.0, 1.0)``).
FIDELITY = "z"
HEARTBEAT_INTERVAL = 30
GRACE_PERIOD = 120


def register(subparsers: Any) -> None:
    """Add ``optimize`` to the ``cmfbo`` subcommands."""
    from objectives.tasks.presets import FIDELITY_MODES, PRESET_NAMES

    opt = subparsers.add_parser(
        "optimize",
        help="run a CMFBO (or baseline) study of an RL objective, resumable",
        description="Run a study end to end on an Optuna storage; rerun to resume.",
    )
    add_objective_arguments(opt, OPTIMIZE_OBJECTIVES, help="what to optimise")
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
        "--ei-threshold",
        choices=("mean", "observed"),
        default=None,
        help="CMFBO's z_max step improves on the best posterior mean or on the best observed "
        "return at z = 1, the choice for noisy returns (docs/sampler.md). Default: a resumed "
        "study's own; for a new study 'observed' on morphology and deepmimic (their returns "
        "are noisy: docs/commands.md), 'mean' on synthetic",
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
    opt.add_argument(
        "--artifact-store",
        default=None,
        help="where checkpoints are shared: a folder or s3://bucket/prefix "
        "(default: a folder next to a SQLite file; none for a database server)",
    )
    opt.add_argument(
        "--workers",
        type=arguments.positive_int,
        default=1,
        help="worker processes to start on this machine",
    )
    opt.add_argument(
        "--rollout-workers",
        type=arguments.nonnegative_int,
        default=None,
        help="processes stepping one trial's environments (default: the cores available "
        "divided by --workers, at most the preset's environments)",
    )
    opt.add_argument(
        "--heartbeat-interval",
        type=arguments.positive_int,
        default=None,
        help=f"seconds between heartbeats of a running trial (default {HEARTBEAT_INTERVAL})",
    )
    opt.add_argument(
        "--grace-period",
        type=arguments.positive_int,
        default=None,
        help="seconds without heartbeat after which a running trial is failed and retried "
        f"(default {GRACE_PERIOD})",
    )
    opt.add_argument(
        "--db-retry-timeout",
        type=arguments.positive_float,
        default=300.0,
        help="seconds to keep retrying an unreachable database before stopping (default 300)",
    )
    opt.add_argument(
        "--function",
        default="curriculum",
        help="synthetic objective: test function (optuna_cmfbo.test_functions)",
    )
    opt.add_argument(
        "--sleep-per-cost",
        type=float,
        default=0.0,
        help="synthetic objective: seconds slept per evaluation at z = 1",
    )
    opt.add_argument("--worker-only", action="store_true", help=argparse.SUPPRESS)
    opt.add_argument("--no-progress", action="store_true", help="no progress bar")
    opt.add_argument(
        "--no-confirm",
        action="store_true",
        help="do not run the final full-difficulty trial when the budget ran out before any",
    )
    opt.add_argument(
        "--confirm-within-budget",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="end the search while the budget still holds the confirmation trial, so that the "
        "answer at z = 1 is within the budget; with --no-confirm-within-budget the search runs "
        f"to the budget and the confirmation beyond it (default: on when the budget holds at "
        f"least {RESERVE_MIN_TRIALS} trials at z = 1)",
    )
    opt.set_defaults(func=reporting_errors(run_optimize, "optimize"))


def default_study_name(args: argparse.Namespace) -> str:
    """``<objective>[-<skill>]-<preset>[-<sampler>][-no-transfer][-iterations][-pruned]``."""
    parts = [args.objective]
    if args.objective == "deepmimic":
        parts.append(args.skill)
    parts.append(args.function if args.objective == "synthetic" else args.preset)
    if args.sampler != "cmfbo":
        parts.append(args.sampler)
    if args.no_transfer:
        parts.append("no-transfer")
    if args.fidelity_mode != "curriculum":
        parts.append(args.fidelity_mode)
    if getattr(args, "pruner", "none") != "none":
        parts.append("pruned")
    return "-".join(parts)


def _storage(
    url: str,
    on_stale: Callable[[optuna.Study, Any], None] | None = None,
    *,
    heartbeat: int | None = None,
    grace: int | None = None,
    retry_timeout: float = 300.0,
) -> Any:
    """The RDB storage of ``url``, with Optuna's heartbeat (a stopped run's trials fail and are
    retried once), retrying an unreachable server (:func:`optuna_cmfbo.storage.open_storage`);
    ``on_stale`` is called after the retry is enqueued."""
    from optuna_cmfbo.storage import open_storage

    storage = open_storage(
        url,
        heartbeat_interval=HEARTBEAT_INTERVAL if heartbeat is None else heartbeat,
        grace_period=GRACE_PERIOD if grace is None else grace,
        retry_timeout=retry_timeout,
    )
    if on_stale is not None and hasattr(storage, "heartbeat_stale_trial_callback"):
        retry = storage.heartbeat_stale_trial_callback

        def both(study: optuna.Study, trial: Any) -> None:
            if retry is not None:
                retry(study, trial)
            on_stale(study, trial)

        storage.heartbeat_stale_trial_callback = both
    return storage


def _sampler(args: argparse.Namespace, seed: int, n_startup: int) -> optuna.samplers.BaseSampler:
    from optuna_cmfbo import BOCASampler, CMFBOSampler, GPUCBSampler

    if args.sampler == "cmfbo":
        return CMFBOSampler(
            seed=seed,
            n_startup_trials=n_startup,
            transfer=not args.no_transfer,
            ei_threshold=args.ei_threshold,
        )
    if args.sampler == "gp-ucb":
        return GPUCBSampler(seed=seed, n_startup_trials=n_startup)
    return BOCASampler(seed=seed, n_startup_trials=n_startup)


#: Study settings written only when not their default (studies made before them lack them):
#: name -> default.
OPTIONAL_SETTINGS: dict[str, str] = {"pruner": "none", "ei_threshold": "mean"}


def default_ei_threshold(args: argparse.Namespace, study: Any) -> str:
    """``--ei-threshold`` when it is not given: an existing study's own (a study made without
    the setting recorded has ``"mean"``, then every study's default); for a new CMFBO study
    ``"observed"`` on the RL objectives, whose returns are noisy (``benchmarks/training_noise.py``:
    the morphology study preset's training noise is 0.16 of the range of four random
    settings' means; on the races' noisy rows ``"observed"`` reached the target on more
    seeds of every row, docs/sampler.md), ``"mean"`` on the noise-free synthetic objective."""
    if study is not None:
        return str(study.user_attrs.get("ei_threshold", OPTIONAL_SETTINGS["ei_threshold"]))
    if args.sampler == "cmfbo" and args.objective != "synthetic":
        return "observed"
    return OPTIONAL_SETTINGS["ei_threshold"]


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
    if args.objective == "synthetic":
        settings["function"] = args.function
    for key, default in OPTIONAL_SETTINGS.items():
        if getattr(args, key) != default:
            settings[key] = getattr(args, key)
    return settings


#: Cost budget of the synthetic objective when --budget is not given: 30 evaluations at z = 1.
SYNTHETIC_BUDGET = 30_000.0


def run_optimize(args: argparse.Namespace) -> int:
    resolve_skill(args)
    from objectives.tasks.artifacts import artifact_store_for
    from objectives.tasks.presets import deepmimic_preset, morphology_preset
    from optuna_cmfbo.storage import StorageUnavailableError

    if args.objective == "synthetic" and args.pruner != "none":
        raise ValueError(f"--pruner {args.pruner} needs an RL objective, not synthetic")
    if args.ei_threshold not in (None, "mean") and args.sampler != "cmfbo":
        raise ValueError(
            f"argument --ei-threshold: applies to --sampler cmfbo only, got --ei-threshold "
            f"{args.ei_threshold} with --sampler {args.sampler}"
        )
    if args.no_confirm and getattr(args, "confirm_within_budget", None):
        raise ValueError(
            "argument --confirm-within-budget: keeps room for the confirmation trial, which "
            "--no-confirm turns off; pass one of them"
        )
    preset: Any
    if args.objective == "synthetic":
        preset = None
    elif args.objective == "morphology":
        preset = morphology_preset(args.preset)
    else:
        preset = deepmimic_preset(args.preset, args.skill)
    store = artifact_store_for(args.storage, args.artifact_store)
    start = time.perf_counter()
    default_budget = SYNTHETIC_BUDGET if preset is None else preset.n_total
    budget = default_budget if args.budget is None else args.budget
    name = args.study_name or default_study_name(args)
    if preset is not None and not args.worker_only:  # worker processes get this choice
        from objectives.tasks.training import rollout_workers

        args.rollout_workers = rollout_workers(
            preset, args.rollout_workers, study_workers=args.workers
        )
    if not args.worker_only:
        print(
            f"study {name!r} in {args.storage}: {args.objective}"
            + (f" ({args.skill})" if args.objective == "deepmimic" else "")
            + (f" ({args.function})" if args.objective == "synthetic" else "")
            + f", preset {args.preset}, sampler {args.sampler}, fidelity {args.fidelity_mode}, "
            f"budget {format_samples(budget)} samples"
            + (f", {args.workers} workers" if args.workers > 1 else "")
            + ("" if preset is None else f", rollout workers per trial: {args.rollout_workers}"),
            flush=True,
        )
    progress = StudyProgress(
        budget,
        sample_cap=None if preset is None else sample_cap_of(preset, args.fidelity_mode),
        workers=1 if preset is None else (args.rollout_workers or 1),
        enabled=not args.no_progress,
    )
    progress.start(f"starting: opening {args.storage}")
    try:
        return _optimize(args, preset, store, budget, name, progress, start)
    except Exception as exc:
        outage = storage_outage_of(exc, StorageUnavailableError)
        if outage is None:
            raise
        progress.close()
        print(
            f"cmfbo optimize: {outage}; finished trials are stored, rerun the same command to "
            "resume",
            file=sys.stderr,
        )
        return 3
    finally:
        progress.close()


def _optimize(
    args: argparse.Namespace,
    preset: Any,
    store: Any,
    budget: float,
    name: str,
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

    storage = _storage(
        args.storage,
        on_stale,
        heartbeat=args.heartbeat_interval,
        grace=args.grace_period,
        retry_timeout=args.db_retry_timeout,
    )
    if store is None and not args.storage.startswith("sqlite") and not args.worker_only:
        progress.write(
            "no --artifact-store: checkpoints stay on the machine that trained them, so warm "
            "starts work only between workers of one machine"
        )
    study = optuna.load_study(study_name=name, storage=storage) if _exists(storage, name) else None
    if args.ei_threshold is None:  # worker processes get the resolved value
        args.ei_threshold = default_ei_threshold(args, study)
    settings = _study_settings(args)
    if study is not None:
        # a setting recorded only when not its default must match when the study has it too
        keys = [*settings, *(k for k in OPTIONAL_SETTINGS if k in study.user_attrs)]
        saved = {k: study.user_attrs.get(k) for k in keys}
        if saved != {k: settings.get(k) for k in keys}:
            progress.close()
            print(
                f"cmfbo optimize: error: study {name!r} in {args.storage} was created with "
                f"{saved}, not {settings}; pass another --study-name",
                file=sys.stderr,
            )
            return 2
    n_existing = 0 if study is None else len(study.trials)
    n_startup = 5 if preset is None else preset.n_startup_trials
    study = optuna.create_study(
        storage=storage,
        study_name=name,
        direction="maximize",
        pruner=make_pruner(args.pruner, preset),
        sampler=_sampler(args, args.seed, n_startup),
        load_if_exists=True,
    )
    for key, value in settings.items():
        if study.user_attrs.get(key) != value:
            study.set_user_attr(key, value)
    if n_existing:
        resumed = resume.fail_trials_of_stopped_runs(study, storage)
        progress.write(resume.describe(name, resumed, total_cost(study), budget))
    else:
        progress.write(f"new study {name!r}")
    starting = False
    artifact_dir = _artifact_dir(args)
    progress.spent = total_cost(study)
    progress.show_spent()
    callback = CostBudget(budget)
    if not args.worker_only:
        over = callback.exhausted(study) or reserve_stopped(study, budget)
        look = "look at it" if over else "look at it while it runs"
        progress.write(f"{look}: {dashboard_command(args.storage, artifact_dir)}")
    progress.status("starting: loading PyTorch, PyBullet and the objective")
    objective = _objective(args, preset, store, progress, prune=args.pruner != "none")
    figures = _dashboard_figures(getattr(args, "worker_index", 0))
    reserve: list[ConfirmationReserve] = []
    trial_cost = _trial_cost(args, preset)
    choice = getattr(args, "confirm_within_budget", None)
    if not args.no_confirm and confirm_within_budget(choice, budget, trial_cost):
        reserve.append(ConfirmationReserve(budget, trial_cost))
    elif not args.no_confirm and choice is None and not args.worker_only:
        progress.write(
            f"the budget holds fewer than {RESERVE_MIN_TRIALS} trials at z = 1 "
            f"({format_samples(trial_cost)} samples each): the search runs to the budget and a "
            "confirmation trial, if one is needed, beyond it (--confirm-within-budget keeps "
            "room for it)"
        )
    with progress.redirect_logging():
        if args.workers > 1:
            progress.close()
            code = _run_workers(args, study, storage)
            if code != 0:
                return code
        elif not callback.exhausted(study) and not reserve_stopped(study, budget):
            progress.choosing(len(study.trials))
            try:
                optimize_past_stale_fails(
                    study,
                    objective,
                    [progress.trial_finished, callback, *reserve, *figures],
                    grace_period=args.grace_period or GRACE_PERIOD,
                    say=progress.write,
                )
            except KeyboardInterrupt:
                progress.close()
                print("interrupted: rerun the same command to resume", file=sys.stderr)
                return 130
        if args.worker_only:
            return 0
        run_leftover_retries(
            study, objective, [progress.trial_finished, callback, *figures], say=progress.write
        )
        if not args.no_confirm:
            try:
                heartbeat = args.heartbeat_interval or HEARTBEAT_INTERVAL
                _wait_for_running_trials(study, storage, poll=min(5.0, float(heartbeat)))
                confirm = _objective(args, preset, store, progress, prune=False)  # never pruned
                _confirm_at_full_difficulty(
                    study,
                    confirm,
                    transfer=settings["transfer"],
                    progress=progress,
                    study_storage=storage,
                )
            except KeyboardInterrupt:
                progress.close()
                print("interrupted: rerun the same command to resume", file=sys.stderr)
                return 130
    progress.close()
    print(f"wall time this run: {time.perf_counter() - start:.0f} s")
    for refresh in figures:
        refresh.refresh(study)
    _print_report(study, render_options=_render_options(args, name))
    return 0


def storage_outage_of(exc: BaseException, kind: type[BaseException]) -> BaseException | None:
    """``exc`` or the first exception of ``kind`` in its chain of causes and contexts; None if
    there is none.

    NOTE: when the storage gives up inside Optuna's own clean-up of a trial (``_run_trial``
    reading the trial back), Optuna raises an ``UnboundLocalError`` of its own with the outage
    as its context (seen once in CI): the outage is still what ended the run.
    """
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, kind):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def optimize_past_stale_fails(
    study: optuna.Study,
    objective: Callable[[optuna.trial.Trial], float],
    callbacks: list[Callable[[optuna.Study, Any], None]],
    *,
    grace_period: float,
    say: Callable[[str], None],
) -> None:
    """``study.optimize(objective, callbacks=callbacks)`` (``RuntimeError`` of a trial caught)
    that goes on when a trial of this process had been failed by another worker's stale-trial
    check before it finished.

    That happens when this process could not beat for ``grace_period`` seconds while its trial
    ran (this machine cut off from the database, or stopped): Optuna then cannot store the
    result ("Cannot tell a FAIL trial") and ends ``optimize`` with a ``ValueError``. The result
    is lost; the failed trial's retry (enqueued by the stale-trial check) runs its parameters
    again. ``say`` tells the user so, and this worker takes the next trial.
    """
    while True:
        try:
            study.optimize(objective, callbacks=callbacks, catch=(RuntimeError,))
            return
        except (ValueError, AssertionError) as exc:
            # NOTE: Optuna raises the ValueError, then an AssertionError ("Should not reach.")
            # from its own clean-up, with the ValueError as its context.
            told = (exc, exc.__context__)
            if not any(str(e).startswith("Cannot tell a FAIL trial") for e in told):
                raise
            say(
                "a trial of this worker had been failed by another worker before it finished "
                f"(no heartbeat stored for more than {grace_period:.0f} s: was the database out "
                "of reach from here?); its result is lost and its retry runs it again"
            )


def run_leftover_retries(
    study: optuna.Study,
    objective: Callable[[optuna.trial.Trial], float],
    callbacks: list[Callable[[optuna.Study, Any], None]],
    *,
    say: Callable[[str], None],
) -> list[int]:
    """Run the WAITING retries of failed trials that no worker took before the budget was
    spent; returns their numbers.

    A killed or stale trial's retry is enqueued when its failure is seen; if the other workers
    spend the budget first (the budget counts finished trials), nobody pops it. The failed trial
    had been admitted by the budget, so its retry runs here, past the budget, once, in the
    process that started the run (``--worker-only`` processes leave it to that one, so that two
    processes do not both find it WAITING and one of them start a new trial instead).
    Only the lowest-numbered WAITING trial is ever popped (Optuna's order), so this stops at the
    first WAITING trial that is not a retry (a confirmation, a trial the user enqueued).
    """
    from optuna.trial import TrialState

    ran: list[int] = []
    for _ in range(len(study.trials)):  # bounded: every pass pops one WAITING trial
        waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        if not waiting or "failed_trial" not in waiting[0].system_attrs:
            return ran
        retry = waiting[0]
        say(
            f"trial #{retry.number} retries failed trial #{retry.system_attrs['failed_trial']}, "
            "which the budget had admitted: running it past the budget"
        )
        study.optimize(objective, n_trials=1, callbacks=callbacks, catch=(RuntimeError,))
        ran.append(retry.number)
    return ran


def _render_options(args: argparse.Namespace, name: str) -> str:
    """What ``cmfbo render artifact:<id>`` needs to find this study's checkpoints."""
    options = f"--storage {shlex.quote(args.storage)} --study-name {shlex.quote(name)}"
    if args.artifact_store is not None:
        options += f" --artifact-store {shlex.quote(args.artifact_store)}"
    return options


def _objective(
    args: argparse.Namespace, preset: Any, store: Any, progress: StudyProgress, *, prune: bool
) -> Callable[[optuna.trial.Trial], float]:
    """The objective, recording which process runs each trial and why a trial failed
    (``prune``: ask the study's pruner; ``store``: the study's artifact store)."""
    import optuna

    inner: Callable[[optuna.trial.Trial], float]
    if args.objective == "synthetic":
        from objectives.tasks.synthetic import make_synthetic_objective

        inner = make_synthetic_objective(
            args.function,
            sleep_per_cost=args.sleep_per_cost,
            checkpoint_dir=args.checkpoint_dir,
            seed=args.seed,
            artifact_store=store,
        )
    elif args.objective == "morphology":
        from objectives.tasks.morphology import make_morphology_objective

        inner = make_morphology_objective(
            preset,
            args.fidelity_mode,
            args.checkpoint_dir,
            args.seed,
            prune=prune,
            progress=progress.trial_event,
            artifact_store=store,
            num_workers=args.rollout_workers,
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
            artifact_store=store,
            num_workers=args.rollout_workers,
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


def _trial_cost(args: argparse.Namespace, preset: Any) -> float:
    """The most one trial spends at z = 1 (what ``--confirm-within-budget`` keeps room for)."""
    if preset is None:
        from objectives.tasks.synthetic import SAMPLES_PER_EVALUATION

        return float(SAMPLES_PER_EVALUATION)
    return float(sample_cap_of(preset, args.fidelity_mode)(1.0))


def _worker_main(options: dict[str, Any], index: int) -> None:
    """Entry point of a worker process started by ``--workers N`` (spawned, so picklable)."""
    import logging

    args = argparse.Namespace(**options)
    args.workers = 1
    args.worker_only = True
    args.worker_index = index
    args.no_progress = args.no_progress or index > 0
    logging.basicConfig(
        level=logging.DEBUG if getattr(args, "verbose", False) else logging.INFO,
        format=f"%(asctime)s %(levelname)s worker {index}: %(name)s: %(message)s",
    )
    try:
        code = reporting_errors(run_optimize, "optimize")(args)
    except KeyboardInterrupt:
        code = 130
    sys.exit(code)


def _run_workers(args: argparse.Namespace, study: optuna.Study, storage: Any) -> int:
    """Start ``args.workers`` worker processes on the study and wait for them.

    A worker killed by a signal (SIGKILL, the OOM killer) has its RUNNING trial failed and
    retried once at once (``resume.fail_and_retry_trials_of``), without waiting for the
    heartbeat's grace period; workers on other machines are left to the heartbeat.
    """
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    options = {k: v for k, v in vars(args).items() if k != "func"}
    processes = []
    for index in range(args.workers):
        process = ctx.Process(target=_worker_main, args=(options, index), daemon=False)
        process.start()
        processes.append(process)
        print(f"worker {index + 1} of {args.workers}: pid {process.pid}", flush=True)
    try:
        alive = list(processes)
        while alive:
            ready = set(wait([p.sentinel for p in alive]))
            for process in [p for p in alive if p.sentinel in ready]:
                process.join()
                alive.remove(process)
                code = process.exitcode
                if code is None or code >= 0 or process.pid is None:
                    continue
                index = processes.index(process)
                why = f"its worker (pid {process.pid}) was killed by signal {-code}"
                failed = resume.fail_and_retry_trials_of(study, storage, process.pid, why)
                print(
                    f"worker {index + 1} (pid {process.pid}) was killed by signal {-code}; "
                    + (
                        f"its trial {', '.join(map(str, failed))} is failed and retried once"
                        if failed
                        else "it was running no trial"
                    ),
                    file=sys.stderr,
                    flush=True,
                )
    except KeyboardInterrupt:
        for process in processes:
            process.join(timeout=30)
            if process.is_alive():
                process.terminate()
        print("interrupted: rerun the same command to resume", file=sys.stderr)
        return 130
    codes = [process.exitcode for process in processes]
    if 130 in codes:
        return 130
    bad = [c for c in codes if c is not None and c > 0]
    return max(bad) if bad else 0


def _wait_for_running_trials(study: optuna.Study, storage: Any, *, poll: float) -> None:
    """Wait until no trial of the study is RUNNING (other workers, other machines).

    Only with a heartbeat (an RDB storage): a trial of a dead worker then turns FAIL after the
    grace period instead of being waited for forever.
    """
    import optuna
    from optuna.trial import TrialState

    if not isinstance(storage, optuna.storages.RDBStorage) or not storage.get_heartbeat_interval():
        return
    announced = False
    while True:
        optuna.storages.fail_stale_trials(study)
        running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        if not running:
            return
        if not announced:
            print(
                f"waiting for {len(running)} running trial(s) of other workers to finish",
                flush=True,
            )
            announced = True
        time.sleep(poll)


CONFIRMATION = "cmfbo_confirmation_of"
#: ``--confirm-within-budget``'s default is on when the budget holds at least this many trials at
#: z = 1: the room it keeps (two trials' cost) is then at most a quarter of the budget. Below,
#: it would end the search after its first trials (the DeepMimic ``paper`` preset's budget holds
#: 1.7, the morphology ``smoke`` preset's 4.7).
RESERVE_MIN_TRIALS = 8


def confirm_within_budget(choice: bool | None, budget: float, trial_cost: float) -> bool:
    """Whether ``cmfbo optimize`` keeps room for the confirmation trial: ``choice`` when given
    (``--[no-]confirm-within-budget``), else whether ``budget`` holds at least
    ``RESERVE_MIN_TRIALS`` trials of ``trial_cost`` (the per-trial sample cap at z = 1)."""
    if choice is not None:
        return choice
    return budget >= RESERVE_MIN_TRIALS * trial_cost


#: Study attribute set when ``--confirm-within-budget`` ended the search to keep room for the
#: confirmation trial: the budget it kept room in. A rerun with that budget does not resume the
#: search, one with a larger budget does (:func:`reserve_stopped`).
RESERVE_STOP = "cmfbo_reserve_stop"


def reserve_stopped(study: optuna.Study, budget: float, attr: str = RESERVE_STOP) -> bool:
    """Whether :class:`ConfirmationReserve` ended ``study``'s search for a budget of at least
    ``budget`` (attribute ``attr``; ``True``, as written before it held the budget, counts for
    any budget), so that a run with ``budget`` does not resume the search."""
    stop = study.user_attrs.get(attr)
    if stop is None or stop is False:
        return False
    if stop is True or not isinstance(stop, (int, float)):
        return True
    return budget <= float(stop)


def _artifact_dir(args: argparse.Namespace) -> Path | None:
    """The folder of the study's ``FileSystemArtifactStore`` (None for S3 or no store)."""
    from objectives.tasks.artifacts import default_artifact_dir

    if args.artifact_store is None:
        return default_artifact_dir(args.storage)
    if args.artifact_store.startswith("s3://"):
        return None
    return Path(args.artifact_store).expanduser().resolve()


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


#: Seconds between two refreshes of the study's dashboard figures by a worker other than the
#: first of its command (``--workers N``): the first refreshes them after each of its trials.
OTHER_WORKERS_FIGURE_INTERVAL_S = 300.0


def _dashboard_figures(worker_index: int = 0) -> list[Any]:
    """The study callback that keeps the dashboard figures current, if optuna-dashboard is here.

    NOTE: the figures are of the whole study, so N workers refreshing them after each trial did
    N times the same work (each refresh reads every trial and redraws every figure; measured with
    4 workers on 2 cores: 2.4 s of each trial's time was not the objective, 0.55 s alone); every
    worker still writes its own trials' notes.
    """
    try:
        from optuna_cmfbo.figures import DashboardFigures

        interval = 0.0 if worker_index == 0 else OTHER_WORKERS_FIGURE_INTERVAL_S
        return [
            DashboardFigures(
                cost_unit="samples",
                intermediate_values=INTERMEDIATE_VALUES,
                min_interval_s=interval,
            )
        ]
    except ImportError:  # optuna-dashboard is optional (the dashboard extra)
        return []


#: How far (a share of the range of the study's values) the GP's prediction at z = 1 for an x
#: tried only below z = 1 must beat the best value observed at z = 1 for the x to be confirmed.
CONFIRM_MARGIN = 0.1


def _confirm_at_full_difficulty(
    study: optuna.Study,
    objective: Callable[[optuna.trial.Trial], float],
    *,
    transfer: bool,
    progress: StudyProgress | None = None,
    study_storage: Any = None,
    reserve_attr: str = RESERVE_STOP,
) -> None:
    """Evaluate at z = 1 the point the GP predicts best there, if no trial at z = 1 answers it
    (one more trial, at most one per study).

    A small budget can end while the progressive search is still at low fidelities, and the
    answer must be a full-difficulty value (paper Algorithm 2). The candidate is the evaluated
    x with the highest GP posterior mean at z = 1 (:func:`optuna_cmfbo.analysis.
    predicted_best_trial`: the model's prediction at the target task, since values observed at
    different z are not comparable); with a single COMPLETE trial, that trial. It is evaluated
    when no trial ran at z = 1, or when it is a trial below z = 1 whose x has no z = 1 trial and
    whose prediction beats the best value observed at z = 1 by more than ``CONFIRM_MARGIN`` of
    the range of the study's values (the GP's smoothing alone puts an untried neighbour of the
    best z = 1 point a little above it; the study's best body or policy
    found at an easier level and never tried at the target task: on the morphology task, 3 of 6
    CMFBO seeds ended so, docs/compare_results.md). It is enqueued at z = 1, warm-started from
    its own checkpoint unless transfer is off, and marked with the ``cmfbo_confirmation_of``
    user attribute. This spends one evaluation beyond the budget, and the line that announces it
    says so, unless :class:`ConfirmationReserve` kept room for it (the study attribute
    ``reserve_attr`` is set: "within the budget"); the report says so.
    """
    import uuid

    from optuna.trial import TrialState

    confirmations = [t for t in study.get_trials(deepcopy=False) if CONFIRMATION in t.user_attrs]
    if any(t.state in (TrialState.RUNNING, TrialState.COMPLETE) for t in confirmations):
        return  # run (or being run) by another process, or this one earlier
    token = None
    if not any(t.state == TrialState.WAITING for t in confirmations):
        pick = confirmation_pick(study)
        if pick is None:
            return
        candidate, predicted, why = pick
        token = uuid.uuid4().hex
        attrs: dict[str, Any] = {CONFIRMATION: candidate.number, _CONFIRMATION_TOKEN: token}
        checkpoint = candidate.user_attrs.get(attributes.CHECKPOINT)
        if transfer and checkpoint:
            attrs |= {
                attributes.WARM_START_TRIAL: candidate.number,
                attributes.WARM_START_CHECKPOINT: checkpoint,
            }
        study.enqueue_trial(candidate.params | {FIDELITY: 1.0}, user_attrs=attrs)
        (print if progress is None else progress.write)(
            f"{why}: evaluating trial #{candidate.number} "
            f"(z = {float(candidate.params[FIDELITY]):.3f}; predicted f(x, 1) = {predicted:.4g}) "
            "at z = 1, "
            + ("within the budget" if study.user_attrs.get(reserve_attr) else "beyond the budget")
        )

    # Several processes may have enqueued one at the same moment. The lowest-numbered live
    # confirmation (any state, not withdrawn) is the one: a process whose own is higher withdraws
    # it (FAIL while still WAITING). Looking at every state, not only WAITING, matters: the lowest
    # may already be RUNNING in another process when this one looks.
    def live() -> list[optuna.trial.FrozenTrial]:
        return sorted(
            (
                t
                for t in study.get_trials(deepcopy=False)
                if _live_confirmation(t)
                and t.state in (TrialState.WAITING, TrialState.RUNNING, TrialState.COMPLETE)
            ),
            key=lambda t: t.number,
        )

    confirmations = live()
    if not confirmations:
        return
    chosen = confirmations[0]
    mine = [
        t
        for t in confirmations[1:]
        if token is not None and t.user_attrs.get(_CONFIRMATION_TOKEN) == token
    ]
    for trial in mine:
        if trial.state != TrialState.WAITING:
            continue  # already popped by some process: it runs
        if study_storage is None:  # no handle to withdraw it: it stays WAITING for a later run
            break
        trial_id = study_storage.get_trial_id_from_study_id_trial_number(
            study_storage.get_study_id_from_name(study.study_name), trial.number
        )
        study_storage.set_trial_user_attr(trial_id, _WITHDRAWN, True)
        study_storage.set_trial_state_values(trial_id, TrialState.FAIL)
        (print if progress is None else progress.write)(
            f"another worker runs the confirmation trial #{chosen.number}"
        )
    callbacks = [] if progress is None else [progress.trial_finished]
    for _ in range(5):  # retries of failed trials (WAITING too) may be popped first
        now = study.get_trials(deepcopy=False)
        if chosen.number >= len(now) or now[chosen.number].state != TrialState.WAITING:
            return  # run, or being run, by this process or another
        study.optimize(objective, n_trials=1, callbacks=callbacks, catch=(RuntimeError,))


_WITHDRAWN = "cmfbo_withdrawn"


def _live_confirmation(trial: optuna.trial.FrozenTrial) -> bool:
    """Whether ``trial`` is a confirmation trial that no process withdrew."""
    return CONFIRMATION in trial.user_attrs and not trial.user_attrs.get(_WITHDRAWN)


_CONFIRMATION_TOKEN = "cmfbo_confirmation_token"


class ConfirmationReserve:
    """Optuna callback: end the search early enough for the confirmation trial to fit in the
    budget (``cmfbo optimize --confirm-within-budget``, ``cmfbo compare``'s ``cmfbo-reserve``).

    After each trial, once the budget left is less than ``n_running + 2`` trials' cost
    (``trial_cost``, the per-trial sample cap, or the dearest trial so far if more; ``n_running``
    the trials other workers are still running, which will spend theirs) and
    :func:`confirmation_pick` has a pick, it stops this worker's ``optimize`` and sets the
    study attribute ``attr`` to the budget; the confirmation (at most one trial's cost) then ends
    within the budget. Every worker's callback sees the same study, so each stops after its
    trial. While a trial at z = 1 answers (no pick), or once the study's one confirmation has
    run or is running (a study resumed with a larger budget), the search goes on to the budget.
    """

    def __init__(self, budget: float, trial_cost: float, attr: str = RESERVE_STOP) -> None:
        if not (math.isfinite(budget) and budget > 0):
            raise ValueError(f"budget must be a finite number > 0, got budget={budget!r}")
        if not (math.isfinite(trial_cost) and trial_cost > 0):
            raise ValueError(
                f"trial_cost must be a finite number > 0, got trial_cost={trial_cost!r}"
            )
        self.budget = budget
        self.trial_cost = trial_cost
        self.attr = attr

    def firing_pick(
        self, study: optuna.Study
    ) -> tuple[optuna.trial.FrozenTrial, float, str] | None:
        """The confirmation pick (:func:`confirmation_pick`) if the rule fires on ``study`` as it
        stands, else None. Reads only (``benchmarks/reserve_replay.py`` asks it of studies
        that ran without the rule)."""
        from optuna.trial import TrialState

        from optuna_cmfbo.attributes import COST
        from optuna_cmfbo.callbacks import total_cost

        trials = study.get_trials(deepcopy=False)
        if any(
            _live_confirmation(t) and t.state in (TrialState.RUNNING, TrialState.COMPLETE)
            for t in trials
        ):
            return None  # at most one confirmation per study: nothing to keep room for
        cost = max([self.trial_cost, *(float(t.user_attrs.get(COST, 0.0)) for t in trials)])
        running = sum(t.state == TrialState.RUNNING for t in trials)
        left = self.budget - total_cost(study)
        if left >= (running + 2) * cost:
            return None
        return confirmation_pick(study)

    def __call__(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        from optuna_cmfbo.callbacks import total_cost

        if self.firing_pick(study) is None:
            return
        study.set_user_attr(self.attr, self.budget)
        _logger.info(
            "%s: %.4g of the budget left: the search stops and the confirmation trial runs "
            "within the budget",
            study.study_name,
            self.budget - total_cost(study),
        )
        study.stop()


def confirmation_pick(
    study: optuna.Study,
) -> tuple[optuna.trial.FrozenTrial, float, str] | None:
    """The trial to confirm at z = 1, its predicted f(x, 1) and why; None when nothing is to be
    confirmed (no COMPLETE trial, a single-fidelity study, or the GP's pick is answered by a
    trial at z = 1: see ``_confirm_at_full_difficulty``). Ignores confirmations already made."""
    from optuna.study import StudyDirection
    from optuna.trial import TrialState

    from optuna_cmfbo.analysis import full_fidelity_trials
    from optuna_cmfbo.fidelity import at_full_fidelity

    complete = [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if t.value is not None and math.isfinite(t.value) and FIDELITY in t.params
    ]
    if not complete:
        return None
    full = full_fidelity_trials(study)
    if full and all(at_full_fidelity(t, FIDELITY) for t in complete):
        return None  # a single-fidelity study: nothing below z = 1 to predict from
    candidate, predicted = confirmation_candidate(study, complete)
    if not full:
        return candidate, predicted, "no trial at full difficulty yet"
    maximize = study.direction == StudyDirection.MAXIMIZE
    best = (max if maximize else min)(t.value for t in full if t.value is not None)
    x = {k: v for k, v in candidate.params.items() if k != FIDELITY}
    tried = any({k: v for k, v in t.params.items() if k != FIDELITY} == x for t in full)
    values = [float(t.value) for t in complete if t.value is not None]
    margin = CONFIRM_MARGIN * (max(values) - min(values))
    beats = predicted > best + margin if maximize else predicted < best - margin  # NaN: False
    if at_full_fidelity(candidate, FIDELITY) or tried or not beats:
        return None
    why = (
        f"the GP predicts trial #{candidate.number} better at full difficulty than the best "
        f"trial there ({best:.4g})"
    )
    return candidate, predicted, why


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


def _print_report(study: optuna.Study, *, render_options: str = "") -> None:
    """The summary printed at the end; ``render_options``: the ``cmfbo render`` options that
    find a checkpoint kept in the artifact store (``artifact:<id>``)."""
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
        when = "within the budget" if study.user_attrs.get(RESERVE_STOP) else "after the budget"
        print(f"confirmation trials at z = 1 run {when}: {confirmations}")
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
            where = (
                f" {render_options}"
                if render_options and str(checkpoint).startswith("artifact:")
                else ""
            )
            print(f"  picture:    cmfbo render {checkpoint}{where} --out best.gif")
    try:
        report = sensitivity_report(study)
    except ValueError as exc:
        print(f"sensitivities: not available ({exc})")
    else:
        print("fitted length scales (short = sensitive):")
        print(report)
