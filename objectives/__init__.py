"""Objectives for CMFBO: synthetic multi-fidelity functions and PyBullet/PPO character tasks."""
