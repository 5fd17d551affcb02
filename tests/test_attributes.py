"""The attribute names in optuna_cmfbo.attributes are the documented contract."""

from __future__ import annotations

from pathlib import Path

from optuna_cmfbo import attributes

DOC = Path(__file__).resolve().parents[1] / "docs" / "attributes.md"


def test_every_constant_is_documented() -> None:
    text = DOC.read_text()
    for name in attributes.__all__:
        value = getattr(attributes, name)
        assert f"`{value}`" in text, f"{name}={value!r} is not documented in docs/attributes.md"


def test_names_are_unique() -> None:
    values = [getattr(attributes, name) for name in attributes.__all__]
    assert len(values) == len(set(values))
