"""Tests for optuna_cmfbo/test_functions/curriculum.py: sharpening, warped and misleading optima."""

from __future__ import annotations

import numpy as np

from optuna_cmfbo.test_functions import Curriculum, Misleading, MultiFidelityFunction


def _uniform(f: MultiFidelityFunction, n: int, rng: np.random.Generator) -> np.ndarray:
    lo, hi = f.bounds[:, 0], f.bounds[:, 1]
    return lo + (hi - lo) * rng.random((n, f.dim))


def test_curriculum_optimal_regions_overlap_and_sharpen() -> None:
    f = Curriculum()
    X = _uniform(f, 50000, np.random.default_rng(2))
    near_optimal = []
    for z in (0.0, 0.25, 0.5, 0.75, 1.0):
        values = f.value(X, z)
        best = max(values.max(), f.value(f.optimizers, z)[0])
        # the z_max optimum is near-optimal at every fidelity: the optimal regions overlap
        assert best - f.value(f.optimizers, z)[0] < 0.01
        near_optimal.append(np.mean(values >= best - 0.1))
    assert all(a > b for a, b in zip(near_optimal, near_optimal[1:], strict=False))
    assert near_optimal[0] > 50 * near_optimal[-1]


def test_curriculum_low_fidelities_compress_and_warp_the_values() -> None:
    f = Curriculum()
    X = _uniform(f, 20000, np.random.default_rng(4))
    v0, v1 = f.value(X, 0.0), f.value(X, 1.0)
    assert v0.min() >= 0.5 - 1e-12 and v1.min() < 0.05  # compressed scale at z = 0
    # Not a shift or scale of one function of x: a fit v1 ~ a + b v0 + c v0^2 leaves large errors.
    design = np.stack([np.ones_like(v0), v0, v0**2], axis=1)
    coef, *_ = np.linalg.lstsq(design, v1, rcond=None)
    assert np.max(np.abs(design @ coef - v1)) > 0.3
    # Local optima appear only at high fidelity: a distractor peak is a strict local maximum at
    # z = 1 but not at z = 0.
    peak = f._distractors[-1]
    ring = peak + 0.05 * np.array(
        [
            np.cos(t) * np.eye(f.dim)[0] + np.sin(t) * np.eye(f.dim)[1]
            for t in np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ]
    )
    assert np.all(f.value(ring, 1.0) < f.value(peak[None, :], 1.0)[0])
    assert np.any(f.value(ring, 0.0) > f.value(peak[None, :], 0.0)[0])


def test_misleading_low_fidelity_optimum_is_far_from_the_z_max_one() -> None:
    f = Misleading()
    X = _uniform(f, 40000, np.random.default_rng(5))
    for z in (0.0, 0.3, 0.6):
        x_low = X[np.argmax(f.value(X, z))]
        assert np.linalg.norm(x_low - f.optimizers[0]) > 0.5
        assert f.value(f.optimizers, z)[0] < f.value(x_low[None, :], z)[0] - 0.2
