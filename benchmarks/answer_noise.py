"""Each seed's answer of a compare run, rerun with other training seeds: how much of a
sampler's score is the draw of one training?

    python benchmarks/answer_noise.py --storage sqlite:////work/runs/s26/replay.db \
        --sampler cmfbo-reserve --seeds 9 --repeats 3 \
        --noise-storage sqlite:////work/runs/s26/noise.db --checkpoint-dir /work/runs/s26/ckpt_noise

For every seed k of ``--sampler``, the answer is the best trial at z = 1 finished within the
budget (`optuna_cmfbo.comparison.answer_trial` at the study's `compare_budget`); this reruns
it ``--repeats`` times with `benchmarks/confirmation_noise.py` (as it ran: warm-started from
the checkpoint it was, or from scratch), one seed after another, and prints one line per
seed (the answer's value in the study, the reruns' values and mean) and then the median over
seeds of the answers and of the reruns' means. Resumable as `confirmation_noise.py` is;
``--skip k`` leaves seeds out. Seeds without a z = 1 trial within the budget are reported
as such.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import optuna
from optuna.trial import TrialState

sys.path.insert(0, str(Path(__file__).resolve().parent))

import confirmation_noise  # noqa: E402

from optuna_cmfbo.comparison import answer_trial  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--storage", required=True)
    parser.add_argument("--sampler", required=True)
    parser.add_argument("--objective", default="morphology")
    parser.add_argument("--preset", default="bench")
    parser.add_argument("--seeds", type=int, default=9)
    parser.add_argument("--skip", type=int, action="append", default=[])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--noise-storage", required=True)
    parser.add_argument("--checkpoint-dir", required=True)
    args = parser.parse_args(argv)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    answers, means = [], []
    for k in range(args.seeds):
        if k in args.skip:
            print(f"seed {k}: skipped")
            continue
        name = f"compare-{args.objective}-{args.preset}-{args.sampler}-s{k}"
        study = optuna.load_study(study_name=name, storage=args.storage)
        trial = answer_trial(study, float(study.user_attrs.get("compare_budget", "inf")))
        if trial is None or trial.value is None:
            print(f"seed {k}: no trial at z = 1 within the budget")
            continue
        confirmation_noise.main(
            [
                "--storage",
                args.storage,
                "--study",
                name,
                "--trial",
                str(trial.number),
                "--repeats",
                str(args.repeats),
                "--noise-storage",
                args.noise_storage,
                "--checkpoint-dir",
                args.checkpoint_dir,
                "--objective",
                args.objective,
                "--preset",
                args.preset,
            ]
        )
        noise = optuna.load_study(
            study_name=f"confirmation-noise-{name}-t{trial.number}", storage=args.noise_storage
        )
        values = [
            float(t.value)
            for t in noise.trials
            if t.state == TrialState.COMPLETE and t.value is not None
        ]
        answers.append(float(trial.value))
        means.append(statistics.fmean(values))
        print(
            f"seed {k}: answer #{trial.number} {trial.value:.4g}; reruns "
            f"{', '.join(f'{v:.4g}' for v in values)}; mean {means[-1]:.4g}",
            flush=True,
        )
    if answers:
        print(
            f"{args.sampler}: median of the answers {statistics.median(answers):.4g}, of the "
            f"reruns' means {statistics.median(means):.4g} ({len(answers)} seeds)"
        )


if __name__ == "__main__":
    main()
