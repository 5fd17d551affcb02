"""Budget presets for the RL objectives: ``smoke``, ``study``, ``bench``, ``paper`` (SPEC 4.3).

A preset scales the *budgets* of an objective, never its formulas: sample counts, samples per PPO
iteration, parallel environments, the patience and threshold that end training, the evaluation
horizon, the scale ``C`` of the sample-efficiency factor, the iteration fidelity ``N(z)`` and the
study's total cost budget ``N_total``. The formulas (kp(z) = 200 - 200 z, T(z) = 30 + 570 z,
N(z) = a + b z, f(x, z) of SPEC 4.1 / 4.2) are fixed in the objective modules.

* ``smoke``: a whole study of a few trials in well under a minute (tests, CI). It exercises every
  code path; nothing is learned.
* ``study``: a complete CMFBO study in 10-30 minutes on 2 CPU cores (the README's main job).
  Every number is the paper's scaled down by about two orders of magnitude.
* ``bench``: the sampler comparison of ``cmfbo compare`` (docs/compare.md): the study preset's
  training with 40 iterations per trial instead of 30 (morphology and DeepMimic) and a budget
  of 1e6 samples (morphology; DeepMimic 8e5). Sized from the study preset's measured 0.68 ms
  per morphology sample, everything included, on a quiet 2-core machine (docs/commands.md):
  1e6 samples are about 11-12 minutes per study, so the 5 samplers x 3 seeds comparison plus
  its final check about 3 hours quiet. Whether f still separates good from bad morphologies at
  this scale is measured by ``benchmarks/preset_spread.py`` (docs/compare.md, "The bench
  preset").
* ``paper``: the paper's settings (Yang & Yin 2021, section 4), for a cluster.

Where each number comes from (paper = Yang & Yin 2021; DeepMimic = the agent and argument files
pybullet ships, ``pybullet_data/data/agents/ct_agent_humanoid_ppo.txt``):

=========================== ==================================== =================================
setting                     paper preset                          source
=========================== ==================================== =================================
samples per iteration       4096                                  paper 4.1; DeepMimic BatchSize
parallel environments       10                                    paper 4.1
morphology minibatch        256                                   paper 4.1
N_total                     1e8 (morphology), 5e7 (DeepMimic)     paper 4.1.3, 4.2.3
patience                    500 iterations                        paper 4.2.2 (reused for 4.1)
C                           1e7 walk, 2e7 backflip                paper 4.2.2
N(z) = a + b z iterations   500+1500z, 500+6500z, 500+11500z      paper 4.1.3, 4.2.3
per-trial sample cap        N(1) iterations x samples/iteration   paper 4.1.3 ("most training
                                                                  finishes within 2000 iterations")
evaluation horizon          500 steps (morphology), T(z)          paper 4.1.2, 4.2.2
networks                    3 x 128 (morphology), 1024-512        paper 4.1.1; DeepMimic
                            (DeepMimic)                           ``fc_2layers_1024units``
=========================== ==================================== =================================

The normalised-return threshold (mean reward per step, in [0, 1] for the DeepMimic reward whose
weights sum to 1) that ends DeepMimic training is "pre-defined in original DeepMimic" according to
the paper, but neither DeepMimic's released argument files nor pybullet's port define one. It is
therefore a per-skill setting of each preset, chosen here (see :data:`DEEPMIMIC_THRESHOLDS`): a
per-step imitation reward of 0.8 for the cyclic skills (walk, run) and 0.7 for the acrobatic
skills (backflip, cartwheel), whose flight phases keep the pose and end-effector terms lower even
for a good imitation. These are our judgement, not a published value; override them with
``dataclasses.replace(preset, threshold=...)``. The smaller presets lower the threshold in
proportion to what their budgets can reach. The morphology task has no threshold in the paper
(training ends on patience or the sample cap), so its presets use ``threshold=None``.

Run and cartwheel are used in the paper only to test hyperparameter transfer; their ``C`` and
``N(z)`` are not given, so they reuse walk's (run, a cyclic skill) and backflip's (cartwheel, an
acrobatic one).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DEEPMIMIC_SKILLS",
    "DEEPMIMIC_THRESHOLDS",
    "FIDELITY_MODES",
    "PRESET_NAMES",
    "DeepMimicPreset",
    "MorphologyPreset",
    "StopRule",
    "TrainingBudget",
    "check_fidelity_mode",
    "deepmimic_preset",
    "morphology_preset",
]

PRESET_NAMES: tuple[str, ...] = ("smoke", "study", "bench", "paper")
#: What the fidelity parameter z means: the curriculum difficulty (CMFBO) or training
#: iterations N(z) at full difficulty (the BOCA baseline, SPEC section 3).
FIDELITY_MODES: tuple[str, ...] = ("curriculum", "iterations")
DEEPMIMIC_SKILLS: tuple[str, ...] = ("walk", "backflip", "run", "cartwheel")

# Per-skill normalised-return threshold at the paper's scale (see the module docstring).
DEEPMIMIC_THRESHOLDS: dict[str, float] = {
    "walk": 0.8,
    "run": 0.8,
    "backflip": 0.7,
    "cartwheel": 0.7,
}

# Paper values per skill: C (paper 4.2.2) and N(z) = a + b z iterations (paper 4.2.3).
_PAPER_C: dict[str, float] = {"walk": 1e7, "run": 1e7, "backflip": 2e7, "cartwheel": 2e7}
_PAPER_ITERATIONS: dict[str, tuple[int, int]] = {
    "walk": (500, 6500),
    "run": (500, 6500),
    "backflip": (500, 11500),
    "cartwheel": (500, 11500),
}


@dataclass(frozen=True)
class TrainingBudget:
    """Budgets shared by both objectives."""

    name: str
    #: Total cost budget of a study, in simulation samples (``CostBudget(n_total)``).
    n_total: float
    #: Random start-up trials of the sampler before the surrogate is used.
    n_startup_trials: int
    #: PPO samples per iteration (``PPOConfig.samples_per_iteration``).
    samples_per_iteration: int
    #: Parallel environments.
    num_envs: int
    #: At most this many processes step the environments, the trainer's included; the default
    #: count is one per core available to the trial (``objectives.tasks.training.
    #: rollout_workers``). 0: always in the trainer's process.
    num_workers: int
    #: Hidden layer sizes of actor and critic.
    hidden_sizes: tuple[int, ...]
    #: Per-trial cap on training samples in ``fidelity_mode="curriculum"``.
    max_samples: int
    #: Training ends after this many iterations without improvement of the normalised return.
    patience: int
    #: Training ends when the normalised return reaches this (``None``: no threshold).
    threshold: float | None
    #: ``fidelity_mode="iterations"``: N(z) = iterations_base + iterations_slope * z iterations.
    iterations_base: int
    iterations_slope: int
    #: Evaluation episodes averaged for f(x, z) (deterministic policy).
    eval_episodes: int

    def iterations(self, z: float) -> int:
        """Training iterations N(z) = a + b z of the iteration fidelity (SPEC section 3)."""
        if not 0.0 <= z <= 1.0:
            raise ValueError(f"z must be in [0, 1], got z={z!r}")
        return int(round(self.iterations_base + self.iterations_slope * z))


@dataclass(frozen=True)
class MorphologyPreset(TrainingBudget):
    """Budgets of the morphology objective (SPEC 4.1)."""

    #: PPO minibatch size and epochs per iteration (paper 4.1.1: minibatch 256).
    minibatch_size: int = 256
    policy_updates: int = 10
    #: Evaluation episode length T of f(x, z) = sum_t r_t / T (paper 4.1.2: 500 steps); also the
    #: training episode length.
    episode_steps: int = 500
    #: ``AssistCurriculum(max_level_iterations=...)``: lower the assistance after this many
    #: iterations at one level even if Yu et al.'s performance test fails (None: their rule
    #: only). Small budgets need it to reach kp(z) at all.
    assist_max_level_iterations: int | None = None


@dataclass(frozen=True)
class DeepMimicPreset(TrainingBudget):
    """Budgets of the DeepMimic objective for one skill (SPEC 4.2)."""

    skill: str = "walk"
    #: Scale C of the sample-efficiency factor exp(-N_sample / C) (paper eq. of 4.2.2).
    c: float = 1e7


def check_fidelity_mode(fidelity_mode: str) -> None:
    """``ValueError`` unless ``fidelity_mode`` is one of :data:`FIDELITY_MODES`."""
    if fidelity_mode not in FIDELITY_MODES:
        raise ValueError(
            f"unknown fidelity_mode={fidelity_mode!r}; known: {', '.join(FIDELITY_MODES)}"
        )


def _check_name(preset: str) -> None:
    if preset not in PRESET_NAMES:
        raise ValueError(f"unknown preset={preset!r}; known presets: {', '.join(PRESET_NAMES)}")


def _split(total: int, base: int, slope: int) -> tuple[int, int]:
    """Split ``total`` iterations into N(z) = a + b z with the paper's ratio a : b."""
    a = max(1, int(round(total * base / (base + slope))))
    return a, max(1, total - a)


