"""Scripted ground truth for referee tests with several pucks (no physics engine): each puck
flies in the referee's own discrete free-flight model (in-plane gravity and air-cushion
damping of cell.yaml, one sample per 1 ms step), and a contact is one velocity change at
the sample after the puck reached a point touching the object (a paddle face, the net).
So every impulse is exactly where the script puts it, and there is nothing else.

    s = PuckScript(cell, "puck2")
    s.throw(1.0, (0.5, 0.9), face_point(cell, "left"), 0.6)   # set_state + flight to the face
    s.hit_to(face_point(cell, "right"), 0.8)                  # the left paddle sends it right
    s.bounce((-0.5, 0.0), 0.05)                               # e.g. off the net
    feed(ref, cell, [s, ...], t_end)                          # joint states at rest + ground truth

Used by ros_ws/src/volley_referee/test/test_referee.py and tests/test_referee_two_pucks.py.
"""

from __future__ import annotations

import math

import numpy as np

DT = 1e-3
ROBOTS = ("left", "right")


def _t(k: int) -> float:
    return round(k * DT, 9)


class PuckScript:
    """Ground-truth samples (t, x, y, vx, vy) of one puck, set_states and contact times."""

    def __init__(self, cell, name: str = "puck"):
        self.name = name
        self.g = float(cell.gravity_in_plane)
        self.c = float(cell.params["puck"]["linear_damping"])
        self.samples: list[tuple] = []  # (t, x, y, vx, vy)
        self.set_states: list[tuple] = []  # (t, x, y, vx, vy)
        self.contacts: list[float] = []  # sim time of each contact (the referee's t_contact)
        self.k = None  # step of the last sample

    # --- the discrete model ------------------------------------------------------------------
    def _step(self, x, v):
        a = 1.0 - DT * self.c
        v1 = np.array([a * v[0], a * v[1] - DT * self.g])
        return x + 0.5 * DT * (v + v1), v1

    def _fly(self, x, v, n):
        for _ in range(n):
            x, v = self._step(x, v)
        return x, v

    def _affine(self, n):
        """x_n = x_0 + alpha v_0 + beta after n steps from (x_0, v_0)."""
        zero = np.zeros(2)
        beta, _ = self._fly(zero, zero, n)
        xa, _ = self._fly(zero, np.array([1.0, 0.0]), n)
        return xa[0] - beta[0], beta

    def _emit(self, x, v):
        self.k += 1
        self.samples.append((_t(self.k), float(x[0]), float(x[1]), float(v[0]), float(v[1])))

    def _coast_steps(self, n):
        t, x, y, vx, vy = self.samples[-1]
        x, v = np.array([x, y]), np.array([vx, vy])
        for _ in range(n):
            x, v = self._step(x, v)
            self._emit(x, v)

    @property
    def t(self) -> float:
        return _t(self.k)

    # --- script ------------------------------------------------------------------------------
    def throw(self, t0: float, start, to, flight: float) -> None:
        """A set_state at ``t0`` at ``start`` whose free flight reaches ``to`` after ``flight``
        (the sim applies it at the next step: the first sample is at t0 + 1 ms). A throw
        while the script still flies cuts it there (a rethrow during play)."""
        k0, n = int(round(t0 / DT)), int(round(flight / DT))
        if self.k is not None and k0 <= self.k:
            self.samples = [s for s in self.samples if s[0] <= _t(k0) + 1e-12]
            self.contacts = [t for t in self.contacts if t < _t(k0)]
        start, to = np.asarray(start, float), np.asarray(to, float)
        alpha, beta = self._affine(n)
        v0 = (to - start - beta) / alpha
        self.set_states.append((_t(k0), float(start[0]), float(start[1]), float(v0[0]), float(v0[1])))
        self.k = k0
        x, v = start, v0
        for _ in range(n):
            x, v = self._step(x, v)
            self._emit(x, v)
        assert np.allclose(x, to, atol=1e-9)

    def hit_to(self, to, flight: float) -> None:
        """A contact at the last sample's position: the next sample leaves with the velocity
        that reaches ``to`` ``flight`` after the last sample."""
        n = int(round(flight / DT))
        t, x, y, vx, vy = self.samples[-1]
        b, v_in = np.array([x, y]), np.array([vx, vy])
        alpha, beta = self._affine(n - 1)
        v_out = (np.asarray(to, float) - b - 0.5 * DT * v_in - beta) / (0.5 * DT + alpha)
        self.contacts.append(t)
        x1 = b + 0.5 * DT * (v_in + v_out)
        self._emit(x1, v_out)
        self._coast_steps(n - 1)
        assert np.allclose(self.samples[-1][1:3], to, atol=1e-9)

    def bounce(self, v_out, coast: float) -> None:
        """A contact at the last sample's position leaving with ``v_out``, then free flight."""
        t, x, y, vx, vy = self.samples[-1]
        v_in, v_out = np.array([vx, vy]), np.asarray(v_out, float)
        self.contacts.append(t)
        self._emit(np.array([x, y]) + 0.5 * DT * (v_in + v_out), v_out)
        self._coast_steps(int(round(coast / DT)) - 1)

    def coast(self, duration: float) -> None:
        self._coast_steps(int(round(duration / DT)))

    def velocity_at(self, t: float) -> np.ndarray:
        s = next(s for s in self.samples if abs(s[0] - t) < 0.5 * DT)
        return np.array(s[3:5])


