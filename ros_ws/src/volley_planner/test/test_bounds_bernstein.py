"""Bernstein bounds of piecewise polynomials (eq. 25, Appendix B) and de Casteljau subdivision."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from volley_planner.bounds.bernstein import (
    PiecewisePolynomial,
    bernstein_bounds,
    bernstein_control_points,
    de_casteljau_split,
    power_to_bernstein_matrix,
    restrict_power_coeffs,
)

DEGREES = (1, 3, 5, 7)


def _random_pp(seed, degree, pieces=3, dim=2, scale=1.0):
    rng = np.random.default_rng(seed)
    bp = np.cumsum(np.r_[rng.uniform(-1, 1), rng.uniform(0.01, 0.3, pieces)])
    return PiecewisePolynomial(bp, scale * rng.normal(size=(pieces, degree + 1, dim)))


def _tol(b):
    return 1e-11 * (1.0 + b.mag)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    degree=st.sampled_from(DEGREES),
    subdivisions=st.integers(0, 2),
    scale=st.sampled_from([1e-3, 1.0, 1e3]),
)
def test_bounds_contain_dense_samples(seed, degree, subdivisions, scale):
    pp = _random_pp(seed, degree, scale=scale)
    bounds = pp.bounds((0, 1, 2), subdivisions)
    for j in range(len(pp.coeffs)):
        t = np.linspace(pp.breakpoints[j], pp.breakpoints[j + 1], 1001)
        for r, b in enumerate(bounds):
            v = pp(t, r, piece=j)
            assert np.all(b.lo[j] - _tol(b)[j] <= v) and np.all(v <= b.hi[j] + _tol(b)[j]), (degree, r)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), degree=st.sampled_from(DEGREES), a=st.floats(0, 1), w=st.floats(1e-9, 1))
def test_restricted_bounds_contain_samples_even_for_tiny_subintervals(seed, degree, a, w):
    """Superimposed grids contain arbitrarily short intervals: the bound on a sub-interval
    [s0, s1] of a piece must stay sound and finite however short it is."""
    pp = _random_pp(seed, degree, pieces=1)
    s0, s1 = a * (1 - w), a * (1 - w) + w
    h = pp.durations
    bounds = bernstein_bounds(pp.coeffs, h, (0, 1, 2), 0, np.array([s0]), np.array([s1]))
    t = pp.breakpoints[0] + h[0] * np.linspace(s0, s1, 201)
    for r, b in enumerate(bounds):
        v = pp(t, r, piece=0)
        assert np.all(np.isfinite(b.lo)) and np.all(np.isfinite(b.hi))
        assert np.all(b.lo[0] - _tol(b)[0] <= v) and np.all(v <= b.hi[0] + _tol(b)[0])
        # and not absurdly wide: within the whole piece's bound
        whole = pp.bounds((r,))[0]
        assert np.all(b.lo >= whole.lo - _tol(whole)) and np.all(b.hi <= whole.hi + _tol(whole))


@pytest.mark.parametrize("degree", DEGREES)
def test_subdivision_tightens_and_converges(degree):
    pp = _random_pp(7, degree, pieces=4)
    bounds = [pp.bounds((0, 1, 2), k) for k in range(6)]
    widths = [np.array([b.width for b in bk]) for bk in bounds]
    mags = np.array([b.mag for b in bounds[0]])
    for k in range(1, len(widths)):
        # never wider, up to the outward rounding of each halving
        assert np.all(widths[k] <= widths[k - 1] + 1e-10 * (1 + mags))
    # the limit is the true range, sampled densely
    for j in range(len(pp.coeffs)):
        t = np.linspace(pp.breakpoints[j], pp.breakpoints[j + 1], 20001)
        for r in range(min(degree, 2) + 1):
            v = pp(t, r, piece=j)
            rng = v.max(0) - v.min(0)
            assert np.all(widths[-1][r][j] <= rng * 1.01 + 1e-6 * (1 + np.abs(v).max()))


def test_paper_eq25_on_a_known_cubic():
    # p(s) = 1 + 2 s + 3 s^2 + 4 s^3 on [0, 1] over h = 0.5 s: p in [1, 10], p' in [2, 20] / h,
    # p'' in [6, 30] / h^2 (all extremes at the end points)
    b = bernstein_bounds(np.array([[[1.0], [2.0], [3.0], [4.0]]]), [0.5])
    np.testing.assert_allclose([b[0].lo[0, 0], b[0].hi[0, 0]], [1, 10], rtol=1e-12)
    np.testing.assert_allclose([b[1].lo[0, 0], b[1].hi[0, 0]], [4, 40], rtol=1e-12)
    np.testing.assert_allclose([b[2].lo[0, 0], b[2].hi[0, 0]], [24, 120], rtol=1e-12)


@pytest.mark.parametrize("degree", DEGREES)
def test_conversion_and_split_reproduce_the_polynomial(degree):
    rng = np.random.default_rng(degree)
    c = rng.normal(size=(degree + 1, 2))
    ctrl = bernstein_control_points(c[None])[0]
    s = np.linspace(0, 1, 101)
    from math import comb

    basis = np.stack([comb(degree, k) * (1 - s) ** (degree - k) * s**k for k in range(degree + 1)], -1)
    power = np.stack([s**k for k in range(degree + 1)], -1)
    np.testing.assert_allclose(basis @ ctrl, power @ c, atol=1e-12)
    # end points interpolate; P is lower triangular with unit first column
    np.testing.assert_allclose(ctrl[0], c[0])
    np.testing.assert_allclose(ctrl[-1], c.sum(0), atol=1e-12)
    assert np.allclose(power_to_bernstein_matrix(degree)[:, 0], 1.0)
    left, right = de_casteljau_split(ctrl, 0.3)
    np.testing.assert_allclose(basis @ left, power @ restrict_power_coeffs(c[None], [0.0], [0.3])[0], atol=1e-12)
    np.testing.assert_allclose(basis @ right, power @ restrict_power_coeffs(c[None], [0.3], [1.0])[0], atol=1e-12)


def test_constructors_match_their_sources():
    from scipy.interpolate import CubicSpline

    t = np.array([0.0, 0.3, 0.7, 1.0])
    y = np.array([[0.0, 1.0], [1.0, 0.0], [3.0, 2.0], [1.0, 1.0]])
    cs = CubicSpline(t, y)
    pp = PiecewisePolynomial.from_ppoly(cs)
    s = np.linspace(0, 1, 333)
    for r in range(3):
        np.testing.assert_allclose(pp(s, r), cs(s, r), atol=1e-9)
    h = PiecewisePolynomial.hermite(t, y, 2 * y, -y)
    for r, v in enumerate((y, 2 * y, -y)):
        np.testing.assert_allclose(h(t, r), v, atol=1e-9)
    fine = pp.restricted(np.linspace(0, 1, 9))
    np.testing.assert_allclose(fine(s, 2), pp(s, 2), atol=1e-9)
    summed = pp + h
    np.testing.assert_allclose(summed(s, 1), pp(s, 1) + h(s, 1), atol=1e-9)
