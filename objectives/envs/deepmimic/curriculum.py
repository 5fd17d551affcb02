"""The episode-length curriculum of the DeepMimic task (paper section 4.2, after DeepMimic).

Curriculum (paper section 4.2): the maximum episode length is ``T(z) = 30 + 570 z`` policy steps;
``EpisodeLengthCurriculum`` starts at 30 steps (1 s) and adds 15 steps (0.5 s) per training
iteration while the fail rate is below 20 %, up to ``T(z)``.
"""

from __future__ import annotations

from typing import Any, Protocol

MIN_EPISODE_STEPS = 30  # T(0): 1 s at 30 Hz
MAX_EPISODE_STEPS = 600  # T(1): 20 s at 30 Hz


def episode_steps(z: float) -> int:
    """Maximum episode length ``T(z) = 30 + 570 z`` in policy steps (paper section 4.2)."""
    if not 0.0 <= z <= 1.0:
        raise ValueError(f"z must be in [0, 1], got z={z!r}")
    return int(round(MIN_EPISODE_STEPS + (MAX_EPISODE_STEPS - MIN_EPISODE_STEPS) * z))


class _IterationStatsLike(Protocol):
    """The fields of ``objectives.rl.trainer.IterationStats`` that the curriculum reads."""

    @property
    def fail_rate(self) -> float: ...

    @property
    def episodes(self) -> int: ...


class EpisodeLengthCurriculum:
    """Adaptive episode-length schedule of the paper (section 4.2, after DeepMimic).

    The maximum episode length starts at ``start_steps`` (1 s) and grows by ``increment_steps``
    (0.5 s) after every training iteration whose fail rate (fraction of ended episodes that fell)
    is below ``max_fail_rate``, up to ``T(z) = 30 + 570 z``. An iteration in which no episode
    ended gives no fail rate and holds the length.
    """

    def __init__(
        self,
        z: float,
        *,
        start_steps: int = MIN_EPISODE_STEPS,
        increment_steps: int = 15,
        max_fail_rate: float = 0.2,
    ) -> None:
        if start_steps < 1:
            raise ValueError(f"start_steps must be >= 1, got start_steps={start_steps!r}")
        if increment_steps < 0:
            raise ValueError(
                f"increment_steps must be >= 0, got increment_steps={increment_steps!r}"
            )
        if not 0.0 <= max_fail_rate <= 1.0:
            raise ValueError(
                f"max_fail_rate must be in [0, 1], got max_fail_rate={max_fail_rate!r}"
            )
        self.z = float(z)
        self.max_steps = episode_steps(z)
        self.increment_steps = int(increment_steps)
        self.max_fail_rate = float(max_fail_rate)
        self.steps = min(int(start_steps), self.max_steps)

    def env_params(self) -> dict[str, float]:
        return {"max_episode_steps": float(self.steps)}

    def update(self, stats: _IterationStatsLike) -> None:
        if stats.episodes > 0 and stats.fail_rate < self.max_fail_rate:
            self.steps = min(self.steps + self.increment_steps, self.max_steps)

    def state_dict(self) -> dict[str, Any]:
        return {"z": self.z, "steps": self.steps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if float(state["z"]) != self.z:
            raise ValueError(f"state is for z={state['z']!r}, this curriculum has z={self.z!r}")
        self.steps = int(state["steps"])