def paddle_at_rest(cell, robot: str):
    """Centre, axis and face normal (table frame) of ``robot``'s paddle at its rest pose."""
    x, y, phi = (float(v) for v in cell.params["arm"]["rest_task"])
    pos, rot = cell.base_pose(robot)
    rot = np.asarray(rot, float)[:2, :2]
    centre = np.asarray(pos, float)[:2] + rot @ np.array([x, y])
    axis = rot @ np.array([math.cos(phi), math.sin(phi)])
    normal = np.array([-axis[1], axis[0]])
    if normal[1] < 0:
        normal = -normal  # the face towards the table's middle (up-slope)
    return centre, axis, normal


def face_point(cell, robot: str, along: float = 0.0, gap: float = 0.001) -> np.ndarray:
    """A puck centre touching ``robot``'s resting paddle face, ``along`` m from its centre."""
    centre, axis, normal = paddle_at_rest(cell, robot)
    half = float(cell.params["arm"]["paddle_half_size"][1])
    r = float(cell.params["puck"]["radius"])
    return centre + along * axis + (half + r + gap) * normal


def net_point(cell, y: float, gap: float = 0.001) -> np.ndarray:
    """A puck centre touching the net's left face at height ``y``."""
    t = cell.params["table"]
    return np.array([-(t["net_thickness"] / 2 + cell.params["puck"]["radius"] + gap), y])


def min_distance(a: PuckScript, b: PuckScript) -> float:
    """Smallest distance between the two pucks at common stamps."""
    pb = {s[0]: s[1:3] for s in b.samples}
    d = [math.hypot(s[1] - pb[s[0]][0], s[2] - pb[s[0]][1]) for s in a.samples if s[0] in pb]
    return min(d) if d else math.inf


def events_by_step(scripts, t_end: float, set_state_delay=None) -> dict:
    """step -> [("set_state" | "puck", name, values)] in feeding order; ``set_state_delay``:
    {puck: s} -- that puck's set_states arrive this much later (with their own stamps)."""
    out: dict = {}
    for s in scripts:
        late = (set_state_delay or {}).get(s.name, 0.0)
        for st in s.set_states:
            out.setdefault(int(round((st[0] + late) / DT)), []).append(("set_state", s.name, st))
        for sm in s.samples:
            out.setdefault(int(round(sm[0] / DT)), []).append(("puck", s.name, sm))
    return {k: v for k, v in out.items() if k * DT <= t_end + 1e-9}


def feed(ref, cell, scripts, t_end: float, t_start: float = 0.5, each_step=None, set_state_delay=None) -> None:
    """Feed ``ref`` (a volley_referee.referee.Referee) as the node would: every step the joint
    states of both arms at rest, then each puck's set_state / ground truth of that step;
    ``each_step(t)`` after them (effort commands, requests); ``set_state_delay`` as in
    events_by_step."""
    rest = {r: tuple(float(v) for v in cell.rest_q(r)) for r in ref.robots}
    steps = events_by_step(scripts, t_end, set_state_delay)
    for k in range(int(round(t_start / DT)), int(round(t_end / DT)) + 1):
        t = _t(k)
        for r, q in rest.items():
            ref.add_paddle(r, t, q, (0.0, 0.0, 0.0))
        for kind, name, v in steps.get(k, []):
            if name not in ref.pucks:  # a referee that knows fewer pucks
                continue
            if kind == "set_state":
                ref.add_set_state(v[0], v[1], v[2], v[3], v[4], puck=name)
            else:
                ref.add_puck(*v, puck=name)
        if each_step is not None:
            each_step(t)


def juggle(cell, pucks=("puck", "puck2")):
    """Two pucks juggled by both robots, then a net fault of puck2 (see test_referee.py):

    puck:  throw 1.00 -> left 1.60 -> right 2.40 -> left 3.50 -> right 4.30 -> (flying on)
    puck2: throw 1.45 -> left 2.05 -> right 2.85 -> left 3.95 -> the net 4.20 (left's fault)

    Left sends a puck right on a low orbit (0.8 s), right sends it back on a high one (1.1 s).
    """
    a, b = PuckScript(cell, pucks[0]), PuckScript(cell, pucks[1])
    fl, fr = face_point(cell, "left"), face_point(cell, "right")
    low, high = 0.8, 1.1
    a.throw(1.0, (0.5, 0.9), fl, 0.6)
    a.hit_to(fr, low)
    a.hit_to(fl, high)
    a.hit_to(fr, low)
    a.hit_to(fl, high)  # right's return at 4.30; the script stops before it lands
    b.throw(1.45, (0.6, 1.0), fl, 0.6)
    b.hit_to(fr, low)
    b.hit_to(fl, high)
    b.hit_to(net_point(cell, 0.2), 0.25)
    v = b.samples[-1][3:5]
    b.bounce((-0.6 * v[0], v[1]), 0.05)
    return a, b
