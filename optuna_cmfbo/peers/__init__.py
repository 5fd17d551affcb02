"""Other samplers to race CMFBO against, wrapped as Optuna samplers (optional dependencies).

``MFKGSampler`` (:mod:`optuna_cmfbo.peers.mfkg`): BoTorch's multi-fidelity knowledge gradient;
needs the ``peers`` extra (``pip install "optuna-cmfbo[peers]"``). Names are imported lazily
(PEP 562), so importing this package does not import BoTorch or torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["MFKGSampler"]

if TYPE_CHECKING:
    from optuna_cmfbo.peers.mfkg import MFKGSampler


def __getattr__(name: str) -> Any:
    if name == "MFKGSampler":
        return importlib.import_module("optuna_cmfbo.peers.mfkg").MFKGSampler
    raise AttributeError(f"module 'optuna_cmfbo.peers' has no attribute {name!r}")
