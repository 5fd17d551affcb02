"""The one-way layers, checked on the imports of every module (no exemptions).

    cmfbo_cli      the ``cmfbo`` command: may import everything below
        |
    objectives     what is optimised: imports from optuna_cmfbo only its public API (below)
        |
    optuna_cmfbo   the library: imports neither objectives nor cmfbo_cli
        |
    optuna_cmfbo/core   the numerical core: imports no Optuna

Optuna's private modules (``optuna._*``, ``optuna.<pkg>._*``) are imported nowhere, and only
optuna_cmfbo/_optuna_private.py touches private attributes of objects it does not own.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import optuna_cmfbo

ROOT = Path(__file__).resolve().parents[1]

# What `objectives` may import from the library: the names in `optuna_cmfbo.__all__` (re-exported
# lazily by optuna_cmfbo/__init__.py), the attribute-name contract (optuna_cmfbo.attributes,
# docs/attributes.md) and the public modules that define the public names. Never a private
# module (`optuna_cmfbo._x`), never the numerical core (`optuna_cmfbo.core`), never the race.
OBJECTIVES_MAY_IMPORT = frozenset(
    {
        "optuna_cmfbo",
        "optuna_cmfbo.attributes",
        "optuna_cmfbo.analysis",
        "optuna_cmfbo.callbacks",
        "optuna_cmfbo.pruner",
        "optuna_cmfbo.sampler",
        "optuna_cmfbo.baselines",
        "optuna_cmfbo.test_functions",
        "optuna_cmfbo.storage",
    }
)


def _public(module: str) -> bool:
    """``module`` (or ``module``'s parent, for an imported name) is one objectives may import."""
    if module in OBJECTIVES_MAY_IMPORT:
        return True
    parent, name = module.rsplit(".", 1)
    if parent == "optuna_cmfbo":  # `from optuna_cmfbo import X`: X must be a public name
        return name in optuna_cmfbo.__all__
    return parent in OBJECTIVES_MAY_IMPORT


def _modules(package: str) -> list[Path]:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"{package} has no modules"
    return files


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, absolute; ``from pkg import name`` gives ``pkg.name`` too."""
    tree = ast.parse(path.read_text())
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            names.add(module)
            names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def _top(module: str) -> str:
    return module.split(".", 1)[0]


def test_the_checker_sees_lazy_and_from_imports() -> None:
    imports = _imports(ROOT / "cmfbo_cli" / "optimize.py")
    assert "objectives.tasks.presets" in imports  # imported inside register()
    assert "cmfbo_cli._common.reporting_errors" in imports


def test_core_imports_no_optuna() -> None:
    for path in _modules("optuna_cmfbo/core"):
        bad = {m for m in _imports(path) if _top(m) == "optuna"}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_library_imports_neither_objectives_nor_the_command() -> None:
    for path in _modules("optuna_cmfbo"):
        bad = {m for m in _imports(path) if _top(m) in ("objectives", "cmfbo_cli")}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_objectives_use_only_the_library_public_api_and_never_the_command() -> None:
    for path in _modules("objectives"):
        imports = _imports(path)
        assert not {m for m in imports if _top(m) == "cmfbo_cli"}, path
        library = {m for m in imports if _top(m) == "optuna_cmfbo"}
        # `from optuna_cmfbo.attributes import COST` yields the module and `...attributes.COST`.
        bad = {m for m in library if not _public(m)}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
        private = {m for m in library if any(p.startswith("_") for p in m.split(".")[1:])}
        assert not private, f"{path.relative_to(ROOT)} imports {private}"


@pytest.mark.parametrize("package", ["optuna_cmfbo", "objectives", "cmfbo_cli", "tests"])
def test_nothing_imports_optuna_private_modules(package: str) -> None:
    for path in _modules(package):
        bad = {
            m
            for m in _imports(path)
            if _top(m) == "optuna" and any(p.startswith("_") for p in m.split(".")[1:])
        }
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


_PRIVATE = "optuna_cmfbo/_optuna_private.py"

# Private attributes (`obj._x`, `getattr(obj, "_x")`) read outside `self`/`cls`: allowed only in
# optuna_cmfbo/_optuna_private.py, and here for objects of the module's own classes.
OWN_PRIVATE_ACCESS = {
    ("optuna_cmfbo/core/gp.py", "new"),  # FidelityGP.condition_on builds a FidelityGP copy
    ("objectives/envs/morphology/env.py", "env"),  # evaluate() restores a MorphologyHumanoidEnv
    ("objectives/rl/trainer.py", "trainer"),  # PPOTrainer.load checks the PPOTrainer it built
}


def _private_accesses(path: Path) -> list[tuple[int, str, str]]:
    """(line, owner expression, attribute) of each private attribute read on a foreign object."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_"):
            owner = ast.unparse(node.value)
            if not node.attr.startswith("__") and owner not in ("self", "cls"):
                found.append((node.lineno, owner, node.attr))
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in ("getattr", "hasattr", "setattr")
            and len(node.args) > 1
            and isinstance(node.args[1], ast.Constant)
            and str(node.args[1].value).startswith("_")
        ):
            found.append((node.lineno, ast.unparse(node.args[0]), str(node.args[1].value)))
    return found


def test_the_private_access_checker_finds_attribute_and_getattr_reads() -> None:
    found = {(owner, attr) for _, owner, attr in _private_accesses(ROOT / _PRIVATE)}
    assert ("study", "_get_trials") in found and ("obj", "_file_path") in found


@pytest.mark.parametrize("package", ["optuna_cmfbo", "objectives", "cmfbo_cli"])
def test_only_optuna_private_touches_private_attributes(package: str) -> None:
    for path in _modules(package):
        name = path.relative_to(ROOT).as_posix()
        if name == _PRIVATE:
            continue
        bad = [
            f"{name}:{line}: {owner}.{attr}"
            for line, owner, attr in _private_accesses(path)
            if (name, owner) not in OWN_PRIVATE_ACCESS
        ]
        assert not bad, bad


def _readme_tree_folders() -> set[str]:
    """The folders drawn in README's "What is where" tree (``name/`` lines, nested by indent)."""
    text = (ROOT / "README.md").read_text()
    start = text.index("```text", text.index("## What is where"))
    tree = text[start + len("```text") : text.index("```", start + len("```text"))]
    folders: set[str] = set()
    stack: list[str] = []
    for line in tree.splitlines():
        stripped = line.lstrip(" ")
        name = stripped.split(" ", 1)[0]
        if not name:
            continue
        depth = (len(line) - len(stripped)) // 2
        stack = [*stack[:depth], name]
        if name.endswith("/"):
            folders.add("".join(stack).rstrip("/"))
        elif "/" in name:  # a file drawn with its folder, e.g. "morphology/env.py"
            folders.add("".join(stack).rsplit("/", 1)[0])
    return folders


def test_readme_draws_every_package_folder() -> None:
    drawn = _readme_tree_folders()
    for package in ("optuna_cmfbo", "objectives", "cmfbo_cli"):
        for init in (ROOT / package).rglob("__init__.py"):
            folder = init.parent.relative_to(ROOT).as_posix()
            assert folder in drawn, f"README's 'What is where' does not draw {folder}/"
    for top in ("tests", "examples", "benchmarks", "docs", "package/samplers/cmfbo"):
        assert top in drawn, f"README's 'What is where' does not draw {top}/"
