"""Tests for cmfbo_cli.compare: ``cmfbo compare`` end to end on the smoke preset, and resuming."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState

from cmfbo_cli import compare
from cmfbo_cli.main import build_parser, main
from optuna_cmfbo.callbacks import total_cost
from optuna_cmfbo.storage import open_storage

ROOT = Path(__file__).resolve().parents[1]
BUDGET = "300"  # two or three smoke trials (about 150 samples each)


def _args(tmp_path: Path, *extra: str) -> list[str]:
    return [
        "compare",
        "morphology",
        "--preset",
        "smoke",
        "--samplers",
        "cmfbo,tpe",
        "--seeds",
        "1",
        "--budget",
        BUDGET,
        "--storage",
        f"sqlite:///{tmp_path / 'compare.db'}",
        "--out",
        str(tmp_path / "out"),
        "--no-progress",
        *extra,
    ]


def _trial_counts(storage: str) -> dict[str, int]:
    return {s.study_name: s.n_trials for s in optuna.get_all_study_summaries(storage)}


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_compare_smoke_end_to_end_and_a_rerun_adds_nothing(tmp_path: Path) -> None:
    assert main(_args(tmp_path)) == 0
    storage = f"sqlite:///{tmp_path / 'compare.db'}"
    counts = _trial_counts(storage)
    names = {"compare-morphology-smoke-cmfbo-s0", "compare-morphology-smoke-tpe-s0"}
    assert set(counts) == names
    for name in names:
        study = optuna.load_study(study_name=name, storage=storage)
        assert total_cost(study) >= float(BUDGET)  # the same budget for both samplers
    tpe = optuna.load_study(study_name="compare-morphology-smoke-tpe-s0", storage=storage)
    assert {t.params["z"] for t in tpe.trials} == {1.0}  # single fidelity: the original task
    cmfbo = optuna.load_study(study_name="compare-morphology-smoke-cmfbo-s0", storage=storage)
    assert any(t.params["z"] == 1.0 for t in cmfbo.get_trials(states=(TrialState.COMPLETE,)))

    out = tmp_path / "out"
    for name in ("best_curve.png", "final_check.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    trials = _rows(out / "trials.csv")
    assert len(trials) == sum(counts.values())
    assert {r["sampler"] for r in trials} == {"cmfbo", "tpe"}
    assert all(r["state"] == "COMPLETE" for r in trials)
    spread = {r["sampler"]: r for r in _rows(out / "fidelity_spread.csv")}
    assert float(spread["tpe"]["fraction_z_below_1"]) == 0.0
    assert float(spread["cmfbo"]["samples"]) == pytest.approx(total_cost(cmfbo))
    curve = _rows(out / "best_curve.csv")
    assert len(curve) == 201 and {"tpe_median", "cmfbo_q75"} <= set(curve[0])
    best_tpe = max(t.value for t in tpe.trials if t.value is not None)
    assert float(curve[-1]["tpe_median"]) == pytest.approx(best_tpe, rel=1e-5)
    assert "| cmfbo |" in (out / "fidelity_spread.md").read_text()
    summary = (out / "summary.md").read_text()
    assert "cmfbo compare morphology --preset smoke" in summary and "load" in summary
    # the per-seed row: within the budget / with the trial that crossed it
    from optuna_cmfbo.comparison import best_curve

    tpe_curve = best_curve(tpe)
    within = float(tpe_curve.at(np.array([float(BUDGET)]))[0])
    row = next(
        line for line in summary.splitlines() if line.startswith("| tpe | ") and " / " in line
    )
    assert row == f"| tpe | {within:.4g} / {best_tpe:.4g} |"
    assert "are not re-trained" in summary and "--retrain-answers 3" in summary
    checks = sorted((out / "final_check").glob("*.json"))
    assert [p.name for p in checks] == ["cmfbo-s0.json", "tpe-s0.json"]
    record = json.loads(checks[1].read_text())
    assert record["params"] == {k: v for k, v in tpe.best_trial.params.items() if k != "z"}
    assert len(record["curve"]["samples"]) == len(record["curve"]["values"]) >= 1
    mtime = checks[0].stat().st_mtime

    assert main(_args(tmp_path)) == 0  # rerun: finished studies and checks are left alone
    assert _trial_counts(storage) == counts
    assert checks[0].stat().st_mtime == mtime

    # A check of a configuration that is no longer the best (as after more seeds): flagged by
    # --report-only, re-trained by a rerun; the other sampler's check is left alone.
    stale = json.loads(checks[1].read_text())
    checks[1].write_text(json.dumps({**stale, "trial": stale["trial"] + 1000}))
    assert main(_args(tmp_path, "--report-only")) == 0
    flagged = [line for line in (out / "summary.md").read_text().splitlines() if "#" in line]
    assert any(
        line.startswith("| tpe | ") and "rerun without --report-only to re-train it" in line
        for line in flagged
    )
    assert not any(line.startswith("| cmfbo | ") and "re-train it" in line for line in flagged)
    assert main(_args(tmp_path)) == 0
    assert json.loads(checks[1].read_text())["trial"] == stale["trial"]
    assert checks[0].stat().st_mtime == mtime
    assert _trial_counts(storage) == counts
    assert "re-train it" not in (out / "summary.md").read_text()


def test_a_rerun_confirms_a_better_predicted_x_that_was_never_run_at_z_1(tmp_path: Path) -> None:
    """A finished CMFBO study with a z = 1 trial whose GP pick was tried only below z = 1 and
    is predicted far better there: a rerun runs that confirmation, once."""
    from optuna.trial import create_trial

    from cmfbo_cli.optimize import CONFIRMATION

    assert main(_args(tmp_path, "--samplers", "cmfbo", "--final-check-seeds", "0")) == 0
    name = "compare-morphology-smoke-cmfbo-s0"
    first = optuna.load_study(study_name=name, storage=f"sqlite:///{tmp_path / 'compare.db'}")
    # The same study in a second storage, its z = 1 trial an ordinary one (no confirmation yet),
    # plus a body found at z = 0 far above every other trial and never run at z = 1.
    storage = f"sqlite:///{tmp_path / 'second.db'}"
    study = optuna.create_study(storage=storage, study_name=name, direction="maximize")
    for key, value in first.user_attrs.items():
        study.set_user_attr(key, value)
    for trial in first.get_trials(states=(TrialState.COMPLETE,)):
        attrs = {k: v for k, v in trial.user_attrs.items() if k != CONFIRMATION}
        study.add_trial(
            create_trial(
                params=trial.params,
                distributions=trial.distributions,
                value=trial.value,
                user_attrs=attrs,
            )
        )
    top = next(t for t in study.trials if t.params["z"] == 1.0)
    values = [float(t.value) for t in study.trials if t.value is not None]
    params = dict(top.params)
    key = next(k for k in params if k != "z")
    dist = top.distributions[key]
    params[key] = dist.low + 0.5 * (dist.high - dist.low)  # type: ignore[attr-defined]
    study.add_trial(
        create_trial(
            params=params | {"z": 0.0},
            distributions=top.distributions,
            value=max(values) + 5.0 * (max(values) - min(values)),
            user_attrs={"cost": 1.0},
        )
    )
    added = study.trials[-1].number
    args = _args(tmp_path, "--samplers", "cmfbo", "--final-check-seeds", "0")
    args[args.index("--storage") + 1] = storage
    assert main(args) == 0
    trials = optuna.load_study(study_name=name, storage=storage).trials
    confirmations = [t for t in trials if CONFIRMATION in t.user_attrs]
    assert [t.user_attrs[CONFIRMATION] for t in confirmations] == [added]
    assert confirmations[0].state == TrialState.COMPLETE and confirmations[0].params["z"] == 1.0
    assert len(trials) == added + 2  # the confirmation and nothing else
    assert main(args) == 0  # one confirmation per study
    assert len(optuna.load_study(study_name=name, storage=storage).trials) == len(trials)


def test_cmfbo_reserve_ends_its_search_so_that_the_confirmation_fits_in_the_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cmfbo_cli.optimize import CONFIRMATION
    from optuna_cmfbo.comparison import best_curve

    budget = 600.0  # four smoke trials of about 150 samples; the first ones below z = 1
    args = _args(tmp_path, "--samplers", "cmfbo-reserve", "--final-check-seeds", "0")
    args[args.index("--budget") + 1] = str(budget)
    assert main(args) == 0
    storage = f"sqlite:///{tmp_path / 'compare.db'}"
    name = "compare-morphology-smoke-cmfbo-reserve-s0"
    study = optuna.load_study(study_name=name, storage=storage)
    assert study.user_attrs[compare.RESERVE_STOP] == budget
    confirmations = [t for t in study.trials if CONFIRMATION in t.user_attrs]
    assert len(confirmations) == 1 and confirmations[0].state == TrialState.COMPLETE
    assert total_cost(study) <= budget  # the answer at z = 1 is within the budget
    assert "at z = 1, within the budget" in capsys.readouterr().out  # and it is announced so
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| cmfbo-reserve | 1/1 |" in summary  # stopped by the reserve: done, not 0/1
    curve = best_curve(study)
    assert float(curve.at(np.array([budget]))[0]) == curve.final
    n = len(study.trials)
    assert main(args) == 0  # a rerun neither resumes the search nor confirms again
    assert len(optuna.load_study(study_name=name, storage=storage).trials) == n
    with pytest.raises(ValueError, match="trial_cost"):
        compare.ConfirmationReserve(1000.0, 0.0)


def test_retrain_answers_trains_each_answer_again_as_it_ran_with_other_seeds(
    tmp_path: Path,
) -> None:
    from optuna_cmfbo import attributes
    from optuna_cmfbo.comparison import answer_trial

    budget = 600.0  # cmfbo-reserve's answer is then a warm-started confirmation within it
    args = _args(tmp_path, "--samplers", "cmfbo-reserve,tpe", "--final-check-seeds", "0")
    args[args.index("--budget") + 1] = str(budget)
    args += ["--retrain-answers", "2"]
    assert main(args) == 0
    storage = f"sqlite:///{tmp_path / 'compare.db'}"
    out = tmp_path / "out"
    files = sorted(p.name for p in (out / "answer_retrain").glob("*.json"))
    assert files == [f"{s}-s0-r{r}.json" for s in ("cmfbo-reserve", "tpe") for r in (0, 1)]
    summary = (out / "summary.md").read_text()
    assert "## Each study's answer re-trained 2 times" in summary
    assert "--retrain-answers 2" in summary  # the command that resumes it
    for sampler in ("cmfbo-reserve", "tpe"):
        study = optuna.load_study(
            study_name=f"compare-morphology-smoke-{sampler}-s0", storage=storage
        )
        answer = answer_trial(study, budget)
        assert answer is not None and answer.params["z"] == 1.0
        records = [
            json.loads((out / "answer_retrain" / f"{sampler}-s0-r{r}.json").read_text())
            for r in (0, 1)
        ]
        trial_seeds = {1000 * t.number for t in study.trials}  # seed 0: 1000 n
        assert {r["trial"] for r in records} == {answer.number}
        assert records[0]["training_seed"] != records[1]["training_seed"]
        assert not {r["training_seed"] for r in records} & trial_seeds
        warm = answer.user_attrs.get(attributes.WARM_START_CHECKPOINT)
        assert [r["warm_start"] for r in records] == [warm, warm]
        assert (warm is not None) == (sampler == "cmfbo-reserve")  # the confirmation's source
        mean = sum(r["value"] for r in records) / 2
        assert f"| {sampler} | {answer.value:.4g} / {mean:.4g} |" in summary
        # "as it ran": with the trial's own training seed, the rerun reproduces its value
        task = compare.make_task(
            build_parser().parse_args(["compare", "morphology", "--preset", "smoke"])
        )
        params = {k: v for k, v in answer.params.items() if k != "z"}
        value, _ = task.rerun(params, 1000 * answer.number, warm)
        assert value == pytest.approx(answer.value, rel=1e-6)
    rows = _rows(out / "answer_retrain.csv")
    assert len(rows) == 4 and {r["sampler"] for r in rows} == {"cmfbo-reserve", "tpe"}
    mtime = (out / "answer_retrain" / "tpe-s0-r0.json").stat().st_mtime
    stale = out / "answer_retrain" / "tpe-s0-r1.json"
    stale.write_text(json.dumps(json.loads(stale.read_text()) | {"trial": -1}))
    assert main(args) == 0  # a rerun trains nothing again, but a stale answer's record
    assert (out / "answer_retrain" / "tpe-s0-r0.json").stat().st_mtime == mtime
    assert json.loads(stale.read_text())["trial"] == records[0]["trial"]  # (the last loop's)


def test_killed_compare_loses_no_finished_trial(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'compare.db'}"
    argv = [sys.executable, "-m", "cmfbo_cli", *_args(tmp_path, "--final-check-seeds", "0")]
    argv[argv.index("cmfbo,tpe")] = "tpe"
    argv[argv.index(BUDGET)] = "450"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    finished: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            try:
                # open_storage, as the command does: a plain URL here raced the command's
                # creation of the new file ("UNIQUE constraint failed: alembic_version" in CI).
                study = optuna.load_study(
                    study_name="compare-morphology-smoke-tpe-s0",
                    storage=open_storage(storage, heartbeat_interval=None),
                )
            except KeyError:
                continue
            finished = [t.number for t in study.get_trials(states=(TrialState.COMPLETE,))]
            if finished:
                break
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert finished, "the command finished no trial in time"
    assert (
        main(_args(tmp_path, "--samplers", "tpe", "--budget", "450", "--final-check-seeds", "0"))
        == 0
    )
    study = optuna.load_study(study_name="compare-morphology-smoke-tpe-s0", storage=storage)
    complete = {t.number for t in study.get_trials(states=(TrialState.COMPLETE,))}
    assert set(finished) <= complete
    assert total_cost(study) >= 450


def test_bad_arguments_end_with_status_2_before_creating_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for extra in (["--samplers", "cmfbo,nope"], ["--seeds", "0"], ["--samplers", "gp,gp"]):
        assert main(_args(tmp_path, *extra)) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and extra[0] in err
    assert main(_args(tmp_path, "--skill", "walk")) == 2  # --skill is deepmimic's
    assert "--skill" in capsys.readouterr().err
    assert not (tmp_path / "compare.db").exists() and not (tmp_path / "out").exists()
    capsys.readouterr()
    assert main(_args(tmp_path, "--storage", "compare.db")) == 2  # a file name, not a URL
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --storage" in err and "sqlite:///compare.db" in err


def test_parser_and_study_names() -> None:
    args = build_parser().parse_args(
        ["compare", "deepmimic", "--skill", "walk", "--preset", "smoke", "--pruner", "fidelity"]
    )
    assert compare.study_name(args, "gp", 2) == "compare-deepmimic-walk-smoke-gp-pruned-s2"
    assert compare.parse_samplers("cmfbo, gp") == ["cmfbo", "gp"]
    with pytest.raises(ValueError, match="twice"):
        compare.parse_samplers("gp,gp")
    assert args.samplers == compare.DEFAULT_SAMPLERS and args.preset == "smoke" and args.seeds == 3
    assert compare.fidelity_mode("boca") == "iterations"
    assert compare.fidelity_mode("cmfbo") == "curriculum"
    assert "--pruner fidelity" in compare.command_line(args)


def test_cmfbo_observed_is_cmfbo_with_the_observed_threshold_and_only_when_named() -> None:
    from optuna_cmfbo import CMFBOSampler

    assert "cmfbo-observed" in compare.SAMPLERS
    assert "cmfbo-observed" not in compare.DEFAULT_SAMPLERS
    assert compare.parse_samplers("cmfbo,cmfbo-observed") == ["cmfbo", "cmfbo-observed"]
    observed = compare.make_sampler("cmfbo-observed", 3, 5)
    plain = compare.make_sampler("cmfbo", 3, 5)
    assert isinstance(observed, CMFBOSampler) and isinstance(plain, CMFBOSampler)
    assert observed._ei_threshold == "observed" and plain._ei_threshold == "mean"
    assert observed._transfer and plain._transfer
    assert compare.fidelity_mode("cmfbo-observed") == "curriculum"
    assert "cmfbo-observed" in compare.COLOURS


def test_first_seed_picks_the_seeds_of_this_process(tmp_path: Path) -> None:
    argv = ["compare", "morphology", "--preset", "smoke", "--samplers", "cmfbo,gp"]
    argv += ["--storage", f"sqlite:///{tmp_path / 'c.db'}"]
    args = build_parser().parse_args([*argv, "--seeds", "2", "--first-seed", "3"])
    comparison = compare._make_comparison(args, compare._validate(args))
    assert comparison.seeds == [3, 4]
    assert [name for _, _, name in comparison.studies()] == [
        "compare-morphology-smoke-cmfbo-s3",
        "compare-morphology-smoke-gp-s3",
        "compare-morphology-smoke-cmfbo-s4",
        "compare-morphology-smoke-gp-s4",
    ]
    assert "--seeds 2 --first-seed 3" in compare.command_line(args)
    default = build_parser().parse_args(argv)
    assert compare._make_comparison(default, ["gp"]).seeds == [0, 1, 2]
    assert "--first-seed" not in compare.command_line(default)
    with pytest.raises(SystemExit):
        build_parser().parse_args([*argv, "--first-seed", "-1"])


def test_the_fidelity_pruner_settings_and_study_names() -> None:
    from cmfbo_cli._common import make_pruner
    from cmfbo_cli.optimize import default_study_name
    from objectives.tasks.presets import morphology_preset
    from optuna_cmfbo import FidelityAwarePruner

    preset = morphology_preset("bench")
    assert isinstance(make_pruner("none", preset), optuna.pruners.NopPruner)
    pruner = make_pruner("fidelity", preset)
    assert isinstance(pruner, FidelityAwarePruner)
    # Steps are training samples: no decision in the first quarter of the per-trial cap.
    assert pruner._n_warmup_steps == preset.max_samples // 4
    with pytest.raises(ValueError, match="pruner"):
        make_pruner("median", preset)
    args = build_parser().parse_args(["optimize", "morphology", "--pruner", "fidelity"])
    assert default_study_name(args) == "morphology-study-pruned"


def test_rollout_workers_reach_the_objective_and_the_final_check(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import objectives.tasks.morphology as morphology

    seen: list[int | None] = []

    def objective(*args: object, num_workers: int | None = None, **kwargs: object) -> object:
        seen.append(num_workers)
        return lambda trial: 0.0

    monkeypatch.setattr(morphology, "make_morphology_objective", objective)
    for given, expected in ((["--rollout-workers", "1"], 1), ([], None)):
        args = build_parser().parse_args(["compare", "morphology", "--preset", "smoke", *given])
        compare.make_task(args).objective("curriculum", None, 0, False)
        assert seen[-1] == expected
    with pytest.raises(SystemExit):
        build_parser().parse_args(["compare", "morphology", "--rollout-workers", "-1"])


def test_random_configurations_are_the_single_fidelity_start_up_trials_once_each() -> None:
    def study(points: list[tuple[float, float, float]]) -> optuna.Study:
        s = optuna.create_study(direction="maximize")
        for x, z, value in points:
            s.add_trial(
                optuna.trial.create_trial(
                    params={"x": x, "z": z},
                    distributions={
                        "x": optuna.distributions.FloatDistribution(0, 1),
                        "z": optuna.distributions.FloatDistribution(0, 1),
                    },
                    value=value,
                )
            )
        return s

    same_start = [(0.1, 1.0, 0.5), (0.2, 1.0, 0.7), (0.3, 1.0, 0.9)]
    studies = {
        "gp": [study(same_start)],
        "tpe": [study([*same_start[:2], (0.4, 1.0, 0.2)])],  # its third start differs
        "cmfbo": [study([(0.5, 0.0, 0.1)])],  # multi-fidelity: not random at z = 1
    }
    found = compare.random_configurations(studies, n_startup=2)
    assert sorted(v for _, v in found) == [0.5, 0.7]
    found = compare.random_configurations(studies, n_startup=3)
    assert sorted(v for _, v in found) == [0.2, 0.5, 0.7, 0.9]


def test_a_cmfbo_only_summary_says_what_it_cannot_evaluate() -> None:
    # A comparison of cmfbo alone (e.g. with and without the pruner) once reported "CMFBO >=
    # every other sampler: met" with no other sampler, and a spread section over no study.
    from types import SimpleNamespace

    import numpy as np
    from optuna.distributions import FloatDistribution

    study = optuna.create_study(direction="maximize")
    for z, value in ((0.0, 0.1), (1.0, 0.2)):
        study.add_trial(
            optuna.trial.create_trial(
                params={"z": z},
                distributions={"z": FloatDistribution(0.0, 1.0)},
                value=value,
                user_attrs={"cost": 10.0},
            )
        )
    comparison = SimpleNamespace(
        budget=20.0, task=SimpleNamespace(preset=SimpleNamespace(n_startup_trials=3))
    )

    def targets(finals: dict[str, float]) -> list[str]:
        return compare._targets(
            comparison,  # type: ignore[arg-type]
            {sampler: [study] for sampler in finals},
            {sampler: [] for sampler in finals},
            np.linspace(0.0, 20.0, 5),
            finals,
        )

    lines = targets({"cmfbo": 0.2})
    assert "not evaluated, no other sampler" in lines[0] and "met" not in lines[0]
    assert "met (50 %)" in lines[-1]
    # A CMFBO variant is judged against the samplers that are not CMFBO, not against cmfbo.
    lines = targets({"cmfbo": 0.1, "cmfbo-reserve": 0.3, "tpe": 0.2})
    first = [line for line in lines if "every other sampler" in line]
    assert first[0].startswith("- CMFBO's") and "NOT met (cmfbo 0.1; tpe 0.2)" in first[0]
    assert (
        first[1].startswith("- CMFBO (cmfbo-reserve)'s")
        and ": met (cmfbo-reserve 0.3; tpe 0.2)" in first[1]
    )
    spread = compare._random_spread(comparison, {"cmfbo": [study]})  # type: ignore[arg-type]
    assert spread[-1] == "Not evaluated: no single-fidelity sampler in this comparison."


def test_the_answer_retrain_section_without_records_or_without_a_rival(tmp_path: Path) -> None:
    from types import SimpleNamespace

    def section(samplers: list[str], values: dict[str, float]) -> list[str]:
        for sampler, value in values.items():
            for r in range(2):
                path = tmp_path / "answer_retrain" / f"{sampler}-s0-r{r}.json"
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps({"study_value": 0.5, "value": value}))
        comparison = SimpleNamespace(
            args=SimpleNamespace(retrain_answers=2), samplers=samplers, seeds=[0], out=tmp_path
        )
        return compare._answer_retrain_section(comparison)  # type: ignore[arg-type]

    lines = section(["cmfbo", "gp"], {})
    assert lines[-1].startswith("No answer is re-trained yet") and "met" not in "".join(lines)
    lines = section(["cmfbo", "gp"], {"cmfbo": 0.4})  # gp's not re-trained: nothing to judge
    assert lines[-1].endswith("not evaluated (cmfbo 0.4, gp -)")
    lines = section(["cmfbo", "gp"], {"cmfbo": 0.4, "gp": 0.3})
    assert lines[-1].endswith(": met (cmfbo 0.4, gp 0.3)")
    assert "| cmfbo | 1/1 | 0.5 | 0.4000 [0.4000, 0.4000] | +20 % |" in lines
