"""Compiled kinematic bounds (eqs. 19, 22-26; bounds/kinematic_kernels.py) against the numpy
reference: (a) the compiled enclosures contain the true values sampled inside the boxes and
intervals, (b) they are never looser than numpy's by more than 1e-9 * max(1, |end point|),
(c) the same validity and finite-ness, and every kernel is compiled for one signature."""

from fractions import Fraction
from math import perm

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from volley_description import load_cell
from volley_common import kernels
from volley_planner.bounds import kinematic_kernels as kk
from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.bounds.bounds_validation import jacobian, joint_motion, paper_like_motion, random_example_motion
from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import (
    OriginalBounds,
    TaskBounds,
    joint_space_bounds,
    kinematic_bounds,
    piecewise_bounds_on_grid,
    superimposed_grid,
    task_space_bounds,
)

FIELDS = ("x", "xd", "xdd", "q", "qd", "qdd", "theta", "omega")
TOL = 1e-9
KERNELS = (kk.restricted_kernel, kk.task_sum_kernel, kk.joint_kernel)


@pytest.fixture(scope="module")
def arm():
    return load_cell().kinematics()


def _assert_not_looser(ref: Interval, got: Interval, name: str = ""):
    """Same finite-ness; where finite, ``got`` within ``ref`` + TOL * max(1, |ref|)."""
    for r, g in ((ref.lo, got.lo), (ref.hi, got.hi)):
        np.testing.assert_array_equal(np.isfinite(r), np.isfinite(g), err_msg=f"{name}: finite-ness")
    fin = np.isfinite(ref.lo) & np.isfinite(ref.hi)
    lo_ok = got.lo[fin] >= ref.lo[fin] - TOL * np.maximum(1.0, np.abs(ref.lo[fin]))
    hi_ok = got.hi[fin] <= ref.hi[fin] + TOL * np.maximum(1.0, np.abs(ref.hi[fin]))
    assert lo_ok.all() and hi_ok.all(), f"{name}: compiled looser than numpy"


def _assert_contains(b: Interval, v: np.ndarray, name: str):
    tol = 1e-9 * (1.0 + np.abs(v))
    fin = np.isfinite(b.lo) & np.isfinite(b.hi)
    assert np.all((b.lo - tol <= v)[fin]) and np.all((v <= b.hi + tol)[fin]), name


def _both(f, *args, **kw):
    with kernels.use("numpy"), np.errstate(invalid="ignore"):  # NaN where numpy makes it
        ref = f(*args, **kw)
    with kernels.use("compiled"):
        got = f(*args, **kw)
    return ref, got


def _motion_case(seed, degree, mode, subdivisions, offset):
    motion = random_example_motion(np.random.default_rng(seed), degree, offset)
    ob = OriginalBounds.precompute(motion.original, subdivisions)
    return motion, (ob, motion.spline), dict(extra_grids=[motion.deformation_grid], original_mode=mode)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    degree=st.sampled_from([3, 5, 7]),
    mode=st.sampled_from(["precomputed", "restrict"]),
    subdivisions=st.integers(0, 2),
    offset=st.sampled_from([0.0, 0.01]),
)
def test_compiled_kinematic_bounds_not_looser_and_same_validity(arm, seed, degree, mode, subdivisions, offset):
    _, args, kw = _motion_case(seed, degree, mode, subdivisions, offset)
    ref, got = _both(kinematic_bounds, arm, *args, **kw)
    np.testing.assert_array_equal(ref.valid, got.valid)
    np.testing.assert_array_equal(ref.grid.times, got.grid.times)
    for name in FIELDS:
        _assert_not_looser(getattr(ref, name), getattr(got, name), name)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    degree=st.sampled_from([3, 5, 7]),
    mode=st.sampled_from(["precomputed", "restrict"]),
    offset=st.sampled_from([0.0, 0.01]),
)
def test_compiled_kinematic_bounds_contain_dense_samples(arm, seed, degree, mode, offset):
    motion, args, kw = _motion_case(seed, degree, mode, 2, offset)
    with kernels.use("compiled"):
        kb = kinematic_bounds(arm, *args, **kw)
    assume(kb.valid.all())
    t = np.unique(np.r_[np.linspace(kb.grid.times[0], kb.grid.times[-1], 1501), kb.grid.times])
    x, xd, xdd = (motion.deformed(t, r) for r in (0, 1, 2))
    q, qd, qdd = joint_motion(arm, x, xd, xdd)
    k = kb.grid.interval_of(t)
    for name, v in (("x", x), ("xd", xd), ("xdd", xdd), ("q", q), ("qd", qd), ("qdd", qdd)):
        _assert_contains(getattr(kb, name)[k], v, name)
    _assert_contains(kb.theta[k], np.cumsum(q, axis=-1), "theta")
    _assert_contains(kb.omega[k], np.cumsum(qd, axis=-1), "omega")


