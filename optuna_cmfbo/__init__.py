"""Curriculum-based Multi-Fidelity Bayesian Optimization (CMFBO) for Optuna."""

from __future__ import annotations

__version__ = "0.1.0"
