"""Human-like throws for the puck_thrower (issue #5), without ROS.

A person on the far side throws the puck over the net into a robot's field. Rather than
drawing speed and angle blindly (most such throws would hit the net or the boards), a throw
is drawn the way a player aims: a release point on the thrower's side, a point in the
robot's field the puck should pass through, and a flight time to get there, all from
uniform ranges; the release velocity then follows from the ballistic flight under the
in-plane gravity and the air-cushion damping (closed form, per axis:
x(t) = x0 + (v0 + g/c)(1 - e^{-ct})/c - g t / c). Spin is drawn independently. The ranges
give release speeds of roughly 1.5-3 m/s, what a person slides a puck with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .sim_core import PuckState


@dataclass(frozen=True)
class ThrowRanges:
    """Uniform ranges, in the frame of a throw towards the LEFT robot (mirrored in x for
    the right one). Release on the thrower's side of the net, target in the robot's field."""

    release_x: tuple = (0.25, 0.5)  # clear of the thrower-side paddle at rest (x = 0.7)
    release_y: tuple = (0.15, 0.6)
    target_x: tuple = (-0.75, -0.45)  # where the puck should pass ...
    target_y: tuple = (0.35, 0.75)
    flight_time: tuple = (0.6, 0.9)  # ... this long after release
    spin: tuple = (-6.0, 6.0)  # rad/s


def release_velocity(p0, p1, t: float, g: float, c: float) -> np.ndarray:
    """Velocity at p0 that reaches p1 after t s with gravity (0, -g) and damping c (1/s)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    if c <= 0:
        return np.array([(p1[0] - p0[0]) / t, (p1[1] - p0[1] + 0.5 * g * t * t) / t])
    f = (1.0 - math.exp(-c * t)) / c  # displacement per unit initial velocity
    vx = (p1[0] - p0[0]) / f
    vy = (p1[1] - p0[1] + g * t / c) / f - g / c
    return np.array([vx, vy])


class Thrower:
    """Draws throws from ``ranges`` with a seeded generator."""

    def __init__(self, gravity_in_plane: float, damping: float, seed: int = 0, ranges: ThrowRanges = ThrowRanges()):
        self.g = float(gravity_in_plane)
        self.c = float(damping)
        self.ranges = ranges
        self.rng = np.random.default_rng(seed)

    def throw(self, target_robot: str) -> PuckState:
        if target_robot not in ("left", "right"):
            raise ValueError(f"target_robot must be 'left' or 'right', got {target_robot!r}")
        r, u = self.ranges, self.rng.uniform
        sign = 1.0 if target_robot == "left" else -1.0
        p0 = np.array([sign * u(*r.release_x), u(*r.release_y)])
        p1 = np.array([sign * u(*r.target_x), u(*r.target_y)])
        v = release_velocity(p0, p1, u(*r.flight_time), self.g, self.c)
        return PuckState(
            float(p0[0]), float(p0[1]), float(u(-math.pi, math.pi)), float(v[0]), float(v[1]), float(u(*r.spin))
        )


def closest_approach(
    throw: PuckState,
    others,
    g: float,
    c: float,
    half_width: float,
    length: float,
    radius: float,
    horizon: float,
    dt: float = 0.01,
) -> float:
    """Closest approach (m, centre to centre) within ``horizon`` s between a throw and each
    puck of ``others`` (PuckStates), every flight free and damped (the closed form of
    ``release_velocity``) and clipped to the table (a puck on a board stays on it); inf
    without others. A cheap look ahead for a thrower that waits for a clear moment, not a
    simulation: hits and bounces off the boards are not modelled."""
    if not others:
        return math.inf
    t = np.arange(0.0, horizon + 1e-9, dt)[:, None]
    lo = np.array([-half_width + radius, radius])
    hi = np.array([half_width - radius, length - radius])

    def flight(s: PuckState) -> np.ndarray:
        p0, v0, a = np.array([s.x, s.y]), np.array([s.vx, s.vy]), np.array([0.0, -g])
        if c <= 1e-9:
            p = p0 + v0 * t + 0.5 * a * t * t
        else:
            p = p0 + (v0 - a / c) * (1.0 - np.exp(-c * t)) / c + (a / c) * t
        return np.clip(p, lo, hi)

    mine = flight(throw)
    return float(min(np.linalg.norm(flight(o) - mine, axis=1).min() for o in others))


