"""The mkdocs hook docs/hooks/docstrings.py flags public names without a docstring."""

from __future__ import annotations

import importlib.util
import logging
from pathlib import Path
from types import ModuleType, SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _hook() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "docstrings_hook", ROOT / "docs/hooks/docstrings.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Documented:
    """A class."""

    def method(self) -> None:
        """A method."""

    @property
    def value(self) -> int:
        """A property."""
        return 1


class Undocumented:
    def method(self) -> None:
        pass

    @property
    def value(self) -> int:
        return 1


def test_missing_lists_the_class_and_its_undocumented_members() -> None:
    hook = _hook()
    assert hook._missing(Documented, "Documented") == []
    assert hook._missing(Undocumented, "U") == ["U", "U.method", "U.value"]


def test_the_project_public_names_all_have_docstrings(caplog: pytest.LogCaptureFixture) -> None:
    hook = _hook()
    with caplog.at_level(logging.WARNING, logger="mkdocs.hooks.docstrings"):
        hook.on_pre_build(SimpleNamespace(config_file_path=str(ROOT / "mkdocs.yml")))
    assert caplog.records == []
