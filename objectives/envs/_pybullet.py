"""Import pybullet without its banner.

pybullet's C extension prints ``pybullet build time: <date>`` (to the C ``stderr``, file
descriptor 2) when it is imported, in every process that imports it: the parent and each
rollout worker of :class:`objectives.rl.vec_env.VecEnv`. Redirecting ``sys.stderr`` does not
catch it, so :func:`import_quietly` points descriptors 1 and 2 at the null device for the
import, flushes the C library's buffers, and restores them. ``objectives.envs`` calls it when it
is imported, which every environment module (and every worker unpickling an environment
factory) does first.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

__all__ = ["import_quietly"]


def _flush_c_streams() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to call (e.g. Windows)
        pass


@contextlib.contextmanager
def _to_null(fd: int) -> Iterator[None]:
    """Point file descriptor ``fd`` at the null device inside the block."""
    stream = {1: sys.stdout, 2: sys.stderr}.get(fd)
    try:
        if stream is not None:
            stream.flush()
    except (AttributeError, OSError, ValueError):
        pass
    try:
        saved = os.dup(fd)
    except OSError:  # no such descriptor (a detached process): nothing to hide
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, fd)
            try:
                yield
            finally:
                _flush_c_streams()
                os.dup2(saved, fd)
        finally:
            os.close(null)
    finally:
        os.close(saved)


def import_quietly() -> None:
    """Import ``pybullet`` (once per process) with its banner sent to the null device.

    Does nothing if pybullet is already imported; if it is not installed, the import error is
    left to the module that needs it.
    """
    if "pybullet" in sys.modules:
        return
    with _to_null(1), _to_null(2), contextlib.suppress(ImportError):
        import pybullet  # noqa: F401
