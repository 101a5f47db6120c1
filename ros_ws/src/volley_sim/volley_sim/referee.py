"""The referee of the volley cell (issue #6), without ROS: it watches the ground truth and
says what happened -- throws, hits, good returns, faults, rally lengths, how well each hit
matched its request, and whether any commanded torque left its certified bound.

    ref = Referee(load_cell())                # pucks=("puck", "puck2"): several pucks (juggling)
    ref.add_paddle("left", t, q, qd)          # /<robot>/joint_states
    ref.add_puck(t, x, y, vx, vy)             # /sim/puck/ground_truth (table frame)
    ref.add_set_state(t, x, y, vx, vy)        # /sim/puck/set_state (a throw or a placement)
    ref.add_puck(t, x, y, vx, vy, puck="puck2")   # /sim/puck2/ground_truth (likewise add_set_state)
    ref.add_hit_request(req)                  # volley_common.hit_request.HitRequest
    ref.add_effort(robot, t, tau)             # /<robot>/effort_command
    ref.add_feasibility(parse_feasibility(robot, key_values))   # /<robot>/feasibility
    for ev in ref.poll_events(): ...          # Event(kind, t, robot, data)
    ref.score(); ref.finish() -> summary dict (JSON-ready)

All times are sim seconds. The node (referee_node) only turns messages into these calls.

Contacts (from the ground truth alone)
--------------------------------------
Between two ground-truth samples the free puck obeys v' = v + Δt (g - c v) with the in-plane
gravity g = (0, -g sin α) and the air-cushion damping c (cell.yaml); the *residual*
r = v' - v - Δt (g - c v) is the impulse per unit mass that some contact gave it. The cell's
objects are the two paddles (rectangles of ``paddle_half_size`` around the paddle centre,
along link 3, from forward kinematics of the joint states), the net (x = 0, y in
[0, net_height], ``net_thickness``) and the four boards. An object is *touching* a sample
when the distance from the puck centre to it is below puck radius + ``contact_tolerance``.
MuJoCo computes the contact force of a step from the state at its start, so the residual
of sample k is credited to the objects touching at k-1 or k, as its component along each
object's outward normal (friction is tangential; the bottom board's support of a resting
puck has no component along the net's normal, so a puck lying by the net is not a net
touch). A *contact* with an object is a run of samples whose normal residual exceeds
``step_dv_threshold``; runs closer than ``merge_gap`` are one contact (the soft contact of
the paddle lasts ~15 ms and its force is not monotonic). A contact *registers* -- once --
when its accumulated normal Δv reaches ``min_contact_dv``; a graze below that is ignored.
Its time is the sample at which its first impulse acted. One registered paddle contact is
one hit, however long the paddle carries the puck. A position inconsistent with the
velocity (more than ``jump_tolerance`` off) is a teleport: a throw if it matches a pending
``set_state``, else a reset (``/sim/reset``, a placement). A set_state can reach the referee
seconds after the sim applied it (a reliable sample lost on a loaded host waits for the
writer's repair), so a teleport that no pending set_state explains holds that puck's
processing at the teleport, at most ``set_state_hold`` of ground truth, for a late set_state
(stamped before it) to match it; only then is it a reset. While a puck is held, every puck
waits (one time order for the shared juggling count) and so does the torque check (its
contact windows come from the pucks). ``counts``:
``set_state_holds`` (teleports held), ``late_set_states`` (of those, explained by a late one).

Rules
-----
- *Throw*: a ``set_state`` with speed >= ``min_throw_speed`` that shows up in the ground
  truth starts a rally. The thrower is the first "hitter"; its half is the one it throws
  from (sign of x; ``left`` half x < 0), the target is the robot of the other half.
  A ``set_state`` slower than that is a placement: it ends a running rally (``reset``).
- *Hit* by robot Q (a registered contact with Q's paddle): always an event with the
  puck's velocity before/after. In a rally: if the hitter so far is the other robot R and
  the puck has crossed the net (it is in Q's half), R's return was good (``return_ok``,
  rally length + 1) and Q becomes the hitter. A hit by the hitter itself is allowed
  (double touch). A hit by Q while the puck is still in the other robot's half before it
  crossed is ``reach_over``, Q's fault. Receiving the throw: Q becomes the hitter, no return
  is counted for the thrower.
- *Crossing*: the puck centre crossing x = 0 from the hitter's half above the net
  (y > net_height) arms the return; crossing back disarms it.
- *Net fault* of the hitter: a registered net contact, or the puck coming down on the
  bottom board in the hitter's own half.
- *Out* of the hitter: a registered contact with the top board, or with the side board
  behind the opponent (the far side board of the other half: board_right after a left
  robot's hit) before the opponent touched the puck. The side board of the hitter's own half
  is a legal bank shot.
- *Landed*: the puck coming down on the bottom board in the opponent's half (it can only
  get there over the net: below the net top it would have touched the net). If the hitter is
  a robot that is a good return (``return_ok``) and the rally ends (``landed``) with the
  opponent as loser; a throw that lands unhit ends it (``not_returned``) with the target robot
  as loser.
- A rally ends (``rally_end`` with reason, loser, winner, length) at a fault, a landing, a
  new throw (``rethrown``), a reset or teleport (``reset``), or after ``rally_timeout``
  without a hit. Rally length = number of good robot returns since the throw. After the end
  contacts are still reported (hits with their errors) but no rule applies until the next
  throw.

Per hit (``hit_report``, once the contact is over and the paddle history around it is in)
------------------------------------------------------------------------------------------
The request is the latest (by arrival) ``hit_request`` of that robot with
|t_hit - t_contact| <= ``hit_match_window`` (and, with several pucks, meant for this puck:
see *Several pucks*). Compared in the robot's base frame (the
request's frame): at the contact (the paddle state at the contact's first sample -- the soft
contact starts before the paddle centre reaches the hit state) and at the *closest
approach*, the point within t_hit ± ``hit_match_window`` where the paddle centre came
nearest to the requested position (the nearest sample, refined on the segments to its
neighbours, states linear in time between them: sub-step timing). Timing error =
t_closest - t_hit (positive: late); position
error in mm, orientation error (wrapped) in rad, velocity errors |ẋ - ẋ_h| (m/s) and
|ω - ω_h| (rad/s).

Torque check (Sec. IV: the planner certifies [τ] per interval, eqs. 32-39)
----------------------------------------------------------------------------
A ``feasibility`` record with verdict ``execute`` carries the certified commanded-torque
enclosure [lo, hi] per interval of its ``bounds.t`` edges. A later execute plan replaces
the earlier one from its t_start on (a ``stop`` verdict publishes no motion, so the earlier
plan goes on). Each effort command stamped t in [t_start, t_final] of the plan in force is
checked joint by joint against its interval (t on an edge: the later interval; the last edge
belongs to the last interval); a sample with some joint outside [lo - tol, hi + tol] is a
violation. Commands are checked ``torque_check_delay`` after their stamp (so the record of a
plan that starts at once is in), all remaining ones at ``finish()``; and only once every
stream that judges them has come as far -- the ground truth of every puck heard (the contact
windows below) and the robot's joint states with efforts (the held steps below): on a loaded
host one reliable stream can stall for seconds, until the writer repairs a lost sample,
while the effort commands flow on. That wait is reported per robot
(``waited_ground_truth_max``, ``waited_joint_states_max``, s of sim time beyond the delay) and
ends after ``torque_check_max_wait``; commands checked then, before their streams were heard,
are counted (``checked_before_heard``). A plan whose record, or refusal, was heard only
after the check had passed its t_start had its first samples checked against the plan
before it (``plans_heard_after_check``). A plan the controller
refused (its ``trajectory_status``, ``add_trajectory_status``) never ran and is dropped; the
plan before it stays in force (counted as ``plans_refused``). One that reached the controller
after its t_start is in force from the step after its arrival (the commands before came from
the plan before it; counted as ``plans_late_at_controller``). Reported per robot and
per plan: checked samples, violations, max excess (Nm), the worst sample; samples in force of
no plan or outside the plan's bound grid are counted apart. With the model the planner
assumes this must stay at zero violations.

Counted apart as well, each with its own max excess, because the certificate the planner
publishes does not cover them by construction: the samples at a plan's own t_start and
t_final (``boundary``: the commanded acceleration jumps there between the hold and the
motion, the bounds hold on the open intervals), and the samples from
``contact_guard_before`` before a paddle contact of that robot (with any puck) until
``contact_guard_after`` after it (``during_contact``: the puck's push and the CT+PD loop's
answer to it; the planner's eq. 27 contact term is off by default, deformation_planner
``contact_force``). The answer decays as the loop's error does: critically damped, the
slowest joint (k_p = 841, ω_n = 29 rad/s) keeps (1 + ω_n t) e^(-ω_n t) of a push -- 57 %
50 ms later, 2 % 200 ms later -- so both guards after a disturbance default to 0.2 s. With
50 ms, a 30 s ``rally`` run counted 230 samples outside their bounds, up to 0.024 Nm, all
of joint 3 and all in the ~10 samples right after the guard of a hit (64-65 ms after it). An unexplained impulse of the puck in a robot's half
counts as such a contact for the torque check: nothing but that robot's paddle or arm can
push the puck there, and a paddle contact is unexplained when its touch was not seen (in
one rally run a return went unseen so, and its push was counted as 3.7 Nm outside the
bounds).

Counted apart too (``after_held``, with its max excess): the samples from a step whose command
the sim did not apply as sent until ``held_guard_after`` after it. In lockstep a controller
that does not answer within the sim's ``lockstep_timeout`` has its last torque held for the
step (its late answer is rejected as stale), and a command beyond tau_nom is clipped; the
certificate assumes each command is applied for its own 1 ms step, so the tracking error
such a step leaves, and the PD torque that answers it, are outside its model (a loaded
``juggle`` run: the right controller missed ~40 steps in a row and its next commands were up
to 1.1 Nm outside their bounds). Such a step is known from the torque the sim reports as
applied (the ``effort`` of the next ``joint_states``: ``add_applied``) when it differs from
the command, or, for a step whose command never came, when it is the command before. A
joint_states without efforts (not this sim) gives no applied torques and no held steps; one
heard after its step's command was checked (the referee behind on that topic) is dropped, not
taken for a step without a command (at rest the torque repeats: it would look held -- a
loaded `juggle` run counted 260 held steps for 5 misses so).

Several pucks (juggling)
------------------------
``Referee(cell, pucks=("puck", "puck2"))``: each puck has a game of its own -- its ground
truth and set_states, contacts, throws, rallies, faults, hits and hit reports, all by the
rules above, exactly as if it were alone -- while the paddles, the hit requests, the torque
check and the event list are shared. The pucks' samples are processed in one time order
(``processing_delay`` behind the newest sample of any puck). The other pucks are objects
too (``puck:<name>``, discs of the puck's radius, from their ground truth at the same
stamp): a collision between two pucks is a ``puck_contact`` event of each (counted in
``counts["puck_contacts"]``), no fault, no hit, and not an unexplained impulse.

Hit requests carry no puck. A contact of puck P with robot Q's paddle is compared with the
latest (by arrival) request of Q within ``hit_match_window`` whose hit position is nearest
to P: for each candidate request, the requested paddle centre (table frame) is compared
with every puck's ground-truth position at the request's t_hit, and the request belongs to
the nearest puck (a puck not heard within 20 ms of t_hit takes no part; no puck heard: the
request may match any puck). With one puck this is the rule above. A hit report waits until
every candidate's t_hit + ``hit_match_window`` has passed.

The torque check is one over all robots: the ``during_contact`` windows come from the
paddle contacts of every puck (finished hits, hits awaiting their report, contacts under
way). ``boundary`` samples are counted apart first, as with one puck.

Juggling: ``hits_in_a_row`` is the number of robot hits, of any puck in play (in a rally),
since the last fault of any puck, where every rally end is a fault: a net fault, an out, a
reach-over (that hit itself does not count), a landing or a throw not returned (the puck
came down), a timeout (it came to rest / was not played for ``rally_timeout``), a rethrow
during play, a reset or teleport, or a restart of the time line. A throw of one puck while
another is in play is no fault. ``max_hits_in_a_row`` is the largest value it reached,
``juggle/hits`` the total of those hits. With one puck, ``hits_in_a_row`` is the number of
robot hits in the running rally (double touches included; 0 between rallies) and the
maximum is the most hits of one rally. ``hits/<robot>`` counts every paddle contact
(also of a puck not in play).

Outputs with several pucks: ``score()`` keeps every key of the first puck as it is with
one puck and adds each other puck's keys prefixed ``<name>/`` (``puck2/throws``,
``puck2/hits/left``, ``puck2/hits_matched/left`` ...; the torque keys are not per puck),
and for every cell ``juggle/hits_in_a_row``, ``juggle/max_hits_in_a_row``,
``juggle/hits``. ``finish()`` keeps its top-level fields for the first puck and adds
``pucks`` ({name: that puck's summary}, every puck) and ``juggle`` ({hits, hits_in_a_row,
max_hits_in_a_row, faults: [{t, puck, rally, reason, loser, hits_in_a_row}]}). Events and
hit records of a cell with several pucks name their ``puck``.

Events and bookkeeping
----------------------
Event kinds: throw, hit, return_ok, net_fault, out, reach_over, landed, rally_end, reset
(a teleport or placement that is no throw), hit_report (the per-hit comparison above),
torque_violation (the first violating sample of each plan; all are counted) and, with
several pucks, puck_contact. ``score()``
is a flat dict of counters (the /referee/score KeyValues), ``finish()`` the summary: score,
rallies, hits, torque statistics per robot and per plan, events, and ``hit_accuracy``: the
hit errors (mean, median, max) of every robot and puck together. What the referee could not
see is counted, not guessed: ``missed_samples`` (ground-truth steps lost on the way, from
the stamps and the cell's timestep), per robot missed effort commands, ``t_first`` (the
first ground truth heard; a throw applied shortly before it still counts at that sample),
``set_state_not_applied`` (a set_state never seen in the ground truth, e.g. rejected by the
sim), ``unexplained_impulses`` (a velocity change with nothing in touch).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field, asdict

import numpy as np

from volley_common import feasibility
from volley_description.kinematics import wrap_angle

# the cell's rule for puck names (MJCF names and ROS topic tokens): one source of truth
from volley_description.mjcf import DEFAULT_PUCKS, validate_pucks

ROBOTS = ("left", "right")
BOARDS = ("board_bottom", "board_top", "board_left", "board_right")
#: s: stamps are integer nanoseconds, so seconds as floats (a stamp's sec + nanosec 1e-9,
#: a JSON time) agree only to rounding; a stamp within this of a plan's edge is on the edge.
TIME_EPS = 1e-9
APPLIED_KEPT = 5000  # steps of applied torques kept (5 s; the check runs 0.2 s behind)
EVENT_KINDS = (
    "throw",
    "hit",
    "return_ok",
    "net_fault",
    "out",
    "reach_over",
    "landed",
    "rally_end",
    "reset",
    "hit_report",
    "torque_violation",
    "puck_contact",
)
#: s: a puck's ground truth this close to a stamp is its position then (puck-puck touches)
SAME_STEP = 6e-4
#: s: a puck's ground truth this close to a request's t_hit locates it (request -> puck)
NEAR_STAMP = 0.02


def _same(a, b) -> bool:
    """Two torque triples equal to rounding (a command and the torque the sim applied)."""
    return max(abs(x - y) for x, y in zip(a, b)) <= 1e-9


class RefereeInputError(ValueError):
    """Input the referee cannot use; ``field`` names the offending field."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


