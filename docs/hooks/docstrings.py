"""mkdocs hook: every public name of the API reference must have a docstring.

mkdocstrings renders a name without a docstring silently; this hook logs a warning for each
such name (and each public method or property of an exported class), which ``mkdocs build
--strict`` turns into a failed build.
"""

from __future__ import annotations

import importlib
import inspect
import logging
import sys
from pathlib import Path
from typing import Any

log = logging.getLogger("mkdocs.hooks.docstrings")

# The modules whose public names docs/api.md documents.
MODULES = ("optuna_cmfbo", "optuna_cmfbo.figures", "optuna_cmfbo.analysis")


def _missing(obj: Any, qualname: str) -> list[str]:
    missing = [] if inspect.getdoc(obj) else [qualname]
    if inspect.isclass(obj):
        for name, member in vars(obj).items():
            if name.startswith("_"):
                continue
            if isinstance(member, property):
                member = member.fget
            if inspect.isfunction(member) and not (member.__doc__ or "").strip():
                missing.append(f"{qualname}.{name}")
    return missing


def on_pre_build(config: Any) -> None:
    # the checkout being documented, not another installed copy
    sys.path.insert(0, str(Path(config.config_file_path).resolve().parent))
    for module_name in MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            if name.startswith("_"):
                continue
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            for qualname in _missing(obj, f"{module.__name__}.{name}"):
                log.warning("public name without a docstring: %s", qualname)
