"""Learning curves: return against training samples, as CSV and PNG.

A curve is a sequence of per-iteration records, either :class:`objectives.rl.trainer.IterationStats`
dataclasses or plain mappings with the same keys (``iteration``, ``samples``, ``mean_return``,
``mean_step_reward``, ``fail_rate``, ...). Records may carry extra numeric keys (say the
curriculum's current ``kp`` or ``max_episode_steps``); they become extra CSV columns.

Notations: n = number of iterations of a curve; every column is an (n,) float array.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Curve", "curve_columns", "plot_curves", "read_curve_csv", "write_curve_csv"]

#: Columns written first, in this order, when present.
STANDARD_COLUMNS: tuple[str, ...] = (
    "iteration",
    "samples",
    "mean_return",
    "mean_step_reward",
    "fail_rate",
    "episodes",
    "seconds",
)

Curve = Mapping[str, np.ndarray]


def _as_dict(record: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(record) and not isinstance(record, type):
        return dataclasses.asdict(record)
    if isinstance(record, Mapping):
        return dict(record)
    raise ValueError(
        f"a curve record must be a dataclass or a mapping, got record={record!r} "
        f"of type {type(record).__name__}"
    )


def curve_columns(records: Iterable[Any]) -> dict[str, np.ndarray]:
    """Columns of a curve: name -> (n,) float array (NaN where a record lacks the key)."""
    rows = [_as_dict(r) for r in records]
    names = [c for c in STANDARD_COLUMNS if any(c in r for r in rows)]
    for row in rows:
        names.extend(k for k in row if k not in names)
    columns: dict[str, np.ndarray] = {}
    for name in names:
        values = []
        for row in rows:
            value = row.get(name, math.nan)
            values.append(float(value) if isinstance(value, (int, float, np.number)) else math.nan)
        columns[name] = np.asarray(values, dtype=float)
    return columns


def write_curve_csv(records: Sequence[Any], path: str | os.PathLike[str]) -> Path:
    """Write one row per iteration; returns the path. Non-numeric fields are dropped."""
    columns = curve_columns(records)
    if "samples" not in columns:
        raise ValueError(f"curve records need a 'samples' field, got columns={list(columns)}")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for i in range(len(records)):
            writer.writerow([_format(columns[name][i]) for name in names])
    return out


def _format(value: float) -> str:
    number = float(value)
    if math.isnan(number):
        return ""
    return str(int(number)) if number.is_integer() and abs(number) < 2**53 else repr(number)


def read_curve_csv(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a curve written by :func:`write_curve_csv` (empty cells are NaN)."""
    with Path(path).open(newline="") as handle:
        reader = csv.reader(handle)
        names = next(reader)
        rows = [[float(v) if v != "" else math.nan for v in row] for row in reader]
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(names))
    return {name: data[:, j] for j, name in enumerate(names)}


def plot_curves(
    curves: Mapping[str, Sequence[Any] | Curve],
    path: str | os.PathLike[str],
    *,
    y: str = "mean_return",
    title: str | None = None,
) -> Path:
    """Plot ``y`` against training samples for one or more labelled curves; write a PNG.

    ``curves`` maps a label to a sequence of records or to columns (as from
    :func:`read_curve_csv`). Iterations where ``y`` is NaN (no episode ended) are skipped.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not curves:
        raise ValueError("curves must hold at least one curve, got curves={}")
    fig = Figure(figsize=(6.4, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for label, curve in curves.items():
        columns = _columns(curve)
        if y not in columns:
            raise ValueError(f"curve {label!r} has no column y={y!r}; columns: {list(columns)}")
        x_values, y_values = columns["samples"], columns[y]
        keep = ~np.isnan(y_values)
        ax.plot(x_values[keep], y_values[keep], label=label)
    ax.set_xlabel("training samples")
    ax.set_ylabel(y.replace("_", " "))
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out


def _columns(curve: Sequence[Any] | Curve) -> Mapping[str, np.ndarray]:
    if isinstance(curve, Mapping):
        return {k: np.asarray(v, dtype=float) for k, v in curve.items()}
    return curve_columns(curve)
