"""`cmfbo-reserve` replayed on the trials of finished `cmfbo` studies of a compare run.

    python benchmarks/reserve_replay.py \
        --storage sqlite:////work/runs/s23/cmpbench/compare_morphology.db \
        --objective morphology --preset bench --seeds 9 \
        [--write sqlite:////work/runs/s26/replay.db]

`cmfbo compare --samplers cmfbo-reserve` is CMFBO with one more callback
(`cmfbo_cli.compare.ConfirmationReserve`): after each trial, once the budget left is less than
two trials' cost (the preset's sample cap, or the dearest trial so far if more) and
`cmfbo_cli.optimize.confirmation_pick` has a pick, the search stops and the confirmation at
z = 1 runs inside the budget. Until that stop a `cmfbo-reserve` study asks the same sampler the
same questions as a `cmfbo` study, so its trials are a `cmfbo` study's first trials. This
script applies the rule, trial by trial, to the trials of each `cmfbo` study
(`compare-<objective>-<preset>-cmfbo-s<k>`, in the order they were created, its confirmation
left out), without training anything: the study's first n finished trials are copied into an
in-memory study and the rule is asked after each n. It prints, per seed, the trial after
which the rule fires, the samples spent by then, the best f(x, 1) observed by then, the pick
and the GP's prediction at z = 1, and the confirmation that the full study ran after its
budget.

With ``--write STORAGE`` it also writes, per seed, the study `cmfbo compare` would have left
at the stop: `compare-<objective>-<preset>-cmfbo-reserve-s<k>` in STORAGE (another storage
than the source: the source keeps the runs as they ran), holding copies of those first n
trials, `cmfbo compare`'s settings for `cmfbo-reserve`, the study attribute
`compare_reserve_stop` and `reserve_replay_of` (the source study's name); where the rule
never fires (a trial at z = 1 answered until the budget's end, so no confirmation was pending),
the `cmfbo-reserve` study is the `cmfbo` study: all its finished trials are copied, without
`compare_reserve_stop`. Then

    python -m cmfbo_cli compare morphology --preset bench --samplers cmfbo-reserve --seeds 9 \
        --storage STORAGE --checkpoint-dir DIR --final-check-seeds 0 --out OUT

runs each study's confirmation trial for real (warm-started from the pick's checkpoint, whose
absolute path the copied trials keep) and reports it. A study already in STORAGE is left as
it is. What the replay does not reproduce: a `cmfbo-reserve` lane of its own would have been
stopped and resumed at other moments, and a resumed `cmfbo compare` study draws its sampler
seed from its trial count, so its trials after a resume would differ.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import optuna
from optuna.trial import TrialState

from cmfbo_cli.compare import RESERVE_STOP
from cmfbo_cli.optimize import CONFIRMATION, ConfirmationReserve
from optuna_cmfbo.callbacks import total_cost
from optuna_cmfbo.fidelity import at_full_fidelity

FIDELITY = "z"
#: Study attribute of a replayed study: the name of the `cmfbo` study its trials were copied from.
REPLAY_OF = "reserve_replay_of"


def reserve_stop(
    trials: list[optuna.trial.FrozenTrial], budget: float, trial_cost: float
) -> tuple[int, float, optuna.trial.FrozenTrial, float] | None:
    """(n, spent, pick, predicted) at the first n after which the reserve rule
    (:meth:`ConfirmationReserve.firing_pick`) fires; ``trials``: finished trials in the order
    they ran. None if it never fires."""
    rule = ConfirmationReserve(budget, trial_cost)
    for n in range(1, len(trials) + 1):
        study = optuna.create_study(direction="maximize")
        study.add_trials(trials[:n])
        pick = rule.firing_pick(study)
        if pick is not None:
            return n, total_cost(study), pick[0], pick[1]
    return None


def _write(
    target: str,
    name: str,
    source: optuna.Study,
    prefix: list[optuna.trial.FrozenTrial],
    *,
    stopped_at: float | None,
) -> str:
    try:
        optuna.load_study(study_name=name, storage=target)
        return "already written"
    except KeyError:
        pass
    study = optuna.create_study(study_name=name, storage=target, direction="maximize")
    for key, value in source.user_attrs.items():
        study.set_user_attr(key, value)
    study.set_user_attr("compare_sampler", "cmfbo-reserve")
    if stopped_at is not None:  # the budget the rule kept room in, as ConfirmationReserve writes
        study.set_user_attr(RESERVE_STOP, stopped_at)
    study.set_user_attr(REPLAY_OF, source.study_name)
    study.add_trials(prefix)
    return "written"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", required=True, help="the compare run's storage (read only)")
    parser.add_argument("--objective", choices=("morphology", "deepmimic"), default="morphology")
    parser.add_argument("--skill", default="walk", help="deepmimic only")
    parser.add_argument("--preset", default="bench")
    parser.add_argument("--seeds", type=int, default=9)
    parser.add_argument("--budget", type=float, default=None, help="default: the preset's")
    parser.add_argument("--write", default=None, help="storage for the replayed studies")
    args = parser.parse_args(argv)
    if args.write is not None and args.write == args.storage:
        parser.error(f"--write must be another storage than --storage, got {args.write!r}")
    from objectives.tasks.presets import deepmimic_preset, morphology_preset

    preset: Any
    if args.objective == "morphology":
        preset = morphology_preset(args.preset)
        prefix_name = f"compare-morphology-{args.preset}"
    else:
        preset = deepmimic_preset(args.preset, args.skill)
        prefix_name = f"compare-deepmimic-{args.skill}-{args.preset}"
    budget = float(preset.n_total if args.budget is None else args.budget)
    trial_cost = float(preset.max_samples)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(f"budget {budget:.4g}, trial cost {trial_cost:.4g} (the rule fires below 2x that)")
    print(
        "| seed | trials | rule fires after trial | spent then | best f(x, 1) by then | "
        "pick (its z) | GP's f(x, 1) | confirmation the full study ran: of, value |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for k in range(args.seeds):
        name = f"{prefix_name}-cmfbo-s{k}"
        try:
            study = optuna.load_study(study_name=name, storage=args.storage)
        except KeyError:
            print(f"| {k} | no study {name} | | | | | | |")
            continue
        trials = [
            t for t in study.trials if CONFIRMATION not in t.user_attrs and t.state.is_finished()
        ]
        ran = "-"
        confirmed = [t for t in study.trials if CONFIRMATION in t.user_attrs]
        if confirmed:
            c = confirmed[-1]
            value = "-" if c.value is None else f"{c.value:.4g}"
            ran = f"#{c.user_attrs[CONFIRMATION]}, {value}"
        stop = reserve_stop(trials, budget, trial_cost)
        if stop is None:
            line = f"| {k} | {len(trials)} | never | | | | | {ran} |"
            if args.write is not None:  # the reserve study is the cmfbo study, whole
                target = f"{prefix_name}-cmfbo-reserve-s{k}"
                whole = [t for t in study.trials if t.state.is_finished()]
                written = _write(args.write, target, study, whole, stopped_at=None)
                line += f" {target} (whole): {written}"
            print(line)
            continue
        n, spent, pick, predicted = stop
        full = [
            float(t.value)
            for t in trials[:n]
            if t.state == TrialState.COMPLETE and t.value is not None and at_full_fidelity(t, "z")
        ]
        best = f"{max(full):.4g}" if full else "-"
        pred = "-" if math.isnan(predicted) else f"{predicted:.4g}"
        line = (
            f"| {k} | {len(trials)} | #{trials[n - 1].number} | {spent:.4g} | {best} | "
            f"#{pick.number} ({pick.params[FIDELITY]:.2g}) | {pred} | {ran} |"
        )
        if args.write is not None:
            target = f"{prefix_name}-cmfbo-reserve-s{k}"
            written = _write(args.write, target, study, trials[:n], stopped_at=budget)
            line += f" {target}: {written}"
        print(line)


if __name__ == "__main__":
    main()
