"""The user commands of the RL objectives: ``cmfbo optimize``, ``cmfbo train``, ``cmfbo render``.

``optuna_cmfbo.cli`` calls :func:`register` to add them; each sets ``func(args) -> int``. Heavy
imports (torch, pybullet, GPy) happen inside the functions, so ``cmfbo --help`` stays fast.

``cmfbo optimize {morphology,deepmimic}``
    A whole study on an Optuna storage, stopped by ``CostBudget(N_total)`` of the preset (or
    ``--budget``) with a progress bar over the budget, then a report: the best trial at full
    difficulty (``best_trial``) and the fitted length scales (``sensitivity_report``). No pruner
    (the paper's loop trains every query to its end); ``RuntimeError`` in a trial (a crashed
    rollout worker) marks that trial FAIL and the study goes on.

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
    any trial ran at z = 1, one confirmation trial evaluates the best point of the highest
    difficulty reached at z = 1 (``--no-confirm`` skips it). A ``Ctrl-C`` marks the running
    trial FAIL at once (Optuna's behaviour) and the command exits with status 130. The sampler's
    seed is ``--seed`` plus the number of trials already in the study, so a resumed run does not
    replay the random start-up points.

``cmfbo train {morphology,deepmimic}``
    Trains one policy for ``--samples`` samples with a named (``--config``) or given
    (``--params`` JSON) configuration at ``--z`` (default 1, the original task); writes
    ``curve.csv``, ``curve.png`` (return against samples) and ``policy.pt`` (+ ``policy.json``)
    to ``--out``, and prints f(x, z) of the trained policy.

``cmfbo render CHECKPOINT --out FILE.png|FILE.gif``
    A PNG strip of 8 frames or an animated GIF of one deterministic rollout.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import optuna

__all__ = ["default_study_name", "register"]

SAMPLERS = ("cmfbo", "gp-ucb", "boca")
OBJECTIVES = ("morphology", "deepmimic")
HEARTBEAT_INTERVAL = 30
GRACE_PERIOD = 120


def register(subparsers: Any) -> None:
    """Add ``optimize``, ``train`` and ``render`` to the ``cmfbo`` subcommands."""
    from objectives.presets import DEEPMIMIC_SKILLS, FIDELITY_MODES, PRESET_NAMES

    opt = subparsers.add_parser(
        "optimize",
        help="run a CMFBO (or baseline) study of an RL objective, resumable",
        description="Run a study end to end on an Optuna storage; rerun to resume.",
    )
    opt.add_argument("objective", choices=OBJECTIVES)
    opt.add_argument("--skill", choices=DEEPMIMIC_SKILLS, default="walk", help="DeepMimic clip")
    opt.add_argument("--preset", choices=PRESET_NAMES, default="study")
    opt.add_argument("--storage", default="sqlite:///cmfbo.db", help="Optuna storage URL")
    opt.add_argument("--study-name", default=None, help="default: derived from the arguments")
    opt.add_argument("--sampler", choices=SAMPLERS, default="cmfbo")
    opt.add_argument("--seed", type=int, default=0)
    opt.add_argument(
        "--no-transfer", action="store_true", help="CMFBO without policy transfer (ablation)"
    )
    opt.add_argument("--fidelity-mode", choices=FIDELITY_MODES, default="curriculum")
    opt.add_argument("--budget", type=float, default=None, help="N_total (default: preset's)")
    opt.add_argument("--checkpoint-dir", default=None, help="default: next to the storage")
    opt.add_argument("--no-progress", action="store_true", help="no progress bar")
    opt.add_argument(
        "--no-confirm",
        action="store_true",
        help="do not run the final full-difficulty trial when the budget ran out before any",
    )
    opt.set_defaults(func=_reporting_errors(run_optimize, "optimize"))

    train = subparsers.add_parser(
        "train",
        help="train one policy, write its learning curve (CSV, PNG) and checkpoint",
        description="Train one policy with a named or given configuration.",
    )
    train.add_argument("objective", choices=OBJECTIVES)
    train.add_argument("--skill", choices=DEEPMIMIC_SKILLS, default="walk")
    train.add_argument(
        "--config",
        default="default",
        help="named configuration: DeepMimic 'default' (paper Table 1), 'walk-optimum', "
        "'backflip-optimum' (Table 3); morphology 'default' (all scales 1)",
    )
    train.add_argument("--params", default=None, help="JSON object overriding the configuration")
    train.add_argument("--samples", type=int, required=True, help="training samples")
    train.add_argument("--out", required=True, help="output folder")
    train.add_argument("--preset", choices=PRESET_NAMES, default="study")
    train.add_argument("--z", type=float, default=1.0, help="difficulty in [0, 1]")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--early-stop", action="store_true", help="stop on the preset's threshold / patience"
    )
    train.add_argument("--workers", type=int, default=None, help="rollout worker processes")
    train.set_defaults(func=_reporting_errors(run_train, "train"))

    render = subparsers.add_parser(
        "render",
        help="render a rollout of a trained policy to a PNG strip or an animated GIF",
        description="Render a checkpoint written by 'cmfbo train' or 'cmfbo optimize'.",
    )
    render.add_argument("checkpoint")
    render.add_argument("--out", required=True, help="FILE.png (strip) or FILE.gif")
    render.add_argument("--steps", type=int, default=None, help="default: evaluation horizon")
    render.add_argument("--seed", type=int, default=0)
    render.set_defaults(func=_reporting_errors(run_render, "render"))


def _reporting_errors(func: Callable[[argparse.Namespace], int], name: str) -> Callable[..., int]:
    """Bad arguments (``ValueError``) end the command with a message and status 2."""

    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except ValueError as exc:
            print(f"cmfbo {name}: error: {exc}", file=sys.stderr)
            return 2

    return run


# ------------------------------------------------------------------------------------------------
# optimize
# ------------------------------------------------------------------------------------------------


def default_study_name(args: argparse.Namespace) -> str:
    """``<objective>[-<skill>]-<preset>[-<sampler>][-no-transfer][-iterations]``."""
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
    return "-".join(parts)


def _storage(url: str) -> Any:
    import optuna

    if url.split(":", 1)[0].split("+", 1)[0] in ("sqlite", "postgresql", "mysql"):
        return optuna.storages.RDBStorage(
            url, heartbeat_interval=HEARTBEAT_INTERVAL, grace_period=GRACE_PERIOD
        )
    return url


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
    return settings


def _quiet_libraries(args: argparse.Namespace) -> None:
    """Keep the terminal to the progress bar and one line per trial unless ``cmfbo -v``."""
    import logging

    import optuna

    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    if getattr(args, "verbose", False):
        return
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for name in ("GP", "GPy", "paramz", "objectives.morphology_env", "objectives.deepmimic_env"):
        logging.getLogger(name).setLevel(logging.WARNING)


def run_optimize(args: argparse.Namespace) -> int:
    import optuna

    from objectives.presets import deepmimic_preset, morphology_preset
    from optuna_cmfbo import CostBudget

    if args.objective == "morphology":
        from objectives.morphology import make_morphology_objective

        preset: Any = morphology_preset(args.preset)
        objective = make_morphology_objective(
            preset, args.fidelity_mode, args.checkpoint_dir, args.seed
        )
    else:
        from objectives.deepmimic import make_deepmimic_objective

        preset = deepmimic_preset(args.preset, args.skill)
        objective = make_deepmimic_objective(
            args.skill, preset, args.fidelity_mode, args.checkpoint_dir, args.seed
        )
    _quiet_libraries(args)
    budget = preset.n_total if args.budget is None else args.budget
    name = args.study_name or default_study_name(args)
    storage = _storage(args.storage)
    study = optuna.load_study(study_name=name, storage=storage) if _exists(storage, name) else None
    settings = _study_settings(args)
    if study is not None:
        saved = {k: study.user_attrs.get(k) for k in settings}
        if saved != settings:
            print(
                f"cmfbo optimize: study {name!r} in {args.storage} was created with {saved}, "
                f"not {settings}; pass another --study-name",
                file=sys.stderr,
            )
            return 2
    n_existing = 0 if study is None else len(study.trials)
    study = optuna.create_study(
        storage=storage,
        study_name=name,
        direction="maximize",
        pruner=optuna.pruners.NopPruner(),
        sampler=_sampler(args, args.seed + n_existing, preset.n_startup_trials),
        load_if_exists=True,
    )
    for key, value in settings.items():
        study.set_user_attr(key, value)
    if n_existing:
        optuna.storages.fail_stale_trials(study)
    callback = CostBudget(budget, show_progress_bar=not args.no_progress)
    print(
        f"study {name!r} in {args.storage}: {args.objective}"
        + (f" ({args.skill})" if args.objective == "deepmimic" else "")
        + f", preset {args.preset}, sampler {args.sampler}, fidelity {args.fidelity_mode}, "
        f"budget {budget:.3g} samples, {n_existing} trials so far",
        flush=True,
    )
    start = time.perf_counter()
    if not callback.exhausted(study):
        try:
            study.optimize(objective, callbacks=[callback], catch=(RuntimeError,))
        except KeyboardInterrupt:
            print("interrupted: rerun the same command to resume", file=sys.stderr)
            return 130
    if not args.no_confirm:
        try:
            _confirm_at_full_difficulty(study, objective, transfer=settings["transfer"])
        except KeyboardInterrupt:
            print("interrupted: rerun the same command to resume", file=sys.stderr)
            return 130
    print(f"wall time this run: {time.perf_counter() - start:.0f} s")
    _print_report(study)
    return 0


CONFIRMATION = "cmfbo_confirmation_of"


def _confirm_at_full_difficulty(
    study: optuna.Study, objective: Callable[[optuna.trial.Trial], float], *, transfer: bool
) -> None:
    """If no trial ran at z = 1, evaluate the most promising point there (one more trial).

    A small budget can end while the progressive search is still at low fidelities, and the
    answer must be a full-difficulty value (paper Algorithm 2). The candidate is the best
    COMPLETE trial among those at the highest difficulty reached (values at different z are not
    comparable); it is enqueued at z = 1, warm-started from its own checkpoint unless transfer
    is off, and marked with the ``cmfbo_confirmation_of`` user attribute. This spends one
    evaluation beyond the budget; the report says so.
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
            if t.value is not None and math.isfinite(t.value) and "z" in t.params
        ]
        if not complete:
            return
        top_z = max(float(t.params["z"]) for t in complete)
        candidate = max(
            (t for t in complete if float(t.params["z"]) >= top_z - 0.05),
            key=lambda t: float(t.value or 0.0),
        )
        attrs: dict[str, Any] = {CONFIRMATION: candidate.number}
        checkpoint = candidate.user_attrs.get("checkpoint")
        if transfer and checkpoint:
            attrs |= {"warm_start_trial": candidate.number, "warm_start_checkpoint": checkpoint}
        study.enqueue_trial(candidate.params | {"z": 1.0}, user_attrs=attrs)
        print(
            f"no trial at full difficulty yet: evaluating trial #{candidate.number} "
            f"(best at z = {top_z:.3f}) at z = 1, beyond the budget",
            flush=True,
        )
    study.optimize(objective, n_trials=1, catch=(RuntimeError,))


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

    states: dict[str, int] = {}
    for trial in study.trials:
        states[trial.state.name] = states.get(trial.state.name, 0) + 1
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    at_full = [t for t in complete if t.params.get("z") == 1.0]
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
        checkpoint = best.user_attrs.get("checkpoint")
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