@dataclass(frozen=True)
class RefereeConfig:
    contact_tolerance: float = 0.003  # m beyond the puck radius that still counts as touching
    step_dv_threshold: float = 5e-4  # m/s normal residual per sample that is a contact impulse
    min_contact_dv: float = 0.05  # m/s accumulated normal Δv that registers a contact
    merge_gap: float = 0.010  # s: impulses on one object closer than this are one contact
    jump_tolerance: float = 0.005  # m: position off the velocity by more = teleport
    max_sample_gap: float = 0.1  # s: a longer gap in the ground truth restarts the tracking
    min_throw_speed: float = 0.1  # m/s: slower set_state = placement, not a throw
    set_state_window: float = 0.5  # s: a set_state not seen in the ground truth by then is dropped
    set_state_tolerance: float = 0.01  # m / m/s
    set_state_hold: float = 2.5  # s: an unexplained teleport waits this long for a late set_state
    hit_match_window: float = 0.05  # s
    processing_delay: float = 0.02  # s of ground truth held back (late set_state / joint states)
    rally_timeout: float = 10.0  # s without a hit ends the rally
    torque_tolerance: float = 1e-6  # Nm
    contact_guard_before: float = 0.002  # s before a paddle contact ...
    contact_guard_after: float = 0.2  # s ... and after it: torques here are the contact's (see docstring)
    held_guard_after: float = 0.2  # s after a step whose command was not applied as sent (docstring)
    torque_check_delay: float = 0.2  # s
    torque_check_max_wait: float = 5.0  # s an effort command waits at most for lagging ground truth / joint states
    history: float = 1.0  # s of paddle history kept
    max_events: int = 20000  # events kept for the summary (all are counted)

    def validate(self) -> "RefereeConfig":
        for k, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"referee parameter {k} must be a finite non-negative number, got {v!r}")
        if self.min_contact_dv <= 0 or self.merge_gap <= 0:
            raise ValueError("min_contact_dv and merge_gap must be positive")
        return self


@dataclass
class Event:
    kind: str
    t: float
    robot: str | None = None  # the robot (or "thrower") the event is about
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t": round(self.t, 6), "robot": self.robot, **self.data}

    def __str__(self) -> str:
        extra = " ".join(f"{k}={_fmt(v)}" for k, v in self.data.items() if not isinstance(v, (dict, list)))
        who = f" {self.robot}" if self.robot else ""
        return f"{self.kind}{who} t={self.t:.3f} s" + (f": {extra}" if extra else "")


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


# --- feasibility records -------------------------------------------------------------------
@dataclass
class FeasibilityRecord:
    robot: str
    plan_id: str
    verdict: str
    motion_id: str
    t_request: float
    t_start: float
    t_hit: float
    t_final: float
    compute_time_ms: float
    min_margin: list
    reasons: list
    edges: np.ndarray | None = None  # K + 1 interval edges (sim s)
    lo: np.ndarray | None = None  # K x 3 certified lower bounds of the commanded torque
    hi: np.ndarray | None = None  # K x 3
    # from when the controller follows it: t_start, or later if the trajectory reached the
    # controller after its start (trajectory_status received_at_ns; the commands before that
    # still came from the plan before)
    t_in_force: float | None = None

    @property
    def in_force(self) -> float:
        return self.t_start if self.t_in_force is None else self.t_in_force