# The table of the presets. Each row scales the paper's budgets; the comments give the reasons.
# What both objectives share, per preset.
_SHARED: dict[str, dict[str, Any]] = {
    "paper": {
        "n_startup_trials": 5,
        "samples_per_iteration": 4096,
        "num_envs": 10,
        "num_workers": 10,
        "patience": 500,
        "eval_episodes": 3,
    },
    "study": {
        "n_startup_trials": 3,
        "samples_per_iteration": 2048,
        "num_envs": 4,
        "num_workers": 4,
        "patience": 10,
        "eval_episodes": 1,
    },
    "bench": {
        "n_startup_trials": 3,
        "samples_per_iteration": 2048,
        "num_envs": 4,
        "num_workers": 4,
        "patience": 10,
        "eval_episodes": 1,
    },
    "smoke": {
        "n_startup_trials": 1,
        "samples_per_iteration": 64,
        "num_envs": 2,
        "num_workers": 0,
        "patience": 1,
        "eval_episodes": 1,
    },
}

# Morphology, per preset: (N_total, iterations per trial, hidden sizes, minibatch, epochs,
# episode steps, assist_max_level_iterations). The paper's 2000 iterations per trial (4.1.3);
# study: 30 iterations of 2048 samples (1/67 of the paper's 2000 x 4096) per trial, about 17
# trials: a study of 10-30 minutes on 2 cores (about 11 min on a quiet machine, 0.68 ms per
# sample all included; 5e5 took 6.4 min quiet and 15 min at load 5).
_MORPHOLOGY: dict[str, tuple[float, int, tuple[int, ...], int, int, int, int | None]] = {
    "paper": (1e8, 2000, (128, 128, 128), 256, 10, 500, None),
    "study": (9e5, 30, (128, 128, 128), 256, 10, 500, 2),
    # bench (cmfbo compare): the study row with 40 iterations per trial and 1e6 samples, one
    # study about 11-12 min quiet (0.68 ms per sample), 5 samplers x 3 seeds about 3 h.
    "bench": (1e6, 40, (128, 128, 128), 256, 10, 500, 2),
    "smoke": (600.0, 2, (16, 16), 32, 1, 20, 1),
}
#: Paper 4.1.3: N(z) = 500 + 1500 z iterations of the morphology task.
_MORPHOLOGY_PAPER_ITERATIONS = (500, 1500)

