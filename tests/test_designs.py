import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.errors import InvalidDesign
from coadapt_lab.robots.designs import DesignSpace

SPACE = DesignSpace.for_robot("daisy")


def designs():
    return st.tuples(*[st.floats(p.low, p.high, allow_nan=False) for p in SPACE.parameters]).map(
        SPACE.validate
    )


def test_daisy_space_has_nine_mirrored_parameters_with_the_papers_bounds():
    assert SPACE.dim == 9
    lengths = [p for p in SPACE.parameters if p.unit == "m"]
    offsets = [p for p in SPACE.parameters if p.unit == "rad"]
    assert [(p.low, p.high) for p in lengths] == [(0.12, 0.5)] * 6
    assert [(p.low, p.high) for p in offsets] == [(-0.2, 0.2)] * 3
    assert SPACE.original().values == (0.325,) * 6 + (0.0,) * 3


@given(designs())
def test_design_json_round_trip(design):
    assert SPACE.from_json(design.to_json()) == design


@given(designs())
def test_unit_scaling_round_trips_and_lands_in_minus_one_one(design):
    scaled = SPACE.to_unit(design.vector)
    assert np.all(scaled >= -1 - 1e-12) and np.all(scaled <= 1 + 1e-12)
    np.testing.assert_allclose(SPACE.from_unit(scaled), design.vector, atol=1e-12)


@given(designs())
def test_legs_of_a_pair_are_mirror_equal(design):
    settings = design.settings()
    assert len(settings) == 18  # 6 legs x (upper length, lower length, base offset)
    for left, right in (("leg1", "leg2"), ("leg3", "leg4"), ("leg5", "leg6")):
        for target in (("upper", "length"), ("lower", "length"), ("base", "offset")):
            assert (
                settings[(f"{left}/{target[0]}", target[1])] == settings[(f"{right}/{target[0]}", target[1])]
            )
    assert settings[("leg1/upper", "length")] == design.as_dict()["front_upper"]
    assert settings[("leg6/base", "offset")] == design.as_dict()["rear_base_offset"]


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=25)
def test_seeded_samples_are_in_bounds_and_repeatable(seed):
    a = SPACE.sample(np.random.default_rng(seed), 16)
    b = SPACE.sample(np.random.default_rng(seed), 16)
    assert np.array_equal(a, b)
    assert np.all(a >= SPACE.low) and np.all(a <= SPACE.high)


@given(st.integers(0, 8), st.sampled_from([-1.0, 1.0]), st.floats(1e-6, 10.0))
def test_out_of_bounds_names_parameter_value_and_bounds(index, direction, excess):
    values = list(SPACE.original().values)
    p = SPACE.parameters[index]
    values[index] = (p.high + excess) if direction > 0 else (p.low - excess)
    with pytest.raises(InvalidDesign) as info:
        SPACE.validate(values)
    message = str(info.value)
    assert p.name in message and f"[{p.low:g}, {p.high:g}]" in message


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_rejected(bad):
    values = list(SPACE.original().values)
    values[2] = bad
    with pytest.raises(InvalidDesign, match="middle_upper"):
        SPACE.validate(values)


@pytest.mark.parametrize("n", [0, 8, 10])
def test_wrong_length_is_rejected(n):
    with pytest.raises(InvalidDesign, match="9 values"):
        SPACE.validate([0.3] * n)


def test_unknown_name_is_rejected():
    with pytest.raises(InvalidDesign, match="unknown design parameter 'tail'"):
        SPACE.from_mapping({"tail": 0.2}, base=SPACE.original())


def test_display_uses_millimetres_and_degrees():
    shown = dict(
        SPACE.from_mapping({"front_upper": 0.4, "rear_base_offset": 0.1}, base=SPACE.original()).display()
    )
    assert shown["front_upper"] == "400.0 mm"
    assert shown["rear_base_offset"] == f"{math.degrees(0.1):+.2f}°"


def test_json_that_is_not_an_object_is_rejected():
    with pytest.raises(InvalidDesign):
        SPACE.from_json(json.dumps([0.3] * 9))
