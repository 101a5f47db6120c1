"""Puck state estimator on simulated flights seen through the default mocap (issue #5).

Run with ``-s`` to see the convergence table."""

import math

import numpy as np
import pytest

from volley_description import load_cell_params
from volley_perception.mocap import MocapConfig, MocapEmulator, MocapFrame
from volley_perception.puck_estimator import (
    EstimatorConfig,
    NonFiniteError,
    Outcome,
    OutOfTableError,
    PuckEstimator,
    TimeReversalError,
)

PARAMS = load_cell_params()
G = PARAMS["table"]["gravity"] * math.sin(math.radians(PARAMS["table"]["tilt_deg"]))
C = PARAMS["puck"]["linear_damping"]
CW = PARAMS["puck"]["angular_damping"]
E = PARAMS["restitution"]["board"]
R = PARAMS["puck"]["radius"]
W = PARAMS["table"]["width"]
FRAME_NS = 4_000_000


def truth(x0, v0, yaw0, w0, t, e_board=E):
    """Reference flight, independent of the estimator's code: 0.1 ms explicit steps of the
    damped, gravity-driven ODE with an instantaneous reflection at the right board."""
    n = int(round(t / 1e-4))
    p, v, yaw, w = np.array(x0, float), np.array(v0, float), yaw0, w0
    dt = 1e-4
    bounced_at = None
    for k in range(n):
        a = -C * v + (0.0, -G)
        # midpoint (exact to O(dt^3) for this linear ODE)
        vm = v + 0.5 * dt * a
        p = p + dt * vm
        v = v + dt * (-C * vm + (0.0, -G))
        yaw += dt * w * (1 - 0.5 * CW * dt)
        w *= math.exp(-CW * dt)
        if p[0] > W / 2 - R and v[0] > 0:
            v[0] = -e_board * v[0]
            p[0] = 2 * (W / 2 - R) - p[0]
            bounced_at = (k + 1) * dt
    return p, v, yaw, w, bounced_at


def flight(rng, n_frames, x0=None, v0=None, e_board=E, mocap=None):
    """Sample a flight every 4 ms; yields (t_ns, true state, mocap output)."""
    # defaults: a free flight over the net, clear of all boards for 0.44 s
    x0 = np.array(x0 if x0 is not None else (rng.uniform(-0.6, 0.6), rng.uniform(0.45, 0.9)))
    v0 = np.array(v0 if v0 is not None else (rng.uniform(-1.0, 1.0), rng.uniform(0.6, 1.5)))
    yaw0, w0 = rng.uniform(-math.pi, math.pi), rng.uniform(-20, 20)
    mocap = mocap or MocapEmulator(MocapConfig(seed=int(rng.integers(1 << 30))))
    p, v, yaw, w = x0.copy(), v0.copy(), yaw0, w0
    out = []
    for k in range(n_frames):
        if k:
            p, v, yaw, w, b = truth(p, v, yaw, w, FRAME_NS * 1e-9, e_board)
        m = mocap.capture(k * FRAME_NS, p[0], p[1], math.remainder(yaw, 2 * math.pi))
        out.append((k * FRAME_NS, p.copy(), v.copy(), yaw, w, m))
    return out


@pytest.mark.slow
def test_velocity_error_converges_with_frames_for_the_default_noise():
    rng = np.random.default_rng(7)
    checkpoints = (2, 3, 5, 10, 20, 40, 80)
    errs = {n: [] for n in checkpoints}
    werrs = {n: [] for n in checkpoints}
    for _ in range(100):
        est = PuckEstimator.from_cell_params(PARAMS)
        used = 0
        for t, p, v, yaw, w, m in flight(rng, 110):
            if not isinstance(m, MocapFrame):
                continue
            assert est.update(m.capture_time_ns, m.x, m.y, m.yaw, m.n_markers) != Outcome.REINITIALISED
            used += 1
            if used in errs:
                s = est.state
                errs[used].append(math.hypot(s.vx - v[0], s.vy - v[1]))
                werrs[used].append(abs(s.omega - w))
    print("\nvelocity error vs frames fused (default mocap: 4 markers, sigma 0.5 mm, dropouts, ghosts)")
    print(" frames ~time[ms]  |v| err median  p90 [mm/s]   omega err median  p90 [rad/s]")
    for n in checkpoints:
        e, ew = np.array(errs[n]) * 1e3, np.array(werrs[n])
        print(
            f" {n:6d}  {4 * (n - 1):8d}  {np.median(e):14.1f}  {np.percentile(e, 90):10.1f}"
            f"   {np.median(ew):16.2f}  {np.percentile(ew, 90):10.2f}"
        )
    med = {n: np.median(errs[n]) for n in checkpoints}
    assert med[20] < 0.02  # the bar: < 2 cm/s after 20 frames
    assert med[80] < 0.005
    assert all(med[a] >= med[b] for a, b in zip(checkpoints[2:], checkpoints[3:]))  # monotone from 5 on


