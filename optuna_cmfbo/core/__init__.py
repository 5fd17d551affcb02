"""Numerical core of CMFBO: GP surrogate, acquisitions, fidelity rules. Imports no Optuna.

Everything works on arrays already scaled: x in [0,1]^d, z in [0,1] (z_max = 1).
"""

from optuna_cmfbo.core.acquisition import UCB, maximize, optimize_acquisition, ucb, ucb_beta
from optuna_cmfbo.core.boca import CostModel, ThresholdAdapter, boca_fidelity, information_gap
from optuna_cmfbo.core.gp import FidelityGP, GPHyperparameters
from optuna_cmfbo.core.kernel import kernel_correlation, product_kernel, se_kernel
from optuna_cmfbo.core.progressive import (
    ProgressiveResult,
    epsilon_in_objective_units,
    progressive_acquisition,
)
from optuna_cmfbo.core.transfer import select_source

__all__ = [
    "UCB",
    "CostModel",
    "FidelityGP",
    "GPHyperparameters",
    "ProgressiveResult",
    "ThresholdAdapter",
    "boca_fidelity",
    "epsilon_in_objective_units",
    "information_gap",
    "kernel_correlation",
    "maximize",
    "optimize_acquisition",
    "product_kernel",
    "progressive_acquisition",
    "se_kernel",
    "select_source",
    "ucb",
    "ucb_beta",
]
