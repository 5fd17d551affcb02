"""Tests for objectives/envs/deepmimic/curriculum.py: T(z) and the episode-length schedule."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from objectives.envs.deepmimic.curriculum import EpisodeLengthCurriculum, episode_steps


@dataclass
class _Stats:
    """The fields of objectives.rl.trainer.IterationStats the curriculum reads (and the others)."""

    fail_rate: float
    episodes: int = 10
    iteration: int = 0
    samples: int = 0
    mean_return: float = 0.0
    mean_step_reward: float = 0.0
    seconds: float = 0.0


def test_episode_steps_formula() -> None:
    assert episode_steps(0.0) == 30
    assert episode_steps(1.0) == 600
    assert episode_steps(0.5) == 315
    with pytest.raises(ValueError, match="z="):
        episode_steps(1.2)


def test_curriculum_schedule() -> None:
    cur = EpisodeLengthCurriculum(0.1)  # T = 87
    assert cur.env_params() == {"max_episode_steps": 30.0}
    cur.update(_Stats(fail_rate=0.1))
    assert cur.env_params()["max_episode_steps"] == 45
    cur.update(_Stats(fail_rate=0.2))  # not below 20 %: held
    assert cur.env_params()["max_episode_steps"] == 45
    cur.update(_Stats(fail_rate=0.5))
    assert cur.env_params()["max_episode_steps"] == 45
    cur.update(_Stats(fail_rate=0.0, episodes=0))  # no episode ended: no fail rate, held
    assert cur.env_params()["max_episode_steps"] == 45
    for expected in (60, 75, 87, 87):  # capped at T(z)
        cur.update(_Stats(fail_rate=0.19))
        assert cur.env_params()["max_episode_steps"] == expected


def test_curriculum_at_z0_and_state_dict() -> None:
    cur0 = EpisodeLengthCurriculum(0.0)
    cur0.update(_Stats(fail_rate=0.0))
    assert cur0.env_params()["max_episode_steps"] == 30
    cur = EpisodeLengthCurriculum(1.0)
    for _ in range(3):
        cur.update(_Stats(fail_rate=0.0))
    state = cur.state_dict()
    other = EpisodeLengthCurriculum(1.0)
    other.load_state_dict(state)
    assert other.env_params() == cur.env_params() == {"max_episode_steps": 75.0}
    with pytest.raises(ValueError, match="z="):
        EpisodeLengthCurriculum(0.5).load_state_dict(state)
