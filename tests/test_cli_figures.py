"""Tests for ``cmfbo figures``: the dashboard figures of an existing study, and PNGs."""

from __future__ import annotations

from pathlib import Path

import optuna
import pytest
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.trial import create_trial

from cmfbo_cli.main import main
from optuna_cmfbo.figures import FIGURE_IDS

pytest.importorskip("optuna_dashboard")
from optuna_dashboard import get_note  # noqa: E402
from optuna_dashboard._custom_plot_data import list_graph_object_ids  # noqa: E402

DISTS: dict[str, BaseDistribution] = {
    "z": FloatDistribution(0.0, 1.0),
    "x": FloatDistribution(0.0, 1.0),
}


def _study(url: str) -> optuna.Study:
    study = optuna.create_study(storage=url, study_name="s", direction="maximize")
    for z, value, x in [(0.0, 0.9, 0.1), (0.0, 0.4, 0.7), (1.0, 0.3, 0.2), (1.0, 0.5, 0.4)]:
        study.add_trial(
            create_trial(
                params={"z": z, "x": x},
                distributions=DISTS,
                value=value,
                user_attrs={"cost": 1.0 + z, "cmfbo_z": z, "cmfbo_phase": "cmfbo"},
            )
        )
    return study


def test_figures_saves_into_the_study_and_writes_pngs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'c.db'}"
    _study(url)
    out = tmp_path / "png"
    assert main(["figures", "--storage", url, "--study-name", "s", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "saved 5 figures into study 's'" in printed and "4 trial notes" in printed
    assert f"optuna-dashboard {url}" in printed
    study = optuna.load_study(study_name="s", storage=url)
    system_attrs = study._storage.get_study_system_attrs(study._study_id)
    assert sorted(list_graph_object_ids(system_attrs)) == sorted(FIGURE_IDS.values())
    assert "**Trial 3**" in get_note(study)
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{i}.png" for i in FIGURE_IDS.values())
    # a second run replaces; the notes are unchanged, so none is rewritten
    assert main(["figures", "--storage", url, "--study-name", "s"]) == 0
    assert "and 0 trial notes" in capsys.readouterr().out
    again = study._storage.get_study_system_attrs(study._study_id)
    assert sorted(list_graph_object_ids(again)) == sorted(FIGURE_IDS.values())


def test_figures_refuses_an_unknown_study_or_a_missing_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'c.db'}"
    _study(url)
    assert main(["figures", "--storage", url, "--study-name", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"cmfbo figures: error: --study-name 'nope' is not in {url}; its studies: s"
    missing = f"sqlite:///{tmp_path / 'missing.db'}"
    assert main(["figures", "--storage", missing, "--study-name", "s"]) == 2
    assert "no such SQLite file" in capsys.readouterr().err
    assert not (tmp_path / "missing.db").exists()  # nothing created