# DeepMimic, per preset: (N_total, iterations per trial (None: the paper's N(1)), hidden sizes,
# threshold as a fraction of the skill's). Study: 20 iterations of 2048 samples per trial, about
# 10 trials. C keeps the paper's ratio cap / C in every preset.
_DEEPMIMIC: dict[str, tuple[float, int | None, tuple[int, ...], float]] = {
    "paper": (5e7, None, (1024, 512), 1.0),
    "study": (4e5, 20, (256, 256), 0.6),
    "bench": (8e5, 40, (256, 256), 0.6),  # bench: twice the study's iterations and budget
    "smoke": (400.0, 2, (16, 16), 0.6),
}


def morphology_preset(preset: str) -> MorphologyPreset:
    """The morphology budgets of ``preset`` (one of :data:`PRESET_NAMES`)."""
    _check_name(preset)
    shared = _SHARED[preset]
    n_total, iterations, hidden, minibatch, epochs, steps, max_level = _MORPHOLOGY[preset]
    a, b = _split(iterations, *_MORPHOLOGY_PAPER_ITERATIONS)
    return MorphologyPreset(
        name=preset,
        n_total=n_total,
        hidden_sizes=hidden,
        max_samples=iterations * shared["samples_per_iteration"],
        threshold=None,
        iterations_base=a,
        iterations_slope=b,
        minibatch_size=minibatch,
        policy_updates=epochs,
        episode_steps=steps,
        assist_max_level_iterations=max_level,
        **shared,
    )