def parse_feasibility(robot: str, values: dict) -> FeasibilityRecord:
    """A ``/<robot>/feasibility`` status's KeyValues (key -> string) as the referee's record
    (the contract's rules: volley_common.feasibility.decode); raises RefereeInputError naming
    the key for anything missing or malformed."""
    try:
        r = feasibility.decode(values)
    except feasibility.FeasibilityError as err:
        raise RefereeInputError(err.field, err.problem) from None
    rec = FeasibilityRecord(
        robot,
        r.plan_id,
        str(r.verdict),
        r.motion_id,
        r.t_request,
        r.t_start,
        r.t_hit,
        r.t_final,
        r.compute_time_ms,
        r.min_margin,
        r.reasons,
    )
    if r.bounds is not None:
        rec.edges, rec.lo, rec.hi = r.bounds.t, r.bounds.lo, r.bounds.hi
    return rec


# --- geometry --------------------------------------------------------------------------------
def _rect_distance(px, py, cx, cy, ca, sa, ax, ay):
    """Signed distance from (px, py) to the rectangle centred (cx, cy) with axis (ca, sa) and
    half sizes (ax, ay), and the unit outward normal at the closest point (table frame)."""
    dx, dy = px - cx, py - cy
    lx, ly = ca * dx + sa * dy, -sa * dx + ca * dy
    ex, ey = abs(lx) - ax, abs(ly) - ay
    if ex > 0.0 or ey > 0.0:
        ex, ey = max(ex, 0.0), max(ey, 0.0)
        d = math.hypot(ex, ey)
        nx, ny = math.copysign(ex, lx) / d, math.copysign(ey, ly) / d
    elif ex > ey:
        d, nx, ny = ex, math.copysign(1.0, lx), 0.0
    else:
        d, nx, ny = ey, 0.0, math.copysign(1.0, ly)
    return d, ca * nx - sa * ny, sa * nx + ca * ny


@dataclass
class PaddleSample:
    t: float
    x: tuple  # (x, y, φ) base frame
    xd: tuple  # (ẋ, ẏ, ω) base frame
    centre: tuple  # (x, y) table frame
    axis: tuple  # (cos, sin) of the paddle axis, table frame


def _closest_approach(samples: list, x) -> PaddleSample | None:
    """The point of the paddle's path nearest to the requested position ``x`` (base frame):
    the nearest sample, refined on the segments to its neighbours (linear in time between
    1 ms samples). Why refined: a motion's 1 ms grid ends at t_hit, which lies a fraction of
    a sim step off the sampled stamps, so the nearest sample alone quantises the timing
    error to whole steps plus that fraction (+0.4 ms, +1.4 ms, ... in a human run)."""
    if not samples:
        return None
    dist = [math.hypot(s.x[0] - x[0], s.x[1] - x[1]) for s in samples]
    i = min(range(len(samples)), key=dist.__getitem__)
    best, best_d = samples[i], dist[i]
    for a, b in ((i - 1, i), (i, i + 1)):
        if a < 0 or b >= len(samples):
            continue
        pa, pb = samples[a], samples[b]
        ex, ey = pb.x[0] - pa.x[0], pb.x[1] - pa.x[1]
        ee = ex * ex + ey * ey
        if ee <= 0.0:
            continue
        u = min(max(((x[0] - pa.x[0]) * ex + (x[1] - pa.x[1]) * ey) / ee, 0.0), 1.0)
        d = math.hypot(pa.x[0] + u * ex - x[0], pa.x[1] + u * ey - x[1])
        if d < best_d:
            best, best_d = _between(pa, pb, u), d
    return best


def _between(a: PaddleSample, b: PaddleSample, u: float) -> PaddleSample:
    """Linear interpolation from ``a`` (u = 0) to ``b`` (u = 1); angles along the short way."""

    def lerp(p, q):
        return tuple(pi + u * (qi - pi) for pi, qi in zip(p, q))

    x = lerp(a.x[:2], b.x[:2]) + (a.x[2] + u * wrap_angle(b.x[2] - a.x[2]),)
    return PaddleSample(a.t + u * (b.t - a.t), x, lerp(a.xd, b.xd), lerp(a.centre, b.centre), lerp(a.axis, b.axis))


class _Paddles:
    """Forward kinematics of the paddles and their recent history."""

    def __init__(self, cell, robots, history: float):
        a = cell.params["arm"]
        self.l1, self.l2, self.l3 = (float(v) for v in a["link_lengths"])
        self.half = (float(a["paddle_half_size"][0]), float(a["paddle_half_size"][1]))
        self.base = {}
        for r in robots:
            pos, rot = cell.base_pose(r)
            rot = np.asarray(rot)
            self.base[r] = (
                float(pos[0]),
                float(pos[1]),
                float(rot[0, 0]),
                float(rot[0, 1]),
                float(rot[1, 0]),
                float(rot[1, 1]),
            )
        self.history = history
        self.times = {r: [] for r in robots}
        self.samples = {r: [] for r in robots}

    def state(self, robot, t, q, qd) -> PaddleSample:
        q1, q2, q3 = q
        a1, a12, a123 = q1, q1 + q2, q1 + q2 + q3
        c1, c12, c123 = self.l1 * math.cos(a1), self.l2 * math.cos(a12), self.l3 * math.cos(a123)
        s1, s12, s123 = self.l1 * math.sin(a1), self.l2 * math.sin(a12), self.l3 * math.sin(a123)
        x, y = c1 + c12 + c123, s1 + s12 + s123
        w1, w2, w3 = qd
        w12, w123 = w1 + w2, w1 + w2 + w3
        xd = -s1 * w1 - s12 * w12 - s123 * w123
        yd = c1 * w1 + c12 * w12 + c123 * w123
        bx, by, r00, r01, r10, r11 = self.base[robot]
        ca, sa = math.cos(a123), math.sin(a123)
        return PaddleSample(
            t,
            (x, y, a123),
            (xd, yd, w123),
            (bx + r00 * x + r01 * y, by + r10 * x + r11 * y),
            (r00 * ca + r01 * sa, r10 * ca + r11 * sa),
        )

    def add(self, robot, t, q, qd) -> None:
        times, samples = self.times[robot], self.samples[robot]
        s = self.state(robot, t, q, qd)
        if times and t <= times[-1]:
            if t == times[-1]:
                samples[-1] = s
                return
            i = bisect.bisect_left(times, t)  # out of order: keep the history sorted
            if i < len(times) and times[i] == t:
                samples[i] = s
            else:
                times.insert(i, t)
                samples.insert(i, s)
            return
        times.append(t)
        samples.append(s)
        if len(times) > 64 and times[0] < t - 2 * self.history:
            cut = bisect.bisect_left(times, t - self.history)
            del times[:cut], samples[:cut]

    def at(self, robot, t) -> PaddleSample | None:
        """The latest sample at or before t (+ half a step), if it is at most 20 ms old (a
        joint state lost on the way: the paddle moves a few cm at most in that time)."""
        times = self.times[robot]
        i = bisect.bisect_right(times, t + 5e-4) - 1
        if i < 0 or t - times[i] > 0.02:
            return None
        return self.samples[robot][i]

    def to_table(self, robot, x, y) -> tuple:
        """A point (x, y) of ``robot``'s base frame in the table frame."""
        bx, by, r00, r01, r10, r11 = self.base[robot]
        return (bx + r00 * x + r01 * y, by + r10 * x + r11 * y)

    def window(self, robot, t0, t1) -> list:
        times = self.times[robot]
        i, j = bisect.bisect_left(times, t0), bisect.bisect_right(times, t1)
        return self.samples[robot][i:j]


@dataclass
class _Contact:
    obj: str
    t_start: float
    t_last: float
    v_before: tuple
    v_after: tuple
    pos: tuple
    dn: float = 0.0
    samples: int = 0
    registered: bool = False
    paddle: PaddleSample | None = None
    hit_index: int | None = None


@dataclass
class _Rally:
    index: int
    t_throw: float
    target: str
    hitter: str  # "thrower" or a robot
    hitter_half: str  # "left" / "right"
    crossed: bool = False
    length: int = 0
    t_last_hit: float = 0.0
    events: int = 0


def _half(x: float) -> str:
    return "left" if x < 0.0 else "right"


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


class _Track:
    """A puck's raw ground-truth positions as they arrive (the other pucks' games look up
    where it was: puck-puck touches, which puck a hit request was for)."""

    def __init__(self, history: float):
        self.history = history
        self.times: list = []
        self.xy: list = []

    def add(self, t, x, y) -> None:
        self.times.append(t)
        self.xy.append((x, y))
        if len(self.times) > 256 and self.times[0] < t - 2 * self.history:
            cut = bisect.bisect_left(self.times, t - self.history)
            del self.times[:cut], self.xy[:cut]

    def at(self, t, max_dt) -> tuple | None:
        """The position of the sample nearest to ``t`` if it is at most ``max_dt`` away."""
        times = self.times
        i = bisect.bisect_left(times, t)
        best = None
        for j in (i - 1, i):
            if (
                0 <= j < len(times)
                and abs(times[j] - t) <= max_dt
                and (best is None or abs(times[j] - t) < abs(times[best] - t))
            ):
                best = j
        return None if best is None else self.xy[best]

    def clear(self) -> None:
        self.times.clear()
        self.xy.clear()


