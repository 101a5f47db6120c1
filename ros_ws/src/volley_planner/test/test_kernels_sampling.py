"""The compiled 1 ms sampling, its necessary check, the per-phase deformation (eqs. 13-14)
and the sampled loop's error prediction against their numpy reference: the same point values
to rounding, the same reasons, hulls that hold every sample, one signature per kernel."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from volley_common import kernels
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.algorithm1 import motions, sample_kernels
from volley_planner.algorithm1.types import JointLimits, PlanningInput, ReturnToRest, TaskState
from volley_planner.algorithm1.violations import sample_violations
from volley_planner.bounds import loop_kernels
from volley_planner.bounds import sampled_loop as sl
from volley_planner.bounds.kinematic_bounds import superimposed_grid
from volley_planner.database.motion_database import MotionDatabase, source_directory
from volley_planner.database.optimal_motion import (
    PAPER_HIT,
    PAPER_HIT_VELOCITY,
    PAPER_REST,
    PAPER_T_FINAL,
    PAPER_T_HIT,
)
from volley_planner.deformation import kernels as deformation_kernels

REL = 1e-12
MODULES = (sample_kernels, deformation_kernels, loop_kernels)


@pytest.fixture(scope="module")
def planner(cell):
    db = MotionDatabase.load(source_directory())
    return a1.Algorithm1(db, cell, sampled_loop=sl.SampledLoop(point_period=0.005))


def request(dx=(0.0, 0.0), dv=(0.0, 0.0), t_hit=PAPER_T_HIT) -> PlanningInput:
    return PlanningInput(
        current_time=0.0,
        start_state=TaskState(PAPER_REST),
        hit_state=TaskState(np.add(PAPER_HIT, (*dx, 0.0)), np.add(PAPER_HIT_VELOCITY, (*dv, 0.0))),
        t_hit=t_hit,
        return_to_rest=ReturnToRest(t_final=PAPER_T_FINAL),
        compute_budget=10.0,
    )


def both(fn, *args, **kw):
    """``fn`` under the numpy reference and under the compiled kernels."""
    with kernels.use("numpy"):
        ref = fn(*args, **kw)
    with kernels.use("compiled"):
        return ref, fn(*args, **kw)


def assert_close(ref, got, scale=None, rel=REL):
    """Equal NaN pattern; elsewhere |got - ref| <= rel * max(1, scale or |ref|)."""
    ref, got = np.asarray(ref, float), np.asarray(got, float)
    assert ref.shape == got.shape
    assert np.array_equal(np.isnan(ref), np.isnan(got))
    ok = ~np.isnan(ref)
    s = np.broadcast_to(np.maximum(1.0, np.abs(ref) if scale is None else scale), ref.shape)
    err = np.abs(got - ref)[ok]
    assert np.all(err <= rel * s[ok]), err.max()


def candidate(planner, inp, motion_index=0):
    """Motion ``motion_index`` of the database re-timed and deformed onto ``inp`` (both ways)."""
    m = planner.motions[motion_index]
    pp, _, scale = motions.retime(m, inp)
    return m, both(motions.deform, m, inp, pp, scale, planner._rest_pose(inp))


offsets = st.tuples(st.floats(-0.08, 0.08), st.floats(-0.08, 0.08))
velocities = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))


@settings(max_examples=40, deadline=None)
@given(dx=offsets, dv=velocities, which=st.integers(0, 2))
def test_deformation_and_samples_are_the_reference_to_rounding(planner, dx, dv, which):
    inp = request(dx, dv)
    m, ((ref, size_ref), (got, size)) = candidate(planner, inp, which % len(planner.motions))
    assert np.allclose(size, size_ref, rtol=REL, atol=REL)
    assert_close(ref.spline.coeffs, got.spline.coeffs, scale=np.abs(ref.spline.coeffs).max())
    assert np.array_equal(ref.spline.breakpoints, got.spline.breakpoints)
    (task_r, joint_r), (task_c, joint_c) = both(motions.sample, ref, planner.params, planner.dyn, planner.dt)
    assert np.array_equal(task_r.t, task_c.t)
    for f in ("x", "xd", "xdd"):
        assert_close(getattr(task_r, f), getattr(task_c, f))
    for f in ("q", "qd", "qdd", "tau"):
        assert_close(getattr(joint_r, f), getattr(joint_c, f))


def reason_fields(reasons):
    return [dataclasses.astuple(r) for r in reasons]


@settings(max_examples=60, deadline=None)
@given(
    dx=offsets,
    shrink=st.floats(0.3, 1.0),
    vel=st.one_of(st.none(), st.floats(0.5, 20.0)),
    acc=st.one_of(st.none(), st.floats(5.0, 400.0)),
    tau=st.floats(0.5, 30.0),
)
def test_the_necessary_check_gives_the_reference_reasons(planner, dx, shrink, vel, acc, tau):
    """Tightened joint ranges, rate and torque limits: the same reasons (bound, interval,
    joint, value, limit, message) from both paths."""
    inp = request(dx)
    m, ((motion, _), _) = candidate(planner, inp)
    with kernels.use("numpy"):
        _, joints = motions.sample(motion, planner.params, planner.dyn, planner.dt)
    pos = planner.limits.position
    mid, half = pos.mean(axis=1), 0.5 * np.diff(pos, axis=1)[:, 0] * shrink
    limits = JointLimits(np.stack([mid - half, mid + half], -1), vel, acc)
    grid = superimposed_grid(motion.original.breakpoints, motion.times)
    ref, got = both(sample_violations, m.name, joints, grid, limits, tau)
    assert reason_fields(ref) == reason_fields(got)


def test_out_of_reach_samples_give_the_reference_reason(planner):
    inp = request((0.5, 0.5))  # far outside the workspace
    m, ((motion, _), _) = candidate(planner, inp)
    (_, jr), (_, jc) = both(motions.sample, motion, planner.params, planner.dyn, planner.dt)
    assert np.isnan(jr.q).any()
    assert_close(jr.q, jc.q)
    grid = superimposed_grid(motion.original.breakpoints, motion.times)
    ref, got = both(sample_violations, m.name, jr, grid, planner.limits, planner.tau_nom)
    assert reason_fields(ref) == reason_fields(got) and ref[0].bound == "reach"


def loop_inputs(planner, dx):
    inp = request(dx)
    _, ((motion, _), _) = candidate(planner, inp)
    with kernels.use("numpy"):
        _, joints = motions.sample(motion, planner.params, planner.dyn, planner.dt)
    return joints, float(motion.times[1])


@settings(max_examples=30, deadline=None)
@given(dx=offsets, period=st.sampled_from([None, 0.002, 0.005, 0.01]), e0=st.floats(-1e-3, 1e-3))
def test_the_loop_error_is_the_reference_to_rounding(planner, dx, period, e0):
    joints, t_hit = loop_inputs(planner, dx)
    loop = sl.SampledLoop(point_period=period)
    initial = (np.full(3, e0), np.full(3, -10 * e0))
    args = (joints.t, joints.q, joints.qd, joints.qdd, planner.gains, planner.dyn, loop)
    ref, got = both(sl.sampled_loop_error, *args, t_hit=t_hit, initial=initial, qdd_before=np.ones(3))
    assert np.array_equal(ref.t, got.t)
    # the interpolant's qdd sums terms ~|q| / h^2 (h the point spacing): its rounding, and
    # that of everything fed by it, is relative to that size, not to the result's
    h = period or planner.dt
    s_qdd = np.abs(joints.q).max() / h**2 + np.abs(joints.qd).max() / h + np.abs(joints.qdd).max()
    s_e = max(np.abs(ref.e).max(), abs(e0), 1e-12)
    s_ed = max(np.abs(ref.ed).max(), 10 * abs(e0), 1e-12)
    tight = period is None
    assert_close(ref.e, got.e, scale=s_e, rel=REL if tight else REL * s_qdd * h)
    assert_close(ref.ed, got.ed, scale=s_ed, rel=REL if tight else REL * s_qdd * h)
    s_u = np.abs(ref.kp * ref.e).max() + np.abs(ref.kv * ref.ed).max() + (0.0 if tight else s_qdd)
    assert_close(ref.u, got.u, scale=s_u)
    assert_close(ref.qdd_ref, got.qdd_ref, scale=s_qdd)


@settings(max_examples=30, deadline=None)
@given(dx=offsets, period=st.sampled_from([0.002, 0.005, 0.01]))
def test_the_hermite_reference_is_the_reference_to_rounding(planner, dx, period):
    joints, t_hit = loop_inputs(planner, dx)
    idx = sl.point_indices(joints.t, t_hit, period)
    ref, got = both(sl.hermite_reference, joints.t, joints.q, joints.qd, joints.qdd, idx)
    scale = np.abs(joints.q).max()
    for k, (r, g) in enumerate(zip(ref, got)):
        assert_close(r, g, scale=scale / period**k)
        assert np.array_equal(r[idx], g[idx])  # the points themselves are copied


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(2, 60),
    cuts=st.integers(1, 12),
    nan=st.booleans(),
    rel=st.floats(0.0, 0.2),
)
def test_the_hulls_are_the_reference_and_hold_every_sample_of_their_window(seed, n, cuts, nan, rel):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    x = rng.normal(size=(3, n, 3)) * 10.0 ** rng.uniform(-6, 0)
    if nan:
        x[rng.integers(3), rng.integers(n), rng.integers(3)] = np.nan
    grid = np.unique(np.r_[t[0], rng.uniform(t[0] - 2e-3, t[-1] + 2e-3, cuts), t[-1]])
    grid[rng.random(grid.size) < 0.3] = t[rng.integers(n)]  # some grid times on samples
    grid = np.unique(grid)
    if grid.size < 2:
        return
    z = np.zeros(3)
    le = sl.LoopError(t, x[0], x[1], x[2], sl.SampledLoop(relative_margin=rel), z, z)
    ref, got = both(le.on_grid, grid)
    for r, g, samples in zip((ref.e, ref.ed, ref.u), (got.e, got.ed, got.u), x):
        assert np.array_equal(r.lo, g.lo, equal_nan=True) and np.array_equal(r.hi, g.hi, equal_nan=True)
        for i in range(grid.size - 1):  # (a) every sample in [t_i - dt, t_i+1 + dt] is inside
            w = (t >= grid[i] - 1e-3 + 1e-12) & (t <= grid[i + 1] + 1e-3 - 1e-12)
            inside = (g.lo[i] <= samples[w]) & (samples[w] <= g.hi[i])
            assert np.all(inside | np.isnan(samples[w]) | np.isnan(g.lo[i]))


def test_a_plan_gives_the_reference_verdict_and_compiles_nothing_new(planner):
    counts = sum(mod.warm_up() for mod in MODULES)
    assert counts == 6  # deformation 2, loop 3, sampling 1
    kernels_ = [k for mod in MODULES for k in mod.KERNELS]
    before = [len(k.signatures) for k in kernels_]
    for dx in ((0.0, 0.0), (-0.03, 0.04), (0.5, 0.5)):
        ref, got = both(planner.plan, request(dx))
        assert ref.feasible == got.feasible
        assert [r.bound for r in ref.reasons] == [r.bound for r in got.reasons]
    assert [len(k.signatures) for k in kernels_] == before
    assert all(n == 1 for n in before), [(k.__name__, k.signatures) for k in kernels_]
