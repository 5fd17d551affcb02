"""Tests for objectives/envs/__init__.py and _pybullet.py: pybullet imported without its banner.

pybullet's C code prints "pybullet build time: ..." on import in each process; the package
imports it with the file descriptors pointed at the null device, in the parent and in the
rollout workers (which import the package when they unpickle an environment factory).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import functools, sys
    print("start", flush=True)
    from objectives.envs.morphology.env import make_morphology_env
    import objectives.envs.deepmimic.env
    from objectives.rl.vec_env import VecEnv
    env_fn = functools.partial(
        make_morphology_env, morphology=(1.0,) * 12, z=0.5, max_episode_steps=20
    )
    with VecEnv(env_fn, 2, num_workers=2, seed=0) as vec:
        vec.reset()
    print("pybullet" in sys.modules, "end", flush=True)
    print("errors still reach stderr", file=sys.stderr)
    """
)


def test_no_pybullet_banner_in_the_parent_or_the_workers() -> None:
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        cwd=ROOT,
    )
    assert result.stdout == "start\nTrue end\n"
    assert result.stderr == "errors still reach stderr\n"


def test_banner_is_printed_without_the_quiet_import() -> None:
    # The check above means something: importing pybullet directly does print the banner.
    result = subprocess.run(
        [sys.executable, "-c", "import pybullet"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert "pybullet build time" in result.stdout + result.stderr
