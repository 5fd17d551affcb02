"""Tests for objectives/envs/morphology/geometry.py: the morphology vector, names and ranges."""

from __future__ import annotations

import numpy as np
import pytest

from objectives.envs.morphology.geometry import (
    MORPHOLOGY_BOUNDS,
    MORPHOLOGY_NAMES,
    capsule_volume,
    validate_morphology,
)


def test_morphology_names_and_ranges() -> None:
    assert len(MORPHOLOGY_NAMES) == 12 and len(set(MORPHOLOGY_NAMES)) == 12
    for name in MORPHOLOGY_NAMES:
        expected = (0.3, 2.0) if name.endswith("_length") else (0.5, 1.5)
        assert MORPHOLOGY_BOUNDS[name] == expected


def test_wrong_shape_morphology_raises() -> None:
    with pytest.raises(ValueError, match="morphology"):
        validate_morphology(np.ones(11))


def test_validate_names_the_number_out_of_range() -> None:
    x = np.ones(12)
    x[MORPHOLOGY_NAMES.index("foot_radius")] = 0.4
    with pytest.raises(ValueError, match="foot_radius"):
        validate_morphology(x)
    assert validate_morphology(np.ones(12)).dtype == float


def test_capsule_volume_is_cylinder_plus_sphere() -> None:
    assert capsule_volume(0.1, 0.5) == pytest.approx(np.pi * 0.01 * 0.5 + 4 / 3 * np.pi * 0.001)
