"""The Optuna glue shared by the three GP samplers (CMFBO, GP-UCB, BOCA).

What lives here and not in :mod:`optuna_cmfbo.core`: which trials count as observations, the
sign of the objective, the startup phase, pending points of other workers, writing the trial
attributes of docs/attributes.md, and policy-transfer bookkeeping. A subclass only decides the
next query ``(x, z)`` from a fitted :class:`~optuna_cmfbo.core.gp.FidelityGP` (``_propose``).

Observations. COMPLETE trials that have every parameter of the relative search space and a
finite value. FAIL trials (including objectives that returned NaN, which Optuna records as FAIL)
and COMPLETE trials with an infinite value are left out with one logged warning per trial;
PRUNED trials enter the GP with their last finite reported value as an observation at their z
(``pruned_trials="last_value"``, the default: "this x, trained this far at this z, scored
this"), or are left out with a DEBUG log (``pruned_trials="exclude"``). NOTE: excluded, a
pruned trial teaches the sampler nothing, so CMFBO proposes the same (x, z) again and the
pruner prunes it again: 483 of 497 trials pruned, no z_max answer in 5 of 5 seeds
(benchmarks/pruned_trials.py, docs/compare.md "The pruner").
Internally every objective is maximised: ``y = value`` for ``direction="maximize"``,
``y = -value`` for minimize.

Parallel workers. Each proposal is saved in the trial's system attributes before the objective
receives it; the known points of other trials that the GP was not fitted on (RUNNING trials: their
saved proposal merged with the parameters they have set; enqueued ones; trials that finished
after the observations were read) are pending points, and the GP is conditioned on them by
kriging believer (``FidelityGP.with_pending``) so that another worker does not get the same
proposal. Two workers that sample at the same moment cannot see each other that way: after the
acquisition optimisation a trial takes the study's proposal turn (mutually exclusive across
workers), proposes again, conditioned on any known point within ``_DUPLICATE_TOL``, and saves
its proposal before giving the turn up (:mod:`optuna_cmfbo._proposals`).

Notations:
    n: observations, p: pending points, d: columns of x (``SearchSpace.dim``).
    X (n, d), z (n,) in [0, 1], y (n,) sign-adjusted objective values.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import optuna
from optuna.distributions import BaseDistribution
from optuna.samplers import BaseSampler
from optuna.search_space import intersection_search_space
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from optuna_cmfbo import _optuna_private, _proposals
from optuna_cmfbo import attributes as attrs
from optuna_cmfbo.core.acquisition import UCB, flat_dimensions, optimize_acquisition, ucb_beta
from optuna_cmfbo.core.gp import FidelityGP
from optuna_cmfbo.core.transfer import select_source
from optuna_cmfbo.search_space import SearchSpace, validate_fidelity_distribution

__all__ = [
    "FidelityGPSampler",
    "Observations",
    "Proposal",
    "collect_observations",
    "relative_search_space",
    "checked_flat_lengthscale",
    "ucb_at_z_max",
]

Projection = Callable[[np.ndarray], np.ndarray]
"""x (d,) -> the representable x it decodes to (``SearchSpace.snap_x``), shape (d,)."""

_logger = logging.getLogger(__name__)

# System attribute holding a trial's proposed parameters (JSON, external representation), so
# that other workers see them as a pending point before the objective has suggested them.
PROPOSAL_KEY = "cmfbo:proposal"
# System attributes: how many observations the GP behind a proposal was fitted on, and how many
# pending points (other workers' RUNNING trials) it was conditioned on.
N_OBSERVATIONS_KEY = "cmfbo:n_observations"
N_PENDING_KEY = "cmfbo:n_pending"
# System attribute: {"moves": re-proposals, "wait_s", "seconds"} of the duplicate check.
DEDUPLICATION_KEY = "cmfbo:deduplication"
# Two proposals closer than this (max-norm in the unit cube of (x, z)) are one point; at most
# _MAX_REPROPOSALS new proposals; wait at most _PROPOSAL_WAIT_S for the proposal turn.
_DUPLICATE_TOL = 1e-3
_MAX_REPROPOSALS = 3
_PROPOSAL_WAIT_S = 10.0
# RDBStorage limits a system attribute value to 2045 characters (as Optuna's GPSampler notes).
_MAX_ATTR_LENGTH = 2045
_Z_MIN_TOL = 1e-9


@dataclass(frozen=True)
class Proposal:
    """The next query chosen by a sampler, in the unit cube.

    x: (d,) in [0, 1]; z: normalised fidelity, None for a single-fidelity space; z_path: the
    fidelities visited (Algorithm 1), sigma: posterior std at (x, z) and acquisition: its value,
    both in (sign-adjusted) objective units; trace: what Algorithm 1 saw (CMFBO: the
    ``cmfbo_trace`` user attribute), None where there is nothing to add.
    """

    x: np.ndarray
    z: float | None
    z_path: list[float]
    sigma: float
    acquisition: float
    trace: dict[str, Any] | None = None


@dataclass
class Observations:
    """The trials a GP is fitted on and their encoding (see the module docstring)."""

    trials: list[FrozenTrial]
    X: np.ndarray  # (n, d)
    z: np.ndarray | None  # (n,)
    y: np.ndarray  # (n,), larger is better
    left_out: dict[int, str] = field(default_factory=dict)  # trial number -> reason

    def __len__(self) -> int:
        return len(self.trials)


def relative_search_space(
    study: optuna.Study, fidelity_param: str | None
) -> dict[str, BaseDistribution]:
    """Intersection of the distributions of the COMPLETE trials, without single-valued ones.

    The intersection contains only distributions the objective actually asked for, so a relative
    value is never discarded by Optuna for lying outside the distribution (SPEC section 5).

    Raises:
        ValueError: if the fidelity parameter has an empty range (``low == high``).
    """
    trials = _optuna_private.cached_trials(study, states=(TrialState.COMPLETE,))
    space: dict[str, BaseDistribution] = {}
    for name, dist in intersection_search_space(trials).items():
        if name == fidelity_param:
            validate_fidelity_distribution(name, dist)
        if not dist.single():
            space[name] = dist
    return space


def _contains(space: SearchSpace, params: dict[str, Any], names: Sequence[str]) -> bool:
    distributions = {b.name: b.distribution for b in space.blocks}
    for name in names:
        if name not in params:
            return False
        dist = distributions.get(name)
        if dist is not None and not _optuna_private.contains(dist, params[name]):
            return False
    return True


PRUNED_TRIALS = ("exclude", "last_value")
"""What the GP samplers do with a PRUNED trial (``pruned_trials``, see the module docstring)."""


def _last_reported(trial: FrozenTrial) -> float | None:
    """The value of the trial's last reported step with a finite value (None if none)."""
    for step in sorted(trial.intermediate_values, reverse=True):
        value = float(trial.intermediate_values[step])
        if math.isfinite(value):
            return value
    return None


