"""Tests for objectives.tasks.presets: the budgets of smoke, study and paper."""

from __future__ import annotations

import dataclasses
import math

import pytest

from objectives.tasks import presets


@pytest.mark.parametrize("name", presets.PRESET_NAMES)
def test_morphology_presets_are_consistent(name: str) -> None:
    p = presets.morphology_preset(name)
    assert p.name == name
    assert p.max_samples >= p.samples_per_iteration > 0
    assert p.num_envs >= p.num_workers >= 0
    assert p.n_total > p.max_samples  # a study holds several trials
    assert p.iterations(0.0) == p.iterations_base
    assert p.iterations(1.0) == p.iterations_base + p.iterations_slope


@pytest.mark.parametrize("skill", presets.DEEPMIMIC_SKILLS)
@pytest.mark.parametrize("name", presets.PRESET_NAMES)
def test_deepmimic_presets_are_consistent(name: str, skill: str) -> None:
    p = presets.deepmimic_preset(name, skill)
    assert p.skill == skill
    assert p.c > 0
    assert p.threshold is not None and 0.0 < p.threshold <= 1.0
    assert p.n_total > p.max_samples / 10


def test_paper_presets_hold_the_paper_numbers() -> None:
    m = presets.morphology_preset("paper")
    assert (m.n_total, m.samples_per_iteration, m.num_envs, m.patience) == (1e8, 4096, 10, 500)
    assert (m.iterations(0.0), m.iterations(1.0)) == (500, 2000)
    assert m.hidden_sizes == (128, 128, 128) and m.episode_steps == 500
    walk = presets.deepmimic_preset("paper", "walk")
    flip = presets.deepmimic_preset("paper", "backflip")
    assert (walk.c, flip.c) == (1e7, 2e7)
    assert walk.n_total == flip.n_total == 5e7
    assert (walk.iterations(1.0), flip.iterations(1.0)) == (7000, 12000)
    assert walk.threshold == presets.DEEPMIMIC_THRESHOLDS["walk"]


def test_smaller_presets_keep_the_paper_ratio_of_cap_to_c() -> None:
    for skill in presets.DEEPMIMIC_SKILLS:
        paper = presets.deepmimic_preset("paper", skill)
        study = presets.deepmimic_preset("study", skill)
        assert study.max_samples / study.c == pytest.approx(paper.max_samples / paper.c)


def test_budgets_shrink_from_paper_to_smoke() -> None:
    names = ("smoke", "study", "bench", "paper")
    for get in (presets.morphology_preset, presets.deepmimic_preset):
        caps = [get(n).max_samples for n in names]
        totals = [get(n).n_total for n in names]
        assert caps == sorted(caps) and totals == sorted(totals)


def test_presets_can_be_overridden_with_replace() -> None:
    p = dataclasses.replace(presets.deepmimic_preset("study", "walk"), threshold=0.3)
    assert p.threshold == 0.3


def test_unknown_names_raise_value_error_listing_known_ones() -> None:
    with pytest.raises(ValueError, match="smoke, study, bench, paper"):
        presets.morphology_preset("huge")
    with pytest.raises(ValueError, match="walk, backflip"):
        presets.deepmimic_preset("study", "moonwalk")
    with pytest.raises(ValueError, match="z=1.5"):
        presets.morphology_preset("study").iterations(1.5)


class _Stats:
    def __init__(self, value: float) -> None:
        self.mean_step_reward = value


def test_stop_rule_ends_on_patience_and_restarts_with_each_stage() -> None:
    stage = [0]
    rule = presets.StopRule(patience=2, threshold=None, stage=lambda: stage[0])
    assert not rule(_Stats(0.5)) and not rule(_Stats(0.4))  # one iteration without improvement
    stage[0] = 1  # the curriculum moved on: the counter restarts
    assert not rule(_Stats(0.1)) and not rule(_Stats(0.1))
    assert rule(_Stats(0.05)) and rule.reason == "patience"


def test_stop_rule_threshold_counts_only_at_the_target_difficulty() -> None:
    at_target = [False]
    rule = presets.StopRule(patience=100, threshold=0.6, at_target=lambda: at_target[0])
    assert not rule(_Stats(0.9))
    at_target[0] = True
    assert not rule(_Stats(0.5))
    assert rule(_Stats(0.6)) and rule.reason == "threshold"
    with pytest.raises(ValueError, match="patience=0"):
        presets.StopRule(patience=0, threshold=None)


def test_stop_rule_uses_the_given_normalised_return_and_ignores_nan() -> None:
    values = iter([0.2, math.nan, math.nan])
    rule = presets.StopRule(patience=2, threshold=0.5, value=lambda stats: next(values))
    assert not rule(_Stats(0.9))  # the value function, not mean_step_reward, is used
    assert not rule(_Stats(0.9))  # NaN: no episode ended, no improvement
    assert rule(_Stats(0.9)) and rule.reason == "patience"


def test_bench_is_the_study_training_at_a_comparison_scale() -> None:
    """bench: the study preset's settings with 40 iterations per trial and a larger budget."""
    for get in (presets.morphology_preset, presets.deepmimic_preset):
        study, bench = get("study"), get("bench")
        assert bench.samples_per_iteration == study.samples_per_iteration
        assert bench.num_workers == study.num_workers and bench.patience == study.patience
        assert bench.max_samples == 40 * bench.samples_per_iteration
        assert bench.iterations(1.0) == 40
        assert bench.n_total > study.n_total
    assert presets.morphology_preset("bench").n_total == 1e6
