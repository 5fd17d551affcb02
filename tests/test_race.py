"""Tests for optuna_cmfbo/race.py: a tiny real race (through ``cmfbo race``) and its bookkeeping."""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from cmfbo_cli import race as race_command
from optuna_cmfbo import race
from optuna_cmfbo.race import RaceConfig, RaceResult, RunResult, _quantile
from optuna_cmfbo.test_functions import get_function

# CMFBO gives the tiny race low-fidelity trials, the random search a single-fidelity sampler.
TINY_SAMPLERS = ("cmfbo", "random")


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    race_command.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def tiny_race(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 samplers x 2 seeds at a budget of 4 full evaluations, two worker processes."""
    out = tmp_path_factory.mktemp("race")
    args = _parse(
        [
            "race",
            "--function", "misleading",
            "--samplers", ",".join(TINY_SAMPLERS),
            "--seeds", "2",
            "--budget", "4",
            "--targets", "0.5,0.1",
            "--costs", "2,4",
            "--jobs", "2",
            "--out", str(out),
            "--no-progress",
        ]
    )  # fmt: skip
    assert args.func(args) == 0
    return out


def _trials(out: Path) -> dict[tuple[str, int], list[dict[str, str]]]:
    runs: dict[tuple[str, int], list[dict[str, str]]] = {}
    with (out / "race_misleading_trials.csv").open() as handle:
        for row in csv.DictReader(handle):
            runs.setdefault((row["sampler"], int(row["seed"])), []).append(row)
    return runs


def test_tiny_race_writes_every_output(tiny_race: Path) -> None:
    names = {p.name for p in tiny_race.iterdir()}
    assert {
        "race_misleading.md",
        "race_misleading.csv",
        "race_misleading_trials.csv",
        "race_misleading.png",
    } <= names
    png = (tiny_race / "race_misleading.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    markdown = (tiny_race / "race_misleading.md").read_text()
    for sampler in TINY_SAMPLERS:
        assert race._LABELS[sampler] in markdown
    assert "cost to regret <= 0.5" in markdown and "regret at cost 2" in markdown
    assert "final regret" in markdown and "s / trial" in markdown
    assert set(_trials(tiny_race)) == {(s, seed) for s in TINY_SAMPLERS for seed in (0, 1)}


def test_tiny_race_spends_the_budget_and_counts_only_z_max(tiny_race: Path) -> None:
    fn = get_function("misleading")
    for (sampler, _seed), rows in _trials(tiny_race).items():
        z = np.array([float(r["z"]) for r in rows])
        cost = np.array([float(r["cost"]) for r in rows])
        value = np.array([float(r["value"]) for r in rows])
        np.testing.assert_allclose(cost, fn.cost(z) / fn.cost(1.0))  # cost of every trial
        cum = np.cumsum(cost)
        np.testing.assert_allclose([float(r["cum_cost"]) for r in rows], cum)
        assert cum[-1] >= 4.0 - 1e-9 and cum[-2] < 4.0  # stopped by the budget, not before
        if sampler != "cmfbo":
            assert np.all(z == 1.0)  # single-fidelity samplers evaluate at z_max
        best = np.array([float(r["best_z_max"]) for r in rows])
        at_max = z == 1.0
        expected = np.maximum.accumulate(np.where(at_max, value, -np.inf))
        expected[~np.isfinite(expected)] = np.nan
        np.testing.assert_allclose(best, expected)
        assert np.all(best[np.isfinite(best)] <= fn.optimal_value + 1e-12)


def test_tiny_race_table_agrees_with_the_trials(tiny_race: Path) -> None:
    fn = get_function("misleading")
    trials = _trials(tiny_race)
    with (tiny_race / "race_misleading.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    # (2 targets + 2 costs + final regret + seconds per trial) per sampler
    assert len(rows) == len(TINY_SAMPLERS) * 6
    for row in rows:
        if row["metric"] in ("final_regret", "seconds_per_trial"):
            continue
        per_seed = []
        for seed in (0, 1):
            runs = trials[(row["sampler"], seed)]
            cum = np.array([float(r["cum_cost"]) for r in runs])
            best = np.array([float(r["best_z_max"]) for r in runs])
            level = float(row["level"])
            if row["metric"] == "cost_to_regret":
                hit = np.nonzero(best >= fn.optimal_value - level)[0]
                per_seed.append(cum[hit[0]] if hit.size else math.inf)
            else:
                seen = best[cum <= level + 1e-9]
                seen = seen[np.isfinite(seen)]
                per_seed.append(seen.max() if seen.size else -math.inf)
        assert float(row["median"]) == pytest.approx(float(np.mean(per_seed)))
        assert int(row["n_finite"]) == int(np.sum(np.isfinite(per_seed)))
        assert float(row["q25"]) <= float(row["median"]) <= float(row["q75"])


def _run(z: list[float], value: list[float], cost: list[float]) -> RunResult:
    return RunResult(
        sampler="cmfbo",
        seed=0,
        z=np.array(z),
        value=np.array(value),
        cost=np.array(cost),
        wall_seconds=0.0,
    )


def test_best_ignores_low_fidelity_values_and_failed_trials() -> None:
    run = _run([0.0, 1.0, 0.5, 1.0, 1.0], [9.0, 0.2, 9.0, math.nan, 0.7], [0.1, 1, 0.3, 1, 1])
    np.testing.assert_allclose(run.best, [np.nan, 0.2, 0.2, 0.2, 0.7])
    np.testing.assert_allclose(run.cum_cost, [0.1, 1.1, 1.4, 2.4, 3.4])
    assert run.cost_to_reach(0.5) == pytest.approx(3.4)
    assert run.cost_to_reach(0.1) == pytest.approx(1.1)
    assert run.cost_to_reach(1.0) == math.inf
    assert math.isnan(run.best_at_cost(1.0))
    assert run.best_at_cost(2.5) == pytest.approx(0.2)


def test_summary_counts_unreached_targets_as_never() -> None:
    config = RaceConfig(function="misleading", samplers=("cmfbo",), seeds=(0, 1, 2), budget=3.0,
                        targets=(0.5,), costs=(3.0,))  # fmt: skip
    runs = [
        _run([1.0], [0.6], [1.0]),
        _run([1.0, 1.0], [0.1, 0.55], [1.0, 1.0]),
        _run([0.0, 1.0], [0.9, 0.2], [0.5, 1.0]),
    ]
    result = RaceResult(config=config, optimal_value=1.0, runs=runs)
    (summary,) = race.summarize(result)
    quartiles = summary.cost_to_target[0.5]
    assert (quartiles.q25, quartiles.median, quartiles.q75) == (1.5, 2.0, math.inf)
    assert quartiles.n_finite == 2
    assert summary.best_at_cost[3.0].median == pytest.approx(0.55)
    assert "never" in race.format_markdown(result)


def test_quantile_keeps_infinities() -> None:
    assert _quantile([1.0, 3.0], 0.5) == 2.0
    assert _quantile([1.0, math.inf], 0.5) == math.inf
    assert _quantile([math.inf, math.inf, 2.0], 0.25) == math.inf
    assert _quantile([-math.inf, 2.0, 4.0], 0.25) == -math.inf
    assert _quantile([-math.inf, 2.0, 4.0], 0.75) == 3.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"function": "nope"}, "function='nope'"),
        ({"samplers": ("cmfbo", "bogus")}, "samplers="),
        ({"seeds": ()}, r"seeds=\(\)"),
        ({"budget": 0.0}, "budget=0.0"),
        ({"targets": (-1.0,)}, "targets="),
        ({"costs": (50.0,)}, "costs="),
        ({"jobs": 0}, "jobs=0"),
    ],
)
def test_bad_config_raises_value_error(kwargs: dict[str, object], match: str) -> None:
    arguments: dict[str, object] = {"function": "curriculum", **kwargs}
    with pytest.raises(ValueError, match=match):
        RaceConfig(**arguments)  # type: ignore[arg-type]


def test_unknown_sampler_name_raises() -> None:
    with pytest.raises(ValueError, match="sampler='bogus'"):
        race.make_sampler("bogus", 0)


def test_ratio_table_divides_cmfbo_median_by_each_other_sampler() -> None:
    config = RaceConfig(function="misleading", samplers=("cmfbo", "gp-ucb", "boca"), seeds=(0,),
                        budget=9.0, targets=(0.5, 0.1), costs=(9.0,))  # fmt: skip
    runs = [
        _run([0.0, 1.0], [0.9, 0.95], [1.0, 1.0]),  # reaches both targets at cost 2
        _run([1.0] * 6, [0.1] * 5 + [0.6], [1.0] * 6),  # regret 0.4 at cost 6 only
        _run([1.0], [0.0], [1.0]),  # reaches nothing
    ]
    for run, name in zip(runs, ("cmfbo", "gp-ucb", "boca"), strict=True):
        object.__setattr__(run, "sampler", name)
    ratios = race.ratio_table(race.summarize(RaceResult(config, 1.0, runs)))
    assert ratios["gp-ucb"] == {0.5: pytest.approx(2 / 6), 0.1: 0.0}
    assert ratios["boca"] == {0.5: 0.0, 0.1: 0.0}


def test_noisy_score_is_the_noise_free_value_of_the_best_observed_point() -> None:
    # Trial 1 is a lucky noisy draw (observed 0.9, truly 0.3); trial 2 truly 0.6, observed 0.5.
    run = RunResult(
        sampler="gp",
        seed=0,
        z=np.array([0.0, 1.0, 1.0, 1.0]),
        value=np.array([2.0, 0.9, 0.5, 0.95]),
        true_value=np.array([0.1, 0.3, 0.6, 0.8]),
        cost=np.ones(4),
        wall_seconds=0.0,
    )
    np.testing.assert_array_equal(run.answer, [-1, 1, 1, 3])
    # The lucky draw becomes the answer and is scored 0.3, not 0.9; the better trial 2 is not
    # the answer (its observation was worse), so its true 0.6 does not count either.
    np.testing.assert_allclose(run.best, [np.nan, 0.3, 0.3, 0.8])
    assert run.cost_to_reach(0.5) == 4.0
    assert run.best_at_cost(3.0) == pytest.approx(0.3)
    assert np.all(run.best[1:] <= np.maximum.accumulate(run.value[1:]))


def test_score_can_fall_when_a_lucky_draw_replaces_a_better_point() -> None:
    run = RunResult(
        sampler="gp",
        seed=0,
        z=np.ones(2),
        value=np.array([0.7, 0.75]),
        true_value=np.array([0.7, 0.4]),
        cost=np.ones(2),
        wall_seconds=0.0,
    )
    np.testing.assert_allclose(run.best, [0.7, 0.4])
    assert run.cost_to_reach(0.7) == 1.0


def test_noisy_race_scores_noise_free_values(tmp_path: Path) -> None:
    args = _parse(
        [
            "race",
            "--function", "curriculum",
            "--samplers", "random",
            "--seeds", "2",
            "--budget", "30",
            "--noise", "0.2",
            "--jobs", "1",
            "--out", str(tmp_path),
            "--no-progress",
        ]
    )  # fmt: skip
    assert args.func(args) == 0
    fn = get_function("curriculum")
    with (tmp_path / "race_curriculum_noise0.2_trials.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    value = np.array([float(r["value"]) for r in rows])
    truth = np.array([float(r["true_value"]) for r in rows])
    best = np.array([float(r["best_z_max"]) for r in rows])
    residual = value - truth
    assert 0.15 < np.std(residual) < 0.25  # noise std 0.2 x range 1, 60 draws
    assert np.all(np.isin(best, truth))  # every score is some trial's noise-free value
    assert np.all(best <= fn.optimal_value + 1e-12)
    markdown = (tmp_path / "race_curriculum_noise0.2.md").read_text()
    assert "noise std 0.2 x range = 0.2" in markdown


def test_run_one_times_the_sampler_without_changing_its_trials() -> None:
    import optuna

    run = race.run_one("misleading", "tpe", 0, 6.0)
    assert run.seconds is not None and np.all(run.seconds > 0) and np.all(run.seconds < 5)
    fn = get_function("misleading")
    study = optuna.create_study(direction="maximize", sampler=race.make_sampler("tpe", 0))
    study.optimize(fn.make_objective(seed=0), n_trials=run.n_trials)
    np.testing.assert_array_equal([t.params["z"] for t in study.trials], run.z)
    np.testing.assert_array_equal([t.value for t in study.trials], run.value)


def test_race_on_a_new_sqlite_storage_with_two_workers_resumes(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'race.db'}"
    config = RaceConfig(function="misleading", samplers=("tpe", "random"), seeds=(0, 1),
                        budget=3.0, storage=storage, jobs=2)  # fmt: skip
    first = race.run_race(config, progress=False)
    assert not first.failed and len(first.runs) == 4
    again = race.run_race(config, progress=False)  # every study is finished: nothing new runs
    assert not again.failed
    for a, b in zip(race.summarize(first), race.summarize(again), strict=True):
        assert a.median_trials == b.median_trials and a.final_regret == b.final_regret
    # The sampler's seconds of the first session come back from the trials' user attribute.
    first_seconds = {(r.sampler, r.seed): r.seconds_per_trial for r in first.runs}
    for r in again.runs:
        assert 0 < r.seconds_per_trial <= first_seconds[(r.sampler, r.seed)]


def test_a_resumed_run_fails_the_trial_a_killed_run_left_running(tmp_path: Path) -> None:
    # a killed race leaves its last trial RUNNING; the resumed run fails it (one process runs a
    # race study) instead of counting it as a pending point and waiting for it on every trial
    import optuna
    from optuna.trial import TrialState

    storage = f"sqlite:///{tmp_path / 'race.db'}"
    name = race.study_name("misleading", "cmfbo", 0)
    study = optuna.create_study(direction="maximize", storage=storage, study_name=name)
    left = study.ask()
    left.suggest_float("z", 0.0, 1.0)
    run = race.run_one("misleading", "cmfbo", 0, 1.0, storage=storage)
    states = {t.number: t.state for t in optuna.load_study(study_name=name, storage=storage).trials}
    assert states[left.number] == TrialState.FAIL
    assert TrialState.RUNNING not in states.values()
    assert sum(s == TrialState.COMPLETE for s in states.values()) >= 2
    assert np.isnan(run.value[0]) and np.isfinite(run.value[1:]).all()


def test_result_of_study_reads_back_what_run_one_returned(tmp_path: Path) -> None:
    # a finished race study read back from its storage gives the run's trials, noise-free
    # values and costs again (benchmarks/pooled_seeds.py pools seeds this way)
    import optuna

    storage = f"sqlite:///{tmp_path / 'race.db'}"
    run = race.run_one("curriculum", "tpe", 3, 4.0, noise=0.1, storage=storage)
    name = race.study_name("curriculum", "tpe", 3, 0.1)
    back = race.result_of_study(optuna.load_study(study_name=name, storage=storage),
                                "curriculum", "tpe", 3)  # fmt: skip
    for field in ("z", "value", "cost", "true_value"):
        np.testing.assert_array_equal(getattr(back, field), getattr(run, field))
    assert back.true_value is not None and not np.array_equal(back.true_value, back.value)
    threshold = get_function("curriculum").optimal_value - race.regret_target("curriculum", 0.5)
    assert back.cost_to_reach(threshold) == run.cost_to_reach(threshold)
    assert back.seconds is not None and np.all(np.isfinite(back.seconds))


def test_regret_target_is_the_race_s_own() -> None:
    config = RaceConfig(function="branin")
    assert config.regret_targets == tuple(
        race.regret_target("branin", f) for f in race.DEFAULT_TARGET_FRACTIONS
    )
    assert race.regret_target("curriculum", 0.05) == 0.05  # range 1 at z_max


def test_read_trials_csv_gives_back_the_race(tiny_race: Path) -> None:
    runs = race.read_trials_csv(tiny_race / "race_misleading_trials.csv")
    config = RaceConfig(function="misleading", samplers=TINY_SAMPLERS, seeds=(0, 1), budget=4.0,
                        targets=(0.5, 0.1), costs=(2.0, 4.0))  # fmt: skip
    again = race.format_markdown(RaceResult(config, 1.0, runs))
    written = (tiny_race / "race_misleading.md").read_text()

    # The same tables but the wall time per run, which the trials CSV does not hold.
    def strip(text: str) -> list[str]:
        return [line.rsplit("|", 2)[0] for line in text.splitlines() if line.startswith("| ")]

    assert strip(again) == strip(written)


def test_numerics_names_the_cpu_blas_and_versions() -> None:
    import scipy

    line = race.numerics()
    assert f"numpy {np.__version__}" in line and f"scipy {scipy.__version__}" in line
    assert "BLAS" in line and "AVX-512" in line


def test_cpuinfo_parsing_finds_the_model_and_avx512() -> None:
    text = "processor\t: 0\nmodel name\t: Some CPU 9000\nflags\t\t: fpu sse2 avx2 avx512f\n"
    assert race._parse_cpuinfo(text, "x86_64") == ("Some CPU 9000", True)
    no_avx = "model name : Other\nflags : fpu avx2 avx512_bf16\nflags : avx512f\n"
    assert race._parse_cpuinfo(no_avx, "x86_64") == ("Other", False)
    assert race._parse_cpuinfo("", "x86_64") == ("x86_64", False)