def deepmimic_preset(preset: str, skill: str = "walk") -> DeepMimicPreset:
    """The DeepMimic budgets of ``preset`` for ``skill`` (one of :data:`DEEPMIMIC_SKILLS`)."""
    _check_name(preset)
    if skill not in DEEPMIMIC_SKILLS:
        raise ValueError(f"unknown skill={skill!r}; known skills: {', '.join(DEEPMIMIC_SKILLS)}")
    shared = _SHARED[preset]
    n_total, iterations, hidden, threshold_fraction = _DEEPMIMIC[preset]
    base, slope = _PAPER_ITERATIONS[skill]
    paper_cap = (base + slope) * _SHARED["paper"]["samples_per_iteration"]
    if iterations is None:  # the paper's own N(z) and C
        a, b, cap, c = base, slope, paper_cap, _PAPER_C[skill]
    else:
        a, b = _split(iterations, base, slope)
        cap = iterations * shared["samples_per_iteration"]
        c = _PAPER_C[skill] * cap / paper_cap
    return DeepMimicPreset(
        name=preset,
        skill=skill,
        n_total=n_total,
        hidden_sizes=hidden,
        max_samples=cap,
        threshold=round(threshold_fraction * DEEPMIMIC_THRESHOLDS[skill], 3),
        iterations_base=a,
        iterations_slope=b,
        c=c,
        **shared,
    )


class StopRule:
    """When PPO training of one trial ends (SPEC 4.2), as a ``PPOTrainer.train`` callback.

    Training ends when

    * the normalised return ``value(stats)`` (default ``IterationStats.mean_step_reward``; the
      objectives pass the mean episode return divided by the current episode length limit, the
      quantity f is made of) reaches ``threshold`` while the curriculum is at its target
      difficulty (``at_target()``), or
    * it has not improved for ``patience`` iterations at the same curriculum stage (``stage()``,
      e.g. the current kp or episode length: a change of stage changes the reward scale, so the
      best value and the counter restart with it).

    ``PPOTrainer.train``'s own ``max_samples`` is the third end, the preset's sample cap.
    ``reason`` tells which ended the run (``"threshold"``, ``"patience"`` or ``None``).
    """

    def __init__(
        self,
        *,
        patience: int,
        threshold: float | None,
        stage: Callable[[], object] | None = None,
        at_target: Callable[[], bool] | None = None,
        value: Callable[[Any], float] | None = None,
    ) -> None:
        if patience < 1:
            raise ValueError(f"patience must be >= 1, got patience={patience!r}")
        self.patience = patience
        self.threshold = threshold
        self._stage = stage
        self._at_target = at_target
        self._value = value
        self._current: object = None
        self._best = -math.inf
        self._since_best = 0
        self.reason: str | None = None

    def __call__(self, stats: Any) -> bool:
        value = float(self._value(stats) if self._value is not None else stats.mean_step_reward)
        stage = self._stage() if self._stage is not None else None
        if stage != self._current:
            self._current, self._best, self._since_best = stage, -math.inf, 0
        if value > self._best:  # NaN (no episode ended) is no improvement
            self._best, self._since_best = value, 0
        else:
            self._since_best += 1
        at_target = self._at_target() if self._at_target is not None else True
        if self.threshold is not None and at_target and value >= self.threshold:
            self.reason = "threshold"
        elif self._since_best >= self.patience:
            self.reason = "patience"
        return self.reason is not None