def in_turn(
    others, target: str, net_band: float, rest_speed: float, lost_below_y: float, band_start: float = 0.0
) -> bool:
    """Juggling: whether a puck thrown at ``target`` now comes to it in turn with the others.

    True when every other puck in play (faster than ``rest_speed``, above ``lost_below_y``)
    moves away from ``target`` inside the band from ``band_start`` to ``band_start +
    net_band`` m past the net (x = 0; a negative ``band_start`` starts the band in the target
    robot's field). The target robot has then just hit it; a throw reaches that robot about
    0.75 s later and the other puck comes back after a whole cycle (1.75-1.9 s in juggling),
    so the robot meets the two about half a cycle apart, where a return plus a swing from rest
    fit between (cells.JUGGLE_HIT_SPACING). With the band just past the net (``band_start``
    0) the throw comes 0.35-0.55 s after that hit, which leaves the thrown puck only 0.45-0.65 s
    before the other's next hit at the target robot; starting the band in the target's field
    throws earlier, nearer half a cycle (cells.JUGGLE_TURN_BAND). Without others in play:
    True."""
    away = 1.0 if target == "left" else -1.0  # the left robot's field is x < 0
    for s in others:
        if math.hypot(s.vx, s.vy) <= rest_speed or s.y <= lost_below_y:
            continue
        if not (band_start <= away * s.x <= band_start + net_band and away * s.vx > 0.0):
            return False
    return True


class RallyWatch:
    """When the puck_thrower's next ``per_rally`` throw is due, from the puck's ground truth.

    A rally is over once the thrown puck rested (speed below ``rest_speed``) for
    ``settle_time``, touched the bottom board (its centre below ``lost_below_y``; 0: off) and
    ``settle_time`` passed since, or ``rally_timeout`` passed since the throw. Samples are
    judged only from the moment the ground truth shows the thrown puck in flight (faster
    than ``rest_speed``, above ``lost_below_y``): the sim applies a set_state a few steps
    after its stamp, and the samples before that still show the old puck resting at the
    bottom, which would end the new rally before it began. Times in integer nanoseconds.
    """

    def __init__(self, settle_time: float, rest_speed: float, lost_below_y: float, rally_timeout: float):
        self.settle_ns = int(round(settle_time * 1e9))
        self.timeout_ns = int(round(rally_timeout * 1e9))
        self.rest_speed, self.lost_below_y = float(rest_speed), float(lost_below_y)
        self.thrown_ns: int | None = None
        self.in_flight = False
        self.resting_since_ns: int | None = None
        self.lost_since_ns: int | None = None

    def thrown(self, t_ns: int) -> None:
        """A throw was published at ``t_ns``: a new rally starts."""
        self.thrown_ns, self.in_flight = int(t_ns), False
        self.resting_since_ns = self.lost_since_ns = None

    def over(self, t_ns: int, speed: float, y: float) -> bool:
        """Feed one ground-truth sample; True once the rally is over (before any throw: never)."""
        if self.thrown_ns is None:
            return False
        self.in_flight = self.in_flight or (speed >= self.rest_speed and y >= self.lost_below_y)
        if self.in_flight:
            self.resting_since_ns = (self.resting_since_ns or t_ns) if speed < self.rest_speed else None
            if self.lost_below_y > 0 and y < self.lost_below_y:
                self.lost_since_ns = self.lost_since_ns or t_ns
        settled = any(
            since is not None and t_ns - since >= self.settle_ns
            for since in (self.resting_since_ns, self.lost_since_ns)
        )
        return settled or t_ns - self.thrown_ns >= self.timeout_ns
