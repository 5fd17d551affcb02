"""Argument checks every subcommand shares: one-line errors, before any side effect.

A mistake on the command line ends the command with ONE line on stderr that names the argument,
the bad value and what would be right, and exit status 2; nothing is created first (no database,
study or folder). Three pieces make that so:

* :class:`Parser`, the ``ArgumentParser`` of ``cmfbo`` and (through ``add_subparsers``) of every
  subcommand: its ``error`` prints one line (no usage block) and its help shows each option's
  default (:class:`HelpFormatter`).
* ``type=`` functions (:func:`storage_url`, :func:`positive_float`, :func:`unit_interval`,
  :func:`json_object`, :func:`comma_choices`, :func:`output_folder`, ...): argparse calls them
  while parsing, before the subcommand runs. They raise ``argparse.ArgumentTypeError`` with a
  message of the form ``expected <what is right>, got '<value>'``; argparse prefixes the
  argument's name. They only look (parse, stat, import a driver); they never create anything.
* :func:`check`, for pre-flight checks of a value already parsed (a combination of arguments,
  or a check that needs a heavy import): it runs one of these functions and raises
  ``ValueError("argument --name: ...")``, which the subcommands' ``reporting_errors`` turns into
  the same one line and status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NoReturn, TypeVar

__all__ = [
    "HelpFormatter",
    "Parser",
    "check",
    "comma_choices",
    "comma_floats",
    "existing_file",
    "image_file",
    "json_object",
    "nonempty_text",
    "nonnegative_float",
    "nonnegative_int",
    "output_folder",
    "plain_text",
    "positive_float",
    "positive_int",
    "storage_url",
    "unit_interval",
]

T = TypeVar("T")

#: Python module and pip package of the default driver of each database server SQLAlchemy knows,
#: and a driver to name explicitly instead (``dialect+driver://``).
_SERVER_DRIVERS: dict[str, tuple[str, str, str]] = {
    "postgresql": (
        "psycopg",
        "psycopg[binary]",
        "postgresql+psycopg2:// (pip install psycopg2-binary)",
    ),
    "mysql": ("MySQLdb", "mysqlclient", "mysql+pymysql:// (pip install PyMySQL)"),
    "mariadb": ("MySQLdb", "mysqlclient", "mariadb+pymysql:// (pip install PyMySQL)"),
}
_URL_EXAMPLE = "a database URL such as sqlite:///cmfbo.db"


# ------------------------------------------------------------------------------------------------
# The parser: one-line errors, defaults in the help, plain text.
# ------------------------------------------------------------------------------------------------


class HelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default, except where there is none to show.

    Like ``argparse.ArgumentDefaultsHelpFormatter``, but silent for ``None``, ``False`` (a flag)
    and a help text that already says ``(default ...`` or starts with ``default:``; tuples print
    as comma-separated lists (the form the option takes).
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            default is None
            or default is False
            or default is argparse.SUPPRESS
            or "(default" in text
            or text.startswith("default:")
            or (not action.option_strings and action.nargs is None)
        ):
            return text
        if isinstance(default, (tuple, list)):
            shown = ",".join(str(v) for v in default) or "none"
        else:
            shown = str(default)
        shown = shown.replace("%", "%%")
        return f"{text} (default: {shown})" if text else f"default: {shown}"


class Parser(argparse.ArgumentParser):
    """``ArgumentParser`` whose errors are one line: ``<prog>: error: <message> (see --help)``.

    Subparsers made by ``add_subparsers().add_parser`` are of this class too (argparse uses the
    parent's class), and get :class:`HelpFormatter` unless they name another formatter.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        if isinstance(kwargs.get("description"), str):
            kwargs["description"] = plain_text(kwargs["description"])
        if isinstance(kwargs.get("help"), str):
            kwargs["help"] = plain_text(kwargs["help"])
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        message = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


_ROLE = re.compile(r":(?:[a-z]+:)?[a-z]+:`~?([^`]+)`")


def plain_text(text: str) -> str:
    """Docstring text without reStructuredText markup (````x````, ``:func:`x```) for ``--help``."""
    text = _ROLE.sub(
        lambda m: m.group(1).split(".")[-1] if "(" not in m.group(1) else m.group(1), text
    )
    return text.replace("``", "'")


def check(value: Any, type_function: Callable[[Any], T], name: str) -> T:
    """Run a ``type=`` function on a parsed value; a bad one raises ``ValueError`` naming ``name``.

    For pre-flight checks outside argparse, e.g. ``check(args.storage, storage_url, "--storage")``.
    """
    try:
        return type_function(value)
    except argparse.ArgumentTypeError as exc:
        raise ValueError(f"argument {name}: {exc}") from None


# ------------------------------------------------------------------------------------------------
# Numbers.
# ------------------------------------------------------------------------------------------------


def _number(text: str, kind: type[float] | type[int], what: str) -> Any:
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (budgets, costs)."""
    value = float(_number(text, float, "a number > 0"))
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0 (noise levels)."""
    value = float(_number(text, float, "a number >= 0"))
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (sample counts, seeds, worker counts, steps)."""
    value = int(_number(text, int, "a whole number >= 1"))
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """A whole number >= 0."""
    value = int(_number(text, int, "a whole number >= 0"))
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def unit_interval(text: str) -> float:
    """A difficulty z in [0, 1] (0 the easiest task, 1 the original one)."""
    what = "a difficulty z in [0, 1] (0 easiest, 1 the original task)"
    value = float(_number(text, float, what))
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def comma_floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers, ``"0.1,0.01"``; an empty string is no numbers."""
    parts = [part.strip() for part in text.split(",") if part.strip()]
    values = []
    for part in parts:
        try:
            value = float(part)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(
                f"expected comma-separated numbers such as 0.1,0.01, got {text!r} ({part!r} is "
                "not a number)"
            )
        values.append(value)
    return tuple(values)


def comma_choices(choices: Iterable[str], what: str = "name") -> Callable[[str], tuple[str, ...]]:
    """A ``type=`` function for comma-separated names from ``choices`` (at least one)."""
    known = tuple(choices)

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(part.strip() for part in text.split(",") if part.strip())
        if not names:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated {what}s from {','.join(known)}, got {text!r}"
            )
        unknown = [name for name in names if name not in known]
        if unknown:
            raise argparse.ArgumentTypeError(
                f"unknown {what} {unknown[0]!r} in {text!r}; choose from {', '.join(known)}"
            )
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise argparse.ArgumentTypeError(
                f"expected each {what} once, got {text!r} ({repeated[0]!r} repeats)"
            )
        return names

    parse.__name__ = f"comma_separated_{what}s"
    return parse


