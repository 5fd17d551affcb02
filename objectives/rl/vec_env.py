"""Vectorised environments: several gymnasium environments stepped in parallel worker processes.

The environments are split into ``num_workers`` contiguous groups stepped by ``num_workers``
processes: the parent steps the first group itself and ``num_workers - 1`` spawned worker
processes step the others, so that ``num_workers`` busy processes use ``num_workers`` cores.
``num_workers=1`` (like 0) steps every environment in the parent and spawns nothing.

Two ways to drive them:

- ``rollout(policy, T)`` (what the PPO trainer uses): every process receives its part of a
  picklable policy (``RolloutPolicy.select``) and runs all T steps of its group on its own
  (policy, step, auto-reset), then sends the whole slice back: one round trip per rollout. Per
  step round trips made the processes take turns here: a pipe write woke the reader on the
  writer's core, and the writer waited for the core (docs/ppo.md, issue 12).
- ``step(actions)``: one round trip per step. The parent sends one action array per worker, steps
  its own group while the workers step theirs, then reads each worker's answer, one stacked array
  (observations, final observations, rewards, termination and truncation flags); both travel as
  raw bytes over a ``multiprocessing`` pipe (no pickling on this path).

Both write the same replay record (exact resume, below).

Design decisions
----------------
- Start method: ``"spawn"`` (``START_METHOD``). Forking a parent that already runs torch's thread
  pools (OpenMP) or holds pybullet clients can deadlock or share a physics server between processes;
  a spawned worker is a fresh interpreter. The cost is one interpreter start per worker (about
  0.3 s, plus 1.5 s if the environment module imports torch). Scripts that create a ``VecEnv``
  with workers need the usual ``if __name__ == "__main__":`` guard.
- Workers set ``OMP_NUM_THREADS=1`` before unpickling the environment factory and call
  ``torch.set_num_threads(1)`` if torch got imported, so that each worker uses one core. They
  ignore SIGINT (the parent handles Ctrl-C and shuts them down).
- Auto-reset: an environment whose episode ends (terminated or truncated) is reset at once;
  ``StepResult.final_obs`` holds the observation of the ended episode (needed to bootstrap the value
  on truncation) and ``StepResult.obs`` the first observation of the next one.
- Seeding: environment ``i`` is built with ``env_fn(seed + i)`` and its ``k``-th episode is reset
  with ``reset(seed=episode_seed(seed + i, k))`` (``k = 0`` gives ``seed + i`` itself). Every
  episode therefore starts from a known seed, whatever happened before.
- Exact resume without pickling physics: the parent records, per environment, the seed of the
  current episode, the actions sent since its reset and the ``call``s made (``state_dict``).
  ``load_state_dict`` replays them in fresh environments, which reproduces the state exactly for
  environments that are deterministic given ``reset(seed)`` and the actions (PyBullet in DIRECT
  mode is). Replay costs at most one episode per environment. Calls made before the current
  episode are compacted to the latest call of each method, which is exact for setters such as
  ``set_curriculum`` (their latest call defines the state).
- Errors: an exception in a worker is sent to the parent with its traceback; the parent then shuts
  every worker down and raises ``RuntimeError``. Workers exit on end-of-file when the parent dies.
  ``close`` (also called by the context manager and at garbage collection) joins every worker,
  terminating any that does not stop within a few seconds, so no process is left behind.
- ``num_workers=0`` and ``1`` step the environments in the parent process (debugging, tests; no
  picklable ``env_fn`` needed); they give the same transitions as any number of workers for the
  same seed. An exception in the parent's own environments propagates unchanged there; with
  workers it closes the VecEnv and raises ``RuntimeError``, as a worker's exception does.

Notations
---------
N        number of environments (``num_envs``)
obs_dim  observation shape (``observation_space.shape``), act_dim likewise for actions
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import pickle
import signal
import sys
import traceback
import warnings
import weakref
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any, Protocol, TypeVar

import gymnasium as gym
import numpy as np
from threadpoolctl import threadpool_limits

__all__ = ["START_METHOD", "RolloutPolicy", "RolloutResult", "StepResult", "VecEnv", "episode_seed"]

_logger = logging.getLogger(__name__)

START_METHOD = "spawn"
"""Multiprocessing start method of the workers (safe with torch thread pools and pybullet)."""

_SHUTDOWN_TIMEOUT_S = 5.0

EnvFn = Callable[[int], gym.Env]
_T = TypeVar("_T")


def episode_seed(base_seed: int, episode: int) -> int:
    """Seed of episode ``episode`` (0, 1, ...) of the environment built with ``base_seed``.

    Episode 0 uses ``base_seed`` itself; later ones a ``numpy.random.SeedSequence`` of
    ``(base_seed, episode)``, so that seeds of different environments do not collide.
    """
    if episode == 0:
        return int(base_seed)
    return int(np.random.SeedSequence([int(base_seed), int(episode)]).generate_state(1)[0])


@dataclass(frozen=True)
class StepResult:
    """Stacked outcome of one step of every environment.

    Attributes:
        obs: (N, *obs_dim) float32, the observation to act on next (after an auto-reset).
        reward: (N,) float64.
        terminated: (N,) bool, the episode ended by a failure (no value bootstrap).
        truncated: (N,) bool, the episode hit its length limit (bootstrap from ``final_obs``).
        final_obs: (N, *obs_dim) float32, the observation the step produced, before any reset.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_obs: np.ndarray


