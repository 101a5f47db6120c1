"""Puck-paddle impact: forward model and its inverse (paper Sec. V-A, ref. [34]; pure numpy).

Planar rigid-body impact of a disc (mass m, radius r, I = m r²/2) against a flat paddle
face that is kinematically driven (the arm is much heavier than the 0.03 kg puck, so the
puck does not change the paddle's motion). With the face normal n (out of the face,
towards the puck), t = z × n, the puck velocity v and spin ω, the contact point velocity
of the paddle u = v_p + ω_p × (q - p_c) (q = c - r n the contact point), and the impulses
per unit puck mass j_n, j_t (momentum and angular momentum about the contact point):

    v' = v + j_n n + j_t t,        ω' = ω - 2 j_t / r,
    j_n = (1 + e) (u - v)·n                    (Newton restitution on the normal approach),
    j_t = -sign(s) min(μ j_n, κ |s| / 3),      s = (v - u)·t - ω r   (slip of the contact).

κ = 1 is rigid Coulomb friction (the slip stops if the friction cone allows it). MuJoCo's
friction is a regularised constraint that damps the slip at the rate 2/timeconst over the
contact duration τ, so in the simulated cell the slip only decays by the factor
exp(-2τ/timeconst) before separation: κ = 1 - exp(-2τ/timeconst) (≈0.53 for the paddle,
0.37 for the boards). ``ImpactParams.from_cell(..., soft=True)`` (the default) uses that κ so
the planner's model agrees with the simulator; ``soft=False`` gives the rigid model of the
real, hard 3D-printed parts.

Inverse (``solve_hit``): the impulse per unit mass Δv = v'_d - v is fixed by the desired
outgoing velocity, so the only freedom is the angle β between Δv and the face normal,
limited by the friction cone |tan β| ≤ μ. The spin after the hit is ω' = ω - 2|Δv| sin β / r,
hence the φ_h minimising (ω' - ω_d)² is closed form: sin β = (ω - ω_d) r / (2|Δv|), clipped
to the cone. The paddle's normal velocity follows from restitution, its tangential velocity
from the friction law (the smallest slip that produces j_t), both at the contact point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from volley_description.kinematics import wrap_angle

from volley_perception.flight_predictor import PuckState, contact_dwell


@dataclass(frozen=True)
class ImpactParams:
    e: float  # restitution
    mu: float  # Coulomb friction coefficient
    radius: float  # puck radius (m)
    stick: float = 1.0  # κ: fraction of the slip the friction can remove (1 = rigid)
    half_thickness: float = 0.008  # paddle half size along its face normal (m)
    half_length: float = 0.08  # paddle half size along its axis (m)

    @staticmethod
    def from_cell(params: dict, kind: str = "paddle", soft: bool = True) -> "ImpactParams":
        """Restitution, friction and geometry from cell.yaml (``kind``: "paddle" or "board";
        for "board" the paddle sizes are meaningless)."""
        stick = 1.0
        if soft:
            tau = contact_dwell(params, kind)
            stick = 1.0 - math.exp(-2.0 * tau / float(params["contact"]["timeconst"]))
        hx, hy, _ = params["arm"]["paddle_half_size"]
        return ImpactParams(
            e=float(params["restitution"][kind]),
            mu=float(params["friction"][kind]),
            radius=float(params["puck"]["radius"]),
            stick=stick,
            half_thickness=float(hy),
            half_length=float(hx),
        )


@dataclass(frozen=True)
class PaddleState:
    """Paddle centre pose and twist in the table frame. ``phi``: angle of the paddle's long
    axis; ``side`` = ±1 selects the hitting face, normal n = side·(-sin φ, cos φ)."""

    x: float
    y: float
    phi: float
    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0
    side: float = 1.0

    @property
    def normal(self) -> np.ndarray:
        return self.side * np.array([-math.sin(self.phi), math.cos(self.phi)])

    @property
    def axis(self) -> np.ndarray:
        return np.array([math.cos(self.phi), math.sin(self.phi)])

    def point_velocity(self, p) -> np.ndarray:
        d = np.asarray(p, float) - np.array([self.x, self.y])
        return np.array([self.vx - self.omega * d[1], self.vy + self.omega * d[0]])


@dataclass(frozen=True)
class ImpactResult:
    after: PuckState
    j_n: float  # normal impulse per unit puck mass (m/s)
    j_t: float  # tangential impulse per unit puck mass (m/s)
    sliding: bool  # friction at the cone limit
    on_face: bool  # contact point within the paddle face (not an edge hit)
    approaching: bool  # False: no impact (separating), ``after`` = input


@dataclass(frozen=True)
class HitSolution:
    """Paddle state at the hit (table frame) that sends the puck off with ``v_out``."""

    paddle: PaddleState  # centre pose, velocity of the centre, angular velocity, face
    v_out: np.ndarray  # outgoing puck velocity (= desired)
    omega_out: float  # outgoing puck spin (closest achievable to ω_d)
    beta: float  # angle from the impulse direction to the face normal (rad)
    sliding: bool


def contact_impulse(v_rel_n: float, slip: float, p: ImpactParams) -> tuple[float, float, bool]:
    """(j_n, j_t, sliding) per unit mass for normal relative velocity ``v_rel_n`` (< 0:
    approaching) and contact slip ``slip``."""
    j_n = -(1.0 + p.e) * v_rel_n
    cap, stick = p.mu * j_n, p.stick * abs(slip) / 3.0
    sliding = stick > cap
    return j_n, -math.copysign(min(cap, stick), slip), sliding


def impact(puck: PuckState, paddle: PaddleState, p: ImpactParams) -> ImpactResult:
    """Forward model: outgoing puck state (position unchanged) for an impact at the current
    poses. The puck is assumed to touch the paddle face (its centre at r + half_thickness
    from the paddle plane)."""
    n = paddle.normal
    t = np.array([-n[1], n[0]])
    c = puck.position
    q = c - p.radius * n
    lever = float((q - np.array([paddle.x, paddle.y])) @ paddle.axis)
    on_face = abs(lever) <= p.half_length
    u = paddle.point_velocity(q)
    v = puck.velocity
    v_rel_n = float((v - u) @ n)
    if v_rel_n >= 0.0:
        return ImpactResult(puck, 0.0, 0.0, False, on_face, False)
    slip = float((v - u) @ t) - puck.omega * p.radius
    j_n, j_t, sliding = contact_impulse(v_rel_n, slip, p)
    v2 = v + j_n * n + j_t * t
    w2 = puck.omega - 2.0 * j_t / p.radius
    return ImpactResult(
        PuckState(puck.x, puck.y, float(v2[0]), float(v2[1]), float(w2)), j_n, j_t, sliding, on_face, True
    )


def solve_hit(
    puck: PuckState,
    v_out,
    p: ImpactParams,
    omega_d: float = 0.0,
    *,
    paddle_omega: float = 0.0,
    side: float = 1.0,
    offset: float = 0.0,
) -> HitSolution:
    """Inverse model: the paddle state that turns the incoming ``puck`` (position = hit
    point, velocity, spin) into outgoing velocity ``v_out`` (2,), with φ_h minimising
    (ω' - ω_d)² (Sec. V-A; ω_d = 0 cooperative). ``paddle_omega``: the paddle's angular
    velocity at the hit (ω_h, given), ``side``: hitting face, ``offset``: contact point
    along the paddle axis from its centre (m). Raises ValueError when Δv = 0."""
    v, w = puck.velocity, puck.omega
    dv = np.asarray(v_out, float) - v
    mag = float(np.linalg.norm(dv))
    if mag < 1e-9:
        raise ValueError("desired outgoing velocity equals the incoming one: no impact needed")
    beta_max = math.atan(p.mu)
    s = (w - omega_d) * p.radius / (2.0 * mag)
    beta = math.asin(max(-1.0, min(1.0, s)))
    sliding = abs(beta) >= beta_max
    beta = max(-beta_max, min(beta_max, beta))
    theta_n = math.atan2(dv[1], dv[0]) - beta
    n = np.array([math.cos(theta_n), math.sin(theta_n)])
    t = np.array([-n[1], n[0]])
    j_n, j_t = float(dv @ n), float(dv @ t)
    u_n = float(v @ n) + j_n / (1.0 + p.e)  # (u - v)·n = j_n / (1 + e)
    u_t = float(v @ t) - w * p.radius + 3.0 * j_t / p.stick  # slip s = -3 j_t / κ
    u = u_n * n + u_t * t
    phi = theta_n - side * math.pi / 2
    phi = wrap_angle(phi)
    axis = np.array([math.cos(phi), math.sin(phi)])
    q = puck.position - p.radius * n
    centre = q - p.half_thickness * n - offset * axis
    d = q - centre
    v_p = u - paddle_omega * np.array([-d[1], d[0]])
    paddle = PaddleState(
        float(centre[0]), float(centre[1]), phi, float(v_p[0]), float(v_p[1]), float(paddle_omega), float(side)
    )
    return HitSolution(paddle, np.asarray(v_out, float), float(w - 2.0 * j_t / p.radius), beta, sliding)


# --- robot base frame <-> table frame ------------------------------------------------------
def paddle_from_task(cell, robot: str, x_task, xdot_task=(0.0, 0.0, 0.0), side: float = 1.0) -> PaddleState:
    """Table-frame paddle state from the robot's task pose (x, y, φ) and velocity in its base
    frame; ``side`` = ±1 is the face in link 3's frame (+1: its +y face)."""
    pos, rot = cell.base_pose(robot)
    R, zz = np.asarray(rot)[:2, :2], math.copysign(1.0, float(np.asarray(rot)[2, 2]))
    x_task, xdot_task = np.asarray(x_task, float), np.asarray(xdot_task, float)
    c = np.asarray(pos, float)[:2] + R @ x_task[:2]
    a = R @ np.array([math.cos(x_task[2]), math.sin(x_task[2])])
    v = R @ xdot_task[:2]
    return PaddleState(
        float(c[0]), float(c[1]), math.atan2(a[1], a[0]), float(v[0]), float(v[1]), zz * float(xdot_task[2]), side * zz
    )


def task_from_paddle(cell, robot: str, paddle: PaddleState) -> tuple[np.ndarray, np.ndarray, float]:
    """Inverse of ``paddle_from_task``: (x_h, ẋ_h) in the base frame and the link-frame face."""
    pos, rot = cell.base_pose(robot)
    R, zz = np.asarray(rot)[:2, :2], math.copysign(1.0, float(np.asarray(rot)[2, 2]))
    b = R.T @ (np.array([paddle.x, paddle.y]) - np.asarray(pos, float)[:2])
    a = R.T @ paddle.axis
    v = R.T @ np.array([paddle.vx, paddle.vy])
    return (np.array([b[0], b[1], math.atan2(a[1], a[0])]), np.array([v[0], v[1], zz * paddle.omega]), paddle.side * zz)
