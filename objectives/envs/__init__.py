"""PyBullet environments: the morphology walker and the DeepMimic humanoid (gymnasium API)."""

from objectives.envs import _pybullet

_pybullet.import_quietly()  # before any environment module imports pybullet: no banner
