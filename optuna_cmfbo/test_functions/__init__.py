"""Synthetic multi-fidelity functions with a continuous fidelity z in [0, 1], to MAXIMISE.

Test functions for samplers, kept inside the library as BoTorch keeps its own, so that the race
(:mod:`optuna_cmfbo.race`) and users can benchmark without the RL objectives:

- :mod:`~optuna_cmfbo.test_functions.base`: ``MultiFidelityFunction``, the base class (data, cost,
  ``value``, ``make_objective``).
- :mod:`~optuna_cmfbo.test_functions.curriculum`: ``Curriculum`` and ``Misleading``, the
  curriculum-shaped functions (SPEC section 4 and issue 2).
- :mod:`~optuna_cmfbo.test_functions.curricula`: ``Narrowing``, ``BiasedNoisy`` and
  ``PartialInformative``, three more curriculum shapes (issue 6).
- :mod:`~optuna_cmfbo.test_functions.classic`: BOCA's standard functions with a continuous
  fidelity, ``CurrinExponential``, ``Branin``, ``Hartmann3``, ``Hartmann6``.

``FUNCTIONS`` maps each registry name to its class; ``get_function(name, **kwargs)`` builds one.
"""

from __future__ import annotations

from typing import Any

from optuna_cmfbo.test_functions.base import MultiFidelityFunction
from optuna_cmfbo.test_functions.classic import Branin, CurrinExponential, Hartmann3, Hartmann6
from optuna_cmfbo.test_functions.curricula import BiasedNoisy, Narrowing, PartialInformative
from optuna_cmfbo.test_functions.curriculum import Curriculum, Misleading

__all__ = [
    "FUNCTIONS",
    "BiasedNoisy",
    "Branin",
    "Curriculum",
    "CurrinExponential",
    "Hartmann3",
    "Hartmann6",
    "Misleading",
    "MultiFidelityFunction",
    "Narrowing",
    "PartialInformative",
    "get_function",
]

FUNCTIONS: dict[str, type[MultiFidelityFunction]] = {
    cls.name: cls
    for cls in (
        Curriculum,
        Misleading,
        Narrowing,
        BiasedNoisy,
        PartialInformative,
        CurrinExponential,
        Branin,
        Hartmann3,
        Hartmann6,
    )
}


def get_function(name: str, **kwargs: Any) -> MultiFidelityFunction:
    """The function registered as ``name`` (a key of ``FUNCTIONS``), built with ``kwargs``."""
    if name not in FUNCTIONS:
        raise ValueError(f"function must be one of {sorted(FUNCTIONS)}, got function={name!r}")
    return FUNCTIONS[name](**kwargs)
