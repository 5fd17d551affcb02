"""Pictures of a trained policy: a PNG strip of frames and an animated GIF of one rollout.

Frames come from the environment's ``render()`` with ``render_mode="rgb_array"``: pybullet's CPU
TinyRenderer camera following the character (docs/ppo.md contract), so no display or GPU is
needed. Images are assembled with Pillow.

Notations: H, W = frame height and width in pixels; a frame is an (H, W, 3) uint8 array.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "Rollout",
    "record_rollout",
    "render_checkpoint",
    "save_frames",
    "save_gif",
    "save_strip",
]


@dataclass
class Rollout:
    """Frames and rewards of one rendered episode."""

    frames: list[np.ndarray]  # each (H, W, 3) uint8
    rewards: list[float]  # one per policy step
    fell: bool  # the episode ended by termination (a fall)


def record_rollout(
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray],
    *,
    max_steps: int,
    frame_every: int = 1,
    seed: int = 0,
) -> Rollout:
    """Run ``policy`` (observation -> action) in ``env`` for up to ``max_steps`` steps.

    A frame is rendered after the reset and after every ``frame_every``-th step, and after the
    last step. The episode stops early on termination or truncation.
    """
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got max_steps={max_steps!r}")
    if frame_every < 1:
        raise ValueError(f"frame_every must be >= 1, got frame_every={frame_every!r}")
    obs, _ = env.reset(seed=seed)
    frames = [_frame(env.render())]
    rewards: list[float] = []
    fell = False
    for step in range(1, max_steps + 1):
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        rewards.append(float(reward))
        done = bool(terminated or truncated)
        if step % frame_every == 0 or done or step == max_steps:
            frames.append(_frame(env.render()))
        if done:
            fell = bool(terminated)
            break
    return Rollout(frames=frames, rewards=rewards, fell=fell)


def _frame(image: Any) -> np.ndarray:
    frame = np.asarray(image)
    if frame.ndim != 3 or frame.shape[2] not in (3, 4):
        raise ValueError(
            f"render() must return an (H, W, 3) rgb_array frame, got shape={frame.shape}"
        )
    return np.ascontiguousarray(frame[:, :, :3]).astype(np.uint8, copy=False)


def _pick(frames: Sequence[np.ndarray], count: int) -> list[np.ndarray]:
    if not frames:
        raise ValueError("frames must hold at least one frame, got frames=[]")
    if count >= len(frames):
        return list(frames)
    index = np.linspace(0, len(frames) - 1, count).round().astype(int)
    return [frames[i] for i in index]


def save_strip(
    frames: Sequence[np.ndarray],
    path: str | os.PathLike[str],
    *,
    count: int = 8,
    columns: int | None = None,
) -> Path:
    """Write ``count`` evenly spaced frames side by side (wrapping after ``columns``) as PNG."""
    from PIL import Image

    if count < 1:
        raise ValueError(f"count must be >= 1, got count={count!r}")
    chosen = _pick(frames, count)
    cols = len(chosen) if columns is None else max(1, min(columns, len(chosen)))
    rows = math.ceil(len(chosen) / cols)
    height, width = chosen[0].shape[:2]
    sheet = np.full((rows * height, cols * width, 3), 255, dtype=np.uint8)
    for i, frame in enumerate(chosen):
        r, c = divmod(i, cols)
        sheet[r * height : (r + 1) * height, c * width : (c + 1) * width] = frame[:height, :width]
    out = _prepare(path)
    Image.fromarray(sheet).save(out, format="PNG")
    return out


def save_gif(
    frames: Sequence[np.ndarray], path: str | os.PathLike[str], *, fps: float = 30.0
) -> Path:
    """Write the frames as an animated GIF that loops, at ``fps`` frames per second."""
    from PIL import Image

    if not frames:
        raise ValueError("frames must hold at least one frame, got frames=[]")
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got fps={fps!r}")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    out = _prepare(path)
    images[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=max(int(round(1000.0 / fps)), 20),
        loop=0,
    )
    return out


def save_frames(
    frames: Sequence[np.ndarray], path: str | os.PathLike[str], *, fps: float = 30.0
) -> Path:
    """A PNG strip (8 frames, 4 per row) or an animated GIF, chosen by the suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        return save_strip(frames, path, columns=4)
    if suffix == ".gif":
        return save_gif(frames, path, fps=fps)
    raise ValueError(f"path must end in .png or .gif, got path={str(path)!r}")


