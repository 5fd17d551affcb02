"""A synthetic objective that behaves like a training run: it sleeps its cost and checkpoints.

For trying a cluster set-up (``cmfbo optimize synthetic --storage ... --workers N``) and for the
parallel benchmark and tests: one of the library's multi-fidelity test functions
(:mod:`optuna_cmfbo.test_functions`, default ``curriculum``, 3-D) evaluated at (x, z), with

* cost: ``round(1000 * lambda(z))`` "samples" (1000 per evaluation at z = 1), written as the
  ``cost`` user attribute by :func:`objectives.tasks.trial.run_trial`;
* wall time: ``sleep_per_cost * lambda(z)`` seconds of sleep (a stand-in for training);
* a checkpoint: a small JSON file (x, z, value, the trial it warm-started from) saved where
  ``run_trial`` says and uploaded to the artifact store, so warm starts go through the same
  hand-off as the RL objectives. A warm start reads the source's file (a corrupt one raises
  ``ValueError``, which fails the trial).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import optuna

from objectives.tasks.training import TrainResult
from objectives.tasks.trial import run_trial
from optuna_cmfbo.test_functions import get_function

if TYPE_CHECKING:
    from objectives.tasks.artifacts import ArtifactStore

__all__ = ["SAMPLES_PER_EVALUATION", "make_synthetic_objective"]

#: Cost units of one evaluation at z = 1.
SAMPLES_PER_EVALUATION = 1000


def make_synthetic_objective(
    function: str = "curriculum",
    *,
    dim: int | None = None,
    sleep_per_cost: float = 0.0,
    checkpoint_dir: str | os.PathLike[str] | None = None,
    seed: int = 0,
    artifact_store: ArtifactStore | None = None,
) -> Callable[[optuna.Trial], float]:
    """An Optuna objective (maximise) on a test function; see the module docstring.

    Args:
        function: a key of ``optuna_cmfbo.test_functions.FUNCTIONS``.
        dim: dimension for functions that take one (``curriculum``); ``None``: the default.
        sleep_per_cost: seconds slept per unit of lambda(z) (an evaluation at z = 1); >= 0.

    Raises:
        ValueError: an unknown function, a bad ``dim`` or a negative ``sleep_per_cost``.
    """
    if not (isinstance(sleep_per_cost, (int, float)) and sleep_per_cost >= 0):
        raise ValueError(f"sleep_per_cost must be >= 0, got sleep_per_cost={sleep_per_cost!r}")
    f = get_function(function, **({} if dim is None else {"dim": dim}))
    names = f.param_names
    bounds = f.bounds

    def objective(trial: optuna.Trial) -> float:
        z = trial.suggest_float("z", 0.0, 1.0)
        x = np.array(
            [
                trial.suggest_float(n, float(lo), float(hi))
                for n, (lo, hi) in zip(names, bounds, strict=True)
            ]
        )

        def train(
            *, seed: int, checkpoint: Path, warm_start: Path | None, callback: Any
        ) -> TrainResult:
            warm_from = None
            if warm_start is not None:
                try:
                    warm_from = json.loads(Path(warm_start).read_text())["trial"]
                except (ValueError, KeyError) as exc:
                    raise ValueError(f"warm-start file {warm_start} is not readable") from exc
            cost = float(f.cost(z)[0])
            time.sleep(sleep_per_cost * cost)
            value = float(f.value(x[None, :], z)[0])
            checkpoint.write_text(
                json.dumps(
                    {
                        "trial": trial.number,
                        "x": x.tolist(),
                        "z": z,
                        "value": value,
                        "warm_started_from": warm_from,
                    }
                )
            )
            return TrainResult(
                value=value,
                history=[],
                train_samples=round(SAMPLES_PER_EVALUATION * cost),
                eval_steps=0,
                stop_reason="max_samples",
                checkpoint=checkpoint,
                warm_started=warm_start is not None,
            )

        return run_trial(
            trial,
            train,
            fidelity_mode="synthetic",
            checkpoint_dir=checkpoint_dir,
            seed=seed,
            artifact_store=artifact_store,
        )

    return objective