def collect_observations(
    study: optuna.Study, space: SearchSpace, names: Sequence[str], *, pruned: str = "exclude"
) -> Observations:
    """Encode the COMPLETE trials with a finite value and every parameter in ``names``.

    ``pruned="last_value"`` also encodes each PRUNED trial with its last finite reported value.
    """
    if pruned not in PRUNED_TRIALS:
        raise ValueError(f"pruned must be one of {PRUNED_TRIALS}, got pruned={pruned!r}")
    sign = -1.0 if study.direction == StudyDirection.MINIMIZE else 1.0
    used: list[FrozenTrial] = []
    values: list[float] = []
    left_out: dict[int, str] = {}
    for trial in study.get_trials(deepcopy=False):
        value: float | None = None
        if trial.state == TrialState.FAIL:
            reason = trial.user_attrs.get(attrs.FAIL_REASON)
            left_out[trial.number] = (
                str(reason) if reason else "failed (an exception, a NaN value, or a stopped run)"
            )
        elif trial.state == TrialState.PRUNED:
            value = _last_reported(trial) if pruned == "last_value" else None
            if value is None:
                left_out[trial.number] = "pruned"
        elif trial.state == TrialState.COMPLETE:
            value = trial.value
            if value is None or not math.isfinite(value):
                left_out[trial.number] = f"non-finite value {value!r}"
                value = None
        if value is not None and _contains(space, trial.params, names):
            used.append(trial)
            values.append(sign * float(value))
    X, z = space.encode([t.params for t in used])
    y = np.array(values, dtype=float)
    return Observations(used, X, z, y, left_out)