def test_gate_rejects_injected_outliers():
    rng = np.random.default_rng(3)
    est = PuckEstimator.from_cell_params(PARAMS)
    rejected = injected = 0
    errs = []
    for k, (t, p, v, yaw, w, m) in enumerate(flight(rng, 120)):
        if not isinstance(m, MocapFrame):
            continue
        x, y = m.x, m.y
        if k > 20 and k % 10 == 0:  # a 1-3 cm jump, as a wrong rigid fit would give
            injected += 1
            ang = rng.uniform(-math.pi, math.pi)
            d = rng.uniform(0.01, 0.03)
            x, y = x + d * math.cos(ang), y + d * math.sin(ang)
            assert est.update(t, x, y, m.yaw, m.n_markers) == Outcome.REJECTED
            rejected += 1
        else:
            assert est.update(t, x, y, m.yaw, m.n_markers) in (Outcome.ACCEPTED, Outcome.INITIALISED)
        if k > 20:
            errs.append(math.hypot(est.state.vx - v[0], est.state.vy - v[1]))
    assert injected >= 8 and rejected == injected
    assert np.median(errs) < 0.02  # the outliers did not pull the estimate


def _bounce_run(e_board, seed):
    rng = np.random.default_rng(seed)
    est = PuckEstimator.from_cell_params(PARAMS)
    # towards the right board at 1.5 m/s: reaches it after ~0.1 s (25 frames)
    frames = flight(rng, 60, x0=(W / 2 - R - 0.15, 0.5), v0=(1.5, 1.0), e_board=e_board)
    t_bounce = None
    outcomes, errs = [], []
    for t, p, v, yaw, w, m in frames:
        if t_bounce is None and v[0] < 0:
            t_bounce = t
        if isinstance(m, MocapFrame):
            o = est.update(t, m.x, m.y, m.yaw, m.n_markers)
            s = est.state
            outcomes.append((t, o))
            errs.append((t, math.hypot(s.vx - v[0], s.vy - v[1])))
    return t_bounce, outcomes, errs


@pytest.mark.parametrize("e_board, kind", [(E, Outcome.BOUNCE), (0.5, Outcome.BOUNCE_REINIT)])
def test_bounce_is_detected_and_the_estimate_recovers_within_a_few_frames(e_board, kind):
    """With the cell's restitution the prediction goes through the bounce (BOUNCE); with a
    board far softer than modelled the frame is gated out next to the board and the velocity
    re-initialised (BOUNCE_REINIT). Either way the velocity is good again 5 frames later."""
    t_b, outcomes, errs = _bounce_run(e_board, seed=11)
    detected = [t for t, o in outcomes if o in (Outcome.BOUNCE, Outcome.BOUNCE_REINIT)]
    assert kind in [o for _, o in outcomes]
    assert detected and abs(detected[0] - t_b) <= 2 * FRAME_NS
    assert Outcome.REINITIALISED not in [o for _, o in outcomes]
    before = [e for t, e in errs if t_b - 40 * FRAME_NS < t < t_b - FRAME_NS]
    after = [e for t, e in errs if t >= t_b + 5 * FRAME_NS]
    assert np.median(before) < 0.02
    assert max(after) < 0.1 and np.median(after) < 0.03


def test_a_jump_away_from_the_boards_reinitialises_the_track():
    """A paddle hit / throw: the puck is elsewhere and stays there; two consistent frames
    re-initialise instead of rejecting forever."""
    est = PuckEstimator.from_cell_params(PARAMS)
    for k in range(10):
        est.update(k * FRAME_NS, 0.5 + 0.004 * k, 0.8, 0.0)
    outs = [est.update((10 + k) * FRAME_NS, -0.3 - 0.004 * k, 0.9, 0.0) for k in range(3)]
    assert outs == [Outcome.REJECTED, Outcome.REINITIALISED, Outcome.ACCEPTED]
    assert est.state.x == pytest.approx(-0.308, abs=1e-3)
    assert est.state.vx == pytest.approx(-1.0, abs=0.3)


def test_invalid_input_raises_clear_errors_and_leaves_the_state():
    est = PuckEstimator.from_cell_params(PARAMS)
    est.update(0, 0.5, 0.8, 0.1)
    est.update(FRAME_NS, 0.504, 0.8, 0.1)
    before = est.state
    with pytest.raises(TimeReversalError) as err:
        est.update(FRAME_NS, 0.508, 0.8, 0.1)
    assert err.value.field == "capture_time"
    with pytest.raises(TimeReversalError):
        est.update(0, 0.508, 0.8, 0.1)
    with pytest.raises(OutOfTableError) as err:
        est.update(2 * FRAME_NS, 1.5, 0.8, 0.1)
    assert err.value.field == "pose.position"
    with pytest.raises(NonFiniteError) as err:
        est.update(2 * FRAME_NS, float("nan"), 0.8, 0.1)
    assert "x" in err.value.field
    assert isinstance(err.value, ValueError)
    after = est.state
    assert after.t_ns == before.t_ns and np.array_equal(after.state, before.state)
    assert est.update(2 * FRAME_NS, 0.508, 0.8, 0.1) == Outcome.ACCEPTED


def test_yaw_is_unwrapped_through_pi():
    est = PuckEstimator.from_cell_params(PARAMS)
    w = 30.0
    for k in range(60):
        yaw = math.remainder(3.0 + w * k * 0.004, 2 * math.pi)
        est.update(k * FRAME_NS, 0.0 + 0.1, 0.8, yaw)
    assert est.state.omega == pytest.approx(w, abs=0.5)


def test_predict_goes_through_the_board():
    est = PuckEstimator.from_cell_params(PARAMS, EstimatorConfig())
    x0 = W / 2 - R - 0.05
    for k in range(20):
        est.update(k * FRAME_NS, x0 - 0.08 + 0.004 * k, 0.8, 0.0)  # 1 m/s towards the right board
    pred = est.predict(est.t_ns + 100_000_000)
    assert pred.vx == pytest.approx(-E * 1.0, abs=0.05)
    assert pred.x < W / 2 - R