# ------------------------------------------------------------------------------------------------
# train
# ------------------------------------------------------------------------------------------------


def _train_params(args: argparse.Namespace) -> dict[str, Any]:
    given: dict[str, Any] = {}
    if args.params:
        loaded = json.loads(args.params)
        if not isinstance(loaded, dict):
            raise ValueError(f"--params must be a JSON object, got params={args.params!r}")
        given = loaded
    if args.objective == "deepmimic":
        from objectives import configs

        return configs.get_config(args.config) | configs.validate_params(given)
    from objectives.morphology_env import MORPHOLOGY_NAMES

    if args.config != "default":
        raise ValueError(f"morphology has one named config, 'default', got config={args.config!r}")
    unknown = set(given) - set(MORPHOLOGY_NAMES)
    if unknown:
        raise ValueError(f"unknown morphology params {sorted(unknown)}; known: {MORPHOLOGY_NAMES}")
    return {name: float(given.get(name, 1.0)) for name in MORPHOLOGY_NAMES}


def run_train(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from objectives import curves

    if args.samples < 1:
        raise ValueError(f"--samples must be >= 1, got samples={args.samples!r}")
    _quiet_libraries(args)
    params = _train_params(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=args.samples, unit="samples", unit_scale=True, dynamic_ncols=True)
    done = 0

    def progress(stats: Any) -> bool:
        nonlocal done
        bar.update(min(stats.samples, args.samples) - done)
        done = min(stats.samples, args.samples)
        bar.set_postfix(ret=f"{stats.mean_return:.3g}", step_r=f"{stats.mean_step_reward:.3f}")
        return False

    common: dict[str, Any] = {
        "z": args.z,
        "preset": args.preset,
        "seed": args.seed,
        "max_samples": args.samples,
        "checkpoint": out / "policy.pt",
        "early_stop": args.early_stop,
        "callback": progress,
        "num_workers": args.workers,
    }
    start = time.perf_counter()
    try:
        if args.objective == "morphology":
            from objectives.morphology import train_morphology

            result = train_morphology(list(params.values()), **common)
        else:
            from objectives.deepmimic import train_deepmimic

            result = train_deepmimic(params, skill=args.skill, **common)
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    label = args.config if not args.params else "custom"
    curves.write_curve_csv(result.history, out / "curve.csv")
    title = f"{args.objective}" + (f" {args.skill}" if args.objective == "deepmimic" else "")
    curves.plot_curves({label: result.history}, out / "curve.png", title=f"{title}, z = {args.z}")
    (out / "params.json").write_text(json.dumps(params, indent=2) + "\n")
    rate = result.train_samples / seconds if seconds > 0 else math.nan
    print(
        f"trained {result.train_samples} samples in {seconds:.0f} s ({rate:.0f} samples/s), "
        f"stop: {result.stop_reason}; f(x, z={args.z}) = {result.value:.4f}"
    )
    print(f"wrote {out / 'curve.csv'}, {out / 'curve.png'}, {out / 'policy.pt'}")
    return 0


# ------------------------------------------------------------------------------------------------
# render
# ------------------------------------------------------------------------------------------------


def run_render(args: argparse.Namespace) -> int:
    from objectives.render import render_checkpoint

    path, rollout = render_checkpoint(
        args.checkpoint, args.out, max_steps=args.steps, seed=args.seed
    )
    ending = "fell" if rollout.fell else "did not fall"
    print(
        f"wrote {path}: {len(rollout.frames)} frames of a {len(rollout.rewards)}-step rollout "
        f"(return {sum(rollout.rewards):.3f}, {ending})"
    )
    return 0