def _set_user_attr(study: optuna.Study, trial: FrozenTrial, key: str, value: Any) -> None:
    """Write a user attribute to the storage and into the (live) FrozenTrial's dict."""
    _optuna_private.set_trial_user_attr(study, trial, key, value)
    trial.user_attrs[key] = value


def _save_proposal(study: optuna.Study, trial: FrozenTrial, params: dict[str, Any]) -> None:
    text = json.dumps(params)
    for i in range(0, len(text), _MAX_ATTR_LENGTH):
        _optuna_private.set_trial_system_attr(
            study, trial, f"{PROPOSAL_KEY}:{i // _MAX_ATTR_LENGTH}", text[i : i + _MAX_ATTR_LENGTH]
        )


def _has_proposal(trial: FrozenTrial) -> bool:
    return f"{PROPOSAL_KEY}:0" in trial.system_attrs


def _load_proposal(trial: FrozenTrial) -> dict[str, Any]:
    """A running trial's known parameters: its saved proposal updated by what it has set."""
    chunks = []
    i = 0
    while (chunk := trial.system_attrs.get(f"{PROPOSAL_KEY}:{i}")) is not None:
        chunks.append(chunk)
        i += 1
    params: dict[str, Any] = json.loads("".join(chunks)) if chunks else {}
    params.update(trial.system_attrs.get("fixed_params") or {})  # enqueued (a retry)
    params.update(trial.params)
    return params


def _nudged(
    space: SearchSpace,
    names: Sequence[str],
    params: dict[str, Any],
    known: Sequence[dict[str, Any]],
) -> dict[str, Any] | None:
    """``params`` with x moved towards the centre of the cube by 2, 4, 8 or 16 times
    ``_DUPLICATE_TOL`` (z unchanged), the first move that leaves every known point farther than
    ``_DUPLICATE_TOL``; None if none does (a space of few discrete values, or no x)."""
    if space.dim == 0:
        return None
    X, z = space.encode([params])
    x = X[0]
    towards = np.where(x <= 0.5, 1.0, -1.0)
    for factor in (2.0, 4.0, 8.0, 16.0):
        moved = np.clip(x + factor * _DUPLICATE_TOL * towards, 0.0, 1.0)
        candidate = space.decode(moved, None if z is None else float(z[0]))
        if not _proposals.close_proposals(space, names, candidate, known, _DUPLICATE_TOL):
            return candidate
    return None


