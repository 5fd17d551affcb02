"""Tests for objectives.reporting.curves: learning curves to CSV and PNG."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from objectives.reporting import curves


@dataclass
class _Stats:
    iteration: int
    samples: int
    mean_return: float
    fail_rate: float


def _records() -> list[_Stats]:
    return [_Stats(i, 64 * (i + 1), float(i) ** 0.5 if i else math.nan, 0.5) for i in range(5)]


def test_csv_round_trip_keeps_values_and_nans(tmp_path: Path) -> None:
    path = curves.write_curve_csv(_records(), tmp_path / "sub" / "curve.csv")
    data = curves.read_curve_csv(path)
    assert list(data)[:3] == ["iteration", "samples", "mean_return"]
    np.testing.assert_array_equal(data["samples"], [64, 128, 192, 256, 320])
    assert math.isnan(data["mean_return"][0])
    np.testing.assert_allclose(data["mean_return"][1:], np.sqrt([1.0, 2.0, 3.0, 4.0]))


def test_extra_keys_of_mappings_become_columns(tmp_path: Path) -> None:
    rows = [{"samples": 10, "mean_return": 1.0, "kp": 200.0}, {"samples": 20, "mean_return": 2.0}]
    data = curves.read_curve_csv(curves.write_curve_csv(rows, tmp_path / "c.csv"))
    assert data["kp"][0] == 200.0 and math.isnan(data["kp"][1])


def test_plot_writes_a_png_with_several_curves(tmp_path: Path) -> None:
    other = curves.read_curve_csv(curves.write_curve_csv(_records(), tmp_path / "c.csv"))
    path = curves.plot_curves({"a": _records(), "b": other}, tmp_path / "c.png", title="t")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_raises_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="samples"):
        curves.write_curve_csv([{"mean_return": 1.0}], tmp_path / "x.csv")
    with pytest.raises(ValueError, match="y='reward'"):
        curves.plot_curves({"a": _records()}, tmp_path / "x.png", y="reward")
    with pytest.raises(ValueError, match="record=3"):
        curves.curve_columns([3])
