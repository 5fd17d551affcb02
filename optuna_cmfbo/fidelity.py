"""A trial's fidelity: where it lies in its range, and whether it ran the original task.

Shared by the samplers, the pruner, the analysis and the command line, so that "at z_max" means
the same everywhere: within :data:`FULL_FIDELITY_TOLERANCE` (relative to ``max(1, |high|)``) of
the top of the fidelity parameter's range. Imports Optuna only when called (the race's command
line reads :data:`FULL_FIDELITY_TOLERANCE` while building its parser).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from optuna.trial import FrozenTrial

__all__ = ["FULL_FIDELITY_TOLERANCE", "at_full_fidelity", "is_z_max", "normalized_fidelity"]

#: How close to the top of its range a fidelity counts as z_max (relative to max(1, |high|)).
FULL_FIDELITY_TOLERANCE = 1e-9


def is_z_max(z: float, high: float = 1.0, tolerance: float = FULL_FIDELITY_TOLERANCE) -> bool:
    """Whether ``z`` is at the top ``high`` of its range (tolerance relative to max(1, |high|))."""
    if not tolerance >= 0:
        raise ValueError(f"tolerance must be >= 0, got tolerance={tolerance!r}")
    return float(z) >= high - tolerance * max(1.0, abs(high))


def normalized_fidelity(trial: FrozenTrial, fidelity_param: str) -> float | None:
    """The trial's fidelity mapped to [0, 1] in its own distribution; ``None`` if it has none."""
    from optuna.distributions import FloatDistribution, IntDistribution

    if fidelity_param not in trial.params:
        return None
    dist = trial.distributions[fidelity_param]
    if not isinstance(dist, (FloatDistribution, IntDistribution)) or dist.low >= dist.high:
        return None
    value, low, high = float(trial.params[fidelity_param]), float(dist.low), float(dist.high)
    if dist.log:
        value, low, high = math.log(value), math.log(low), math.log(high)
    return (value - low) / (high - low)


def at_full_fidelity(
    trial: FrozenTrial, fidelity_param: str = "z", tolerance: float = FULL_FIDELITY_TOLERANCE
) -> bool:
    """Whether ``trial`` ran at z_max (its fidelity parameter at the ``high`` of its range).

    A trial that never asked for the fidelity parameter ran the original task: True.
    """
    from optuna.distributions import FloatDistribution, IntDistribution

    if fidelity_param not in trial.params:
        return True
    dist = trial.distributions[fidelity_param]
    if not isinstance(dist, (FloatDistribution, IntDistribution)):
        return False
    return is_z_max(float(trial.params[fidelity_param]), float(dist.high), tolerance)
