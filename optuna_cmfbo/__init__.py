"""Curriculum-based Multi-Fidelity Bayesian Optimization (CMFBO) for Optuna.

Public API: the samplers :class:`CMFBOSampler`, :class:`GPUCBSampler`, :class:`BOCASampler`, and
:class:`FixedFidelitySampler` (any single-fidelity sampler run at z_max); the
pruner :class:`FidelityAwarePruner`; the callback :class:`CostBudget`; and the study readers
:func:`best_trial` and :func:`fitted_lengthscales`. See docs/sampler.md.

The names are imported lazily (PEP 562) so that ``import optuna_cmfbo.attributes``, which
objectives use, does not import GPy, scipy and the samplers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS = {
    "CMFBOSampler": "optuna_cmfbo.sampler",
    "GPUCBSampler": "optuna_cmfbo.baselines",
    "BOCASampler": "optuna_cmfbo.baselines",
    "FidelityAwarePruner": "optuna_cmfbo.pruner",
    "FixedFidelitySampler": "optuna_cmfbo.single_fidelity",
    "CostBudget": "optuna_cmfbo.callbacks",
    "best_trial": "optuna_cmfbo.analysis",
    "fitted_lengthscales": "optuna_cmfbo.analysis",
}

__all__ = [
    "BOCASampler",
    "CMFBOSampler",
    "CostBudget",
    "FidelityAwarePruner",
    "FixedFidelitySampler",
    "GPUCBSampler",
    "__version__",
    "best_trial",
    "fitted_lengthscales",
]

if TYPE_CHECKING:
    from optuna_cmfbo.analysis import best_trial, fitted_lengthscales
    from optuna_cmfbo.baselines import BOCASampler, GPUCBSampler
    from optuna_cmfbo.callbacks import CostBudget
    from optuna_cmfbo.pruner import FidelityAwarePruner
    from optuna_cmfbo.sampler import CMFBOSampler
    from optuna_cmfbo.single_fidelity import FixedFidelitySampler


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'optuna_cmfbo' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