def _random_task_boxes(arm, rng, n):
    """Boxes around reachable task states (and a few out of reach), of radii from 1e-7 to
    0.3: small ones well inside the workspace, large ones across its edge or the
    singularity sin q2 = 0."""
    q = np.stack([rng.uniform(-np.pi, np.pi, n), arm.elbow_sign * rng.uniform(0.05, 3.0, n), rng.uniform(-2, 2, n)], 1)
    c = np.array([arm.forward(qi) for qi in q])
    c[: n // 8, :2] *= 3.0  # out of reach
    r = 10.0 ** rng.uniform(-7, -0.5, (n, 1)) * rng.uniform(0.2, 1.0, (n, 3))
    v = rng.normal(0, 2, (n, 3))
    a = rng.normal(0, 20, (n, 3))
    rv = np.abs(v) * rng.uniform(0, 0.3, (n, 3))
    ra = np.abs(a) * rng.uniform(0, 0.3, (n, 3))
    return TaskBounds(Interval(c - r, c + r), Interval(v - rv, v + rv), Interval(a - ra, a + ra))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_compiled_joint_space_not_looser_and_same_finiteness(arm, seed, n):
    task = _random_task_boxes(arm, np.random.default_rng(seed), n)
    ref, got = _both(joint_space_bounds, arm.l, arm.elbow_sign, task)
    for name, r, g in zip(FIELDS[3:], ref, got):
        _assert_not_looser(r, g, name)


def _samples_in(box: Interval, rng, m):
    u = rng.uniform(0, 1, (m,) + box.shape)
    u[: 2 ** box.shape[-1]] = np.array(np.meshgrid(*[[0, 1]] * box.shape[-1])).reshape(box.shape[-1], -1).T[:, None]
    return box.lo + u * (box.hi - box.lo)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_compiled_joint_space_contains_sampled_point_motion(arm, seed):
    rng = np.random.default_rng(seed)
    task = _random_task_boxes(arm, rng, 12)
    with kernels.use("compiled"):
        q_b, qd_b, qdd_b, th_b, om_b = joint_space_bounds(arm.l, arm.elbow_sign, task)
    xs, vs, accs = (_samples_in(b, rng, 64).reshape(-1, 3) for b in (task.x, task.xd, task.xdd))
    box = np.tile(np.arange(12), 64)
    l1, l2, l3 = arm.l
    w = xs[:, :2] - l3 * np.stack([np.cos(xs[:, 2]), np.sin(xs[:, 2])], 1)
    c2 = ((w * w).sum(1) - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    # the interval IK (numpy's as well) is an enclosure of one continuous branch of q: not
    # over boxes whose wrist point straddles atan2's cut (the negative x axis), where the
    # point IK jumps by 2 pi; those boxes are compared with numpy only (test above)
    left = w[:, 0] < 0
    below = np.bincount(box[left & (w[:, 1] < 0)], minlength=12) > 0
    cut = below & (np.bincount(box[left & (w[:, 1] >= 0)], minlength=12) > 0)
    keep = (np.abs(c2) <= 1.0) & ~cut[box]
    q, qd, qdd = joint_motion(arm, xs[keep], vs[keep], accs[keep])
    ok = np.abs(np.linalg.det(jacobian(arm, q))) > 1e-9  # J^-1 exists at the sample
    k = box[keep][ok]
    for name, b, v in (("q", q_b, q), ("qd", qd_b, qd), ("qdd", qdd_b, qdd)):
        _assert_contains(b[k], v[ok], name)
    _assert_contains(th_b[k], np.cumsum(q[ok], axis=-1), "theta")
    _assert_contains(om_b[k], np.cumsum(qd[ok], axis=-1), "omega")


def _random_pieces(rng, degree, n_pieces):
    bp = np.cumsum(np.r_[rng.uniform(0, 1), rng.uniform(0.01, 0.5, n_pieces)])
    return PiecewisePolynomial(bp, rng.normal(0, 1, (n_pieces, degree + 1, 3)) * 10.0 ** rng.uniform(-3, 1))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), degree=st.integers(2, 7), n_pieces=st.integers(1, 6))
def test_restricted_kernel_contains_and_is_not_looser(seed, degree, n_pieces):
    rng = np.random.default_rng(seed)
    pp = _random_pieces(rng, degree, n_pieces)
    extra = rng.uniform(pp.breakpoints[0], pp.breakpoints[-1], int(rng.integers(0, 30)))
    tiny = pp.breakpoints[1:-1] + 1e-12  # very short intervals next to breakpoints
    grid = superimposed_grid(pp.breakpoints, pp.breakpoints, extra, tiny)
    got = kk.restricted_bounds(pp, grid.times, grid.deformation_index)
    i = grid.deformation_index
    ref = piecewise_bounds_on_grid(pp, grid.times, i)  # the numpy path of the same windows
    for r, name, iv in zip(range(3), ("x", "xd", "xdd"), (ref.x, ref.xd, ref.xdd)):
        _assert_not_looser(iv, Interval(got[r, 0], got[r, 1]), name)
    t = rng.uniform(grid.times[:-1, None], grid.times[1:, None], (grid.n_intervals, 16))
    t = np.concatenate([grid.times[:-1, None], t, grid.times[1:, None]], 1)
    k = np.repeat(np.arange(grid.n_intervals), t.shape[1])
    for r in range(3):
        v = pp(t.ravel(), r, piece=i[k])
        _assert_contains(Interval(got[r, 0][k], got[r, 1][k]), v, f"order {r}")


