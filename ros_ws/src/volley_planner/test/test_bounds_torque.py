"""Tracking-error and torque bounds (eqs. 27-39): soundness against dense samples of the
nominal motion and against closed-loop simulations of CT + PD on the exact model with
disturbances inside the assumed interval; tightness = bound / true maximum is printed."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from volley_description import load_cell
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.bounds_validation import (
    disturbance_laws,
    paper_like_motion,
    random_example_motion,
    sample_true_motion,
    simulate_ct_pd,
)
from volley_planner.bounds.kinematic_bounds import OriginalBounds, kinematic_bounds
from volley_planner.bounds.contact_torque import contact_torque_from_force
from volley_planner.bounds.torque_bounds import (
    TORQUE_BOUND_METHODS,
    ContactDisturbance,
    Disturbance,
    U_GAIN,
    PDGains,
    feedback_bounds,
    torque_bounds_analytic,
    torque_bounds_mixed,
    tracking_error_bounds,
)

METHODS = list(TORQUE_BOUND_METHODS)


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def arm(cell):
    return cell.kinematics()


@pytest.fixture(scope="module")
def dyn(cell):
    return ArmDynamics.from_cell(cell)


@pytest.fixture(scope="module")
def paper(arm):
    motion = paper_like_motion()
    kb = kinematic_bounds(
        arm, OriginalBounds.precompute(motion.original, 2), motion.spline, extra_grids=[motion.deformation_grid]
    )
    return motion, kb


def _inside(iv, k, v, rtol=1e-9, atol=1e-9):
    tol = atol + rtol * iv.mag[k]
    return bool(np.all((iv.lo[k] - tol <= v) & (v <= iv.hi[k] + tol)))


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), degree=st.sampled_from([1, 3, 5, 7]))
def test_nominal_torque_samples_inside_all_methods(arm, dyn, seed, degree):
    motion = random_example_motion(np.random.default_rng(seed), degree)
    kb = kinematic_bounds(
        arm, OriginalBounds.precompute(motion.original, 1), motion.spline, extra_grids=[motion.deformation_grid]
    )
    t = np.unique(np.r_[np.linspace(0, motion.t_final, 2001), kb.grid.times])
    true = sample_true_motion(arm, dyn, motion.deformed, t)
    k = kb.grid.interval_of(t)
    for name, fn in TORQUE_BOUND_METHODS.items():
        tb = fn(kb, dyn, PDGains(), Disturbance())
        assert tb.certified and np.all(tb.e == 0) and np.all(tb.ed == 0)
        assert _inside(tb.tau, k, true.tau), name
    tau_norm = TORQUE_BOUND_METHODS["inf_norm"](kb, dyn).tau_norm  # eq. 37, all joints at once
    assert np.all(tau_norm[k] >= np.abs(true.tau).max(-1) - 1e-9)


def _closed_loop_check(kb, res, tb):
    k = kb.grid.interval_of(res.t)
    assert tb.certified, tb.method
    e_ok = np.all(np.abs(res.e) <= tb.e[k][:, None] * (1 + 1e-6) + 1e-12)
    ed_ok = np.all(np.abs(res.ed) <= tb.ed[k][:, None] * (1 + 1e-6) + 1e-12)
    tau_ok = np.all((res.tau >= tb.tau.lo[k][:, None] - 1e-9) & (res.tau <= tb.tau.hi[k][:, None] + 1e-9))
    assert e_ok and ed_ok and tau_ok, (tb.method, e_ok, ed_ok, tau_ok)
    true_tau = np.abs(res.tau).max(axis=(0, 1))
    return tb.tau.mag.max(0) / true_tau, tb.e.max(0) / np.abs(res.e).max(axis=(0, 1))


def _print_table(title, rows):
    print(f"\n{title}")
    print("  method     tau bound / true max (j1 j2 j3)    e bound / true max (j1 j2 j3)")
    for name, (rt, re) in rows.items():
        print(f"  {name:9s}  " + " ".join(f"{v:6.2f}" for v in rt) + "          " + " ".join(f"{v:7.2f}" for v in re))


def test_closed_loop_with_bounded_disturbance_stays_inside(arm, dyn, paper):
    motion, kb = paper
    dist = Disturbance(tau_dist=0.01)
    res = simulate_ct_pd(arm, dyn, motion.deformed, disturbance_laws(dist.tau_dist, 6, seed=1), 6)
    rows = {
        name: _closed_loop_check(kb, res, fn(kb, dyn, PDGains(), dist)) for name, fn in TORQUE_BOUND_METHODS.items()
    }
    _print_table("|tau_dist| <= 0.01 Nm, paper-like motion, 68 intervals", rows)
    # the analytic method is the tightest, the inf-norm method the most conservative (Fig. 17b)
    assert np.all(rows["analytic"][0] <= rows["mixed"][0] + 1e-9)
    assert np.all(rows["mixed"][0] <= rows["inf_norm"][0] + 1e-9)


def test_closed_loop_with_contact_around_the_hit_stays_inside(arm, dyn, paper):
    """Fig. 16c: a short contact with a modelled mean torque fed forward and a deviation."""
    motion, kb = paper
    th = motion.t_hit
    center = np.array([2.0, 1.0, 0.3])
    window = (th - 0.005, th + 0.005)
    contact = ContactDisturbance(*window, center, [0.065] * 3)
    dist = Disturbance(tau_dist=0.01, contact=contact)
    phases = np.arange(6)[:, None]
    res = simulate_ct_pd(
        arm,
        dyn,
        motion.deformed,
        disturbance_laws(0.01, 6, seed=2),
        6,
        contact=(*window, center, lambda t: center + 0.065 * np.sign(np.sin(400 * t + phases))),
    )
    rows = {}
    for name in ("analytic", "mixed", "inf_norm"):
        tb = TORQUE_BOUND_METHODS[name](kb, dyn, PDGains(), dist)
        rows[name] = _closed_loop_check(kb, res, tb)
    _print_table("contact (2, 1, 0.3) +- 0.065 Nm for 10 ms at the hit, plus |tau_dist| <= 0.01 Nm", rows)
    # the contact only raises the bounds near the hit, and they decay afterwards
    base = torque_bounds_analytic(kb, dyn, PDGains(), Disturbance(tau_dist=0.01))
    tb = torque_bounds_analytic(kb, dyn, PDGains(), dist)
    k_hit = kb.grid.interval_of(th)
    far = kb.grid.times[:-1] > th + 0.25
    assert np.all(tb.e[k_hit] > 2 * base.e[k_hit])
    assert np.all(tb.e[far] <= base.e[far] + 0.05 * (tb.e[k_hit] - base.e[k_hit]))


def test_closed_loop_with_mass_matrix_error_stays_inside(arm, dyn, paper):
    """Eq. 28: the plant's M differs from the controller's by Delta M inside the assumed bound."""
    motion, kb = paper
    m0 = dyn.mass_matrix(np.array([-0.28, 0.91, 0.16]))
    bound = 0.002 * np.abs(m0)
    rng = np.random.default_rng(5)
    dm = rng.uniform(-1, 1, (6, 3, 3)) * bound
    dm = 0.5 * (dm + np.swapaxes(dm, 1, 2))
    dist = Disturbance(tau_dist=0.01, delta_m=bound)
    res = simulate_ct_pd(arm, dyn, motion.deformed, disturbance_laws(0.01, 6, seed=3), 6, delta_m=dm)
    tb = torque_bounds_analytic(kb, dyn, PDGains(), dist)
    rows = {"analytic": _closed_loop_check(kb, res, tb)}
    _print_table("|Delta M_ij| <= 0.2 % |M_ij|, |tau_dist| <= 0.01 Nm", rows)


def test_closed_loop_from_an_initial_tracking_error_stays_inside(arm, dyn, paper):
    """Replanning mid-motion: the new motion starts with a bounded tracking error."""
    motion, kb = paper
    e0, ed0 = np.array([2e-3, -2e-3, 4e-3]), np.array([-0.02, 0.03, 0.05])
    signs = np.array([[1, 1, 1], [-1, 1, -1], [1, -1, -1], [-1, -1, 1], [1, 1, -1], [-1, -1, -1]], float)
    res = simulate_ct_pd(
        arm,
        dyn,
        motion.deformed,
        disturbance_laws(0.01, 6, seed=4),
        6,
        initial_error=(signs * e0, signs[::-1] * ed0),
        t_final=0.3,
    )
    dist = Disturbance(tau_dist=0.01, initial_error=(np.abs(e0), np.abs(ed0)))
    rows = {
        name: _closed_loop_check(kb, res, fn(kb, dyn, PDGains(), dist)) for name, fn in TORQUE_BOUND_METHODS.items()
    }
    _print_table("initial error |e(0)| <= (2, 2, 4) mrad, |ed(0)| <= (0.02, 0.03, 0.05) rad/s", rows)


def test_an_initial_error_alone_is_bounded_by_its_free_response(arm, dyn, paper):
    """No disturbance, only an initial error (the online planner's re-deformation): the
    certificate takes the free response's envelope directly. It holds the closed loop; its
    error bounds equal the general certificate loop's (forced here by a 1e-300 Nm disturbance)
    and its torque bounds lie inside the loop's ([M] on the box of the bound itself, not of
    the loop's larger hypothesis)."""
    motion, kb = paper
    e0, ed0 = np.array([1e-3, -1e-3, 2e-3]), np.array([0.01, -0.02, 0.05])
    signs = np.array([[1, 1, 1], [-1, 1, -1], [1, -1, -1], [-1, -1, 1], [1, 1, -1], [-1, -1, -1]], float)
    res = simulate_ct_pd(
        arm,
        dyn,
        motion.deformed,
        disturbance_laws(0.0, 6, seed=4),
        6,
        initial_error=(signs * e0, signs[::-1] * ed0),
        t_final=0.3,
    )
    init = (np.abs(e0), np.abs(ed0))
    rows = {}
    for name, fn in TORQUE_BOUND_METHODS.items():
        direct = fn(kb, dyn, PDGains(), Disturbance(initial_error=init))
        loop = fn(kb, dyn, PDGains(), Disturbance(tau_dist=1e-300, initial_error=init))
        assert direct.certified and loop.certified
        np.testing.assert_allclose(direct.e, loop.e, rtol=1e-9, atol=1e-12)
        assert np.all(direct.tau.lo >= loop.tau.lo - 1e-12) and np.all(direct.tau.hi <= loop.tau.hi + 1e-12)
        rows[name] = _closed_loop_check(kb, res, direct)
    _print_table("initial error only |e(0)| <= (1, 1, 2) mrad, |ed(0)| <= (0.01, 0.02, 0.05) rad/s", rows)


def test_initial_error_bounds_do_not_depend_on_where_the_grid_starts():
    """The online planner's grids are in absolute sim time: the free response of an initial
    error must be measured from the grid's start (it was measured from t = 0, which made it
    vanish for a motion starting 10 s into a run)."""
    gains = PDGains()
    t = np.linspace(0.0, 0.3, 31)
    w = np.full((30, 3), 0.5)
    init = (np.array([2e-3, 2e-3, 4e-3]), np.array([0.02, 0.03, 0.05]))
    e, ed = tracking_error_bounds(t, w, gains, init)
    e10, ed10 = tracking_error_bounds(t + 10.0, w, gains, init)
    np.testing.assert_allclose(e10, e, rtol=1e-9)
    np.testing.assert_allclose(ed10, ed, rtol=1e-9)
    assert np.all(e[0] >= init[0]) and np.all(ed[0] >= init[1])  # the first interval holds e(t_0)


def test_error_bound_is_the_exact_worst_case_and_paper_eq30_is_not_sound():
    """For a constant bound W the error bound tends to W / k_p (the steady state of a constant
    disturbance: attained), and ed to 2 W / (e sqrt(k_p)) (attained by a switching input).
    The paper's eq. 30 constants 1/(4 k_p) and 1/(e sqrt(k_p)) are exceeded."""
    gains = PDGains()
    t = np.linspace(0, 1.0, 101)
    w = np.full((100, 3), 1.0)
    e, ed = tracking_error_bounds(t, w, gains)
    np.testing.assert_allclose(e[-1], 1.0 / gains.kp, rtol=1e-6)
    np.testing.assert_allclose(ed[-1], 2.0 / (np.e * gains.omega), rtol=1e-6)
    # simulate edd + kv ed + kp e = w with w = +1, then the ed-maximising switch
    dt = 1e-5
    x = np.zeros(3)
    v = np.zeros(3)
    emax = np.zeros(3)
    edmax = np.zeros(3)
    t_switch = 1.0 - 1.0 / gains.omega  # sign of the impulse response of s/(s+w)^2
    for i in range(int(1.0 / dt)):
        ti = i * dt
        u = np.where(ti < t_switch, 1.0, -1.0) if i * dt > 0.5 else 1.0
        a = u - gains.kv * v - gains.kp * x
        v = v + dt * a
        x = x + dt * v
        if ti < 0.5:
            emax = np.maximum(emax, np.abs(x))
        edmax = np.maximum(edmax, np.abs(v))
    assert np.all(emax <= e[-1] * (1 + 1e-3)) and np.all(emax > 0.99 / gains.kp)
    assert np.all(emax > 1.0 / (4 * gains.kp))  # eq. 30 (e) violated
    assert np.all(edmax <= ed[-1] * (1 + 1e-2))
    assert np.all(edmax > 1.0 / (np.e * gains.omega))  # eq. 30 (ed) violated


def test_feedback_bound_is_one_filter_output_and_attained():
    """The feedback acceleration u = K_p e + K_v ed of a constant bound W tends to
    (1 + 2 e^-2) W, about half of K_p ebar + K_v edbar (1 + 4/e): the worst input switches
    sign where h = w (2 - w t) e^{-w t} does, 2/w before the end, and comes within 1 % of it."""
    gains = PDGains()
    t = np.linspace(0, 1.0, 101)
    w = np.full((100, 3), 1.0)
    e, ed = tracking_error_bounds(t, w, gains)
    u = feedback_bounds(t, w, gains)
    np.testing.assert_allclose(u[-1], U_GAIN, rtol=1e-6)
    assert np.all(u <= gains.kp * e + gains.kv * ed) and np.all(u[-1] < 0.52 * (gains.kp * e + gains.kv * ed)[-1])
    dt = 1e-5
    x, v = np.zeros(3), np.zeros(3)
    t_switch = 1.0 - 2.0 / gains.omega
    for i in range(int(1.0 / dt)):
        a = np.where(i * dt < t_switch, -1.0, 1.0) - gains.kv * v - gains.kp * x
        v = v + dt * a
        x = x + dt * v
    reached = np.abs(gains.kp * x + gains.kv * v)
    assert np.all(reached <= u[-1] * (1 + 1e-3)) and np.all(reached > 0.99 * U_GAIN)


def test_uncertifiable_disturbance_gives_infinite_bounds(dyn, paper):
    _motion, kb = paper
    tb = torque_bounds_mixed(kb, dyn, PDGains(), Disturbance(tau_dist=5.0))
    assert not tb.certified and np.all(np.isinf(tb.tau.hi)) and not tb.feasible(18.4).any()


def test_contact_torque_from_force_encloses_jacobian_transpose(arm, paper):
    _motion, kb = paper
    lo, hi = np.array([-3.0, -1.0, -0.1]), np.array([5.0, 2.0, 0.1])
    c, r = contact_torque_from_force(kb, arm.l, lo, hi, angle_margin=0.0)
    rng = np.random.default_rng(0)
    for k in range(0, kb.grid.n_intervals, 7):
        for _ in range(20):
            x = kb.x.lo[k] + rng.uniform(0, 1, 3) * kb.x.width[k]
            try:
                q = arm.inverse(x)
            except ValueError:
                continue
            if not np.all((kb.q.lo[k] <= q) & (q <= kb.q.hi[k])):
                continue
            f = lo + rng.uniform(0, 1, 3) * (hi - lo)
            tau = arm.jacobian(q).T @ f
            assert np.all(np.abs(tau - c[k]) <= r[k] + 1e-9)
