"""What CMFBO optimises: PyBullet character tasks trained with PPO, as Optuna objectives.

Built on the library's public API (``optuna_cmfbo``) and its documented attribute names; the
library never imports this package. Sub-packages by role:

- :mod:`objectives.envs`: the simulation environments (``morphology``, ``deepmimic``).
- :mod:`objectives.rl`: reinforcement learning (PPO, the vector environment, mirror symmetry).
- :mod:`objectives.tasks`: the Optuna objectives, their presets, configurations and checkpoints.
- :mod:`objectives.reporting`: learning curves and rendered rollouts.
"""
