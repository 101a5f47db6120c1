"""Kinematic bounds (eqs. 19, 24-26): dense samples of the true x_d, q, qd, qdd of random
admissible deformed motions never leave the per-interval bounds of the superimposed grid."""

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from volley_description import load_cell
from volley_planner.bounds.bounds_validation import joint_motion, paper_like_motion, random_example_motion
from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import (
    OriginalBounds,
    inverse_kinematics_interval,
    kinematic_bounds,
    superimposed_grid,
)


@pytest.fixture(scope="module")
def arm():
    return load_cell().kinematics()


def _check_samples(kb, motion, arm, n=3001):
    t0, t1 = kb.grid.times[0], kb.grid.times[-1]
    # dense samples plus every grid time (where pieces of either grid change)
    t = np.unique(np.r_[np.linspace(t0, t1, n), kb.grid.times])
    traj = motion.deformed
    x, xd, xdd = traj(t), traj(t, 1), traj(t, 2)
    q, qd, qdd = joint_motion(arm, x, xd, xdd)
    k = kb.grid.interval_of(t)
    worst = {}
    for name, v in (("x", x), ("xd", xd), ("xdd", xdd), ("q", q), ("qd", qd), ("qdd", qdd)):
        b = getattr(kb, name)[k]
        tol = 1e-9 * (1.0 + b.mag)
        assert np.all(b.lo - tol <= v) and np.all(v <= b.hi + tol), name
        worst[name] = b.mag.max(0) / np.maximum(np.abs(v).max(0), 1e-12)
    return worst


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    degree=st.sampled_from([1, 3, 5, 7]),
    mode=st.sampled_from(["precomputed", "restrict"]),
    subdivisions=st.integers(0, 2),
    offset=st.sampled_from([0.0, 0.01]),
)
def test_dense_samples_stay_inside_kinematic_bounds(arm, seed, degree, mode, subdivisions, offset):
    motion = random_example_motion(np.random.default_rng(seed), degree, offset)
    kb = kinematic_bounds(
        arm,
        OriginalBounds.precompute(motion.original, subdivisions),
        motion.spline,
        extra_grids=[motion.deformation_grid],
        original_mode=mode,
        subdivisions=subdivisions,
    )
    # A random deformation may leave the region where the interval IK is certified (the
    # bounds then say so with valid=False): that is conservatism, not unsoundness; the
    # property checked here is containment wherever the bounds claim validity.
    assume(kb.valid.all())
    _check_samples(kb, motion, arm)


def test_explicit_offset_is_added(arm):
    motion = paper_like_motion()
    ob = OriginalBounds.precompute(motion.original)
    a = kinematic_bounds(arm, ob, motion.spline, extra_grids=[motion.deformation_grid])
    b = kinematic_bounds(arm, ob, motion.spline, offset=[0.01, -0.02, 0.0], extra_grids=[motion.deformation_grid])
    np.testing.assert_allclose(b.x.lo - a.x.lo, np.tile([0.01, -0.02, 0.0], (a.grid.n_intervals, 1)), atol=1e-12)


def test_accepts_the_deformation_result_type(arm):
    """x_s as produced by deformation.py: breakpoints, coeffs and the offset delta_x_i."""
    deformation = pytest.importorskip("volley_planner.deformation.deformation")
    motion = paper_like_motion()
    ob = OriginalBounds.precompute(motion.original)
    off = np.array([0.01, -0.02, 0.0])
    d = deformation.Deformation(motion.spline.breakpoints, motion.spline.coeffs, off)
    a = kinematic_bounds(arm, ob, d, extra_grids=[motion.deformation_grid])
    b = kinematic_bounds(arm, ob, motion.spline, offset=off, extra_grids=[motion.deformation_grid])
    np.testing.assert_array_equal(a.q.lo, b.q.lo)
    np.testing.assert_array_equal(a.qdd.hi, b.qdd.hi)


def test_superimposed_grid_is_the_union_and_indexes_the_pieces():
    g = superimposed_grid([0, 0.2, 0.5, 1.0], [0, 0.375, 1.0], np.linspace(0, 1, 5))
    np.testing.assert_allclose(g.times, [0, 0.2, 0.25, 0.375, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(g.original_index, [0, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(g.deformation_index, [0, 0, 0, 1, 1, 1])
    assert g.interval_of(1.0) == 5 and g.interval_of(0.375) == 3


def test_paper_example_tightness_and_restrict_mode(arm):
    motion = paper_like_motion()
    ob = OriginalBounds.precompute(motion.original, 2)
    pre = kinematic_bounds(arm, ob, motion.spline, extra_grids=[motion.deformation_grid])
    res = kinematic_bounds(
        arm, ob, motion.spline, extra_grids=[motion.deformation_grid], original_mode="restrict", subdivisions=2
    )
    assert pre.grid.n_intervals == 68  # the paper's 68 subintervals
    w_pre = _check_samples(pre, motion, arm)
    w_res = _check_samples(res, motion, arm)
    for name in ("x", "xd", "xdd", "q", "qd", "qdd"):
        # bounding x_o on each superimposed interval instead of its whole original interval
        assert getattr(res, name).width.sum() < getattr(pre, name).width.sum()
    print("\nkinematic bound / true max |.| on the paper-like motion (precomputed x_o bounds):")
    for name, r in w_pre.items():
        print(
            f"  {name:4s} "
            + "  ".join(f"{v:6.3f}" for v in r)
            + "   restrict: "
            + "  ".join(f"{v:6.3f}" for v in w_res[name])
        )


def test_interval_ik_encloses_point_ik_and_flags_unreachable_boxes(arm):
    rng = np.random.default_rng(1)
    c = np.array([[1.2, 0.4, 0.7], [1.0, 0.6, 0.5], [2.0, 0.0, 0.0]])  # last: out of reach
    box = Interval(c - 0.01, c + 0.01)
    q = inverse_kinematics_interval(arm.l, arm.elbow_sign, box)
    assert np.all(np.isnan(q.lo[2]))
    for _ in range(300):
        x = c[:2] + rng.uniform(-0.01, 0.01, (2, 3))
        for i in range(2):
            qi = arm.inverse(x[i])
            assert np.all(q.lo[i] <= qi + 1e-12) and np.all(qi - 1e-12 <= q.hi[i])