def test_other_arguments_take_the_numpy_path(arm):
    """Subdivisions, a degree below 2 or an interval-wise offset: the task bounds are the
    numpy ones bit for bit (the joint-space part is compiled whatever the task bounds)."""
    motion = random_example_motion(np.random.default_rng(3), 1, 0.0)
    ob = OriginalBounds.precompute(motion.original, 0)
    grid = superimposed_grid(ob.trajectory.breakpoints, motion.spline.breakpoints, motion.deformation_grid)
    m5 = paper_like_motion()
    ob5 = OriginalBounds.precompute(m5.original, 0)
    g5 = superimposed_grid(ob5.trajectory.breakpoints, m5.spline.breakpoints, m5.deformation_grid)
    cases = [
        (grid, ob, motion.spline, None, "precomputed", 0),  # x_s linear
        (g5, ob5, m5.spline, None, "restrict", 1),
        (g5, ob5, m5.spline, np.full((g5.n_intervals, 3), 0.01), "precomputed", 0),
    ]
    for case in cases:
        assert not kk.supports_task_space(case[1], case[2], case[3], case[4], case[5])
        ref, got = _both(task_space_bounds, *case)
        for name in ("x", "xd", "xdd"):
            np.testing.assert_array_equal(getattr(ref, name).lo, getattr(got, name).lo)
            np.testing.assert_array_equal(getattr(ref, name).hi, getattr(got, name).hi)


def test_bare_original_polynomial_and_explicit_offset(arm):
    m = paper_like_motion()
    grid = superimposed_grid(m.original.breakpoints, m.spline.breakpoints, m.deformation_grid)
    for mode in ("precomputed", "restrict"):
        for off in (None, [0.01, -0.02, 0.0]):
            ref, got = _both(task_space_bounds, grid, m.original, m.spline, off, mode)
            for name in ("x", "xd", "xdd"):
                _assert_not_looser(getattr(ref, name), getattr(got, name), name)


def test_warm_up_and_one_signature_per_kernel(arm):
    assert kk.warm_up() == len(KERNELS)
    m = paper_like_motion()
    ob = OriginalBounds.precompute(m.original, 2)
    with kernels.use("compiled"):
        for mode in ("precomputed", "restrict"):
            kinematic_bounds(
                arm, ob, m.spline, offset=[0.01, 0.0, 0.0], extra_grids=[m.deformation_grid], original_mode=mode
            )
            kinematic_bounds(arm, ob, m.spline, extra_grids=[m.deformation_grid], original_mode=mode)
    for kernel in KERNELS:
        assert len(kernel.signatures) == 1, kernel


def _exact_derivative(coeffs, bp0, bp1, t, r):
    """The ``r``-th time derivative of one piece at ``t``, in exact rational arithmetic."""
    h = Fraction(bp1) - Fraction(bp0)
    s = (Fraction(t) - Fraction(bp0)) / h
    n = coeffs.shape[0]
    return [sum(perm(k, r) * Fraction(coeffs[k, d]) * s ** (k - r) for k in range(r, n)) / h**r for d in range(3)]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), degree=st.integers(2, 7))
def test_restricted_kernel_contains_exact_values_without_tolerance(seed, degree):
    """At the ends of the windows the hull is tight (a control point is the value there), so
    a missing rounding margin shows at the level of one ulp against the exact value."""
    rng = np.random.default_rng(seed)
    pp = _random_pieces(rng, degree, 3)
    grid = superimposed_grid(pp.breakpoints, pp.breakpoints, rng.uniform(pp.breakpoints[0], pp.breakpoints[-1], 8))
    got = kk.restricted_bounds(pp, grid.times, grid.deformation_index)
    for k in range(grid.n_intervals):
        i = grid.deformation_index[k]
        for t in (grid.times[k], grid.times[k + 1], rng.uniform(grid.times[k], grid.times[k + 1])):
            for r in range(3):
                v = _exact_derivative(pp.coeffs[i], pp.breakpoints[i], pp.breakpoints[i + 1], t, r)
                for d in range(3):
                    assert Fraction(got[r, 0, k, d]) <= v[d] <= Fraction(got[r, 1, k, d]), (k, r, d)
