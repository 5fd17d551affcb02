"""Tests for optuna_cmfbo.search_space: distributions <-> columns of [0, 1]^d and z."""

from __future__ import annotations

import math

import numpy as np
import pytest
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)

from optuna_cmfbo.search_space import SearchSpace

DISTRIBUTIONS: list[BaseDistribution] = [
    FloatDistribution(-2.0, 3.0),
    FloatDistribution(1e-5, 1e-1, log=True),
    FloatDistribution(-1.0, 1.0, step=0.1),
    IntDistribution(0, 10),
    IntDistribution(1, 1000, log=True),
    IntDistribution(3, 11, step=2),
    CategoricalDistribution(["a", "b", None, 3]),
]


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
def test_round_trip_of_random_points_stays_inside_and_is_stable(dist: BaseDistribution) -> None:
    space = SearchSpace({"p": dist}, fidelity_param=None)
    rng = np.random.default_rng(0)
    for u in rng.uniform(-0.2, 1.2, size=(200, space.dim)):
        value = space.decode_x(u)["p"]
        assert dist._contains(dist.to_internal_repr(value))
        x = space.encode_x({"p": value})
        assert np.all((x >= 0.0) & (x <= 1.0))
        assert space.decode_x(x)["p"] == value  # decode(encode(v)) == v


def test_python_types_not_numpy() -> None:
    space = SearchSpace(
        {"f": DISTRIBUTIONS[0], "i": DISTRIBUTIONS[3], "c": CategoricalDistribution([1, 2])},
        fidelity_param=None,
    )
    params = space.decode_x(np.full(space.dim, 0.7))
    assert type(params["f"]) is float
    assert type(params["i"]) is int
    assert type(params["c"]) is int


def test_linear_and_log_float_columns() -> None:
    space = SearchSpace(
        {"a": FloatDistribution(-2.0, 3.0), "b": FloatDistribution(1e-4, 1e-2, log=True)},
        fidelity_param=None,
    )
    x = space.encode_x({"a": 0.5, "b": 1e-3})
    np.testing.assert_allclose(x, [0.5, 0.5])
    params = space.decode_x(np.array([1.0, 0.0]))
    assert params["a"] == pytest.approx(3.0)
    assert params["b"] == pytest.approx(1e-4)


def test_every_integer_gets_an_equal_cell() -> None:
    space = SearchSpace({"i": IntDistribution(0, 4)}, fidelity_param=None)
    counts = np.bincount(
        [space.decode_x(np.array([u]))["i"] for u in np.linspace(0.0, 1.0, 5001)], minlength=5
    )
    assert counts.min() > 0.19 * counts.sum()  # 5 cells of about 20% each


def test_step_grid_is_respected() -> None:
    dist = FloatDistribution(-1.0, 1.0, step=0.25)
    space = SearchSpace({"s": dist}, fidelity_param=None)
    for u in np.linspace(0.0, 1.0, 101):
        v = space.decode_x(np.array([u]))["s"]
        assert (v + 1.0) / 0.25 == pytest.approx(round((v + 1.0) / 0.25))


def test_categorical_is_one_hot_and_decodes_by_argmax() -> None:
    space = SearchSpace(
        {"x": FloatDistribution(0, 1), "c": CategoricalDistribution(["r", "g", "b"])},
        fidelity_param=None,
    )
    assert space.dim == 4
    np.testing.assert_array_equal(space.categorical_columns, [False, True, True, True])
    np.testing.assert_allclose(space.encode_x({"x": 0.25, "c": "g"}), [0.25, 0, 1, 0])
    assert space.decode_x(np.array([0.0, 0.2, 0.3, 0.9]))["c"] == "b"


