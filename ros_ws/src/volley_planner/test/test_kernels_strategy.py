"""The compiled hit strategy (``strategy.search_kernels``, ``volley_perception.flight_kernels``)
against the numpy reference: the same flights, the same rows, the same chosen hit.

The kernels evaluate point functions (no intervals), so "enclosure" here is agreement with
the closed form evaluated by plain numpy, and "never looser" is agreement to rounding
(1e-9, scaled) of every row the choice depends on."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from volley_perception import estimator_kernels, flight_kernels
from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_perception.puck_estimator import PuckEstimator
from volley_common import kernels
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.strategy import search_kernels
from volley_planner.strategy.config import FilterConfig, StrategyConfig
from volley_planner.strategy.hit_search import HitStrategy, warm_up
from volley_planner.strategy.request_filter import RequestFilter
from volley_sim.throws import Thrower

TOL = 1e-9


@pytest.fixture(scope="module")
def fp(cell):
    return FlightPredictor(cell)


@pytest.fixture(scope="module")
def strategy(cell, fp):
    hits = [(m.spec.hit, m.spec.hit_velocity) for m in MotionDatabase.load()]
    return HitStrategy(cell, "left", StrategyConfig(), fp, database_hits=hits)


def seeded_throws(cell, n, seed, robot="left"):
    th = Thrower(cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=seed)
    return [PuckState(s.x, s.y, s.vx, s.vy, s.wz) for s in (th.throw(robot) for _ in range(n))]


def both(fn):
    """``fn()`` with the numpy reference, then with the compiled kernels."""
    out = {}
    for name in ("numpy", "compiled"):
        with kernels.use(name):
            out[name] = fn()
    return out["numpy"], out["compiled"]


def close(a, b, tol=TOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.maximum(1.0, np.abs(a))
    return a.shape == b.shape and bool(np.all((np.abs(a - b) <= tol * scale) | (np.isnan(a) & np.isnan(b))))


def same_plan(a, b):
    """The same result: reason, counts and the chosen hit (t_h, hit state, return)."""
    assert (a.reason, a.evaluated, a.admissible) == (b.reason, b.evaluated, b.admissible)
    if a.plan is None:
        return b.plan is None
    p, q = a.plan, b.plan
    fields = ("t_hit", "flight_time", "omega_out", "apex", "cost", "opponent_manipulability", "t_partner")
    assert all(close(getattr(p, f), getattr(q, f)) for f in fields), [(getattr(p, f), getattr(q, f)) for f in fields]
    for f in ("x_base", "xd_base", "q", "v_out", "landing", "opponent_velocity"):
        assert close(getattr(p, f), getattr(q, f)), (f, getattr(p, f), getattr(q, f))
    assert close(p.puck_in.as_array(), q.puck_in.as_array())
    return True


def same_flight(a, b):
    assert (len(a.segments), len(a.bounces), a.settled) == (len(b.segments), len(b.bounces), b.settled)
    assert close(a.t_end, b.t_end)
    for x, y in zip(a.segments, b.segments):
        assert x.kind == y.kind and close(x.t0, y.t0)
        assert close(x.s0, y.s0) and close(x.t1, y.t1) and close(x.v_t_mean, y.v_t_mean)
    for x, y in zip(a.bounces, b.bounces):
        assert x.obstacle == y.obstacle and close(x.t, y.t) and close(x.normal, y.normal)
        assert close(x.after.as_array(), y.after.as_array())


def test_warm_up_compiles_each_kernel_once_and_a_plan_adds_no_signature(cell, strategy, fp):
    assert warm_up() > 0
    dispatchers = [*search_kernels.KERNELS, *flight_kernels.KERNELS, *estimator_kernels.KERNELS]
    assert all(len(f.signatures) == 1 for f in dispatchers), [(f.__name__, f.signatures) for f in dispatchers]
    with kernels.use("compiled"):
        flt = RequestFilter(strategy, FilterConfig())
        for s in seeded_throws(cell, 3, seed=1):
            flt.reset()
            flt.step(0.0, s)
            if flt.committed is not None:
                flt.step(0.05, fp.predict(s, 1.0).state_at(0.05))
    assert all(len(f.signatures) == 1 for f in dispatchers), [(f.__name__, f.signatures) for f in dispatchers]


def test_seeded_throws_give_the_same_flight_and_the_same_chosen_hit(cell, fp, strategy):
    chosen = 0
    for s in seeded_throws(cell, 25, seed=3):
        a, b = both(lambda: fp.predict(s, strategy.config.max_lead + 0.01, 0.0))
        same_flight(a, b)
        ra, rb = both(lambda: strategy.plan(fp.predict(s, strategy.config.max_lead + 0.01, 0.0), 0.0))
        chosen += same_plan(ra, rb) and ra.plan is not None
    assert chosen >= 10


def test_the_request_filter_issues_the_same_requests(cell, fp, strategy):
    """Noisy re-estimates along seeded flights: fresh plans, then the hysteresis updates."""

    def run(s):
        flt, truth, rng, out = RequestFilter(strategy, FilterConfig()), fp.predict(s, 2.0), np.random.default_rng(0), []
        for k in range(150):
            x = truth.state_at(k * 0.004).as_array()
            x[:4] += rng.normal(0, [0.0003, 0.0003, 0.003, 0.003])
            d = flt.step(k * 0.004, PuckState.from_array(x))
            out.append((d.publish, d.why, d.plan))
        return out

    for s in seeded_throws(cell, 4, seed=7):
        a, b = both(lambda: run(s))
        assert [x[:2] for x in a] == [x[:2] for x in b]
        for (_, _, p), (_, _, q) in zip(a, b):
            assert (p is None) == (q is None)
            if p is not None:
                assert close(p.t_hit, q.t_hit) and close(p.x_base, q.x_base) and close(p.xd_base, q.xd_base)


puck_states = st.builds(
    PuckState,
    st.floats(0.1, 1.1),
    st.floats(0.1, 1.5),
    st.floats(-3.5, 0.5),
    st.floats(-2.0, 2.5),
    st.floats(-20.0, 20.0),
)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(puck_states, st.sampled_from(["cooperative", "competitive", "human"]), st.booleans(), st.booleans())
def test_random_flights_and_configs_give_the_same_hit(cell, fp, s, mode, band, inertia):
    cfg = StrategyConfig(mode=mode, apex_band=(0.6, 1.3) if band else None, arm_inertia=inertia)
    strat = HitStrategy(cell, "left", cfg, fp)
    ra, rb = both(lambda: strat.plan(fp.predict(s, cfg.max_lead + 0.01, 0.0), 0.0))
    same_plan(ra, rb)


@settings(max_examples=60, deadline=None)
@given(
    st.builds(
        PuckState, st.floats(-1.1, 1.1), st.floats(0.04, 1.56), st.floats(-4, 4), st.floats(-4, 4), st.floats(-30, 30)
    ),
    st.floats(0.05, 3.0),
)
def test_the_compiled_flight_is_the_closed_form_between_contacts(fp, s, horizon):
    """Every segment of the compiled flight, sampled inside, is the numpy closed form from
    the segment's start (``FlightModel.propagate`` / the dwell drift); the contacts agree."""
    a, b = both(lambda: fp.predict(s, horizon, 1.0))
    same_flight(a, b)
    times = np.linspace(b.t0 - 0.05, b.t_end + 0.05, 97)
    with kernels.use("compiled"):
        got, contact = b.states_at(times), b.in_contact(times)
    with kernels.use("numpy"):
        want, want_contact = b.states_at(times), b.in_contact(times)
        for seg in b.segments:
            if seg.kind == "flight" and seg.t1 > seg.t0:
                t = np.linspace(seg.t0, seg.t1, 5)[1:-1]
                assert close(fp.model.propagate(seg.s0, t - seg.t0), b.states_at(t))
    assert close(got, want) and np.array_equal(contact, want_contact)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["left", "right"]))
