"""How much does one confirmation trial at z = 1 vary with its training seed alone?

    python benchmarks/confirmation_noise.py \
        --storage sqlite:////work/runs/s23/cmpbench/compare_morphology.db \
        --study compare-morphology-bench-cmfbo-s0 --trial 4 --repeats 3 \
        --noise-storage sqlite:////work/runs/s26/noise.db --checkpoint-dir /work/runs/s26/ckpt_noise

A CMFBO study's answer at z = 1 is often its confirmation trial: the GP's pick, trained at
z = 1 warm-started from the pick's own checkpoint (`cmfbo_cli.optimize`,
`_confirm_at_full_difficulty`). Given such a pick (a trial below z = 1), this runs that
confirmation ``--repeats`` times; given a trial at z = 1 (any sampler's answer), it reruns
that trial as it ran: warm-started from the checkpoint it was warm-started from (its
`warm_start_checkpoint`, an absolute path), or from scratch if it was trained so. The runs
are trials 0, 1, ... of the study `confirmation-noise-<study>-t<trial>` in a storage of
their own (``--noise-storage``; the source storage is only read), with the objective
`cmfbo compare` builds for `--objective` at `--preset` and the source study's seed (``--seed``
to change it); trial n trains with seed ``seed * 1_000_000 + 1000 n`` (the objectives' rule),
so the repeats differ by their training seed alone. It prints each value, their mean and
std, and the values the source study's trials at z = 1 of the same x already had (run at
other trial numbers, so with other seeds). Resumable: a rerun adds only the missing repeats.
"""

from __future__ import annotations

import argparse
import statistics

import optuna
from optuna.trial import TrialState

from cmfbo_cli.compare import make_task
from optuna_cmfbo import attributes

FIDELITY = "z"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", required=True, help="the source storage (read only)")
    parser.add_argument("--study", required=True)
    parser.add_argument("--trial", type=int, required=True)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--noise-storage", required=True)
    parser.add_argument("--checkpoint-dir", required=True)
    parser.add_argument("--objective", choices=("morphology", "deepmimic"), default="morphology")
    parser.add_argument("--skill", default="walk", help="deepmimic only")
    parser.add_argument("--preset", default="bench")
    parser.add_argument(
        "--seed", type=int, default=None, help="the objective's seed (default: the study's)"
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    if args.noise_storage == args.storage:
        parser.error(f"--noise-storage must differ from --storage, got {args.noise_storage!r}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    source = optuna.load_study(study_name=args.study, storage=args.storage)
    trial = source.trials[args.trial]
    if trial.state != TrialState.COMPLETE:
        parser.error(f"trial {args.trial} of {args.study} is not COMPLETE")
    attrs: dict[str, object] = {}
    if trial.params.get(FIDELITY) == 1.0:  # an answer at z = 1: rerun as it ran
        for key in (attributes.WARM_START_TRIAL, attributes.WARM_START_CHECKPOINT):
            if key in trial.user_attrs:
                attrs[key] = trial.user_attrs[key]
    else:  # a pick below z = 1: its confirmation, from its own checkpoint
        checkpoint = trial.user_attrs.get(attributes.CHECKPOINT)
        if not checkpoint:
            parser.error(f"trial {args.trial} of {args.study} has no checkpoint")
        attrs = {
            attributes.WARM_START_TRIAL: trial.number,
            attributes.WARM_START_CHECKPOINT: checkpoint,
        }
    params = trial.params | {FIDELITY: 1.0}
    name = f"confirmation-noise-{args.study}-t{args.trial}"
    study = optuna.create_study(
        study_name=name, storage=args.noise_storage, direction="maximize", load_if_exists=True
    )
    missing = args.repeats - len([t for t in study.trials if t.state == TrialState.COMPLETE])
    task = make_task(
        argparse.Namespace(
            objective=args.objective, preset=args.preset, skill=args.skill, rollout_workers=1
        )
    )
    seed = int(source.user_attrs.get("compare_seed", 0)) if args.seed is None else args.seed
    objective = task.objective("curriculum", args.checkpoint_dir, seed, False)
    for _ in range(max(0, missing)):
        study.enqueue_trial(params, user_attrs=attrs)
        study.optimize(objective, n_trials=1)
    values = [
        float(t.value)
        for t in study.trials
        if t.state == TrialState.COMPLETE and t.value is not None
    ]
    x = {k: v for k, v in trial.params.items() if k != FIDELITY}
    earlier = [
        f"#{t.number} {t.value:.4g}"
        for t in source.trials
        if t.state == TrialState.COMPLETE
        and t.value is not None
        and t.params.get(FIDELITY) == 1.0
        and {k: v for k, v in t.params.items() if k != FIDELITY} == x
    ]
    std = statistics.stdev(values) if len(values) > 1 else float("nan")
    print(
        f"{args.study} trial #{args.trial} (z = {trial.params[FIDELITY]:.3g}) at z = 1, "
        + (
            f"warm-started from trial #{attrs[attributes.WARM_START_TRIAL]}'s checkpoint"
            if attrs
            else "from scratch"
        )
        + f", {len(values)} training seeds: "
        f"{', '.join(f'{v:.4g}' for v in values)}; mean {statistics.fmean(values):.4g}, "
        f"std {std:.3g}; the source study's z = 1 trials of this x: {', '.join(earlier) or '-'}"
    )


if __name__ == "__main__":
    main()
