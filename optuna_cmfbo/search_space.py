"""Map Optuna distributions to columns of the unit cube and back.

The numerical core (:mod:`optuna_cmfbo.core`) works on x in [0, 1]^d and a fidelity z in [0, 1]
(SPEC section 2). :class:`SearchSpace` is the bridge: it turns the parameters of a trial into one
row of ``X`` plus one ``z``, and a proposal ``(x, z)`` back into parameter values that the
distributions accept.

Encodings (one block of columns per parameter, in the order of the mapping passed in):

* ``FloatDistribution`` without step: one column, ``(v - low) / (high - low)``; with ``log=True``
  the same on ``log v``.
* ``IntDistribution`` and ``FloatDistribution`` with a step: one column over the range widened by
  half a step on each side, ``[low - step/2, high + step/2]`` (on the log scale for ``log=True``),
  so every representable value owns a cell of equal width (equal width in log space for log
  ints). Decoding rounds to the nearest representable value.
* ``CategoricalDistribution``: one-hot, one column per choice (the SE kernel then sees every pair
  of distinct choices at the same distance). Decoding takes the largest column of the block.
* A single-valued distribution (``low == high`` or one choice) has no column; decoding returns its
  only value, so no parameter is ever silently dropped.

The fidelity parameter (name given by ``fidelity_param``) is not a column of ``X``: it is mapped
exactly onto ``z`` in [0, 1], ``z = (v - low) / (high - low)`` (log scale when ``log=True``), so
``z_min = 0`` is ``low`` and ``z_max = 1`` is ``high`` (the original task). An empty fidelity range
(``low == high``) or a categorical fidelity parameter is an error.

Notations:
    n: number of trials, d: number of columns of x (``SearchSpace.dim``),
    X: (n, d) array in [0, 1], z: (n,) array in [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)

__all__ = ["ParamBlock", "SearchSpace", "validate_fidelity_distribution"]


@dataclass(frozen=True)
class ParamBlock:
    """Where one parameter lives in x: columns ``start:start + width`` (width 0 if single)."""

    name: str
    distribution: BaseDistribution
    start: int
    width: int


def validate_fidelity_distribution(name: str, distribution: BaseDistribution) -> None:
    """Raise ``ValueError`` unless ``distribution`` can serve as the fidelity parameter ``name``."""
    if not isinstance(distribution, (FloatDistribution, IntDistribution)):
        raise ValueError(
            f"the fidelity parameter must be a float or int distribution, got "
            f"{name}={distribution!r}"
        )
    if distribution.low >= distribution.high:
        raise ValueError(
            f"the fidelity parameter needs a non-empty range low < high, got "
            f"{name}: low={distribution.low!r}, high={distribution.high!r}"
        )


def _numeric_bounds(dist: FloatDistribution | IntDistribution) -> tuple[float, float]:
    """Bounds of the column before scaling to [0, 1] (log space for log distributions)."""
    half = 0.5 * dist.step if dist.step is not None else 0.0
    low, high = float(dist.low) - half, float(dist.high) + half
    if dist.log:
        return math.log(low), math.log(high)
    return low, high


def _snap(dist: FloatDistribution | IntDistribution, value: float) -> int | float:
    """Round ``value`` to the nearest value ``dist`` contains, as a Python int or float."""
    value = min(max(value, float(dist.low)), float(dist.high))
    if dist.step is not None:
        n_steps = round((value - dist.low) / dist.step)
        value = dist.low + n_steps * dist.step
        value = min(value, float(dist.high))
    if isinstance(dist, IntDistribution):
        return int(round(value))
    if dist.step is not None:
        # Remove floating-point residue such as 0.30000000000000004 (step grids are decimal).
        value = float(np.round(value, 12))
        value = min(max(value, float(dist.low)), float(dist.high))
    return float(value)


class SearchSpace:
    """A set of Optuna distributions as columns of [0, 1]^d plus an optional fidelity z.

    Args:
        distributions: parameter name -> distribution; the order of the mapping is the column order.
        fidelity_param: name of the fidelity parameter; ``None`` or a name that is not in
            ``distributions`` gives a single-fidelity space (``has_fidelity`` is False).

    Raises:
        ValueError: if the fidelity distribution is categorical or has an empty range.
    """

    def __init__(
        self,
        distributions: Mapping[str, BaseDistribution],
        *,
        fidelity_param: str | None = "z",
    ) -> None:
        self._fidelity_name: str | None = None
        self._fidelity_dist: FloatDistribution | IntDistribution | None = None
        blocks: list[ParamBlock] = []
        start = 0
        for name, dist in distributions.items():
            if name == fidelity_param:
                validate_fidelity_distribution(name, dist)
                assert isinstance(dist, (FloatDistribution, IntDistribution))
                self._fidelity_name, self._fidelity_dist = name, dist
                continue
            if not isinstance(dist, (FloatDistribution, IntDistribution, CategoricalDistribution)):
                raise ValueError(f"unsupported distribution for {name!r}: {dist!r}")
            width = 0 if dist.single() else _block_width(dist)
            blocks.append(ParamBlock(name, dist, start, width))
            start += width
        self._blocks = tuple(blocks)
        self._dim = start

    # ------------------------------------------------------------------ properties
    @property
    def dim(self) -> int:
        """Number of columns of x (the fidelity is not one of them)."""
        return self._dim

    @property
    def blocks(self) -> tuple[ParamBlock, ...]:
        """One block per non-fidelity parameter, in column order."""
        return self._blocks

    @property
    def has_fidelity(self) -> bool:
        return self._fidelity_dist is not None

    @property
    def fidelity_param(self) -> str | None:
        """Name of the fidelity parameter, ``None`` for a single-fidelity space."""
        return self._fidelity_name

    @property
    def param_names(self) -> list[str]:
        """All parameter names: the x parameters in column order, then the fidelity."""
        names = [b.name for b in self._blocks]
        if self._fidelity_name is not None:
            names.append(self._fidelity_name)
        return names

    @property
    def categorical_columns(self) -> np.ndarray:
        """(d,) bool: True for the one-hot columns of categorical parameters."""
        mask = np.zeros(self._dim, dtype=bool)
        for b in self._blocks:
            if isinstance(b.distribution, CategoricalDistribution):
                mask[b.start : b.start + b.width] = True
        return mask

    # ------------------------------------------------------------------ encoding
    def encode_x(self, params: Mapping[str, Any]) -> np.ndarray:
        """Parameters (external representation) -> x, shape (d,)."""
        x = np.zeros(self._dim)
        for b in self._blocks:
            if b.width == 0:
                continue
            value = params[b.name]
            if isinstance(b.distribution, CategoricalDistribution):
                x[b.start + int(b.distribution.to_internal_repr(value))] = 1.0
            else:
                assert isinstance(b.distribution, (FloatDistribution, IntDistribution))
                lo, hi = _numeric_bounds(b.distribution)
                v = math.log(value) if b.distribution.log else float(value)
                x[b.start] = (v - lo) / (hi - lo)
        return x

    def encode_fidelity(self, value: float) -> float:
        """Fidelity parameter value -> z in [0, 1] (exact: low -> 0, high -> 1)."""
        dist = self._require_fidelity()
        lo, hi = float(dist.low), float(dist.high)
        if dist.log:
            return (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
        return (float(value) - lo) / (hi - lo)

    def encode(
        self, params_list: Sequence[Mapping[str, Any]]
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Parameters of n trials -> (X (n, d), z (n,) or None for a single-fidelity space)."""
        X = np.zeros((len(params_list), self._dim))
        for i, params in enumerate(params_list):
            X[i] = self.encode_x(params)
        if not self.has_fidelity:
            return X, None
        assert self._fidelity_name is not None
        z = np.array([self.encode_fidelity(p[self._fidelity_name]) for p in params_list])
        return X, z.reshape(len(params_list))

    # ------------------------------------------------------------------ decoding
    def decode_x(self, x: np.ndarray) -> dict[str, Any]:
        """x (d,) (any real values; clipped to [0, 1]) -> parameters the distributions contain."""
        x = np.clip(np.asarray(x, dtype=float).reshape(self._dim), 0.0, 1.0)
        params: dict[str, Any] = {}
        for b in self._blocks:
            dist = b.distribution
            if isinstance(dist, CategoricalDistribution):
                index = 0 if b.width == 0 else int(np.argmax(x[b.start : b.start + b.width]))
                params[b.name] = dist.to_external_repr(index)
                continue
            assert isinstance(dist, (FloatDistribution, IntDistribution))
            if b.width == 0:
                params[b.name] = _snap(dist, float(dist.low))
                continue
            lo, hi = _numeric_bounds(dist)
            v = lo + float(x[b.start]) * (hi - lo)
            params[b.name] = _snap(dist, math.exp(v) if dist.log else v)
        return params

    def decode_fidelity(self, z: float) -> int | float:
        """z in [0, 1] (clipped) -> a fidelity value the distribution contains."""
        dist = self._require_fidelity()
        z = min(max(float(z), 0.0), 1.0)
        lo, hi = float(dist.low), float(dist.high)
        if dist.log:
            value = math.exp(math.log(lo) + z * (math.log(hi) - math.log(lo)))
        else:
            value = lo + z * (hi - lo)
        return _snap(dist, value)

    def decode(self, x: np.ndarray, z: float | None = None) -> dict[str, Any]:
        """(x, z) -> all parameters; z is required exactly when the space has a fidelity."""
        params = self.decode_x(x)
        if self.has_fidelity:
            if z is None:
                raise ValueError("z is required for a space with a fidelity parameter, got z=None")
            assert self._fidelity_name is not None
            params[self._fidelity_name] = self.decode_fidelity(z)
        return params

    def snap_x(self, x: np.ndarray) -> np.ndarray:
        """The encoding of the parameters x decodes to: x moved onto representable values."""
        return self.encode_x(self.decode_x(x))

    def sample_x(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n uniform random points of the space, already snapped: shape (n, d)."""
        X = np.zeros((n, self._dim))
        for i in range(n):
            X[i] = self.snap_x(rng.uniform(0.0, 1.0, self._dim))
        return X

    def _require_fidelity(self) -> FloatDistribution | IntDistribution:
        if self._fidelity_dist is None:
            raise ValueError("this search space has no fidelity parameter")
        return self._fidelity_dist


def _block_width(dist: BaseDistribution) -> int:
    if isinstance(dist, CategoricalDistribution):
        return len(dist.choices)
    return 1