def test_the_hitting_region_and_the_map_agree(fp, strategy, seed, robot):
    xy = np.random.default_rng(seed).uniform([-1.25, -0.05], [1.25, 1.65], (200, 2))
    region = fp.regions[robot]
    a, b = both(lambda: region.contains(xy))
    assert np.array_equal(a, b)
    a, b = both(lambda: strategy.opp_map(xy))
    assert np.array_equal(a, b)


def test_mass_ratio_and_the_solve_match_numpy(strategy):
    rng = np.random.default_rng(2)
    q, n = rng.uniform(-2, 2, (40, 3)), rng.normal(size=(40, 2))
    n /= np.linalg.norm(n, axis=1)[:, None]
    want = strategy._mass_ratio(q, n)
    A = np.empty((3, 4))
    got = [search_kernels.mass_ratio(*qi, *ni, strategy._static, A) for qi, ni in zip(q, n)]
    assert close(want, got)
    assert all(0.0 < g < 1.0 and math.isfinite(g) for g in got)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_estimator_gives_the_same_outcomes_and_estimates(cell, fp, seed):
    """Noisy 250 Hz frames of a predicted flight with board bounces, dropped frames and
    outliers through both estimators: the same outcome per frame, states and covariances
    within 1e-9 (scaled)."""
    rng = np.random.default_rng(seed)
    s = PuckState(rng.uniform(-1.0, 1.0), rng.uniform(0.1, 1.5), *rng.uniform(-3, 3, 2), rng.uniform(-10, 10))
    truth = fp.predict(s, 1.2)
    frames = []
    for k in range(300):
        if rng.random() < 0.05:
            continue  # dropped
        x = truth.state_at(k * 0.004)
        noise = rng.normal(0, [3e-4, 3e-4, 0.015]) * (30 if rng.random() < 0.03 else 1)
        frames.append((k * 4_000_000, x.x + noise[0], x.y + noise[1], 0.3 + x.omega * k * 0.004 + noise[2]))

    def run():
        est, out = PuckEstimator.from_cell_params(cell.params), []
        for f in frames:
            try:
                outcome = est.update(*f)
            except ValueError as e:
                out.append((type(e).__name__, None, None))
                continue
            out.append((outcome, est.s.copy(), est.P.copy()))
        return out

    with kernels.use("numpy"):
        a = run()
    with kernels.use("compiled"):
        b = run()
    assert [x[0] for x in a] == [x[0] for x in b]
    for (_, sa, pa), (_, sb, pb) in zip(a, b):
        assert sa is None or (close(sa, sb) and close(pa, pb))