class RolloutPolicy(Protocol):
    """What ``VecEnv.rollout`` acts with; picklable (it is sent to every worker once per rollout).

    ``objectives.rl.rollout.GaussianMlpPolicy`` is the trainer's.
    """

    def select(self, envs: slice) -> RolloutPolicy:
        """The policy of the environments ``envs`` (what one process needs)."""
        ...

    def __call__(self, t: int, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(action to record (k, ...), environment action (k, *act_dim)) at step ``t`` for the
        observations (k, *obs_dim) of the selected environments."""
        ...


@dataclass(frozen=True)
class RolloutResult:
    """``steps`` steps of every environment (``VecEnv.rollout``); leading dims (T, N).

    Attributes:
        obs: (T, N, *obs_dim) float32, the observation acted on at each step.
        actions: (T, N, ...) float32, what the policy returned to record (e.g. the raw sample).
        env_actions: (T, N, *act_dim), the actions the environments were stepped with.
        reward: (T, N) float64.
        terminated, truncated: (T, N) bool.
        final_t, final_env: (M,) int64, the (step, environment) of each ended episode, sorted by
            step, then environment.
        final_obs: (M, *obs_dim) float32, the last observation of each of those episodes.
    """

    obs: np.ndarray
    actions: np.ndarray
    env_actions: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_t: np.ndarray
    final_env: np.ndarray
    final_obs: np.ndarray


def _env_attr(env: gym.Env, name: str) -> Any:
    """Attribute ``name`` of ``env`` or of the first wrapped environment that has it."""
    if hasattr(env, name):
        return getattr(env, name)
    return env.get_wrapper_attr(name)


class _EnvGroup:
    """The environments of one worker (or all of them when ``num_workers=0``)."""

    def __init__(self, env_fn: EnvFn, base_seeds: Sequence[int]) -> None:
        self.envs: list[gym.Env] = []
        try:
            for s in base_seeds:
                self.envs.append(env_fn(int(s)))
        except BaseException:
            self.close()
            raise
        self.base_seeds = [int(s) for s in base_seeds]
        self.episodes = [-1] * len(self.envs)
        space = self.envs[0].observation_space
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"observation_space must be a gymnasium Box, got {space!r}")
        self.obs_shape = space.shape
        self.obs = np.zeros((len(self.envs), *space.shape), dtype=np.float32)
        """(k, *obs_dim) the observations to act on next (after reset, step, restore)."""

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.envs[0].observation_space, self.envs[0].action_space

    def _reset_one(self, j: int) -> Any:
        self.episodes[j] += 1
        obs, _info = self.envs[j].reset(seed=episode_seed(self.base_seeds[j], self.episodes[j]))
        return obs

    def reset(self) -> np.ndarray:
        self.obs = np.stack(
            [np.asarray(self._reset_one(j), dtype=np.float32) for j in self._range()]
        )
        return self.obs

    def _range(self) -> range:
        return range(len(self.envs))

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        k = len(self.envs)
        obs = np.empty((k, *self.obs_shape), dtype=np.float32)
        final_obs = np.empty_like(obs)
        reward = np.empty(k, dtype=np.float64)
        terminated = np.empty(k, dtype=bool)
        truncated = np.empty(k, dtype=bool)
        for j, env in enumerate(self.envs):
            o, r, te, tr, _info = env.step(actions[j])
            final_obs[j] = o
            reward[j] = r
            terminated[j] = te
            truncated[j] = tr
            obs[j] = self._reset_one(j) if (te or tr) else o
        self.obs = obs
        return obs, reward, terminated, truncated, final_obs

    def rollout(self, policy: RolloutPolicy, steps: int) -> dict[str, np.ndarray]:
        """``steps`` steps of every environment acting with ``policy``; arrays of ``RolloutResult``
        for this group (final observations indexed by (t, j) within the group)."""
        k = len(self.envs)
        obs_buf = np.empty((steps, k, *self.obs_shape), dtype=np.float32)
        reward = np.empty((steps, k), dtype=np.float64)
        terminated = np.empty((steps, k), dtype=bool)
        truncated = np.empty((steps, k), dtype=bool)
        act_buf: np.ndarray | None = None
        env_act_buf: np.ndarray | None = None
        final_t: list[int] = []
        final_j: list[int] = []
        final_obs: list[np.ndarray] = []
        for t in range(steps):
            obs_buf[t] = self.obs
            action, env_action = policy(t, self.obs)
            if act_buf is None or env_act_buf is None:
                act_buf = np.empty((steps, *action.shape), dtype=np.float32)
                env_act_buf = np.empty((steps, *env_action.shape), dtype=env_action.dtype)
            act_buf[t] = action
            env_act_buf[t] = env_action
            _obs, reward[t], terminated[t], truncated[t], final = self.step(env_action)
            for j in np.flatnonzero(terminated[t] | truncated[t]):
                final_t.append(t)
                final_j.append(int(j))
                final_obs.append(final[j])
        assert act_buf is not None and env_act_buf is not None  # steps >= 1
        return {
            "obs": obs_buf,
            "actions": act_buf,
            "env_actions": env_act_buf,
            "reward": reward,
            "terminated": terminated,
            "truncated": truncated,
            "final_t": np.asarray(final_t, dtype=np.int64),
            "final_env": np.asarray(final_j, dtype=np.int64),
            "final_obs": np.asarray(final_obs, dtype=np.float32).reshape(-1, *self.obs_shape),
            "last_obs": self.obs,
        }

    def call(self, method: str, kwargs: dict[str, Any]) -> list[Any]:
        return [_env_attr(env, method)(**kwargs) for env in self.envs]

    def get_attr(self, name: str, default: tuple[Any] | None = None) -> list[Any]:
        """Attribute of every env; ``default=(value,)`` is returned where it is missing."""
        out = []
        for env in self.envs:
            try:
                out.append(_env_attr(env, name))
            except AttributeError:
                if default is None:
                    raise
                out.append(default[0])
        return out

    def restore(self, states: list[dict[str, Any]]) -> tuple[np.ndarray, list[bool]]:
        """Replay each environment's current episode; returns (obs (k, *obs_dim), diverged)."""
        obs_list: list[np.ndarray] = []
        diverged: list[bool] = []
        for j, state in enumerate(states):
            env = self.envs[j]
            for method, kwargs in state["calls_before"]:
                _env_attr(env, method)(**kwargs)
            self.episodes[j] = int(state["episode"]) - 1
            obs = self._reset_one(j)
            after = list(state["calls_after"])
            actions = np.asarray(state["actions"])
            ci = 0
            ended = False
            for s in range(len(actions)):
                while ci < len(after) and after[ci][0] <= s:
                    _env_attr(env, after[ci][1])(**after[ci][2])
                    ci += 1
                obs, _r, te, tr, _info = env.step(actions[s])
                if te or tr:
                    ended = True
                    break
            if ended:
                obs = self._reset_one(j)
            else:
                for _s, method, kwargs in after[ci:]:
                    _env_attr(env, method)(**kwargs)
            obs_list.append(np.asarray(obs, dtype=np.float32))
            diverged.append(ended)
        self.obs = np.stack(obs_list)
        return self.obs, diverged

    def close(self) -> None:
        for env in self.envs:
            try:
                env.close()
            except Exception:  # noqa: BLE001 - closing must go on for the other envs
                _logger.exception("closing an environment failed")


# Wire protocol (bytes, 8-byte header keeping float64 payloads aligned). Parent -> worker:
# _STEP + the worker's actions as raw bytes (the hot path: no pickling), or _CMD + pickled
# (command, payload). Worker -> parent: _OK + payload or _ERR + pickled traceback; the payload of
# a step is one raw float64 array (k, 2 D + 3) = [obs, final_obs, reward, terminated, truncated]
# with D = prod(obs_dim), other payloads are pickled.
_HEADER = 8
_STEP = b"STEP\0\0\0\0"
_CMD = b"CMD\0\0\0\0\0"
_OK = b"OK\0\0\0\0\0\0"
_ERR = b"ERR\0\0\0\0\0"


def _pack_step(
    result: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> bytes:
    obs, reward, terminated, truncated, final_obs = result
    k = obs.shape[0]
    packed = np.concatenate(
        [
            obs.reshape(k, -1),
            final_obs.reshape(k, -1),
            reward[:, None],
            terminated[:, None],
            truncated[:, None],
        ],
        axis=1,
        dtype=np.float64,
    )
    return _OK + packed.tobytes()


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Spawned children see one-thread BLAS / OpenMP settings (read when numpy loads, which is
    before ``_worker`` runs); this process's environment is restored afterwards."""
    saved = {name: os.environ.get(name) for name in _THREAD_VARIABLES}
    os.environ.update(dict.fromkeys(_THREAD_VARIABLES, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _worker(conn: Connection, env_fn_bytes: bytes, base_seeds: list[int]) -> None:
    """Worker process loop: build the environments, then answer commands until "close"."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    try:
        env_fn = pickle.loads(env_fn_bytes)
        group = _EnvGroup(env_fn, base_seeds)
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)
        act_space = group.spaces()[1]
        if not isinstance(act_space, gym.spaces.Box):
            raise ValueError(f"action_space must be a gymnasium Box, got {act_space!r}")
        act_shape = (len(group.envs), *act_space.shape)
        act_dtype = act_space.dtype
        conn.send_bytes(_OK + pickle.dumps(group.spaces()))
    except BaseException:  # noqa: BLE001 - reported to the parent
        conn.send_bytes(_ERR + pickle.dumps(traceback.format_exc()))
        conn.close()
        return
    try:
        while True:
            try:
                msg = conn.recv_bytes()
            except EOFError:
                break
            try:
                if msg[:_HEADER] == _STEP:
                    actions = np.frombuffer(msg, dtype=act_dtype, offset=_HEADER)
                    conn.send_bytes(_pack_step(group.step(actions.reshape(act_shape))))
                    continue
                cmd, payload = pickle.loads(msg[_HEADER:])
                if cmd == "close":
                    break
                if cmd == "reset":
                    result: Any = group.reset()
                elif cmd == "call":
                    result = group.call(payload[0], payload[1])
                elif cmd == "get_attr":
                    result = group.get_attr(payload[0], payload[1])
                elif cmd == "restore":
                    result = group.restore(payload)
                elif cmd == "rollout":
                    result = group.rollout(payload[0], payload[1])
                else:
                    raise ValueError(f"unknown worker command cmd={cmd!r}")
                conn.send_bytes(_OK + pickle.dumps(result))
            except Exception:  # noqa: BLE001 - reported to the parent
                conn.send_bytes(_ERR + pickle.dumps(traceback.format_exc()))
    finally:
        group.close()
        conn.close()


def _shutdown(procs: list[BaseProcess], conns: list[Connection]) -> None:
    """Stop the workers: ask politely, then terminate, then kill; always join (no zombies)."""
    for conn in conns:
        with contextlib.suppress(OSError, ValueError):
            conn.send_bytes(_CMD + pickle.dumps(("close", None)))
    for proc in procs:
        proc.join(_SHUTDOWN_TIMEOUT_S)
        if proc.is_alive():
            _logger.warning("vec_env worker %s did not stop; terminating it", proc.pid)
            proc.terminate()
            proc.join(_SHUTDOWN_TIMEOUT_S)
        if proc.is_alive():
            proc.kill()
            proc.join()
    for conn in conns:
        conn.close()
    procs.clear()
    conns.clear()


@dataclass
class _EnvRecord:
    """What the parent remembers of one environment to replay its current episode."""

    episode: int = -1
    actions: list[np.ndarray] = field(default_factory=list)
    calls_before: dict[str, dict[str, Any]] = field(default_factory=dict)
    calls_after: list[tuple[int, str, dict[str, Any]]] = field(default_factory=list)

    def new_episode(self) -> None:
        self.episode += 1
        self.actions.clear()
        for _s, method, kwargs in self.calls_after:
            self.calls_before.pop(method, None)  # re-insert at the end: keeps the call order
            self.calls_before[method] = kwargs
        self.calls_after.clear()


class VecEnv:
    """``num_envs`` environments stepped in ``num_workers`` processes, this one included.

    Args:
        env_fn: picklable factory ``env_fn(seed) -> gym.Env`` (a module-level class or function,
            or a ``functools.partial`` of one; no lambdas when ``num_workers > 1``).
        num_envs: number of environments N.
        num_workers: processes stepping environments, this one included; environments are split
            into ``num_workers`` contiguous groups (sizes differ by at most one), the first one
            stepped here, each other one by a spawned worker. Capped at ``num_envs``. 0 and 1 run
            everything in this process.
        seed: environment ``i`` is built with ``env_fn(seed + i)``; see ``episode_seed``.

    Call ``reset`` once before the first ``step`` (after any ``call`` that must affect the first
    episodes); after that, ended episodes are reset automatically.
    """

    def __init__(self, env_fn: EnvFn, num_envs: int, *, num_workers: int = 2, seed: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got num_envs={num_envs!r}")
        if num_workers < 0:
            raise ValueError(f"num_workers must be >= 0, got num_workers={num_workers!r}")
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got seed={seed!r}")
        self.num_envs = int(num_envs)
        self.num_workers = min(int(num_workers), self.num_envs)
        self.seed = int(seed)
        self._closed = False
        self._local: _EnvGroup | None = None
        self._procs: list[BaseProcess] = []
        self._conns: list[Connection] = []
        self._finalizer = weakref.finalize(self, _shutdown, self._procs, self._conns)
        base_seeds = [self.seed + i for i in range(self.num_envs)]
        groups = max(self.num_workers, 1)
        bounds = np.linspace(0, self.num_envs, groups + 1).round().astype(int)
        slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self._local_slice = slices[0]
        """Environments stepped in this process: the first group."""
        self._slices = slices[1:]
        """Environments of the spawned workers, one group each."""
        if self._slices:
            env_fn_bytes = self._pickle_env_fn(env_fn)
            self._start_workers(env_fn_bytes, base_seeds)
        try:
            self._local = _EnvGroup(env_fn, base_seeds[self._local_slice])
            if self._slices:
                remote_spaces = [self._recv(w) for w in range(len(self._slices))]
        except BaseException:
            self._finalizer()
            raise
        obs_space, act_space = self._local.spaces()
        if self._slices:
            remote_obs, remote_act = remote_spaces[0]
            if remote_obs.shape != obs_space.shape or remote_act.shape != act_space.shape:
                self.close()
                raise ValueError(
                    f"env_fn built different spaces in the workers ({remote_obs!r}, "
                    f"{remote_act!r}) and in this process ({obs_space!r}, {act_space!r})"
                )
        if not isinstance(act_space, gym.spaces.Box):
            self.close()
            raise ValueError(f"action_space must be a gymnasium Box, got {act_space!r}")
        assert isinstance(obs_space, gym.spaces.Box)  # checked by _EnvGroup
        self.observation_space: gym.spaces.Box = obs_space
        self.action_space: gym.spaces.Box = act_space
        self._obs_size = int(np.prod(obs_space.shape))
        self._records = [_EnvRecord() for _ in range(self.num_envs)]
        self._needs_reset = True
        self.obs = np.zeros((self.num_envs, *obs_space.shape), dtype=np.float32)
        """(N, *obs_dim) float32, the current observations (valid after ``reset``)."""

    # -- processes -------------------------------------------------------------------------------

    @staticmethod
    def _pickle_env_fn(env_fn: EnvFn) -> bytes:
        try:
            return pickle.dumps(env_fn)
        except Exception as exc:
            raise ValueError(
                f"env_fn must be picklable for num_workers > 1 (use a module-level class or "
                f"functools.partial), got env_fn={env_fn!r}"
            ) from exc

    def _start_workers(self, env_fn_bytes: bytes, base_seeds: list[int]) -> None:
        """Spawn one worker per remote group; their spaces are received later (``_recv``)."""
        ctx: Any = mp.get_context(START_METHOD)
        with _single_threaded_children():
            for w, sl in enumerate(self._slices):
                parent_conn, child_conn = ctx.Pipe()
                proc = ctx.Process(
                    target=_worker,
                    args=(child_conn, env_fn_bytes, base_seeds[sl]),
                    name=f"vec_env-worker-{w}",
                    daemon=True,
                )
                proc.start()
                child_conn.close()
                self._procs.append(proc)
                self._conns.append(parent_conn)

    def _local_part(self, fn: Callable[[_EnvGroup], _T]) -> _T:
        """``fn(local group)`` while the workers work on the same command.

        Called after the command was sent to every worker and before their answers are read.
        Without workers an exception propagates unchanged; with workers the environments are out
        of step with each other, so this VecEnv is closed and ``RuntimeError`` raised, as for an
        exception in a worker.
        """
        assert self._local is not None
        if not self._slices:
            return fn(self._local)
        try:
            return fn(self._local)
        except Exception as exc:
            self.close()
            raise RuntimeError(
                f"vec_env environments in the parent process failed: {exc!r}"
            ) from exc
        except BaseException:
            self.close()
            raise

    def _recv_raw(self, w: int) -> bytes:
        try:
            msg = self._conns[w].recv_bytes()
        except (EOFError, OSError) as exc:
            self.close()
            raise RuntimeError(f"vec_env worker {w} died unexpectedly") from exc
        if msg[:_HEADER] != _OK:
            self.close()
            raise RuntimeError(f"vec_env worker {w} failed:\n{pickle.loads(msg[_HEADER:])}")
        return msg

    def _recv(self, w: int) -> Any:
        return pickle.loads(self._recv_raw(w)[_HEADER:])

    def _send_bytes(self, w: int, msg: bytes) -> None:
        try:
            self._conns[w].send_bytes(msg)
        except (OSError, ValueError) as exc:
            self.close()
            raise RuntimeError(f"vec_env worker {w} is not reachable") from exc

    def _send(self, w: int, cmd: str, payload: Any) -> None:
        self._send_bytes(w, _CMD + pickle.dumps((cmd, payload)))

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this VecEnv is closed")

    @property
    def worker_pids(self) -> list[int | None]:
        """Process ids of the spawned workers (``num_workers - 1`` of them; none for 0 or 1)."""
        return [p.pid for p in self._procs]

    def close(self) -> None:
        """Stop and join every worker and close the environments; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self._local is not None:
            self._local.close()
        self._finalizer()

    def __enter__(self) -> VecEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- environment API -------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        """Start a new episode in every environment; returns the observations (N, *obs_dim)."""
        self._check_open()
        for rec in self._records:
            rec.new_episode()
        for w in range(len(self._slices)):
            self._send(w, "reset", None)
        local_obs = self._local_part(lambda g: g.reset())
        obs = np.concatenate([local_obs, *[self._recv(w) for w in range(len(self._slices))]])
        self.obs = obs
        self._needs_reset = False
        return obs

    def step(self, actions: np.ndarray) -> StepResult:
        """Step every environment with ``actions`` (N, *act_dim); auto-resets ended episodes."""
        self._check_open()
        if self._needs_reset:
            raise RuntimeError("call reset() before the first step()")
        actions = np.array(actions, dtype=self.action_space.dtype)  # a copy: kept for replay
        if actions.shape != (self.num_envs, *self.action_space.shape):
            raise ValueError(
                f"actions must have shape {(self.num_envs, *self.action_space.shape)}, "
                f"got actions of shape {actions.shape}"
            )
        # Overlap: the workers step their groups while this process steps the first one.
        for w, sl in enumerate(self._slices):
            self._send_bytes(w, _STEP + actions[sl].tobytes())
        local_actions = actions[self._local_slice]
        local = self._local_part(lambda g: g.step(local_actions))
        if not self._slices:
            obs, reward, terminated, truncated, final_obs = local
        else:
            n_local = self._local_slice.stop
            packed = np.concatenate(
                [
                    np.frombuffer(self._recv_raw(w), dtype=np.float64, offset=_HEADER)
                    for w in range(len(self._slices))
                ]
            ).reshape(self.num_envs - n_local, -1)
            d = self._obs_size
            shape = (self.num_envs - n_local, *self.observation_space.shape)
            obs = np.concatenate([local[0], packed[:, :d].astype(np.float32).reshape(shape)])
            final_obs = np.concatenate(
                [local[4], packed[:, d : 2 * d].astype(np.float32).reshape(shape)]
            )
            reward = np.concatenate([local[1], packed[:, 2 * d]])
            terminated = np.concatenate([local[2], packed[:, 2 * d + 1] != 0.0])
            truncated = np.concatenate([local[3], packed[:, 2 * d + 2] != 0.0])
        for i, rec in enumerate(self._records):
            if terminated[i] or truncated[i]:
                rec.new_episode()
            else:
                rec.actions.append(actions[i])
        self.obs = obs
        return StepResult(obs, reward, terminated, truncated, final_obs)

    def rollout(self, policy: RolloutPolicy, steps: int) -> RolloutResult:
        """``steps`` steps of every environment, each process acting with its part of ``policy``.

        Every process (this one and each worker) receives ``policy.select(its environments)``,
        runs all ``steps`` steps of its group on its own (policy, step, auto-reset) and sends the
        whole slice back at the end: one round trip per rollout instead of one per step. The
        result equals stepping with ``step`` and the same actions, whatever ``num_workers``.
        """
        self._check_open()
        if self._needs_reset:
            raise RuntimeError("call reset() before the first rollout()")
        if int(steps) != steps or steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got steps={steps!r}")
        steps = int(steps)
        for w, sl in enumerate(self._slices):
            self._send(w, "rollout", (policy.select(sl), steps))
        local_policy = policy.select(self._local_slice)

        def local_rollout(g: _EnvGroup) -> dict[str, np.ndarray]:
            with threadpool_limits(1):
                return g.rollout(local_policy, steps)

        parts = [self._local_part(local_rollout)]
        parts += [self._recv(w) for w in range(len(self._slices))]
        starts = [self._local_slice.start, *(sl.start for sl in self._slices)]

        def cat(key: str) -> np.ndarray:
            return np.concatenate([p[key] for p in parts], axis=1)

        final_t = np.concatenate([p["final_t"] for p in parts])
        final_env = np.concatenate(
            [p["final_env"] + start for p, start in zip(parts, starts, strict=True)]
        )
        final_obs = np.concatenate([p["final_obs"] for p in parts])
        order = np.lexsort((final_env, final_t))
        result = RolloutResult(
            obs=cat("obs"),
            actions=cat("actions"),
            env_actions=cat("env_actions"),
            reward=cat("reward"),
            terminated=cat("terminated"),
            truncated=cat("truncated"),
            final_t=final_t[order],
            final_env=final_env[order],
            final_obs=final_obs[order],
        )
        ended = result.terminated | result.truncated
        env_actions = result.env_actions.astype(self.action_space.dtype)  # a copy: kept for replay
        for i, rec in enumerate(self._records):
            ends = np.flatnonzero(ended[:, i])
            for _ in range(ends.size):
                rec.new_episode()
            rec.actions.extend(env_actions[ends[-1] + 1 if ends.size else 0 :, i])
        self.obs = np.concatenate([p["last_obs"] for p in parts])
        return result

    def call(self, method: str, **kwargs: Any) -> list[Any]:
        """Call ``env.method(**kwargs)`` on every environment; returns the N results.

        Calls are recorded for ``state_dict`` (see the module docstring): use it for methods that
        change the environments (``set_curriculum``), ``get_attr`` to read attributes.
        """
        self._check_open()
        for rec in self._records:
            rec.calls_after.append((len(rec.actions), method, dict(kwargs)))
        for w in range(len(self._slices)):
            self._send(w, "call", (method, kwargs))
        local = self._local_part(lambda g: g.call(method, kwargs))
        return local + [r for w in range(len(self._slices)) for r in self._recv(w)]

    def get_attr(self, name: str, *default: Any) -> list[Any]:
        """Attribute ``name`` of every environment (looked up through wrappers); not recorded.

        Like ``getattr``, an optional ``default`` is returned for environments that lack it;
        without one a missing attribute raises (``AttributeError`` in-process, ``RuntimeError``
        from workers, which also closes this VecEnv).
        """
        self._check_open()
        if len(default) > 1:
            raise ValueError(f"get_attr takes at most one default, got default={default!r}")
        dflt = (default[0],) if default else None
        for w in range(len(self._slices)):
            self._send(w, "get_attr", (name, dflt))
        local = self._local_part(lambda g: g.get_attr(name, dflt))
        return local + [r for w in range(len(self._slices)) for r in self._recv(w)]

    # -- exact resume ----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """What replays every environment to its current state (no worker round trip).

        Keys: ``num_envs``, ``seed``, ``obs`` (N, *obs_dim) and ``envs``: per environment the
        ``episode`` index, ``calls_before`` [(method, kwargs)], ``calls_after`` [(step, method,
        kwargs)] and ``actions`` (L, *act_dim), the actions of the current episode.
        """
        act_shape = self.action_space.shape
        envs = []
        for rec in self._records:
            actions = (
                np.stack(rec.actions)
                if rec.actions
                else np.zeros((0, *act_shape), dtype=self.action_space.dtype)
            )
            envs.append(
                {
                    "episode": rec.episode,
                    "calls_before": [(m, dict(kw)) for m, kw in rec.calls_before.items()],
                    "calls_after": [(s, m, dict(kw)) for s, m, kw in rec.calls_after],
                    "actions": actions,
                }
            )
        return {
            "num_envs": self.num_envs,
            "seed": self.seed,
            "obs": self.obs.copy(),
            "envs": envs,
        }

    def load_state_dict(self, state: dict[str, Any]) -> np.ndarray:
        """Replay ``state`` (from ``state_dict``) in these environments; returns the diverged mask.

        The returned (N,) bool array flags environments whose replay did not reproduce the saved
        observation (the environment is not deterministic given its seed and actions); those
        environments start a new episode (and a warning is issued). ``self.obs`` holds the
        observations after the replay.
        """
        self._check_open()
        if int(state["num_envs"]) != self.num_envs or int(state["seed"]) != self.seed:
            raise ValueError(
                f"state is for num_envs={state['num_envs']}, seed={state['seed']}; this VecEnv "
                f"has num_envs={self.num_envs}, seed={self.seed}"
            )
        env_states: list[dict[str, Any]] = [
            {
                "episode": int(s["episode"]),
                "calls_before": [(m, dict(kw)) for m, kw in s["calls_before"]],
                "calls_after": [(int(st), m, dict(kw)) for st, m, kw in s["calls_after"]],
                "actions": np.asarray(s["actions"], dtype=self.action_space.dtype),
            }
            for s in state["envs"]
        ]
        for w, sl in enumerate(self._slices):
            self._send(w, "restore", env_states[sl])
        local_states = env_states[self._local_slice]
        parts = [self._local_part(lambda g: g.restore(local_states))]
        parts += [self._recv(w) for w in range(len(self._slices))]
        obs = np.concatenate([p[0] for p in parts])
        ended = [e for p in parts for e in p[1]]
        saved_obs = np.asarray(state["obs"], dtype=np.float32)
        diverged = np.array(ended, dtype=bool) | np.any(
            (obs != saved_obs).reshape(self.num_envs, -1), axis=1
        )
        for i, (rec, s) in enumerate(zip(self._records, env_states, strict=True)):
            rec.episode = s["episode"]
            rec.actions = list(s["actions"])
            rec.calls_before = dict(s["calls_before"])
            rec.calls_after = list(s["calls_after"])
            if ended[i]:
                rec.new_episode()
        if diverged.any():
            warnings_msg = (
                f"replaying environments {np.flatnonzero(diverged).tolist()} did not reproduce "
                "their saved state: the environment is not deterministic given reset(seed) and "
                "the actions, so training does not continue exactly as before"
            )
            warnings.warn(warnings_msg, RuntimeWarning, stacklevel=2)
        self.obs = obs
        self._needs_reset = False
        return diverged