def test_single_valued_distributions_are_kept_without_a_column() -> None:
    space = SearchSpace(
        {
            "x": FloatDistribution(0, 1),
            "one_f": FloatDistribution(2.0, 2.0),
            "one_i": IntDistribution(5, 5),
            "one_c": CategoricalDistribution(["only"]),
        },
        fidelity_param=None,
    )
    assert space.dim == 1
    params = space.decode_x(np.array([0.3]))
    assert params == {"x": pytest.approx(0.3), "one_f": 2.0, "one_i": 5, "one_c": "only"}


def test_fidelity_maps_any_range_exactly_to_unit_interval() -> None:
    space = SearchSpace(
        {"x": FloatDistribution(0, 1), "level": FloatDistribution(10.0, 30.0)},
        fidelity_param="level",
    )
    assert space.has_fidelity and space.dim == 1
    assert space.param_names == ["x", "level"]
    assert space.encode_fidelity(10.0) == 0.0
    assert space.encode_fidelity(30.0) == 1.0
    assert space.encode_fidelity(15.0) == pytest.approx(0.25)
    assert space.decode_fidelity(0.0) == 10.0
    assert space.decode_fidelity(1.0) == 30.0
    X, z = space.encode([{"x": 0.5, "level": 20.0}, {"x": 1.0, "level": 30.0}])
    np.testing.assert_allclose(X, [[0.5], [1.0]])
    assert z is not None
    np.testing.assert_allclose(z, [0.5, 1.0])
    params = space.decode(np.array([0.5]), 0.5)
    assert params == {"x": pytest.approx(0.5), "level": pytest.approx(20.0)}


def test_int_and_log_fidelity() -> None:
    space = SearchSpace({"n": IntDistribution(100, 1100, step=100)}, fidelity_param="n")
    assert space.decode_fidelity(0.0) == 100
    assert space.decode_fidelity(1.0) == 1100
    assert space.decode_fidelity(0.52) == 600
    log_space = SearchSpace({"n": FloatDistribution(1.0, 100.0, log=True)}, fidelity_param="n")
    assert log_space.encode_fidelity(10.0) == pytest.approx(0.5)
    assert log_space.decode_fidelity(0.5) == pytest.approx(10.0)


def test_missing_fidelity_param_gives_single_fidelity_space() -> None:
    space = SearchSpace({"x": FloatDistribution(0, 1)}, fidelity_param="z")
    assert not space.has_fidelity
    X, z = space.encode([{"x": 0.1}])
    assert z is None and X.shape == (1, 1)
    with pytest.raises(ValueError, match="no fidelity"):
        space.encode_fidelity(0.5)


@pytest.mark.parametrize(
    "dist",
    [FloatDistribution(1.0, 1.0), IntDistribution(3, 3), CategoricalDistribution([0.0, 1.0])],
)
def test_bad_fidelity_distribution_is_an_error(dist: BaseDistribution) -> None:
    with pytest.raises(ValueError, match="z"):
        SearchSpace({"z": dist, "x": FloatDistribution(0, 1)}, fidelity_param="z")


def test_sample_x_is_uniform_and_snapped() -> None:
    space = SearchSpace(
        {"i": IntDistribution(0, 3), "c": CategoricalDistribution([1, 2])}, fidelity_param=None
    )
    X = space.sample_x(400, np.random.default_rng(1))
    assert X.shape == (400, 3)
    values = [space.decode_x(x)["i"] for x in X]
    np.testing.assert_allclose(space.encode_x(space.decode_x(X[0])), X[0])
    assert set(values) == {0, 1, 2, 3}
    assert np.all(X[:, 1:].sum(axis=1) == 1.0)  # one-hot rows


def test_log_int_bounds_cover_low_and_high() -> None:
    space = SearchSpace({"b": IntDistribution(32, 1024, log=True)}, fidelity_param=None)
    assert space.decode_x(np.array([0.0]))["b"] == 32
    assert space.decode_x(np.array([1.0]))["b"] == 1024
    mid = space.decode_x(np.array([0.5]))["b"]
    assert mid == pytest.approx(math.sqrt(31.5 * 1024.5), abs=1)
