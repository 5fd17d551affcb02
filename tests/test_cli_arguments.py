"""Tests for cmfbo_cli.arguments: the ``type=`` checks, the one-line parser, plain help text."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from cmfbo_cli import arguments
from cmfbo_cli.main import build_parser


def _refused(function: object, text: str) -> str:
    with pytest.raises(argparse.ArgumentTypeError) as info:
        function(text)  # type: ignore[operator]
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("sqlite//bad.db", "sqlite:///bad.db"),
        ("bad.db", "sqlite:///bad.db"),
        ("sqlite:/bad.db", "sqlite:///bad.db"),
        ("nosuchdb://host/x", "no database called 'nosuchdb'"),
        ("sqlite:///no_such_folder/x.db", "there is no folder 'no_such_folder'"),
    ],
)
def test_storage_url_refuses_what_cannot_open(
    url: str, expected: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    message = _refused(arguments.storage_url, url)
    assert repr(url) in message and expected in message
    assert list(tmp_path.iterdir()) == []


def test_storage_url_names_the_missing_driver_and_an_alternative(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sqlalchemy.dialects.postgresql.psycopg as psycopg_dialect

    def missing() -> None:
        raise ModuleNotFoundError("No module named 'psycopg'", name="psycopg")

    monkeypatch.setattr(psycopg_dialect.PGDialect_psycopg, "import_dbapi", staticmethod(missing))
    message = _refused(arguments.storage_url, "postgresql://user@host/db")
    assert "pip install 'psycopg[binary]'" in message
    assert "postgresql+psycopg2://" in message


def test_storage_url_checks_the_sqlite_file(tmp_path: Path) -> None:
    text_file = tmp_path / "notes.txt"
    text_file.write_text("not a database")
    assert "some other file" in _refused(arguments.storage_url, f"sqlite:///{text_file}")
    assert "is a folder" in _refused(arguments.storage_url, f"sqlite:///{tmp_path}")
    empty = tmp_path / "empty.db"
    empty.touch()
    for url in (f"sqlite:///{empty}", f"sqlite:///{tmp_path / 'new.db'}", "sqlite://"):
        assert arguments.storage_url(url) == url
    assert not (tmp_path / "new.db").exists()


@pytest.mark.parametrize(
    ("function", "text", "expected"),
    [
        (arguments.positive_float, "-5", "a number > 0"),
        (arguments.positive_float, "nan", "a number > 0"),
        (arguments.positive_float, "lots", "a number > 0"),
        (arguments.nonnegative_float, "-0.1", "a number >= 0"),
        (arguments.positive_int, "0", "a whole number >= 1"),
        (arguments.positive_int, "2.5", "a whole number >= 1"),
        (arguments.nonnegative_int, "-1", "a whole number >= 0"),
        (arguments.unit_interval, "2", "in [0, 1]"),
        (arguments.unit_interval, "-0.5", "in [0, 1]"),
        (arguments.comma_floats, "0.1,x", "'x' is not a number"),
        (arguments.json_object, "notjson", "a JSON object"),
        (arguments.json_object, "[1, 2]", "a JSON list"),
        (arguments.nonempty_text, "  ", "a non-empty name"),
    ],
)
def test_value_checks_name_the_value_and_what_is_right(
    function: object, text: str, expected: str
) -> None:
    message = _refused(function, text)
    assert expected in message and repr(text) in message


def test_value_checks_pass_good_values() -> None:
    assert arguments.positive_float("1e5") == 1e5
    assert arguments.unit_interval("0") == 0.0 and arguments.unit_interval("1") == 1.0
    assert arguments.comma_floats("0.1, 0.01") == (0.1, 0.01) and arguments.comma_floats("") == ()
    assert arguments.json_object('{"clip": 0.1}') == {"clip": 0.1}
    pick = arguments.comma_choices(("a", "b"), "sampler")
    assert pick("b,a") == ("b", "a")
    assert "unknown sampler 'c'" in _refused(pick, "a,c")
    assert "'a' repeats" in _refused(pick, "a,a")
    assert "comma-separated samplers" in _refused(pick, ",")


def test_paths(tmp_path: Path) -> None:
    file = tmp_path / "f.txt"
    file.write_text("x")
    assert "an existing file" in _refused(arguments.output_folder, str(file))
    assert "is a file" in _refused(arguments.output_folder, str(file / "sub"))
    new = tmp_path / "a" / "b"
    assert arguments.output_folder(str(new)) == new and not new.parent.exists()
    assert "no such file" in _refused(arguments.existing_file, str(tmp_path / "none.pt"))
    assert "a folder" in _refused(arguments.existing_file, str(tmp_path))
    image = arguments.image_file((".png", ".gif"))
    assert "ending in .png or .gif" in _refused(image, str(tmp_path / "x.jpg"))
    assert "no folder" in _refused(image, str(tmp_path / "none" / "x.png"))
    assert image(str(tmp_path / "x.GIF")) == tmp_path / "x.GIF"


def test_parser_errors_are_one_line_with_status_2(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["optimize", "morphology", "--budget", "-5"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("cmfbo optimize: error: argument --budget: expected a number > 0")
    assert "'-5'" in err


def test_help_shows_defaults_in_plain_text(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert {"race", "optimize", "train", "render"} <= set(commands)
    for command in commands:
        with pytest.raises(SystemExit):
            parser.parse_args([command, "--help"])
        text = capsys.readouterr().out
        assert "``" not in text and ":mod:" not in text and ":func:" not in text, command
        assert "(default: " in text, command
    with pytest.raises(SystemExit):
        parser.parse_args(["optimize", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: sqlite:///cmfbo.db)" in text and "(default: study)" in text
    assert "(default: None)" not in text and "(default: False)" not in text


def test_plain_text_drops_markup() -> None:
    text = "``cmfbo race``: see :mod:`optuna_cmfbo.race` and :func:`~optuna_cmfbo.best_trial`."
    assert arguments.plain_text(text) == "'cmfbo race': see race and best_trial."


def test_check_names_the_argument() -> None:
    with pytest.raises(ValueError, match=r"^argument --budget: expected a number > 0"):
        arguments.check("-1", arguments.positive_float, "--budget")
    assert arguments.check("2", arguments.positive_int, "--seeds") == 2
