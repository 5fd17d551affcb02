"""Named DeepMimic PPO configurations: the author defaults and the paper's optima.

Each configuration is a mapping of :class:`objectives.rl.config.PPOConfig` field names to values,
the seven hyperparameters of paper Table 1 (SPEC 4.2). The same names are the Optuna parameter
names of :func:`objectives.tasks.deepmimic.make_deepmimic_objective`, so a trial's ``params``
(minus ``z``) is a configuration too.

========================= ================ ================ ===================== ================
PPOConfig field           paper name       ``default``      ``walk-optimum``      ``backflip-
                                           (Table 1)        (Table 3)             optimum``
========================= ================ ================ ===================== ================
``minibatch_size``        batch size       256              172                   48
``policy_updates``        policy updates   1                8                     10
``actor_lr``              actor lr         2.5e-6           1.68e-5               4.6e-5
``critic_lr``             critic lr        1e-2             2e-3                  1e-2
``weight_decay``          weight decay     5e-4             5e-4                  5e-4
``clip``                  PPO clip rate    0.2              0.18                  0.02
``max_grad_norm``         max grad norm    100              47.36                 12.30
========================= ================ ================ ===================== ================

The paper's "batch size" is the PPO minibatch (DeepMimic's ``MiniBatchSize``; its ``BatchSize``
of 4096 is the samples per iteration, a budget set by the preset), and "policy updates per
iteration" is the number of epochs over the iteration's samples.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

__all__ = [
    "CONFIGS",
    "DEEPMIMIC_SEARCH_SPACE",
    "HYPERPARAMETERS",
    "config_names",
    "get_config",
    "validate_params",
]

#: The seven hyperparameters of paper Table 1, in order, as PPOConfig field names.
HYPERPARAMETERS: tuple[str, ...] = (
    "minibatch_size",
    "policy_updates",
    "actor_lr",
    "critic_lr",
    "weight_decay",
    "clip",
    "max_grad_norm",
)

#: Search space of paper Table 1: name -> (low, high, log scale, integer).
DEEPMIMIC_SEARCH_SPACE: Mapping[str, tuple[float, float, bool, bool]] = MappingProxyType(
    {
        "minibatch_size": (32, 1024, False, True),
        "policy_updates": (1, 10, False, True),
        "actor_lr": (2.5e-6, 2.5e-4, True, False),
        "critic_lr": (1e-4, 1e-2, True, False),
        "weight_decay": (5e-4, 5e-2, True, False),
        "clip": (0.02, 0.2, False, False),
        "max_grad_norm": (1.0, 100.0, False, False),
    }
)


def _config(values: tuple[float, ...]) -> Mapping[str, Any]:
    out: dict[str, Any] = {}
    for name, value in zip(HYPERPARAMETERS, values, strict=True):
        out[name] = int(value) if DEEPMIMIC_SEARCH_SPACE[name][3] else float(value)
    return MappingProxyType(out)


#: Named configurations (read-only). Values from the paper's Tables 1 and 3.
CONFIGS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "default": _config((256, 1, 2.5e-6, 1e-2, 5e-4, 0.2, 100.0)),
        "walk-optimum": _config((172, 8, 1.68e-5, 2e-3, 5e-4, 0.18, 47.36)),
        "backflip-optimum": _config((48, 10, 4.6e-5, 0.01, 5e-4, 0.02, 12.30)),
    }
)


def config_names() -> list[str]:
    """Names accepted by :func:`get_config`."""
    return sorted(CONFIGS)


def get_config(name: str) -> dict[str, Any]:
    """A copy of the named configuration (PPOConfig overrides)."""
    if name not in CONFIGS:
        raise ValueError(
            f"unknown config name={name!r}; known configs: {', '.join(config_names())}"
        )
    return dict(CONFIGS[name])


def validate_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Check a (possibly partial) configuration against paper Table 1 and coerce its types.

    Unknown names and values outside the Table 1 range raise ``ValueError``.
    """
    out: dict[str, Any] = {}
    for name, value in params.items():
        if name not in DEEPMIMIC_SEARCH_SPACE:
            raise ValueError(
                f"unknown hyperparameter name={name!r}; known: {', '.join(HYPERPARAMETERS)}"
            )
        low, high, _, is_int = DEEPMIMIC_SEARCH_SPACE[name]
        number = float(value)
        if not low <= number <= high:
            raise ValueError(f"{name} must be in [{low}, {high}], got {name}={value!r}")
        if is_int and number != int(number):
            raise ValueError(f"{name} must be an integer, got {name}={value!r}")
        out[name] = int(number) if is_int else number
    return out
