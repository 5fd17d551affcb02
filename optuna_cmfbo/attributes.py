"""Names of the trial attributes shared by samplers and objectives (see docs/attributes.md).

This module has no dependencies so that objectives can import it without importing the samplers.
"""

from __future__ import annotations

# Written by the objective.
COST = "cost"
CHECKPOINT = "checkpoint"
WARM_STARTED_FROM = "warm_started_from"
FIDELITY_MODE = "fidelity_mode"
# Optional, read by the dashboard figures and notes (optuna_cmfbo.figures) when present.
STOP_REASON = "stop_reason"
CONFIRMATION_OF = "cmfbo_confirmation_of"
#: Why a FAIL trial failed, written before it is marked FAIL (by the objective before it
#: raises, or by whatever marks an interrupted run's trial); the GP samplers' log quotes it.
FAIL_REASON = "fail_reason"

# Written by the sampler (user attributes, shown by optuna-dashboard).
Z = "cmfbo_z"
Z_PATH = "cmfbo_z_path"
SIGMA = "cmfbo_sigma"
ACQUISITION = "cmfbo_acquisition"
PHASE = "cmfbo_phase"
TRACE = "cmfbo_trace"
WARM_START_TRIAL = "warm_start_trial"
WARM_START_CHECKPOINT = "warm_start_checkpoint"

# Study user attribute written by optuna_cmfbo.figures: the answer at full difficulty in words.
ANSWER = "cmfbo_answer"

__all__ = [
    "ACQUISITION",
    "ANSWER",
    "CHECKPOINT",
    "CONFIRMATION_OF",
    "COST",
    "FAIL_REASON",
    "FIDELITY_MODE",
    "PHASE",
    "TRACE",
    "SIGMA",
    "STOP_REASON",
    "WARM_STARTED_FROM",
    "WARM_START_CHECKPOINT",
    "WARM_START_TRIAL",
    "Z",
    "Z_PATH",
]
