"""PyBullet environments: the morphology walker and the DeepMimic humanoid (gymnasium API)."""
