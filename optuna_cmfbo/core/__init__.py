"""Numerical core of CMFBO: GP surrogate, acquisition functions, fidelity rules. Imports no Optuna."""
