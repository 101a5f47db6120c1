"""Vectorised interval arithmetic: every operation encloses random point evaluations."""

from fractions import Fraction

import numpy as np
from hypothesis import given, settings, strategies as st

from volley_planner.bounds import intervals as ia
from volley_planner.bounds.intervals import Interval

N = 64


def _random_interval(rng, n=N, scale=10.0, shape=None):
    shape = (n,) if shape is None else shape
    c = rng.uniform(-scale, scale, shape)
    r = rng.uniform(0, scale, shape) * rng.choice([0.0, 1e-9, 1e-3, 1.0], shape)
    return Interval(c - r, c + r)


def _points(rng, x: Interval, k=50):
    """k points inside each interval (the first two: the end points themselves)."""
    u = rng.uniform(0, 1, (k,) + x.shape)
    p = np.clip(x.lo + u * (x.hi - x.lo), x.lo, x.hi)
    if k >= 2:
        p[0], p[1] = x.lo, x.hi
    return p


def _encloses(iv: Interval, values):
    values = np.asarray(values)
    return np.all((iv.lo <= values) & (values <= iv.hi))


seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(seed=seeds)
def test_arithmetic_encloses_point_evaluations(seed):
    rng = np.random.default_rng(seed)
    a, b = _random_interval(rng), _random_interval(rng)
    pa, pb = _points(rng, a), _points(rng, b)
    c = rng.uniform(-3, 3, N)
    assert _encloses(a + b, pa + pb)
    assert _encloses(a - b, pa - pb)
    assert _encloses(a * b, pa * pb)
    assert _encloses(a * c, pa * c) and _encloses(a * 2.5, pa * 2.5) and _encloses(a * -0.3, pa * -0.3)
    assert _encloses(c - a, c - pa) and _encloses(a + c, pa + c)
    assert _encloses(a.sqr(), pa * pa)
    assert _encloses(-a, -pa)
    ok = (b.lo > 0) | (b.hi < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = a / b
        assert np.all(((q.lo <= pa / pb) & (pa / pb <= q.hi))[:, ok])
        assert np.all(np.isinf(q.lo[~ok]) | np.isnan(q.lo[~ok]) | ~np.isfinite(q.hi[~ok]))
    assert _encloses(a / 3.0, pa / 3.0)


@settings(max_examples=60, deadline=None)
@given(seed=seeds)
def test_elementary_functions_enclose_point_evaluations(seed):
    rng = np.random.default_rng(seed)
    a = _random_interval(rng, scale=8.0)
    pa = _points(rng, a, 200)
    assert _encloses(ia.cos(a), np.cos(pa))
    assert _encloses(ia.sin(a), np.sin(pa))
    c, s = ia.cos_sin(a)
    assert _encloses(c, np.cos(pa)) and _encloses(s, np.sin(pa))
    u = Interval(np.clip(a.lo / 8, -1, 1), np.clip(a.hi / 8, -1, 1))
    assert _encloses(ia.arccos(u), np.arccos(_points(rng, u, 200)))
    y, x = _random_interval(rng, scale=2.0), _random_interval(rng, scale=2.0)
    py, px = _points(rng, y, 200), _points(rng, x, 200)
    at = ia.atan2(y, x)
    assert _encloses(at, np.arctan2(py, px))
    pos = Interval(np.abs(a.lo), np.abs(a.lo) + a.width)
    assert _encloses(ia.sqrt(pos), np.sqrt(_points(rng, pos, 100)))


def test_cos_of_wide_and_degenerate_intervals():
    x = Interval([0.0, -0.1, np.pi - 1e-3, 1.0, 3.0], [7.0, 0.1, np.pi + 1e-3, 1.0, 3.0 + 2 * np.pi])
    c = ia.cos(x)
    assert c.hi[0] == 1.0 and c.lo[0] == -1.0
    assert c.hi[1] == 1.0 and c.lo[1] > 0.99
    assert c.lo[2] == -1.0
    assert c.lo[3] <= np.cos(1.0) <= c.hi[3] and c.width[3] < 1e-14
    assert c.lo[4] == -1.0 and c.hi[4] == 1.0


@settings(max_examples=40, deadline=None)
@given(seed=seeds)
def test_matrix_products_and_sums_enclose(seed):
    rng = np.random.default_rng(seed)
    a = _random_interval(rng, shape=(8, 3, 3))
    x = _random_interval(rng, shape=(8, 3))
    pm = rng.normal(size=(5, 3))
    big = _random_interval(rng, shape=(8, 9))
    for _ in range(30):
        pa, px, pb = _points(rng, a, 1)[0], _points(rng, x, 1)[0], _points(rng, big, 1)[0]
        assert _encloses(ia.matvec(a, x), np.einsum("kij,kj->ki", pa, px))
        assert _encloses(ia.point_matvec(pm, x), px @ pm.T)
        assert _encloses(ia.matmul(a, a), pa @ pa)
        assert _encloses(x.sum(-1), px.sum(-1)) and _encloses(big.sum(-1), pb.sum(-1))
        assert _encloses(a.sum(axis=1), pa.sum(axis=1))


def test_outward_rounding_encloses_exact_results():
    # 0.1 + 0.2 and 0.1 * 3 in exact rational arithmetic of the float inputs
    a, b = Interval(0.1), Interval(0.2)
    s = a + b
    exact = Fraction(0.1) + Fraction(0.2)
    assert Fraction(float(s.lo)) <= exact <= Fraction(float(s.hi))
    p = a * 3.0
    assert Fraction(float(p.lo)) <= Fraction(0.1) * 3 <= Fraction(float(p.hi))
    r = Interval(3.0).reciprocal()
    assert Fraction(float(r.lo)) <= Fraction(1, 3) <= Fraction(float(r.hi))
    terms = np.array([1e16, 1.0, -1e16, 1.0, 1e-3])
    t = Interval(terms).sum()
    exact = sum(Fraction(float(v)) for v in terms)
    assert Fraction(float(t.lo)) <= exact <= Fraction(float(t.hi))


@settings(max_examples=40, deadline=None)
@given(seed=seeds, width=st.sampled_from([1e-6, 1e-3, 1e-2, 1e-1]))
def test_rohn_eigenvalue_enclosure_contains_member_eigenvalues(seed, width):
    rng = np.random.default_rng(seed)
    b = rng.normal(size=(16, 3, 3))
    c = b @ np.swapaxes(b, -1, -2) + np.diag([1.0, 0.1, 0.01])
    r = width * np.abs(rng.normal(size=(16, 3, 3)))
    r = 0.5 * (r + np.swapaxes(r, -1, -2))
    m = Interval(c - r, c + r)
    plain = ia.rohn_eigenvalue_bounds(m, scaled=False)
    lam = ia.rohn_eigenvalue_bounds(m)
    assert np.all(lam.lo >= plain.lo - 1e-12)  # scaling never loses
    for _ in range(40):
        e = rng.uniform(-1, 1, (16, 3, 3)) * r
        e = 0.5 * (e + np.swapaxes(e, -1, -2))
        ev = np.linalg.eigvalsh(c + e)
        assert np.all(lam.lo <= ev[:, 0] + 1e-12) and np.all(ev[:, 2] <= lam.hi + 1e-12)
    vals, err, _ = ia.symmetric_eigenvalues_3x3(c)
    np.testing.assert_allclose(vals, np.linalg.eigvalsh(c), atol=1e-9)
    assert np.all(np.abs(vals - np.linalg.eigvalsh(c)) <= err[:, None] + 1e-14)
