"""The feasibility ``bounds`` JSON (volley_common.feasibility.encode through
volley_common.float_json): the text json.dumps writes, valid JSON, decoded to the very arrays."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from volley_common import feasibility as F
from volley_common import float_json

EDGES = [
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    1e-10,
    np.nextafter(1e-10, 0),
    1e16,
    np.nextafter(1e16, 0),
    1e-4,
    np.nextafter(1e-4, 0),
    0.1,
    0.3,
    1 / 3,
    2.0**52,
    2.0**53,
    2.0**-30,
    9007199254740993.0,
    123456789012345678.0,
    1.5,
    100.0,
    1e22,
    1e-5,
]


def reference(b: F.CertifiedBounds) -> str:
    """The encoding before the compiled formatter: json.dumps of nested lists."""
    out = {k: np.asarray(getattr(b, k)).tolist() for k in ("t", "lo", "hi", "e", "ed") if getattr(b, k) is not None}
    return json.dumps(out)


def bounds(rng, k: int, special=()) -> F.CertifiedBounds:
    t = np.cumsum(rng.uniform(1e-4, 0.01, k + 1)) + rng.uniform(0, 1e4)
    scale = 10.0 ** rng.uniform(-12, 18, (k, 3))
    lo = -rng.uniform(0, 1, (k, 3)) * scale
    hi = lo + rng.uniform(0, 1, (k, 3)) * scale
    e, ed = np.abs(rng.standard_normal((k, 3))) * 1e-3, np.abs(rng.standard_normal((k, 3)))
    flat = lo.reshape(-1)
    flat[: len(special)] = np.asarray(special, float)[: flat.size]
    return F.CertifiedBounds(t, lo, np.maximum(hi, lo), e, ed)


def record(b: F.CertifiedBounds) -> F.FeasibilityRecord:
    return F.FeasibilityRecord(
        "1",
        F.Verdict.EXECUTE,
        motion_id="m",
        compute_time_ms=1.0,
        t_request=0.0,
        t_start=0.0,
        t_hit=0.1,
        t_final=0.2,
        bounds=b,
        min_margin=[1.0, 2.0, 3.0],
    )


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("k", [1, 2, 241, 350])
def test_text_is_json_dumps_and_decodes_to_the_same_arrays(seed, k):
    rng = np.random.default_rng(seed)
    b = bounds(rng, k, special=EDGES if seed % 2 else ())
    values = dict(F.encode(record(b)))
    assert values["bounds"] == reference(b)
    assert json.loads(values["bounds"]).keys() == {"t", "lo", "hi", "e", "ed"}
    back = F.decode(values).bounds
    for name in ("t", "lo", "hi", "e", "ed"):
        np.testing.assert_array_equal(getattr(back, name).view(np.uint64), getattr(b, name).view(np.uint64))


def test_nan_and_inf_as_json_dumps_writes_them():
    rng = np.random.default_rng(9)
    b = bounds(rng, 4)
    b.lo[0] = [-np.inf, -1e300, -np.inf]
    b.hi[1] = [np.inf, np.inf, 1e300]
    text = F.bounds_json(b)
    assert text == reference(b) and "-Infinity" in text
    back = F.decode(dict(F.encode(record(b)))).bounds
    np.testing.assert_array_equal(back.lo, b.lo)
    np.testing.assert_array_equal(back.hi, b.hi)
    b.e[2, 1] = np.nan  # written as json.dumps does; decode refuses it, as before
    values = dict(F.encode(record(b)))
    assert values["bounds"] == reference(b) and np.isnan(json.loads(values["bounds"])["e"][2][1])
    with pytest.raises(F.FeasibilityError, match="bounds.e"):
        F.decode(values)


def test_without_tracking_error_bounds_and_other_dtypes_and_shapes():
    b = F.CertifiedBounds(np.array([0, 1, 2]), np.float32([[-1.5, -2.25, 0.1]] * 2), np.ones((2, 3)))
    assert F.bounds_json(b) == reference(b)  # int edges stay ints, float32 as its double's repr
    odd = F.CertifiedBounds(np.zeros(0), np.zeros((0, 3)), np.zeros((2, 0)), np.zeros((1, 2, 3)))
    assert F.bounds_json(odd) == reference(odd)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=2, min_side=1, max_side=40), elements=finite))
def test_any_finite_array_round_trips_with_the_text_of_json_dumps(a):
    text = float_json.dumps_arrays([a])[0]
    assert text == json.dumps(a.tolist())
    back = np.asarray(json.loads(text), float)
    np.testing.assert_array_equal(back.view(np.uint64), a.view(np.uint64))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.integers(0, 2**64 - 1), min_size=1, max_size=200))
def test_any_bit_pattern_prints_as_json_dumps(bits):
    a = np.array(bits, np.uint64).view(np.float64)
    assert float_json.dumps_arrays([a])[0] == json.dumps(a.tolist())


def test_many_random_values_in_the_compiled_range():
    rng = np.random.default_rng(11)
    for a in (
        10.0 ** rng.uniform(-10.5, 16.5, 50_000) * rng.choice([-1.0, 1.0], 50_000),
        np.nextafter(np.round(rng.uniform(-1e3, 1e3, 50_000), 4), np.inf),
        2.0 ** np.arange(-40, 54, dtype=float),
    ):
        assert float_json.dumps_arrays([a])[0] == json.dumps(a.tolist())


def test_warm_up_runs_the_kernel():
    assert float_json.warm_up() == 1
