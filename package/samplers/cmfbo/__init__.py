"""OptunaHub package ``samplers/cmfbo``: the CMFBO sampler of the optuna-cmfbo project.

The implementation lives in the installed ``optuna_cmfbo`` package (``pip install
optuna-cmfbo``, see README.md); this module re-exports its public names, so that

    module = optunahub.load_module("samplers/cmfbo")
    sampler = module.CMFBOSampler(seed=0)

gives the same objects as ``from optuna_cmfbo import CMFBOSampler``.
"""

from __future__ import annotations

from optuna_cmfbo import (
    BOCASampler,
    CMFBOSampler,
    CostBudget,
    FidelityAwarePruner,
    GPUCBSampler,
    best_trial,
    fitted_lengthscales,
)

__all__ = [
    "BOCASampler",
    "CMFBOSampler",
    "CostBudget",
    "FidelityAwarePruner",
    "GPUCBSampler",
    "best_trial",
    "fitted_lengthscales",
]