class FidelityGPSampler(BaseSampler):
    """Base class of the GP samplers over (x, z); see the module docstring.

    Subclasses set ``_phase_name`` (the ``cmfbo_phase`` attribute), ``_startup_z`` (normalised
    fidelity of the random startup trials) and implement ``_propose``.
    """

    _phase_name: ClassVar[str] = "gp"
    _startup_z: ClassVar[float] = 0.0

    def __init__(
        self,
        *,
        fidelity_param: str = "z",
        n_startup_trials: int = 5,
        transfer: bool = False,
        seed: int | None = None,
        n_starts: int = 10,
        n_candidates: int = 2000,
        pruned_trials: str = "last_value",
    ) -> None:
        if pruned_trials not in PRUNED_TRIALS:
            raise ValueError(
                f"pruned_trials must be one of {PRUNED_TRIALS}, got pruned_trials={pruned_trials!r}"
            )
        if not isinstance(fidelity_param, str) or not fidelity_param:
            raise ValueError(
                f"fidelity_param must be a non-empty string, got fidelity_param={fidelity_param!r}"
            )
        if n_startup_trials < 0:
            raise ValueError(
                f"n_startup_trials must be >= 0, got n_startup_trials={n_startup_trials!r}"
            )
        if n_starts < 1:
            raise ValueError(f"n_starts must be >= 1, got n_starts={n_starts!r}")
        if n_candidates < 1:
            raise ValueError(f"n_candidates must be >= 1, got n_candidates={n_candidates!r}")
        self._fidelity_param = fidelity_param
        self._n_startup_trials = int(n_startup_trials)
        self._transfer = bool(transfer)
        self._n_starts = int(n_starts)
        self._n_candidates = int(n_candidates)
        self._pruned_trials = pruned_trials
        if seed is not None and (not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"seed must be None or an int >= 0, got seed={seed!r}")
        # NOTE: every random draw of trial n comes from default_rng([seed, n, ...]): the same
        # seed gives the same trials in any order of workers and after a resume, and two
        # workers sharing a seed still draw different startup points (different trial numbers).
        self._seed = int(seed) if seed is not None else _fresh_seed()
        self._lock = threading.RLock()
        self._gp: FidelityGP | None = None
        self._gp_signature: tuple[Any, ...] | None = None
        self._gp_data_key: tuple[Any, ...] | None = None
        self._warned: set[int] = set()
        self._warned_independent: set[str] = set()
        self._last_observations: list[int] = []
        self._gp_options: dict[str, Any] = {}  # extra FidelityGP arguments of a subclass

    # ------------------------------------------------------------------ public helpers
    @property
    def fidelity_param(self) -> str:
        """Name of the fidelity parameter."""
        return self._fidelity_param

    @property
    def last_observed_trials(self) -> list[int]:
        """Numbers of the trials the last GP proposal was fitted on (diagnostics, tests)."""
        return list(self._last_observations)

    def reseed_rng(self) -> None:
        with self._lock:
            self._seed = _fresh_seed()

    # ------------------------------------------------------------------ BaseSampler API
    def infer_relative_search_space(
        self, study: optuna.Study, trial: FrozenTrial
    ) -> dict[str, BaseDistribution]:
        if len(study.directions) > 1:
            return {}
        return relative_search_space(study, self._fidelity_param)

    def sample_relative(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        search_space: dict[str, BaseDistribution],
    ) -> dict[str, Any]:
        self._check_single_objective(study)
        if not search_space:
            return {}
        with self._lock:
            space = SearchSpace(search_space, fidelity_param=self._fidelity_param)
            names = list(search_space)
            obs = collect_observations(study, space, names, pruned=self._pruned_trials)
            self._warn_left_out(obs)
            if len(obs) < max(1, self._n_startup_trials):
                return {}  # startup: sample_independent draws x at random, z at _startup_z
            gp = self._fit(space, obs)
            gp_pending = self._condition_on_pending(study, trial, space, names, gp, obs)
            n_pending = gp_pending.n_pending
            t = len(obs) + 1
            proposal = self._propose(study, gp_pending, space, obs, t, self._trial_rng(trial))
            params = space.decode(proposal.x[: space.dim], proposal.z)
            proposal, params = self._settle_proposal(
                study, trial, space, names, gp_pending, obs, t, proposal, params
            )
            self._last_observations = [tr.number for tr in obs.trials]
            self._record(study, trial, space, obs, gp, proposal, params, n_pending)
        return params

    def sample_independent(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        self._check_single_objective(study)
        in_startup = self._n_complete(study) < max(1, self._n_startup_trials)
        if in_startup and attrs.PHASE not in trial.user_attrs:
            _set_user_attr(study, trial, attrs.PHASE, "startup")
        elif not in_startup:
            self._warn_independent(trial, param_name)
        if param_name != self._fidelity_param:
            return self._sample_uniform(trial, param_name, param_distribution)
        validate_fidelity_distribution(param_name, param_distribution)
        space = SearchSpace({param_name: param_distribution}, fidelity_param=param_name)
        value = space.decode_fidelity(self._startup_z)
        if attrs.Z not in trial.user_attrs:
            z = float(space.encode_fidelity(value))
            _set_user_attr(study, trial, attrs.Z, z)
            _set_user_attr(study, trial, attrs.Z_PATH, [z])
        return value

    # ------------------------------------------------------------------ subclass hook
    def _propose(
        self,
        study: optuna.Study,
        gp: FidelityGP,
        space: SearchSpace,
        obs: Observations,
        t: int,
        rng: np.random.Generator,
    ) -> Proposal:
        """The next query from the GP (conditioned on pending points); t = iteration index."""
        raise NotImplementedError

    # ------------------------------------------------------------------ internals
    def _trial_rng(self, trial: FrozenTrial, *extra: int) -> np.random.Generator:
        return np.random.default_rng([self._seed, trial.number, *extra])

    def _sample_uniform(
        self, trial: FrozenTrial, param_name: str, distribution: BaseDistribution
    ) -> Any:
        """A uniform draw in the unit-cube encoding (log-uniform for log distributions)."""
        space = SearchSpace({param_name: distribution}, fidelity_param=None)
        rng = self._trial_rng(trial, zlib.crc32(param_name.encode()))
        return space.decode_x(rng.random(space.dim))[param_name]

    def _check_single_objective(self, study: optuna.Study) -> None:
        if len(study.directions) > 1:
            raise ValueError(
                f"{type(self).__name__} supports single-objective studies only, got "
                f"directions={[d.name for d in study.directions]}"
            )

    def _n_complete(self, study: optuna.Study) -> int:
        trials = _optuna_private.cached_trials(study, states=(TrialState.COMPLETE,))
        return sum(1 for t in trials if t.value is not None and math.isfinite(t.value))

    def _warn_left_out(self, obs: Observations) -> None:
        for number, reason in obs.left_out.items():
            if number in self._warned:
                continue
            self._warned.add(number)
            if reason == "pruned":
                _logger.debug("trial %d was pruned; it is left out of the GP", number)
            else:
                _logger.warning("trial %d is left out of the GP: %s", number, reason)

    def _warn_independent(self, trial: FrozenTrial, param_name: str) -> None:
        if param_name in self._warned_independent:
            return
        self._warned_independent.add(param_name)
        what = (
            f"the fidelity parameter {param_name!r} is set to its startup value"
            if param_name == self._fidelity_param
            else f"parameter {param_name!r} is sampled at random"
        )
        _logger.warning(
            "trial %d: %s by %s because it is not in the relative search space (its "
            "distribution changed between trials or it is conditional)",
            trial.number,
            what,
            type(self).__name__,
        )

    def _fit(self, space: SearchSpace, obs: Observations) -> FidelityGP:
        """Fit (or reuse) the GP; warm-started while the search space stays the same."""
        signature = (
            tuple((b.name, repr(b.distribution)) for b in space.blocks),
            space.fidelity_param,
        )
        data_key = (signature, tuple(t.number for t in obs.trials), tuple(obs.y.tolist()))
        if self._gp is not None and data_key == self._gp_data_key:
            return self._gp
        if self._gp is None or signature != self._gp_signature:
            self._gp = FidelityGP(
                _gp_dim(space),
                has_fidelity=space.has_fidelity,
                seed=self._seed,
                **self._gp_options,
            )
            self._gp_signature = signature
        self._gp.fit(_gp_X(space, obs.X), obs.z, obs.y)
        self._gp_data_key = data_key
        return self._gp

    def _condition_on_pending(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        space: SearchSpace,
        names: Sequence[str],
        gp: FidelityGP,
        obs: Observations,
    ) -> FidelityGP:
        """Kriging believer on the known points the GP was not fitted on (other workers')."""
        pending = self._known_points(study, trial, space, names, obs)
        if not pending:
            return gp
        X_p, z_p = space.encode(pending)
        return gp.with_pending(_gp_X(space, X_p), z_p)

    def _known_points(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        space: SearchSpace,
        names: Sequence[str],
        obs: Observations | None = None,
        *,
        failed: bool = False,
    ) -> list[dict[str, Any]]:
        """Parameters of the other trials (``_proposals.known_proposals``) in this space;
        with ``obs``, those not among its observations (RUNNING, enqueued, or finished since);
        with ``failed``, FAIL trials too."""
        exclude = () if obs is None else {t.number for t in obs.trials}
        found = _proposals.known_proposals(
            study, trial, _load_proposal, _has_proposal, exclude=exclude, failed=failed
        )
        return [p for p in found if _contains(space, p, names)]

    def _settle_proposal(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        space: SearchSpace,
        names: Sequence[str],
        gp: FidelityGP,
        obs: Observations,
        t: int,
        proposal: Proposal,
        params: dict[str, Any],
    ) -> tuple[Proposal, dict[str, Any]]:
        """Check the proposal against the known points of the other trials in the study's
        proposal turn and save it there; while one is within ``_DUPLICATE_TOL``, give the turn
        up, propose again conditioned on it and check again (``_proposals``)."""
        start = time.perf_counter()
        waited = 0.0
        moves = nudges = 0
        while True:
            with _proposals.turn(study, trial, timeout=_PROPOSAL_WAIT_S) as wait:
                waited += wait
                # a failed point too: its retry may not have been added yet
                known = self._known_points(study, trial, space, names, failed=True)
                close = _proposals.close_proposals(space, names, params, known, _DUPLICATE_TOL)
                if close and moves == _MAX_REPROPOSALS:
                    # NOTE: seen at a corner of the cube that an observation already holds: the
                    # acquisition's argmax stays there whatever it is conditioned on.
                    nudged = _nudged(space, names, params, known)
                    if nudged is None:
                        _logger.warning(
                            "trial %d: the proposal is still within %g of another trial's "
                            "parameters after %d new proposals; evaluating it anyway",
                            trial.number,
                            _DUPLICATE_TOL,
                            moves,
                        )
                    else:
                        params, close, nudges = nudged, [], 1
                if not close or moves == _MAX_REPROPOSALS:
                    _save_proposal(study, trial, params)
                    break
            # NOTE: outside the turn, so the other workers' checks need not wait for this one.
            moves += 1
            X_c, z_c = space.encode(close)
            gp = gp.with_pending(_gp_X(space, X_c), z_c)
            proposal = self._propose(study, gp, space, obs, t, self._trial_rng(trial, moves))
            params = space.decode(proposal.x[: space.dim], proposal.z)
        seconds = time.perf_counter() - start
        _optuna_private.set_trial_system_attr(
            study,
            trial,
            DEDUPLICATION_KEY,
            {
                "moves": moves,
                "nudged": bool(nudges),
                "wait_s": round(waited, 4),
                "seconds": round(seconds, 4),
            },
        )
        return proposal, params

    def _record(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        space: SearchSpace,
        obs: Observations,
        gp: FidelityGP,
        proposal: Proposal,
        params: dict[str, Any],
        n_pending: int,
    ) -> None:
        """Write the attributes of docs/attributes.md (the proposal is saved already)."""
        _optuna_private.set_trial_system_attr(study, trial, N_OBSERVATIONS_KEY, len(obs))
        _optuna_private.set_trial_system_attr(study, trial, N_PENDING_KEY, n_pending)
        if space.has_fidelity:
            assert space.fidelity_param is not None
            z = space.encode_fidelity(params[space.fidelity_param])
            _set_user_attr(study, trial, attrs.Z, float(z))
            _set_user_attr(study, trial, attrs.Z_PATH, [float(v) for v in proposal.z_path])
        _set_user_attr(study, trial, attrs.SIGMA, float(proposal.sigma))
        _set_user_attr(study, trial, attrs.ACQUISITION, float(proposal.acquisition))
        _set_user_attr(study, trial, attrs.PHASE, self._phase_name)
        if proposal.trace is not None:
            _set_user_attr(study, trial, attrs.TRACE, proposal.trace)
        if self._transfer and space.has_fidelity:
            self._record_transfer(study, trial, space, obs, gp, params)

    def _record_transfer(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        space: SearchSpace,
        obs: Observations,
        gp: FidelityGP,
        params: dict[str, Any],
    ) -> None:
        """Policy transfer (paper 3.4): name the most correlated trial that left a checkpoint."""
        assert space.fidelity_param is not None and obs.z is not None
        z = space.encode_fidelity(params[space.fidelity_param])
        if z <= _Z_MIN_TOL:
            return
        eligible = np.array(
            [isinstance(t.user_attrs.get(attrs.CHECKPOINT), str) for t in obs.trials], dtype=bool
        )
        if not eligible.any():
            return
        x = _gp_X(space, space.encode_x(params)[None, :])[0]
        index = select_source(gp, x, z, _gp_X(space, obs.X), obs.z, eligible)
        if index is None:
            return
        source = obs.trials[index]
        _set_user_attr(study, trial, attrs.WARM_START_TRIAL, int(source.number))
        _set_user_attr(
            study, trial, attrs.WARM_START_CHECKPOINT, source.user_attrs[attrs.CHECKPOINT]
        )


def _fresh_seed() -> int:
    return int(np.random.default_rng().integers(2**63 - 1))


def checked_flat_lengthscale(flat_lengthscale: float | None) -> float | None:
    """The ``flat_lengthscale`` argument of a sampler as a float, or None.

    Raises ValueError unless it is None or a finite number > 0.
    """
    if flat_lengthscale is None:
        return None
    if not (
        isinstance(flat_lengthscale, (int, float))
        and math.isfinite(flat_lengthscale)
        and flat_lengthscale > 0
    ):
        raise ValueError(
            "flat_lengthscale must be None or a finite number > 0, got "
            f"flat_lengthscale={flat_lengthscale!r}"
        )
    return float(flat_lengthscale)


def ucb_at_z_max(
    gp: FidelityGP,
    t: int,
    n_starts: int,
    n_candidates: int,
    rng: np.random.Generator,
    project: Projection | None = None,
    flat_lengthscale: float | None = None,
) -> Proposal:
    """GP-UCB (Srinivas et al. 2010): argmax mu(x, z_max) + sqrt(beta_t) sigma(x, z_max).

    beta_t = 0.2 d log(2t) as in paper eq. 8. Multi-start L-BFGS-B from the best of
    ``n_candidates`` random points and the training x; the argmax is then projected onto
    representable values (``project``) and sigma / the acquisition are read there. The query is
    at z_max (z = 1), or has no z for a GP without fidelity. Coordinates whose fitted length
    scales are at least ``flat_lengthscale`` keep their random start value
    (``core.acquisition.flat_dimensions``); None: every coordinate is optimised.
    """
    z = 1.0 if gp.has_fidelity else None
    acquisition = UCB(gp, z, ucb_beta(t, gp.dim_x), z)
    # NOTE: the observed x are starts too, with their own values in the flat coordinates (a
    # start at the best x may keep a bound it reached before the coordinate was flat). Giving
    # them random values there as well was measured and dropped: hartmann6's final regret 0.414
    # against 0.241 (10 seeds; docs/race.md, "Sixth session of issue 6").
    x, value = optimize_acquisition(
        acquisition,
        dim=gp.dim_x,
        rng=rng,
        n_starts=n_starts,
        n_candidates=n_candidates,
        extra_candidates=gp.X_train,
        fixed=flat_dimensions(gp, flat_lengthscale),
    )
    if project is not None:
        x = project(x)
        value = float(acquisition(x[None, :])[0])
    sigma = float(gp.predict(x[None, :], z)[1][0])
    return Proposal(x=x, z=z, z_path=[] if z is None else [z], sigma=sigma, acquisition=value)


def projection(space: SearchSpace) -> Projection:
    """x (GP columns) -> the representable x it decodes to (the dummy column stays as it is)."""
    if space.dim == 0:
        return lambda x: np.asarray(x, dtype=float)
    return space.snap_x


def _gp_dim(space: SearchSpace) -> int:
    """GP input dimension: a space with no x column gets one constant dummy column."""
    return max(space.dim, 1)


def _gp_X(space: SearchSpace, X: np.ndarray) -> np.ndarray:
    """X (n, d) as the GP sees it: (n, 1) zeros when the space has no x column."""
    if space.dim == 0:
        return np.zeros((X.shape[0], 1))
    return X