# ------------------------------------------------------------------------------------------------
# Text.
# ------------------------------------------------------------------------------------------------


def json_object(text: str) -> dict[str, Any]:
    """A JSON object, ``'{"actor_lr": 1e-4}'``."""
    example = """a JSON object such as '{"actor_lr": 1e-4}'"""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"expected {example}, got {text!r} (not JSON: {exc.msg} at character {exc.pos})"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(
            f"expected {example}, got {text!r} (a JSON {type(value).__name__})"
        )
    return value


def nonempty_text(text: str) -> str:
    """A name that is not empty or only spaces (study names)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a non-empty name, got {text!r}")
    return text


# ------------------------------------------------------------------------------------------------
# Files and folders.
# ------------------------------------------------------------------------------------------------


def _nearest_existing(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path.cwd()


def output_folder(text: str) -> Path:
    """A folder to write into: an existing folder, or one that can be created (not yet created).

    Refused: an existing file of that name, or an existing file or read-only folder where the
    folder would have to be created.
    """
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a folder path, got {text!r}")
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"expected a folder, got {text!r}, which is an existing file"
        )
    base = _nearest_existing(path.absolute())
    if not base.is_dir():
        raise argparse.ArgumentTypeError(
            f"expected a folder path, got {text!r}: {str(base)!r} is a file, not a folder"
        )
    if not os.access(base, os.W_OK):
        raise argparse.ArgumentTypeError(
            f"expected a folder you can write to, got {text!r} ({str(base)!r} is read-only)"
        )
    return path


def existing_file(text: str) -> Path:
    """An existing file (a checkpoint to read)."""
    path = Path(text).expanduser()
    if not path.is_file():
        why = "a folder" if path.is_dir() else "no such file"
        raise argparse.ArgumentTypeError(f"expected an existing file, got {text!r} ({why})")
    return path


def image_file(suffixes: Iterable[str] = (".png", ".gif")) -> Callable[[str], Path]:
    """A ``type=`` function for an image to write: one of ``suffixes``, in an existing folder."""
    allowed = tuple(s.lower() for s in suffixes)

    def parse(text: str) -> Path:
        path = Path(text).expanduser()
        if path.suffix.lower() not in allowed:
            raise argparse.ArgumentTypeError(
                f"expected a file name ending in {' or '.join(allowed)}, got {text!r}"
            )
        parent = path.absolute().parent
        if not parent.is_dir():
            raise argparse.ArgumentTypeError(
                f"expected a file in an existing folder, got {text!r} (no folder "
                f"{str(path.parent)!r})"
            )
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"expected a file name, got {text!r}, a folder")
        return path

    parse.__name__ = "image_file"
    return parse


# ------------------------------------------------------------------------------------------------
# Storage URLs.
# ------------------------------------------------------------------------------------------------


def storage_url(text: str) -> str:
    """An Optuna RDB storage URL that can be opened, checked without opening it.

    * It parses as a SQLAlchemy URL (``dialect[+driver]://...``); a bare file name or a URL
      missing its ``://`` is refused with the URL it probably meant (``sqlite:///bad.db``).
    * SQLite: the folder of the file exists; the file, if it exists, is a file and a SQLite
      database (an empty file is one); ``sqlite://`` and ``sqlite:///:memory:`` are in memory.
    * A database server (PostgreSQL, MySQL, ...): SQLAlchemy knows the dialect and its driver
      module can be imported; the message names the package to install and a driver to name
      instead. Nothing is connected to: a wrong host or password is reported by the first use.

    Returns ``text`` unchanged.
    """
    if "://" not in text:
        stem = re.sub(r"^sqlite:?/*", "", text) or "cmfbo.db"
        raise argparse.ArgumentTypeError(
            f"expected {_URL_EXAMPLE}, got {text!r}; for a SQLite file write sqlite:///{stem} "
            "(three slashes before a relative path, four before an absolute one)"
        )
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        url = make_url(text)
    except (ArgumentError, ValueError) as exc:
        raise argparse.ArgumentTypeError(
            f"expected {_URL_EXAMPLE}, got {text!r} ({' '.join(str(exc).split())})"
        ) from None
    backend = url.get_backend_name()
    if backend == "sqlite":
        _check_sqlite_file(text, url.database)
        return text
    try:
        dialect = url.get_dialect()
    except NoSuchModuleError:
        raise argparse.ArgumentTypeError(
            f"expected {_URL_EXAMPLE}, postgresql+DRIVER://... or mysql+DRIVER://..., got "
            f"{text!r} (no database called {url.drivername!r})"
        ) from None
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        raise argparse.ArgumentTypeError(
            _missing_driver(text, url.drivername, backend, exc)
        ) from None
    return text


def _missing_driver(text: str, drivername: str, backend: str, exc: ImportError) -> str:
    module = exc.name or str(exc)
    if "+" not in drivername and backend in _SERVER_DRIVERS:
        default_module, package, alternative = _SERVER_DRIVERS[backend]
        if module.split(".")[0] == default_module:
            return (
                f"{text!r} needs the Python module {default_module!r}, not installed: "
                f"pip install '{package}', or name an installed driver, e.g. {alternative}"
            )
    return (
        f"{text!r} needs the Python module {module!r} for {drivername!r}, not installed: "
        f"install it (pip install {module.split('.')[0]}) or name another driver"
    )


def _check_sqlite_file(text: str, database: str | None) -> None:
    if not database or database == ":memory:" or database.startswith("file:"):
        return
    path = Path(database).expanduser()
    folder = path.absolute().parent
    if not folder.is_dir():
        shown = str(path.parent)
        raise argparse.ArgumentTypeError(
            f"expected a SQLite file in an existing folder, got {text!r}: there is no folder "
            f"{shown!r} (create it first: mkdir -p {shown})"
        )
    if path.is_dir():
        raise argparse.ArgumentTypeError(
            f"expected a SQLite file, got {text!r}: {database!r} is a folder"
        )
    if path.is_file() and path.stat().st_size > 0:
        with path.open("rb") as handle:
            header = handle.read(16)
        if header != b"SQLite format 3\x00":
            raise argparse.ArgumentTypeError(
                f"expected a SQLite database file, got {text!r}: {database!r} is some other file"
            )
    if not path.exists() and not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(
            f"expected a SQLite file in a folder you can write to, got {text!r} "
            f"({str(folder)!r} is read-only)"
        )
