"""Tests for objectives.reporting.render: rollouts to PNG strips and animated GIFs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from objectives.reporting import render


class _Env:
    """A 1-D toy env whose frame colour encodes the step count; it terminates at step 7."""

    def __init__(self) -> None:
        self.t = 0

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self.t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        return np.full(1, self.t, np.float32), float(action[0]), self.t >= 7, False, {}

    def render(self) -> np.ndarray:
        return np.full((4, 6, 3), 10 * self.t, dtype=np.uint8)


def test_record_rollout_stops_at_termination_and_keeps_frames() -> None:
    rollout = render.record_rollout(_Env(), lambda obs: np.ones(1), max_steps=100, frame_every=3)
    assert rollout.rewards == [1.0] * 7 and rollout.fell
    assert [int(f[0, 0, 0]) for f in rollout.frames] == [0, 30, 60, 70]


def test_strip_places_evenly_spaced_frames_side_by_side(tmp_path: Path) -> None:
    frames = [np.full((4, 6, 3), i, dtype=np.uint8) for i in range(10)]
    path = render.save_strip(frames, tmp_path / "s.png", count=4, columns=2)
    image = np.asarray(Image.open(path))
    assert image.shape == (8, 12, 3)
    assert [image[0, 0, 0], image[0, 6, 0], image[4, 0, 0], image[4, 6, 0]] == [0, 3, 6, 9]


def test_gif_holds_every_frame(tmp_path: Path) -> None:
    frames = [np.full((4, 6, 3), 40 * i, dtype=np.uint8) for i in range(5)]
    path = render.save_frames(frames, tmp_path / "a.gif", fps=10)
    with Image.open(path) as gif:
        assert getattr(gif, "n_frames", 1) == 5
        assert gif.info["duration"] == 100


def test_bad_arguments_raise_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="path"):
        render.save_frames([np.zeros((2, 2, 3), np.uint8)], tmp_path / "x.mp4")
    with pytest.raises(ValueError, match="frames"):
        render.save_strip([], tmp_path / "x.png")
    with pytest.raises(ValueError, match="max_steps=0"):
        render.record_rollout(_Env(), lambda obs: obs, max_steps=0)
    with pytest.raises(ValueError, match="shape"):
        render._frame(np.zeros((4, 4)))


@pytest.mark.parametrize("objective", ["morphology", "deepmimic"])
def test_render_checkpoint_rebuilds_the_env_and_writes_png_and_gif(
    tmp_path: Path, objective: str
) -> None:
    if objective == "morphology":
        from objectives.tasks.morphology import train_morphology

        train_morphology([1.0] * 12, z=0.5, preset="smoke", checkpoint=tmp_path / "p.pt")
    else:
        from objectives.tasks.deepmimic import train_deepmimic

        train_deepmimic({}, skill="walk", z=0.0, preset="smoke", checkpoint=tmp_path / "p.pt")
    png, rollout = render.render_checkpoint(tmp_path / "p.pt", tmp_path / "r.png", max_steps=12)
    assert 1 <= len(rollout.rewards) <= 12
    image = np.asarray(Image.open(png))
    assert image.ndim == 3 and image.shape[2] == 3 and image.std() > 0  # not a blank picture
    gif, _ = render.render_checkpoint(tmp_path / "p.pt", tmp_path / "r.gif", max_steps=12)
    with Image.open(gif) as animation:
        assert getattr(animation, "n_frames", 1) >= 2
    with pytest.raises(ValueError, match="out"):
        render.render_checkpoint(tmp_path / "p.pt", tmp_path / "r.bmp")


def test_max_frames_bounds_the_frames_rendered(tmp_path: Path) -> None:
    from objectives.tasks.morphology import train_morphology

    train_morphology([1.0] * 12, z=0.5, preset="smoke", checkpoint=tmp_path / "p.pt")
    _, every_step = render.render_checkpoint(tmp_path / "p.pt", tmp_path / "a.png", max_steps=40)
    _, bounded = render.render_checkpoint(
        tmp_path / "p.pt", tmp_path / "b.png", max_steps=40, max_frames=5
    )
    assert len(bounded.rewards) == len(every_step.rewards)  # the same rollout
    assert len(bounded.frames) <= 5 + 2 < len(every_step.frames)  # reset and last frame added
    with pytest.raises(ValueError, match="max_frames=0"):
        render.render_checkpoint(tmp_path / "p.pt", tmp_path / "c.png", max_frames=0)