def hit_error_stats(hits) -> dict:
    """Errors of the hit reports ``hits`` that matched a request, at the closest approach:
    position (mm) and timing (ms, signed: positive = late) -- mean, median (the issue's goals
    are medians: <= 5 mm, <= 2 ms) and max -- and the mean velocity error."""
    hs = [h for h in hits if h.get("at_closest")]
    if not hs:
        return {"matched": 0}
    pos = [h["at_closest"]["position_error_mm"] for h in hs]
    signed = [h["timing_error_ms"] for h in hs]
    tim = np.abs(signed)
    vel = [h["at_closest"]["velocity_error"] for h in hs]
    return {
        "matched": len(hs),
        "position_error_mm_mean": float(np.mean(pos)),
        "position_error_mm_median": float(np.median(pos)),
        "position_error_mm_max": float(np.max(pos)),
        "timing_error_ms_mean_abs": float(np.mean(tim)),
        "timing_error_ms_median_abs": float(np.median(tim)),
        "timing_error_ms_median": float(np.median(signed)),
        "timing_error_ms_max_abs": float(np.max(tim)),
        "velocity_error_mean": float(np.mean(vel)),
    }


class _PuckGame:
    """The game of one puck: its ground truth, contacts, throws, rally, faults and hits (the
    rules of the module docstring). The paddles, the requests, the torque check and the
    events are the Referee's, shared by every puck."""

    def __init__(self, ref: "Referee", name: str):
        self.ref, self.name, self.cfg = ref, name, ref.cfg
        self.robots = ref.robots
        self.others = tuple(p for p in ref.pucks if p != name)
        #: added to the events and hit records of a cell with several pucks
        self.label = {"puck": name} if len(ref.pucks) > 1 else {}
        self.r, self.c, self.dt, self.g = ref.r, ref.c, ref.dt, ref.g
        self.w2, self.length, self.net_h, self.net_ht = ref.w2, ref.length, ref.net_h, ref.net_ht
        self.paddles = ref.paddles
        self.objects = [f"{r}_paddle" for r in self.robots] + ["net", *BOARDS] + [f"puck:{o}" for o in self.others]

        self.pending: deque = deque()  # samples not yet processed, stamp order
        self.latest_t = -math.inf
        self.t_first = None  # first ground-truth stamp heard
        self.prev = None  # last processed sample (t, x, y, vx, vy)
        self.prev_touch: dict = {}  # obj -> normal (nx, ny) at the previous sample
        self.contacts: dict[str, _Contact] = {}
        self.pending_set: list = []  # (t, x, y, vx, vy, wz)
        self.held_at = None  # stamp of the teleport held for a late set_state
        self.rally: _Rally | None = None
        self.rallies: list = []
        self.hits: list[dict] = []  # finalised hit reports
        self._open_hits: list = []  # (contact, record) awaiting their report
        self.impulses: list[tuple[float, float]] = []  # (t, x) of unexplained impulses, recent
        self.counts = {
            "throws": 0,
            "placements": 0,
            "resets": 0,
            "teleports": 0,
            "set_state_not_applied": 0,
            "set_state_holds": 0,
            "late_set_states": 0,
            "unexplained_impulses": 0,
            "samples": 0,
            "missed_samples": 0,
            "gaps": 0,
            "landed": 0,
        }
        if self.others:
            self.counts["puck_contacts"] = 0
        self.per = {
            who: {"hits": 0, "returns": 0, "net_faults": 0, "outs": 0, "reach_overs": 0}
            for who in (*self.robots, "thrower")
        }

    def _emit(self, kind: str, t: float, robot=None, /, **data) -> Event:
        return self.ref._emit(kind, t, robot, **self.label, **data)

    # --- input -------------------------------------------------------------------------------
    def add(self, t: float, x: float, y: float, vx: float, vy: float) -> None:
        last = self.pending[-1][0] if self.pending else (self.prev[0] if self.prev else -math.inf)
        if not t > last:
            raise RefereeInputError("header.stamp", f"{t:.6f} s is not after the last ground truth")
        if self.t_first is None:
            self.t_first = t
        self.pending.append((t, x, y, vx, vy))
        self.latest_t = t

    def add_set_state(self, t: float, x: float, y: float, vx: float, vy: float, wz: float) -> None:
        # Older than the window before the ground truth processed so far (not the newest
        # heard: a held teleport waits for exactly such a late one): taken as now.
        processed = self.prev[0] if self.prev is not None else self.latest_t
        if not math.isfinite(t) or t < processed - self.cfg.set_state_window:
            t = self.latest_t if math.isfinite(self.latest_t) else 0.0
        self.pending_set.append((t, x, y, vx, vy, wz))

    # --- ground-truth processing -------------------------------------------------------------
    def _explains(self, s, t, x, y, vx, vy, jump: bool) -> bool:
        """Set_state ``s`` is the sample (t, x, y, vx, vy): the sim applies a set_state at its
        next step after it arrives, so the puck is then where it says, moved on by its
        velocity and gravity since. "tight": it was applied about when stamped; "loose" (only
        at a teleport): applied later."""
        ts, xs, ys, vxs, vys, _ = s
        tau = t - ts
        if tau < -1e-9 or tau > self.cfg.set_state_window:
            return False
        tol = self.cfg.set_state_tolerance
        if math.hypot(vx - vxs, vy - vys) > tol + (self.g + self.c * 20.0) * tau:
            return False
        if math.hypot(x - xs - vxs * tau, y - ys - vys * tau) <= tol + self.g * tau * tau:
            return True
        return jump and math.hypot(x - xs, y - ys) <= tol + (math.hypot(vxs, vys) + self.g * tau) * tau

    def _match_set_state(self, t, x, y, vx, vy, jump: bool):
        keep, hit = [], None
        for s in self.pending_set:
            if t - s[0] > self.cfg.set_state_window:
                self.counts["set_state_not_applied"] += 1
                continue
            if hit is None and self._explains(s, t, x, y, vx, vy, jump):
                hit = s
                continue
            keep.append(s)
        self.pending_set = keep
        return hit

    def _is_jump(self, prev, t, x, y, vx, vy) -> bool:
        dt = t - prev[0]
        return (
            math.hypot(x - prev[1] - 0.5 * dt * (vx + prev[3]), y - prev[2] - 0.5 * dt * (vy + prev[4]))
            > self.cfg.jump_tolerance
        )

    def held(self) -> bool:
        """The next sample is a teleport no pending set_state explains, and a late set_state
        may still come (``set_state_hold`` of this puck's ground truth after it): its
        processing waits there (module docstring)."""
        if self.cfg.set_state_hold <= 0 or self.prev is None or not self.pending:
            return False
        t, x, y, vx, vy = self.pending[0]
        # on the newest ground truth of any puck: a puck whose stream stopped is let go too
        newest = max(self.latest_t, self.ref.latest_any)
        if newest - t >= self.cfg.set_state_hold or t - self.prev[0] > self.cfg.max_sample_gap:
            return False
        if self.held_at != t and not self._is_jump(self.prev, t, x, y, vx, vy):
            return False
        if any(self._explains(s, t, x, y, vx, vy, True) for s in self.pending_set):
            return False
        if self.held_at != t:
            self.held_at = t
            self.counts["set_state_holds"] += 1
        return True

    def _sample(self, t, x, y, vx, vy) -> None:
        self.counts["samples"] += 1
        prev = self.prev
        if prev is not None:
            missed = int(round((t - prev[0]) / self.dt)) - 1
            if missed > 0:
                self.counts["missed_samples"] += missed  # lost on the way (or a held sim)
        if prev is not None and t - prev[0] > self.cfg.max_sample_gap:
            self.counts["gaps"] += 1
            self._close_all()
            prev = None
        jump = prev is not None and self._is_jump(prev, t, x, y, vx, vy)
        applied = self._match_set_state(t, x, y, vx, vy, jump) if self.pending_set else None
        if self.held_at is not None:
            if self.held_at == t and applied is not None:
                self.counts["late_set_states"] += 1
            self.held_at = None
        if applied is not None:
            self._close_all()
            self.prev, self.prev_touch = (t, x, y, vx, vy), {}
            self._on_set_state(t, applied)
            return
        if jump:
            self.counts["teleports"] += 1
            self._close_all()
            self.prev, self.prev_touch = (t, x, y, vx, vy), {}
            if self.rally is not None:
                self._end_rally(t, "reset", None)
            self._emit("reset", t, None, x=x, y=y)
            return
        touch = self._touching(t, x, y)
        self.prev = (t, x, y, vx, vy)
        if prev is None:
            self.prev_touch = touch
            return
        tp, xp, yp, vxp, vyp = prev
        dt = t - tp
        rx = vx - vxp - dt * (-self.c * vxp)
        ry = vy - vyp - dt * (-self.g - self.c * vyp)
        # crossing of x = 0 (before the contacts of this step: the net check is its own contact)
        if (xp < 0.0) != (x < 0.0) and self.rally is not None:
            yc = yp + (y - yp) * (-xp) / (x - xp) if x != xp else y
            self._on_cross(t, _half(xp), _half(x), yc)
        active = dict(touch)
        for obj, n in self.prev_touch.items():
            active[obj] = n  # the force of this step acted at the previous state
        thr = self.cfg.step_dv_threshold
        explained = False
        for obj in self.objects:
            n = active.get(obj)
            c = self.contacts.get(obj)
            dn = rx * n[0] + ry * n[1] if n is not None else 0.0
            if dn > thr:
                explained = True
                if c is None:
                    c = self.contacts[obj] = _Contact(obj, tp, t, (vxp, vyp), (vx, vy), (xp, yp))
                    if obj.endswith("_paddle"):
                        c.paddle = self.paddles.at(obj[:-7], tp)
                c.dn += dn
                c.samples += 1
                c.t_last, c.v_after = t, (vx, vy)
                if not c.registered and c.dn >= self.cfg.min_contact_dv:
                    c.registered = True
                    self._on_contact(c)
            elif c is not None and t - c.t_last > self.cfg.merge_gap:
                self._close(c)
        if not explained and math.hypot(rx, ry) > 10 * thr:
            self.counts["unexplained_impulses"] += 1
            self.impulses.append((t, x))
            if len(self.impulses) > 200:
                del self.impulses[:100]
        self.prev_touch = touch
        if self.rally is not None and t - self.rally.t_last_hit > self.cfg.rally_timeout:
            self._end_rally(t, "timeout", None)

    def _touching(self, t, x, y) -> dict:
        lim = self.r + self.cfg.contact_tolerance
        out = {}
        if y < lim:
            out["board_bottom"] = (0.0, 1.0)
        if self.length - y < lim:
            out["board_top"] = (0.0, -1.0)
        if x + self.w2 < lim:
            out["board_left"] = (1.0, 0.0)
        if self.w2 - x < lim:
            out["board_right"] = (-1.0, 0.0)
        if abs(x) < self.net_ht + lim and y < self.net_h + lim:
            d, nx, ny = _rect_distance(x, y, 0.0, 0.5 * self.net_h, 1.0, 0.0, self.net_ht, 0.5 * self.net_h)
            if d < lim:
                out["net"] = (nx, ny)
        ax, ay = self.paddles.half
        for r in self.robots:
            s = self.paddles.at(r, t)
            if s is None:
                continue
            cx, cy = s.centre
            if abs(x - cx) > ax + ay + lim or abs(y - cy) > ax + ay + lim:
                continue
            d, nx, ny = _rect_distance(x, y, cx, cy, s.axis[0], s.axis[1], ax, ay)
            if d < lim:
                out[f"{r}_paddle"] = (nx, ny)
        for o in self.others:
            p = self.ref.tracks[o].at(t, SAME_STEP)
            if p is None:
                continue
            dx, dy = x - p[0], y - p[1]
            d = math.hypot(dx, dy)
            if 0.0 < d < self.r + lim:
                out[f"puck:{o}"] = (dx / d, dy / d)
        return out

    def _close(self, c: _Contact) -> None:
        del self.contacts[c.obj]
        if c.hit_index is not None:
            self._open_hits[c.hit_index][1]["closed"] = True

    def _close_all(self) -> None:
        for c in list(self.contacts.values()):
            self._close(c)

    # --- rules -------------------------------------------------------------------------------
    def _on_set_state(self, t, s) -> None:
        _, x, y, vx, vy, wz = s
        speed = math.hypot(vx, vy)
        if self.rally is not None:
            self._end_rally(t, "rethrown" if speed >= self.cfg.min_throw_speed else "reset", None)
        if speed < self.cfg.min_throw_speed:
            self.counts["placements"] += 1
            self._emit("reset", t, None, x=x, y=y, placement=True)
            return
        self.counts["throws"] += 1
        half = _half(x)
        target = _other(half)
        self.rally = _Rally(len(self.rallies) + 1, t, target, "thrower", half, t_last_hit=t)
        self._emit("throw", t, "thrower", rally=self.rally.index, target=target, x=x, y=y, vx=vx, vy=vy, spin=wz)

    def _on_cross(self, t, from_half, to_half, yc) -> None:
        r = self.rally
        if from_half == r.hitter_half:
            r.crossed = yc > self.net_h
        elif to_half == r.hitter_half:
            r.crossed = False

    def _fault(self, kind: str, t: float, who: str, **data) -> None:
        key = {"net_fault": "net_faults", "out": "outs", "reach_over": "reach_overs"}[kind]
        self.per[who][key] += 1
        self._emit(kind, t, who, rally=self.rally.index, **data)
        self._end_rally(t, kind, who)

    def _on_contact(self, c: _Contact) -> None:
        t, (x, y) = c.t_start, c.pos
        if c.obj.endswith("_paddle"):
            self._on_hit(c)
            return
        if c.obj.startswith("puck:"):
            self.counts["puck_contacts"] += 1
            self._emit(
                "puck_contact", t, None, other=c.obj[5:], x=x, y=y, rally=self.rally.index if self.rally else None
            )
            return
        r = self.rally
        if r is None:
            return
        if c.obj == "net":
            self._fault("net_fault", t, r.hitter, cause="net", x=x, y=y)
        elif c.obj == "board_bottom":
            half = _half(x)
            self.counts["landed"] += 1
            self._emit("landed", t, half, rally=r.index, x=x, half=half)
            if half == r.hitter_half:
                self._fault("net_fault", t, r.hitter, cause="landed on own side", x=x)
            else:
                if r.hitter != "thrower":
                    self._return_ok(t, r, "landed")
                self._end_rally(t, "landed" if r.hitter != "thrower" else "not_returned", half)
        elif c.obj == "board_top":
            self._fault("out", t, r.hitter, cause="top board", x=x)
        elif c.obj == f"board_{_other(r.hitter_half)}":
            self._fault("out", t, r.hitter, cause=f"{c.obj} (behind the opponent)", y=y)

    def _return_ok(self, t, r: _Rally, how: str) -> None:
        r.length += 1
        self.per[r.hitter]["returns"] += 1
        self._emit("return_ok", t, r.hitter, rally=r.index, rally_length=r.length, by=how)

    def _on_hit(self, c: _Contact) -> None:
        robot = c.obj[:-7]
        t = c.t_start
        self.per[robot]["hits"] += 1
        vb = c.v_before
        rec = {
            "robot": robot,
            **self.label,
            "t_contact": t,
            "puck_position": list(c.pos),
            "v_before": list(vb),
            "rally": self.rally.index if self.rally else None,
            "closed": False,
        }
        c.hit_index = len(self._open_hits)
        self._open_hits.append((c, rec))
        self._emit("hit", t, robot, rally=rec["rally"], x=c.pos[0], y=c.pos[1], speed_in=math.hypot(*vb))
        r = self.rally
        if r is None:
            return
        half = _half(c.pos[0])
        if robot == r.hitter:
            r.crossed = False
        elif half == robot:
            if r.hitter != "thrower" and r.crossed:
                self._return_ok(t, r, f"{robot} hit")
            r.hitter, r.hitter_half, r.crossed = robot, robot, False
        else:
            self._fault("reach_over", t, robot, x=c.pos[0])
            return
        r.t_last_hit = t
        self.ref._juggle_hit(t, self.name, robot)

    def _end_rally(self, t, reason: str, loser) -> None:
        r = self.rally
        if r is None:
            return
        winner = None
        if loser in ROBOTS:
            winner = _other(loser)
        elif loser == "thrower":
            winner = r.target
        info = {
            "index": r.index,
            "t_throw": r.t_throw,
            "t_end": t,
            "duration": t - r.t_throw,
            "target": r.target,
            "length": r.length,
            "reason": reason,
            "loser": loser,
            "winner": winner,
        }
        self.rallies.append(info)
        self._emit(
            "rally_end",
            t,
            loser,
            rally=r.index,
            reason=reason,
            length=r.length,
            loser=loser,
            winner=winner,
            duration=t - r.t_throw,
        )
        self.rally = None
        self.ref._juggle_fault(t, self.name, r.index, reason, loser)

    # --- hit reports -------------------------------------------------------------------------
    def _finalise_hits(self, now: float, force: bool = False) -> None:
        if not self._open_hits:
            return
        w = self.cfg.hit_match_window
        keep = []
        for c, rec in self._open_hits:
            req = self._match_request(rec["robot"], rec["t_contact"])
            t_ref = max(rec["t_contact"], req.t_hit if req is not None else -math.inf)
            if self.others:  # every candidate's puck positions at its t_hit must be in
                t_ref = max([t_ref] + [q.t_hit for q in self._candidates(rec["robot"], rec["t_contact"])])
            if not force and not (rec["closed"] and now >= t_ref + w):
                keep.append((c, rec))
                continue
            rec.pop("closed")
            rec["v_after"] = list(c.v_after)
            rec["contact_duration"] = c.t_last - c.t_start
            rec["dv"] = math.hypot(c.v_after[0] - c.v_before[0], c.v_after[1] - c.v_before[1])
            rec["speed_out"] = math.hypot(*c.v_after)
            self._compare(rec, c.paddle, req)
            self.hits.append(rec)
            self._emit(
                "hit_report",
                rec["t_contact"],
                rec["robot"],
                **{k: v for k, v in rec.items() if k not in ("robot", "puck")},
            )
        self._open_hits = keep
        for i, (c, _) in enumerate(self._open_hits):
            c.hit_index = i

    def _candidates(self, robot, t_contact) -> list:
        """The robot's requests with |t_hit - t_contact| within the window, latest first."""
        w = self.cfg.hit_match_window
        return [req for req in reversed(self.ref.requests.get(robot, [])) if abs(req.t_hit - t_contact) <= w]

    def _match_request(self, robot, t_contact):
        for req in self._candidates(robot, t_contact):
            if not self.others or self.ref.request_puck(req) in (self.name, None):
                return req
        return None

    @staticmethod
    def _errors(s: PaddleSample, req) -> dict:
        x, xd = np.asarray(req.x, float), np.asarray(req.xd, float)
        return {
            "position_error_mm": 1e3 * math.hypot(s.x[0] - x[0], s.x[1] - x[1]),
            "orientation_error": float(wrap_angle(s.x[2] - x[2])),
            "velocity_error": math.hypot(s.xd[0] - xd[0], s.xd[1] - xd[1]),
            "angular_velocity_error": float(s.xd[2] - xd[2]),
        }

    def _compare(self, rec: dict, at_contact: PaddleSample | None, req) -> None:
        if at_contact is not None:
            rec["paddle_at_contact"] = {"x": list(at_contact.x), "xd": list(at_contact.xd), "t": at_contact.t}
        if req is None:
            rec["request"] = None
            return
        rec["request"] = {
            "t_request": req.t_request,
            "t_hit": req.t_hit,
            "x": list(map(float, req.x)),
            "xd": list(map(float, req.xd)),
        }
        rec["contact_minus_t_hit_ms"] = 1e3 * (rec["t_contact"] - req.t_hit)
        if at_contact is not None:
            rec["at_contact"] = self._errors(at_contact, req)
        w = self.cfg.hit_match_window
        closest = _closest_approach(self.paddles.window(rec["robot"], req.t_hit - w, req.t_hit + w), req.x)
        if closest is not None:
            rec["at_closest"] = self._errors(closest, req)
            rec["timing_error_ms"] = 1e3 * (closest.t - req.t_hit)

    def near_contact(self, robot: str, t: float) -> bool:
        """Whether ``t`` lies in the guard window around a contact of this puck with
        ``robot``'s paddle (finished hits, hits awaiting their report, a contact under way)."""
        lo, hi = self.cfg.contact_guard_before, self.cfg.contact_guard_after
        for h in reversed(self.hits):
            if h["robot"] != robot:
                continue
            t0 = h["t_contact"]
            t1 = t0 + h.get("contact_duration", 0.0)
            if t0 - lo <= t <= t1 + hi:
                return True
            if t1 + hi < t - 1.0:
                break
        for c, rec in self._open_hits:
            if rec["robot"] == robot and c.t_start - lo <= t and (not rec["closed"] or t <= c.t_last + hi):
                return True
        own = -1.0 if robot == "left" else 1.0  # the robot's half: x < 0 for left
        for ti, xi in reversed(self.impulses):
            if ti - lo <= t <= ti + hi and xi * own > 0:
                return True
            if ti + hi < t - 1.0:
                break
        c = self.contacts.get(f"{robot}_paddle")
        return c is not None and t >= c.t_start - lo

    # --- reports -----------------------------------------------------------------------------
    def hit_stats(self, robot) -> dict:
        return hit_error_stats([h for h in self.hits if h["robot"] == robot])

    def score_head(self) -> dict:
        """This puck's game counters (the first keys of /referee/score)."""
        lengths = [r["length"] for r in self.rallies]
        out = {
            "t": self.latest_t if math.isfinite(self.latest_t) else 0.0,  # newest ground truth heard
            "t_processed": self.prev[0] if self.prev else 0.0,  # processing_delay behind
            "throws": self.counts["throws"],
            "rallies_ended": len(self.rallies),
            "rally_active": self.rally is not None,
            "rally_length": self.rally.length if self.rally else 0,
            "last_rally_length": lengths[-1] if lengths else 0,
            "max_rally_length": max(lengths, default=0),
            "mean_rally_length": float(np.mean(lengths)) if lengths else 0.0,
            "landed": self.counts["landed"],
            "resets": self.counts["placements"] + self.counts["teleports"],
        }
        for who, c in self.per.items():
            for k, v in c.items():
                out[f"{k}/{who}"] = v
        return out

    def score_hits(self, robot) -> dict:
        """This puck's hit-accuracy keys of ``robot``."""
        hs = self.hit_stats(robot)
        out = {f"hits_matched/{robot}": hs["matched"]}
        if hs["matched"]:
            for k in (
                "position_error_mm_mean",
                "position_error_mm_median",
                "timing_error_ms_mean_abs",
                "timing_error_ms_median_abs",
            ):
                out[f"hit_{k}/{robot}"] = hs[k]
        return out

    def score(self) -> dict:
        out = self.score_head()
        for r in self.robots:
            out.update(self.score_hits(r))
        return out

    def settle(self, force_hits: bool) -> None:
        """What finish() / a time-line restart settle of this puck: the last hits, the
        set_states never seen."""
        if self.prev is not None:
            self._finalise_hits(self.prev[0], force=force_hits)

    def restart(self) -> None:
        if self.prev is not None:
            self._finalise_hits(self.prev[0], force=True)
            if self.rally is not None:
                self._end_rally(self.prev[0], "time_reset", None)
        self._close_all()
        self.prev, self.prev_touch, self.pending_set = None, {}, []
        self.latest_t, self.held_at = -math.inf, None

    def summary(self) -> dict:
        """This puck's part of finish() (call after the Referee settled everything)."""
        rally_open = None
        if self.rally is not None:
            r = self.rally
            rally_open = {"index": r.index, "t_throw": r.t_throw, "length": r.length, "hitter": r.hitter}
        return {
            "t_first": self.t_first,
            "t_end": self.prev[0] if self.prev else 0.0,
            "score": self.score(),
            "counts": dict(self.counts),
            "per": self.per,
            "rallies": self.rallies,
            "rally_open": rally_open,
            "hits": self.hits,
            "hit_stats": {r: self.hit_stats(r) for r in self.robots},
        }


