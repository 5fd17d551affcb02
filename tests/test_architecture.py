"""Layering rules: the numerical core imports no Optuna; objectives know no sampler internals."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "optuna_cmfbo":  # `from optuna_cmfbo import attributes`
                names.update(f"optuna_cmfbo.{alias.name}" for alias in node.names)
            else:
                names.add(node.module)
    return names


def test_core_imports_no_optuna() -> None:
    files = sorted((ROOT / "optuna_cmfbo" / "core").glob("*.py"))
    assert files, "optuna_cmfbo/core has no modules"
    for path in files:
        bad = {m for m in _imported_modules(path) if m == "optuna" or m.startswith("optuna.")}
        assert not bad, f"{path.name} imports {bad}"


def test_objectives_use_only_the_attribute_contract() -> None:
    for path in sorted((ROOT / "objectives").glob("*.py")):
        if path.name == "commands.py":  # the CLI glue may call the samplers' public API
            continue
        for module in _imported_modules(path):
            if module.startswith("optuna_cmfbo"):
                assert module == "optuna_cmfbo.attributes", f"{path.name} imports {module}"
