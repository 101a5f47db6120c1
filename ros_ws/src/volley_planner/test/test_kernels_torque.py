"""Compiled interval dynamics, tracking-error and torque bounds (eqs. 21, 27-39;
bounds/dynamics_kernels.py, bounds/torque_kernels.py) against the numpy reference: (a) the
compiled enclosures contain the true values sampled inside the boxes (point functions in plain
numpy), (b) they are never looser than numpy's by more than 1e-9 * max(1, |end point|), (c) the
same certificate verdict and finite-ness, and every kernel is compiled for one signature."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from volley_description import load_cell
from volley_common import kernels
from volley_planner.bounds import dynamics_kernels as dk
from volley_planner.bounds import intervals as ia
from volley_planner.bounds import torque_kernels as tk
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.bounds_validation import paper_like_motion, random_example_motion, sample_true_motion
from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import OriginalBounds, kinematic_bounds
from volley_planner.bounds.sampled_loop import LoopOffsets
from volley_planner.bounds.torque_bounds import (
    TORQUE_BOUND_METHODS,
    ContactDisturbance,
    Disturbance,
    PDGains,
    inverse_mass_matrix_adj_det,
    feedback_bounds,
    tracking_error_bounds,
)

TOL = 1e-9
SEEDS = st.integers(0, 2**32 - 1)
COMPILED = [m for m in TORQUE_BOUND_METHODS if m in tk.METHODS]
#: the kernels called from Python (the row functions are compiled into them)
ENTRY_KERNELS = (
    dk.mass_kernel,
    dk.nonlinear_kernel,
    dk.rohn_kernel,
    dk.inverse_kernel,
    tk.zero_kernel,
    tk.reference_kernel,
    tk.mass_on_box_kernel,
    tk.torque_kernel,
    tk.mixed_w_kernel,
    tk.analytic_w_kernel,
    tk.envelope_kernel,
    tk.tracking_kernel,
    tk.feedback_kernel,
)


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def arm(cell):
    return cell.kinematics()


@pytest.fixture(scope="module")
def dyn(cell):
    d = ArmDynamics.from_cell(cell)
    # Coulomb friction on, so that its branch is exercised too
    return ArmDynamics(
        d.link_lengths,
        d.link_masses,
        d.link_com,
        d.link_izz,
        d.armature,
        d.viscous_friction,
        [0.02, 0.01, 0.005],
        [2.0, -1.0],
    )


@pytest.fixture(scope="module")
def paper(arm):
    motion = paper_like_motion()
    kb = kinematic_bounds(
        arm, OriginalBounds.precompute(motion.original, 2), motion.spline, extra_grids=[motion.deformation_grid]
    )
    return motion, kb


def _assert_not_looser(ref, got, name=""):
    """Same finite-ness; where finite, ``got`` within ``ref`` + TOL * max(1, |ref|)."""
    ref_lo, ref_hi = (ref.lo, ref.hi) if isinstance(ref, Interval) else (None, np.asarray(ref))
    got_lo, got_hi = (got.lo, got.hi) if isinstance(got, Interval) else (None, np.asarray(got))
    for r, g, sign in ((ref_lo, got_lo, -1.0), (ref_hi, got_hi, 1.0)):
        if r is None:
            continue
        np.testing.assert_array_equal(np.isfinite(r), np.isfinite(g), err_msg=f"{name}: finite-ness")
        fin = np.isfinite(r)
        ok = sign * (g[fin] - r[fin]) <= TOL * np.maximum(1.0, np.abs(r[fin]))
        assert ok.all(), f"{name}: compiled looser than numpy by {np.max(sign * (g[fin] - r[fin]))}"


def _assert_contains(b: Interval, v, name):
    assert np.all(b.lo <= v) and np.all(v <= b.hi), f"{name}: sample outside the compiled enclosure"


def _both(f, *args, **kw):
    with kernels.use("numpy"), np.errstate(all="ignore"):
        ref = f(*args, **kw)
    with kernels.use("compiled"):
        got = f(*args, **kw)
    return ref, got


def _boxes(rng, k, scale, width):
    c = rng.uniform(-scale, scale, (k, 3))
    r = rng.uniform(0.0, width, (k, 3)) * rng.integers(0, 2, (k, 3))  # some degenerate
    return Interval(c - r, c + r)


def _inside(rng, box: Interval, n):
    """``n`` points per box (end points included): (n, K, 3)."""
    u = rng.uniform(0, 1, (n,) + box.shape)
    u[0], u[1] = 0.0, 1.0
    return box.lo + u * (box.hi - box.lo)


# ---------------------------------------------------------------------- (a) + (b) dynamics
@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, width=st.sampled_from([0.0, 0.01, 0.3, 4.0]))
def test_interval_dynamics_contains_samples_and_is_not_looser(dyn, seed, width):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 40))
    q, qd = _boxes(rng, k, np.pi, width), _boxes(rng, k, 8.0, 10 * width)
    omega = ArmDynamics.absolute_velocities_interval(qd)
    theta = ArmDynamics.absolute_angles_interval(q)
    m_ref, m = _both(dyn.mass_matrix_interval, q)
    n_ref, n = _both(dyn.nonlinear_interval, q, qd, omega, theta)
    _assert_not_looser(m_ref, m, "M")
    _assert_not_looser(n_ref, n, "N")
    lam_ref = ia.rohn_eigenvalue_bounds(m_ref)
    lam = Interval(*dk.rohn_kernel(m.lo, m.hi))
    _assert_not_looser(lam_ref, lam, "lambda")
    with np.errstate(all="ignore"):
        inv_ref = inverse_mass_matrix_adj_det(m_ref)
    inv = Interval(*dk.inverse_kernel(m.lo, m.hi))
    _assert_not_looser(inv_ref, inv, "M^-1")
    qs, qds = _inside(rng, q, 12), _inside(rng, qd, 12)
    _assert_contains(m, dyn.mass_matrix(qs), "M")
    _assert_contains(n, dyn.nonlinear(qs, qds), "N")
    ev = np.linalg.eigvalsh(dyn.mass_matrix(qs))
    _assert_contains(Interval(lam.lo[None, :, None], lam.hi[None, :, None]), ev, "lambda")
    fin = np.isfinite(inv.lo).all(axis=(-1, -2))
    _assert_contains(inv[fin], np.linalg.inv(dyn.mass_matrix(qs))[:, fin], "M^-1")


def test_interval_dynamics_propagates_nan(dyn):
    q = Interval(np.array([[0.0, np.nan, 0.1]]), np.array([[0.1, np.nan, 0.2]]))
    _, m = _both(dyn.mass_matrix_interval, q)
    assert np.isnan(m.lo[0, 1, 1]) and np.isnan(dk.rohn_kernel(m.lo, m.hi)[0][0])


# ---------------------------------------------------------------------- tracking errors
def _simulate_error(times, w_of_t, kp, dt=5e-5):
    """``edd + 2 sqrt(kp) ed + kp e = w(t)``, RK4 from rest with ``w`` held over each step
    (its value at the step's middle: exact for a piecewise-constant ``w`` whose edges lie on
    the ``dt`` grid; an edge inside a step let the substeps see the next value early, and the
    simulated error then exceeded the exact one); returns (t, e, ed)."""
    kv = 2 * np.sqrt(kp)
    t = np.arange(times[0], times[-1], dt)
    x = np.zeros((2, 3))
    out = np.empty((t.size, 2, 3))
    for i, ti in enumerate(t):
        out[i] = x

        w_step = w_of_t(ti + dt / 2)

        def f(s, x):
            return np.stack([x[1], w_step - kv * x[1] - kp * x[0]])

        a = f(ti, x)
        b = f(ti + dt / 2, x + dt / 2 * a)
        c = f(ti + dt / 2, x + dt / 2 * b)
        d = f(ti + dt, x + dt * c)
        x = x + dt / 6 * (a + 2 * b + 2 * c + d)
    return t, out[:, 0], out[:, 1]


@settings(max_examples=6, deadline=None)
@given(seed=SEEDS)
def test_tracking_errors_contain_a_simulated_response(seed):
    rng = np.random.default_rng(seed)
    times = np.unique(np.round(np.r_[0.0, np.cumsum(rng.uniform(0.005, 0.03, 10))] / 5e-5) * 5e-5)
    wb = rng.uniform(0, 50, (times.size - 1, 3)) * rng.integers(0, 2, (times.size - 1, 3))
    gains = PDGains()
    sign = rng.choice([-1.0, 1.0], (times.size - 1, 3))

    def w_of_t(s):
        k = min(np.searchsorted(times, s, side="right") - 1, times.size - 2)
        return sign[k] * wb[k]

    e, ed = tracking_error_bounds(times, wb, gains)
    t, es, eds = _simulate_error(times, w_of_t, gains.kp)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
    assert np.all(np.abs(es) <= e[k] * (1 + 1e-6) + 1e-12)
    assert np.all(np.abs(eds) <= ed[k] * (1 + 1e-6) + 1e-12)
    us = np.abs(gains.kp * es + gains.kv * eds)  # the feedback acceleration, one filter output
    for u in _both(feedback_bounds, times, wb, gains):
        assert np.all(us <= u[k] * (1 + 1e-6) + 1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, initial=st.booleans())
def test_tracking_errors_not_looser(seed, initial):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 120))
    times = np.r_[0.3, 0.3 + np.cumsum(rng.uniform(1e-4, 0.02, n))]
    wb = rng.uniform(0, 10.0 ** rng.uniform(-3, 3), (n, 3))
    wb[rng.uniform(size=(n, 3)) < 0.2] = 0.0
    init = (rng.uniform(0, 1e-3, 3), rng.uniform(0, 1e-2, 3)) if initial else None
    ref, got = _both(tracking_error_bounds, times, wb, PDGains(), init)
    ref_u, got_u = _both(feedback_bounds, times, wb, PDGains(), init)
    for r, g, name in zip((*ref, ref_u), (*got, got_u), ("e", "ed", "u")):
        _assert_not_looser(r, g, name)
        assert np.all(g >= 0)


# ---------------------------------------------------------------------- torque bounds
def _loop(rng, k, scale):
    def iv(s):
        c = rng.normal(0, s, (k, 3))
        r = np.abs(rng.normal(0, s, (k, 3)))
        return Interval(c - r, c + r)

    return LoopOffsets(iv(1e-3 * scale), iv(1e-2 * scale), iv(0.05 * scale))


def _disturbance(rng, kind, kb):
    if kind == "zero":
        return Disturbance()
    if kind == "tau":
        return Disturbance(tau_dist=rng.uniform(0, 0.05, 3))
    if kind == "init":
        return Disturbance(initial_error=(rng.uniform(0, 1e-3, 3), rng.uniform(0, 1e-2, 3)))
    if kind == "delta_m":
        return Disturbance(tau_dist=rng.uniform(0, 0.01, 3), delta_m=rng.uniform(0, 2e-4, (3, 3)))
    t = kb.grid.times
    a = rng.uniform(t[0], t[-1])
    return Disturbance(
        tau_dist=0.005, contact=ContactDisturbance(a, a + 0.01, rng.normal(0, 1, 3), rng.uniform(0, 0.05, 3))
    )


def _assert_same_bounds(ref, got):
    assert type(got) is type(ref) and got.method == ref.method and got.certified == ref.certified
    assert got.loop is ref.loop and got.grid_times is ref.grid_times
    _assert_not_looser(ref.tau, got.tau, "tau")
    for f in ("e", "ed", "w"):
        assert getattr(got, f).dtype == np.float64 and getattr(got, f).shape == getattr(ref, f).shape
        _assert_not_looser(getattr(ref, f), getattr(got, f), f)
    assert (ref.lambda_m is None) == (got.lambda_m is None) and got.tau_norm is None
    if ref.lambda_m is not None and ref.certified:
        _assert_not_looser(ref.lambda_m, got.lambda_m, "lambda")


@settings(max_examples=30, deadline=None)
@given(
    seed=SEEDS,
    kind=st.sampled_from(["zero", "tau", "init", "delta_m", "contact"]),
    with_loop=st.booleans(),
    method=st.sampled_from(COMPILED),
)
def test_torque_bounds_not_looser_same_verdict(dyn, paper, seed, kind, with_loop, method):
    rng = np.random.default_rng(seed)
    _, kb = paper
    loop = _loop(rng, kb.q.shape[0], rng.uniform(0.1, 3)) if with_loop else None
    dist = _disturbance(rng, kind, kb)
    ref, got = _both(TORQUE_BOUND_METHODS[method], kb, dyn, PDGains(), dist, loop)
    _assert_same_bounds(ref, got)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, width=st.sampled_from([0.0, 1e-3, 0.1, 1.0]))
def test_torque_kernel_contains_samples(dyn, seed, width):
    """Eq. 32 by ``torque_kernel`` for a point [M] and [a] (so that every part of [N]'s width
    shows) and random error radii: ``M a + N(q, qd)`` at points of ``[q_ref] + [-e, e]``,
    ``[qd_ref] + [-ed, ed]``, ``a`` in ``[a_ref] + [-u, u]``, is inside."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 30))
    q, qd = _boxes(rng, k, np.pi, width), _boxes(rng, k, 8.0, 10 * width)
    acc = _boxes(rng, k, 50.0, 0.0)
    e, ed = rng.uniform(0, 1e-3, (k, 3)) * width, rng.uniform(0, 1e-2, (k, 3)) * width
    th, om = ArmDynamics.absolute_angles_interval(q), ArmDynamics.absolute_velocities_interval(qd)
    refs = np.stack([x for v in (q, th, qd, om, acc) for x in (v.lo, v.hi)])
    m = dyn.mass_matrix(q.mid)
    z = np.zeros((k, 3))
    gains = PDGains()
    u = gains.kp * e + gains.kv * ed
    lo, hi = tk.torque_kernel(refs, m, m.copy(), e, ed, u, z, z, dyn.kernel_parameters)
    qs = _inside(rng, Interval(q.lo - e, q.hi + e), 12)
    qds = _inside(rng, Interval(qd.lo - ed, qd.hi + ed), 12)
    a = _inside(rng, Interval(acc.lo - u, acc.hi + u), 12)
    tau = np.einsum("kij,nkj->nki", m, a) + dyn.nonlinear(qs, qds)
    tol = 1e-12 * (1 + np.abs(tau))  # the point evaluation's own rounding
    assert np.all(lo - tol <= tau) and np.all(tau <= hi + tol)