class Referee:
    """Feed it timestamped samples in any interleaving (each topic in stamp order); it
    processes the ground truth ``processing_delay`` behind the newest sample (of any puck).

    ``pucks``: the puck names (default the single ``puck``); ``puck=`` of add_puck and
    add_set_state names one (default: the first). Attributes of the single-puck referee
    (``counts``, ``per``, ``rally``, ``rallies``, ``hits``, ...) are the first puck's;
    ``games[name]`` holds each puck's."""

    def __init__(self, cell, config: RefereeConfig = RefereeConfig(), robots=ROBOTS, pucks=DEFAULT_PUCKS):
        self.cfg = config.validate()
        self.robots = tuple(robots)
        for r in self.robots:
            if r not in ROBOTS:
                raise ValueError(f"unknown robot {r!r}; expected some of {ROBOTS}")
        self.pucks = validate_pucks(pucks)
        p = cell.params
        t = p["table"]
        self.r = float(p["puck"]["radius"])
        self.c = float(p["puck"]["linear_damping"])
        self.dt = float(p["timestep"])  # the sim's step: ground truth comes every dt
        self.g = float(cell.gravity_in_plane)
        self.w2, self.length = float(t["width"]) / 2, float(t["length"])
        self.net_h, self.net_ht = float(t["net_height"]), float(t["net_thickness"]) / 2
        # a puck held for a late set_state is processed up to set_state_hold late: the
        # paddle history its contacts need must still be there
        history = max(config.history, 4 * config.hit_match_window, config.set_state_hold + 0.5)
        self.paddles = _Paddles(cell, self.robots, history)
        self.tracks = {name: _Track(history) for name in self.pucks}

        self.latest_any = -math.inf  # newest ground-truth stamp of any puck
        self.requests = {r: [] for r in self.robots}
        self.events: list[Event] = []
        self._new: list[Event] = []
        self.n_events = 0
        self.games = {name: _PuckGame(self, name) for name in self.pucks}
        self.first = self.games[self.pucks[0]]
        # juggling (module docstring)
        self.juggle = {"hits": 0, "hits_in_a_row": 0, "max_hits_in_a_row": 0, "faults": []}
        # torque check
        self.plans = {r: [] for r in self.robots}
        self.plan_stats: dict = {}
        self.efforts = {r: [] for r in self.robots}
        # controller answers (t_start, accepted, received_at) whose record has not come yet
        self._answers = {r: [] for r in self.robots}
        self.torque = {
            r: {
                "received": 0,
                "repeated": 0,
                "missed": 0,
                "t_first": None,
                "t_last": None,
                "checked": 0,
                "violations": 0,
                "max_excess": 0.0,
                "worst": None,
                "unplanned": 0,
                "outside_bounds_grid": 0,
                "plans_execute": 0,
                "plans_stop": 0,
                "plans_refused": 0,
                "plans_late_at_controller": 0,
                "boundary": 0,
                "boundary_max_excess": 0.0,
                "during_contact": 0,
                "during_contact_max_excess": 0.0,
                "held_steps": 0,
                "after_held": 0,
                "after_held_max_excess": 0.0,
                "waited_ground_truth_max": 0.0,
                "waited_joint_states_max": 0.0,
                "checked_before_heard": 0,
                "plans_heard_after_check": 0,
            }
            for r in self.robots
        }
        # torques the sim applied, by step index (add_applied), and the recent held steps
        self.applied: dict = {r: {} for r in self.robots}
        self._applied_newest: dict = {r: -math.inf for r in self.robots}  # newest joint_states stamp with efforts
        self.held: dict = {r: [] for r in self.robots}  # sorted step times
        self._last_command: dict = {r: None for r in self.robots}  # of the checked samples
        self._last_step: dict = {r: -1 << 62 for r in self.robots}  # step index of the last checked one
        self.finished = None

    # --- the first puck's game, as the single-puck referee had it ---------------------------
    counts = property(lambda self: self.first.counts)
    per = property(lambda self: self.first.per)
    rally = property(lambda self: self.first.rally)
    rallies = property(lambda self: self.first.rallies)
    hits = property(lambda self: self.first.hits)
    prev = property(lambda self: self.first.prev)
    latest_t = property(lambda self: self.first.latest_t)
    t_first = property(lambda self: self.first.t_first)
    contacts = property(lambda self: self.first.contacts)
    pending_set = property(lambda self: self.first.pending_set)

    def _game(self, puck) -> _PuckGame:
        if puck is None:
            return self.first
        try:
            return self.games[puck]
        except KeyError:
            raise RefereeInputError("puck", f"{puck!r} is not refereed ({list(self.pucks)})") from None

    # --- input -------------------------------------------------------------------------------
    def add_paddle(self, robot: str, t: float, q, qd) -> None:
        self.paddles.add(robot, float(t), tuple(float(v) for v in q), tuple(float(v) for v in qd))

    def add_puck(self, t: float, x: float, y: float, vx: float, vy: float, puck: str | None = None) -> None:
        """A ground-truth sample of ``puck`` (default the first); RefereeInputError
        ``header.stamp`` unless after that puck's last one."""
        g = self._game(puck)
        t = float(t)
        g.add(t, float(x), float(y), float(vx), float(vy))
        self.tracks[g.name].add(t, float(x), float(y))
        self.latest_any = max(self.latest_any, t)
        self._process(self.latest_any - self.cfg.processing_delay)

    def add_set_state(
        self, t: float, x: float, y: float, vx: float, vy: float, wz: float = 0.0, puck: str | None = None
    ) -> None:
        """A /sim/<puck>/set_state. An unstamped (or older than that puck's ground truth by
        more than the window) one counts from its newest ground truth."""
        self._game(puck).add_set_state(float(t), float(x), float(y), float(vx), float(vy), float(wz))

    def add_hit_request(self, req) -> None:
        """``req``: volley_common.hit_request.HitRequest (robot, t_request, t_hit, x, xd)."""
        if req.robot not in self.requests:
            raise RefereeInputError("robot", f"{req.robot!r} is not refereed ({self.robots})")
        self.requests[req.robot].append(req)
        if len(self.requests[req.robot]) > 200:
            del self.requests[req.robot][:100]

    def add_applied(self, robot: str, t: float, tau) -> None:
        """The torque the sim applied over the step that ended at ``t`` (the ``effort`` of its
        ``joint_states`` stamped ``t``): compared with the command of that step."""
        if robot not in self.applied:
            raise RefereeInputError("robot", f"{robot!r} is not refereed ({self.robots})")
        applied = self.applied[robot]
        self._applied_newest[robot] = max(self._applied_newest[robot], float(t))
        step = int(round(float(t) / self.dt)) - 1
        if step <= self._last_step[robot]:
            # its command is checked already: nothing to compare (the check waits for the
            # joint states up to torque_check_max_wait, so only a longer lag comes here)
            return
        applied[step] = tuple(float(v) for v in tau)
        # an arm with no commands (no controller) never has them popped by the torque check
        while len(applied) > APPLIED_KEPT:
            applied.pop(next(iter(applied)))

    def add_effort(self, robot: str, t: float, tau) -> None:
        buf = self.efforts[robot]
        t = float(t)
        tau = tuple(float(v) for v in tau)
        if buf and t <= buf[-1][0]:
            if t == buf[-1][0]:
                # a repeated answer to the same joint state (the sim resends a state until a
                # joining controller answers): the last counts, "received" counts commands once
                buf[-1] = (t, tau)
                self.torque[robot]["repeated"] += 1
                return
            raise RefereeInputError("header.stamp", f"{t:.6f} s is before the last effort command ({buf[-1][0]:.6f} s)")
        st = self.torque[robot]
        st["received"] += 1
        if st["t_last"] is not None:
            missed = int(round((t - st["t_last"]) / self.dt)) - 1
            if missed > 0:
                st["missed"] += missed
        else:
            st["t_first"] = t
        st["t_last"] = t
        buf.append((t, tau))
        if len(buf) > 64:
            until = self._check_until(robot, t)
            if buf[0][0] < until:
                self._check_torques(robot, until)

    def _check_until(self, robot: str, t: float) -> float:
        """Up to where ``robot``'s commands can be checked once the one stamped ``t`` is in:
        ``torque_check_delay`` behind it (for its plan's feasibility record), behind the
        ground truth of every puck heard (the contact windows) and behind the joint states
        with efforts (the held steps) -- a reliable stream can stall for seconds on a loaded
        host while the others flow (module docstring, *Torque check*) -- but at most
        ``torque_check_max_wait`` behind ``t``."""
        cfg, st = self.cfg, self.torque[robot]
        until = t - cfg.torque_check_delay
        heard = [g.latest_t for g in self.games.values() if g.latest_t > -math.inf]
        if heard:
            gt = min(heard) - max(cfg.torque_check_delay, cfg.processing_delay + cfg.contact_guard_before)
            if gt < until:
                st["waited_ground_truth_max"] = max(st["waited_ground_truth_max"], until - gt)
                until = gt
        if self._applied_newest[robot] > -math.inf:
            ap = self._applied_newest[robot] - max(cfg.torque_check_delay, self.dt)
            if ap < until:
                st["waited_joint_states_max"] = max(st["waited_joint_states_max"], t - cfg.torque_check_delay - ap)
                until = ap
        until = min(until, self._contacts_known_until())
        floor = t - max(cfg.torque_check_max_wait, cfg.torque_check_delay)
        if until < floor:
            for s, _ in self.efforts[robot]:  # sorted; the ones checked now come first
                if s > floor:
                    break
                if s > until:
                    st["checked_before_heard"] += 1
            until = floor
        return until

    def _checked_past(self, robot: str, t: float) -> bool:
        """Whether the torque check of ``robot`` has already checked a command after ``t``."""
        return t < self._last_step[robot] * self.dt - TIME_EPS

    def _contacts_known_until(self) -> float:
        """Up to where every contact window of the torque check is known: before the
        guard of a contact at the teleport a held puck waits at."""
        held = [g.pending[0][0] for g in self.games.values() if g.held_at is not None and g.pending]
        return min(held) - self.cfg.contact_guard_before - self.dt if held else math.inf

    def add_feasibility(self, rec: FeasibilityRecord) -> None:
        if rec.robot not in self.plans:
            raise RefereeInputError("status.name", f"robot {rec.robot!r} is not refereed ({self.robots})")
        st = self.torque[rec.robot]
        if rec.verdict != "execute":
            st["plans_stop"] += 1
            return
        st["plans_execute"] += 1
        if self._checked_past(rec.robot, rec.t_start):
            st["plans_heard_after_check"] += 1  # its first samples went against the plan before it
        self.plan_stats[(rec.robot, rec.plan_id)] = {
            "robot": rec.robot,
            "plan_id": rec.plan_id,
            "motion_id": rec.motion_id,
            "t_start": rec.t_start,
            "t_final": rec.t_final,
            "t_hit": rec.t_hit,
            "intervals": int(rec.edges.size - 1),
            "checked": 0,
            "violations": 0,
            "max_excess": 0.0,
            "refused": False,
        }
        pending = self._answers[rec.robot]
        match = next((i for i, a in enumerate(pending) if abs(a[0] - rec.t_start) < 0.5e-3), None)
        if match is not None:  # the controller's answer came before the record
            _, accepted, received_at = pending.pop(match)
            if not accepted:
                self._refuse(rec)
                return
            self._in_force(rec, received_at)
        self.plans[rec.robot].append(rec)

    def add_trajectory_status(
        self, robot: str, t_start: float, accepted: bool, received_at: float | None = None
    ) -> None:
        """The controller's answer to a trajectory starting at ``t_start`` (its
        /<robot>/trajectory_status), which reached it at sim time ``received_at``. A refused
        plan never ran: the plan before it stays in force for the torque check. An accepted
        one that arrived after its start is in force from the step after ``received_at``
        (module docstring, *Torque check*)."""
        if robot not in self.plans:
            raise RefereeInputError("status.name", f"robot {robot!r} is not refereed ({self.robots})")
        if not accepted and self._checked_past(robot, t_start):
            self.torque[robot]["plans_heard_after_check"] += 1  # checked against the refused plan
        plans = self.plans[robot]
        for i in range(len(plans) - 1, -1, -1):  # the newest plan with that start
            if abs(plans[i].t_start - t_start) < 0.5e-3 and plans[i].t_in_force is None:
                if accepted:
                    self._in_force(plans[i], received_at)
                else:
                    self._refuse(plans.pop(i))
                return
        self._answers[robot].append((float(t_start), bool(accepted), received_at))
        del self._answers[robot][:-64]

    def _in_force(self, rec: FeasibilityRecord, received_at: float | None) -> None:
        rec.t_in_force = rec.t_start
        if received_at is not None and received_at + self.dt > rec.t_start + TIME_EPS:
            rec.t_in_force = received_at + self.dt
            self.torque[rec.robot]["plans_late_at_controller"] += 1

    def _refuse(self, rec: FeasibilityRecord) -> None:
        self.torque[rec.robot]["plans_refused"] += 1
        self.plan_stats[(rec.robot, rec.plan_id)]["refused"] = True

    # --- output ------------------------------------------------------------------------------
    def poll_events(self) -> list[Event]:
        out, self._new = self._new, []
        return out

    def _emit(self, kind: str, t: float, robot=None, /, **data) -> Event:
        ev = Event(kind, t, robot, data)
        self.n_events += 1
        if len(self.events) < self.cfg.max_events:
            self.events.append(ev)
        self._new.append(ev)
        return ev

    # --- ground-truth processing -------------------------------------------------------------
    def _process(self, until: float, hold: bool = True) -> None:
        """Every puck's samples up to ``until``, in one time order (ties: puck list order); a
        puck held for a late set_state stops them all at its teleport (unless not ``hold``)."""
        games = list(self.games.values())
        done = []
        while True:
            best = None
            for g in games:
                if g.pending and g.pending[0][0] <= until and (best is None or g.pending[0][0] < best.pending[0][0]):
                    best = g
            if best is None:
                break
            if hold and best.held():
                break  # every puck waits there: the shared juggling count needs one time order
            best._sample(*best.pending.popleft())
            if best not in done:
                done.append(best)
        for g in done:
            g._finalise_hits(g.prev[0])

    def request_puck(self, req) -> str | None:
        """The puck a hit request was for: the one nearest to the requested paddle centre at
        the request's t_hit (None: no puck heard then)."""
        cx, cy = self.paddles.to_table(req.robot, float(req.x[0]), float(req.x[1]))
        best = None
        for name, track in self.tracks.items():
            p = track.at(req.t_hit, NEAR_STAMP)
            if p is None:
                continue
            d = math.hypot(p[0] - cx, p[1] - cy)
            if best is None or d < best[0]:
                best = (d, name)
        return best[1] if best else None

    # --- juggling ----------------------------------------------------------------------------
    def _juggle_hit(self, t: float, puck: str, robot: str) -> None:
        j = self.juggle
        j["hits"] += 1
        j["hits_in_a_row"] += 1
        j["max_hits_in_a_row"] = max(j["max_hits_in_a_row"], j["hits_in_a_row"])

    def _juggle_fault(self, t: float, puck: str, rally: int, reason: str, loser) -> None:
        j = self.juggle
        if len(j["faults"]) < self.cfg.max_events:
            j["faults"].append(
                {
                    "t": t,
                    "puck": puck,
                    "rally": rally,
                    "reason": reason,
                    "loser": loser,
                    "hits_in_a_row": j["hits_in_a_row"],
                }
            )
        j["hits_in_a_row"] = 0

    # --- torque check ------------------------------------------------------------------------
    def _plan_at(self, robot, t):
        return feasibility.plan_in_force(self.plans[robot], t, start=lambda rec: rec.in_force)

    def _held_step(self, robot: str, t: float) -> None:
        """Step ``t`` was held: kept sorted, each step once (the torque check finds held steps
        in time order, but joint states heard out of order can give an earlier one)."""
        held = self.held[robot]
        i = bisect.bisect_left(held, t - 0.5 * self.dt)
        if i < len(held) and held[i] <= t + 0.5 * self.dt:
            return
        held.insert(i, t)
        self.torque[robot]["held_steps"] += 1

    def _after_held(self, robot: str, t: float) -> bool:
        """Whether ``t`` lies within ``held_guard_after`` after a held step (samples are
        checked in time order, so the held steps before that window are forgotten here)."""
        held, guard = self.held[robot], self.cfg.held_guard_after
        k = 0
        while k < len(held) and held[k] + guard + TIME_EPS < t:
            k += 1
        del held[:k]
        return bool(held) and held[0] <= t + TIME_EPS

    def _check_torques(self, robot: str, until: float) -> None:
        buf = self.efforts[robot]
        st = self.torque[robot]
        tol = self.cfg.torque_tolerance
        applied = self.applied[robot]
        n = 0
        for t, tau in buf:
            if t > until:
                break
            n += 1
            step = int(round(t / self.dt))
            # steps before this one that no command reached: held if the sim kept the last torque
            last = self._last_command[robot]
            while applied and next(iter(applied)) < step:
                k = next(iter(applied))
                kept = applied.pop(k)
                if last is not None and _same(kept, last):
                    self._held_step(robot, k * self.dt)
            done = applied.pop(step, None)
            if done is not None and not _same(done, tau):
                self._held_step(robot, t)  # held (its answer came late) or clipped
            self._last_command[robot], self._last_step[robot] = tau, step
            plan = self._plan_at(robot, t)
            if plan is None or t > plan.t_final + TIME_EPS:
                st["unplanned"] += 1
                continue
            e = plan.edges
            if t < e[0] - TIME_EPS or t > e[-1] + TIME_EPS:
                st["outside_bounds_grid"] += 1
                continue
            k = min(max(int(np.searchsorted(e, t + TIME_EPS, side="right")) - 1, 0), e.size - 2)
            lo, hi = plan.lo[k], plan.hi[k]
            excess = max(max(lo[j] - tau[j], tau[j] - hi[j]) for j in range(3))
            apart = (
                "boundary"
                if min(abs(t - plan.in_force), abs(t - plan.t_final)) < 0.5e-3
                else "during_contact"
                if self._near_contact(robot, t)
                else "after_held"
                if self._after_held(robot, t)
                else None
            )
            if apart is not None:
                st[apart] += 1
                st[f"{apart}_max_excess"] = max(st[f"{apart}_max_excess"], excess)
                continue
            ps = self.plan_stats[(robot, plan.plan_id)]
            st["checked"] += 1
            ps["checked"] += 1
            if excess > tol:
                j = max(range(3), key=lambda j: max(lo[j] - tau[j], tau[j] - hi[j]))
                worst = {
                    "t": t,
                    "joint": j + 1,
                    "tau": tau[j],
                    "lo": float(lo[j]),
                    "hi": float(hi[j]),
                    "excess": excess,
                    "plan_id": plan.plan_id,
                    "interval": k,
                }
                st["violations"] += 1
                ps["violations"] += 1
                if ps["violations"] == 1:
                    self._emit("torque_violation", t, robot, **worst)
                if excess > st["max_excess"]:
                    st["max_excess"], st["worst"] = excess, worst
                ps["max_excess"] = max(ps["max_excess"], excess)
        if n:
            del buf[:n]
        if not math.isfinite(until):
            applied.clear()
        # Plans that ended before every sample still to come: the last of them (arrival
        # order) supersedes all earlier ones for those samples and leaves them uncovered.
        plans = self.plans[robot]
        ended = [i for i, p in enumerate(plans) if p.t_final < until]
        if ended and ended[-1] > 0:
            del plans[: ended[-1]]

    def _near_contact(self, robot: str, t: float) -> bool:
        """Whether ``t`` lies in the guard window around a paddle contact of ``robot`` with
        any puck (finished hits, hits awaiting their report, a contact under way)."""
        return any(g.near_contact(robot, t) for g in self.games.values())

    # --- reports -----------------------------------------------------------------------------
    def _hit_stats(self, robot) -> dict:
        return self.first.hit_stats(robot)

    def score(self) -> dict:
        """Flat counters (the /referee/score KeyValues): the first puck's keys and the torque
        keys as with one puck, then every other puck's keys prefixed ``<name>/``, then
        ``juggle/...``."""
        out = self.first.score_head()
        for r in self.robots:
            out.update(self.first.score_hits(r))
            st = self.torque[r]
            out[f"efforts/{r}"] = st["received"]
            out[f"torque_checked/{r}"] = st["checked"]
            out[f"torque_violations/{r}"] = st["violations"]
            out[f"torque_max_excess/{r}"] = st["max_excess"]
            out[f"torque_during_contact/{r}"] = st["during_contact"]
            out[f"torque_during_contact_max_excess/{r}"] = st["during_contact_max_excess"]
            out[f"torque_boundary/{r}"] = st["boundary"]
            out[f"torque_after_held/{r}"] = st["after_held"]
            out[f"torque_after_held_max_excess/{r}"] = st["after_held_max_excess"]
            out[f"held_steps/{r}"] = st["held_steps"]
        for name in self.pucks[1:]:
            for k, v in self.games[name].score().items():
                out[f"{name}/{k}"] = v
        j = self.juggle
        out["juggle/hits_in_a_row"] = j["hits_in_a_row"]
        out["juggle/max_hits_in_a_row"] = j["max_hits_in_a_row"]
        out["juggle/hits"] = j["hits"]
        return out

    def restart_time(self) -> None:
        """The sim's time line restarted (a new sim process): settle what the old one left,
        end the rallies and forget the old time line's samples and plans."""
        self._process(math.inf, hold=False)
        for r in self.robots:
            self._check_torques(r, math.inf)
            self.paddles.times[r].clear()
            self.paddles.samples[r].clear()
            self.plans[r].clear()
            # the torque check's place on the old time line (else the new one's applied
            # torques would all look heard after their check, and every plan late)
            self.applied[r].clear()
            self.held[r].clear()
            self._applied_newest[r] = -math.inf
            self._last_command[r], self._last_step[r] = None, -1 << 62
        for g in self.games.values():
            g.restart()
        for track in self.tracks.values():
            track.clear()
        self.latest_any = -math.inf

    def finish(self) -> dict:
        """Process everything still held back and return the summary (JSON-ready). Idempotent."""
        if self.finished is not None:
            return self.finished
        self._process(math.inf, hold=False)
        for r in self.robots:
            self._check_torques(r, math.inf)
        for g in self.games.values():
            g.settle(force_hits=True)
            g.counts["set_state_not_applied"] += len(g.pending_set)
            g.pending_set = []
        pucks = {name: g.summary() for name, g in self.games.items()}
        first = pucks[self.pucks[0]]
        j = self.juggle
        self.finished = {
            "t_first": first["t_first"],
            "t_end": first["t_end"],
            "robots": list(self.robots),
            "config": asdict(self.cfg),
            "score": self.score(),
            "counts": first["counts"],
            "per": first["per"],
            "rallies": first["rallies"],
            "rally_open": first["rally_open"],
            "hits": first["hits"],
            "hit_stats": first["hit_stats"],
            # every robot's hits of every puck: the figure the accuracy goals are about
            "hit_accuracy": hit_error_stats([h for g in self.games.values() for h in g.hits]),
            "torque": {r: dict(self.torque[r]) for r in self.robots},
            "plans": list(self.plan_stats.values()),
            "events": [e.to_dict() for e in self.events],
            "events_total": self.n_events,
            "pucks": pucks,
            "juggle": {
                "hits": j["hits"],
                "hits_in_a_row": j["hits_in_a_row"],
                "max_hits_in_a_row": j["max_hits_in_a_row"],
                "faults": list(j["faults"]),
            },
        }
        return self.finished