def _rollout_length(
    env: Any, policy: Callable[[np.ndarray], np.ndarray], *, max_steps: int, seed: int
) -> int:
    """Steps of one episode of ``policy`` (as :func:`record_rollout` runs it), no rendering."""
    obs, _ = env.reset(seed=seed)
    for step in range(1, max_steps + 1):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            return step
    return max_steps


def _prepare(path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def render_checkpoint(
    checkpoint: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    max_steps: int | None = None,
    seed: int = 0,
    frames_per_second: float = 30.0,
    max_frames: int | None = None,
) -> tuple[Path, Rollout]:
    """Render a rollout of the policy saved in ``checkpoint`` to ``out`` (``.png`` or ``.gif``).

    The environment is rebuilt from the JSON metadata the objectives write beside each
    checkpoint (objective, morphology or skill, difficulty); the episode lasts the objective's
    evaluation horizon unless ``max_steps`` says otherwise. The policy is deterministic (the
    mean action). A GIF keeps one frame per ``1 / frames_per_second`` s of simulated time.
    ``max_frames`` bounds the frames rendered (the rendering cost): at most about that many,
    evenly spaced (a GIF still plays at the simulated speed, with fewer frames).
    """
    import dataclasses

    from objectives.rl.config import PPOConfig
    from objectives.rl.trainer import PPOTrainer
    from objectives.tasks import checkpoints

    suffix = Path(out).suffix.lower()
    if suffix not in (".png", ".gif"):
        raise ValueError(f"out must end in .png or .gif, got out={str(out)!r}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got max_frames={max_frames!r}")
    meta = checkpoints.read_metadata(checkpoint)
    kind = meta.get("objective")
    if kind == "morphology":
        from objectives.tasks.morphology import env_fn_from_metadata
    elif kind == "deepmimic":
        from objectives.tasks.deepmimic import env_fn_from_metadata
    else:
        raise ValueError(f"checkpoint metadata names an unknown objective={kind!r}")
    known = {f.name for f in dataclasses.fields(PPOConfig)}
    saved: dict[str, Any] = {
        k: v for k, v in checkpoints.read_ppo_config(checkpoint).items() if k in known
    }
    saved.update(num_envs=1, num_workers=0)
    config = PPOConfig(**saved)
    steps = int(meta["episode_steps"]) if max_steps is None else int(max_steps)
    with PPOTrainer(env_fn_from_metadata(meta), config) as trainer:
        trainer.warm_start(checkpoint)
        env = env_fn_from_metadata(meta, render_mode="rgb_array")(seed)
        try:

            def policy(obs: np.ndarray) -> np.ndarray:
                return trainer.act(obs, deterministic=True)

            policy_hz = float(env.metadata.get("render_fps", frames_per_second))
            every = max(1, int(round(policy_hz / frames_per_second))) if suffix == ".gif" else 1
            if max_frames is not None:
                # space the frames over the episode as it will run (a fall ends it early): one
                # pass without rendering first, which costs steps only
                length = _rollout_length(env, policy, max_steps=steps, seed=seed)
                every = max(every, math.ceil(length / max_frames))
            rollout = record_rollout(
                env,
                policy,
                max_steps=steps,
                frame_every=every,
                seed=seed,
            )
        finally:
            env.close()
    fps = policy_hz / every
    return save_frames(rollout.frames, out, fps=fps), rollout