@settings(max_examples=10, deadline=None)
@given(seed=SEEDS, degree=st.sampled_from([1, 3, 5, 7]))
def test_compiled_torque_contains_nominal_torque(arm, dyn, seed, degree):
    motion = random_example_motion(np.random.default_rng(seed), degree)
    kb = kinematic_bounds(
        arm, OriginalBounds.precompute(motion.original, 1), motion.spline, extra_grids=[motion.deformation_grid]
    )
    t = np.unique(np.r_[np.linspace(0, motion.t_final, 1001), kb.grid.times])
    true = sample_true_motion(arm, dyn, motion.deformed, t)
    k = kb.grid.interval_of(t)
    for method in COMPILED:
        with kernels.use("compiled"):
            tb = TORQUE_BOUND_METHODS[method](kb, dyn, PDGains(), Disturbance())
        tau = tb.tau[k]
        assert tb.certified
        assert np.all(tau.lo - 1e-9 <= true.tau) and np.all(true.tau <= tau.hi + 1e-9), method


def test_each_kernel_has_one_signature(dyn, paper):
    _, kb = paper
    rng = np.random.default_rng(3)
    dk.warm_up(), tk.warm_up()
    for kind in ("zero", "tau", "init", "delta_m", "contact"):
        for loop in (None, _loop(rng, kb.q.shape[0], 1.0)):
            for method in COMPILED:
                with kernels.use("compiled"):
                    TORQUE_BOUND_METHODS[method](kb, dyn, PDGains(), _disturbance(rng, kind, kb), loop)
    for fn in ENTRY_KERNELS:
        assert len(fn.signatures) == 1, f"{fn.__name__}: {fn.signatures}"


def test_warm_up_counts_the_kernels():
    assert dk.warm_up() == 4
    assert tk.warm_up() == 9
