"""Contacts of one puck, from its ground truth alone (no ROS): the paddles' forward kinematics
and history, the other pucks' positions, and the contact tracking every puck's game is built on
(``rules.PuckGame``); what a contact means for the rally is the rules'.

Contacts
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

"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .events import RefereeInputError

BOARDS = ("board_bottom", "board_top", "board_left", "board_right")
#: s: a puck's ground truth this close to a stamp is its position then (puck-puck touches)
SAME_STEP = 6e-4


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


class Paddles:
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

    def clear(self, robot) -> None:
        self.times[robot].clear()
        self.samples[robot].clear()


class PuckTrack:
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


@dataclass
class Contact:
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


class ContactTracker:
    """One puck's ground truth as it is processed: set_states matched to teleports, the
    touching objects and the contacts of each sample (module docstring). What a contact, a
    teleport, a set_state or a crossing of the net plane means is left to the hooks
    (``_on_contact``, ``_on_teleport``, ...), which ``rules.PuckGame`` gives."""

    def __init__(self, ref, name: str):
        self.ref, self.name, self.cfg = ref, name, ref.cfg
        self.robots = ref.robots
        self.others = tuple(p for p in ref.pucks if p != name)
        self.r, self.c, self.dt, self.g = ref.r, ref.c, ref.dt, ref.g
        self.w2, self.length, self.net_h, self.net_ht = ref.w2, ref.length, ref.net_h, ref.net_ht
        self.paddles = ref.paddles
        self.objects = [f"{r}_paddle" for r in self.robots] + ["net", *BOARDS] + [f"puck:{o}" for o in self.others]
        self.pending: deque = deque()  # samples not yet processed, stamp order
        self.latest_t = -math.inf
        self.t_first = None  # first ground-truth stamp heard
        self.prev = None  # last processed sample (t, x, y, vx, vy)
        self.prev_touch: dict = {}  # obj -> normal (nx, ny) at the previous sample
        self.contacts: dict[str, Contact] = {}
        self.pending_set: list = []  # (t, x, y, vx, vy, wz)
        self.held_at = None  # stamp of the teleport held for a late set_state
        self.impulses: list[tuple[float, float]] = []  # (t, x) of unexplained impulses, recent
        self.counts = {
            "teleports": 0,
            "set_state_not_applied": 0,
            "set_state_holds": 0,
            "late_set_states": 0,
            "unexplained_impulses": 0,
            "samples": 0,
            "missed_samples": 0,
            "gaps": 0,
        }

    # --- what the contacts mean (rules.PuckGame) ---------------------------------------------
    def _on_set_state(self, t: float, s: tuple) -> None:
        """Set_state ``s`` showed up in the ground truth at ``t`` (a throw or a placement)."""

    def _on_teleport(self, t: float, x: float, y: float) -> None:
        """The puck jumped to (x, y) at ``t`` and no set_state explains it."""

    def _on_cross(self, t: float, x_before: float, x_after: float, y_cross: float) -> None:
        """The puck centre crossed x = 0 at height ``y_cross`` between two samples."""

    def _on_contact(self, c: Contact) -> None:
        """Contact ``c`` registered (its accumulated normal Δv reached ``min_contact_dv``)."""

    def _on_contact_closed(self, c: Contact) -> None:
        """Contact ``c`` is over (no impulse for ``merge_gap``, a gap, a teleport)."""

    def _after_sample(self, t: float) -> None:
        """Sample ``t`` of free flight is processed."""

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

    # --- set_states and teleports --------------------------------------------------------------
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

    # --- one sample ----------------------------------------------------------------------------
    def _sample(self, t, x, y, vx, vy) -> None:
        """Process the sample (t, x, y, vx, vy), in stamp order: a set_state that shows up, a
        teleport, or free flight whose residual impulses are contacts (module docstring)."""
        prev = self._count_sample(t)
        jump = prev is not None and self._is_jump(prev, t, x, y, vx, vy)
        applied = self._match_set_state(t, x, y, vx, vy, jump) if self.pending_set else None
        if self.held_at is not None:
            if self.held_at == t and applied is not None:
                self.counts["late_set_states"] += 1
            self.held_at = None
        if applied is not None or jump:
            if applied is None:
                self.counts["teleports"] += 1
            self._close_all()
            self.prev, self.prev_touch = (t, x, y, vx, vy), {}
            if applied is not None:
                self._on_set_state(t, applied)
            else:
                self._on_teleport(t, x, y)
            return
        touch = self._touching(t, x, y)
        self.prev = (t, x, y, vx, vy)
        if prev is None:
            self.prev_touch = touch
            return
        self._flight(prev, (t, x, y, vx, vy), touch)
        self.prev_touch = touch
        self._after_sample(t)

    def _count_sample(self, t):
        """Count sample ``t`` and the steps lost before it; the previous sample, or None after
        a gap longer than ``max_sample_gap`` (the tracking restarts)."""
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
        return prev

    def _flight(self, prev, sample, touch: dict) -> None:
        """The residual impulse from ``prev`` to ``sample``, credited to the objects touching
        at either (module docstring); an impulse nothing explains is counted."""
        tp, xp, yp, vxp, vyp = prev
        t, x, y, vx, vy = sample
        dt = t - tp
        rx = vx - vxp - dt * (-self.c * vxp)
        ry = vy - vyp - dt * (-self.g - self.c * vyp)
        # crossing of x = 0 (before the contacts of this step: the net check is its own contact)
        if (xp < 0.0) != (x < 0.0):
            yc = yp + (y - yp) * (-xp) / (x - xp) if x != xp else y
            self._on_cross(t, xp, x, yc)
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
                self._push(obj, dn, prev, t, vx, vy)
            elif c is not None and t - c.t_last > self.cfg.merge_gap:
                self._close(c)
        if not explained and math.hypot(rx, ry) > 10 * thr:
            self.counts["unexplained_impulses"] += 1
            self.impulses.append((t, x))
            if len(self.impulses) > 200:
                del self.impulses[:100]

    def _push(self, obj: str, dn: float, prev, t, vx, vy) -> None:
        """A normal impulse ``dn`` of ``obj`` in the step from ``prev`` to ``t``: it starts or
        extends that object's contact, which registers once it is large enough."""
        tp, xp, yp, vxp, vyp = prev
        c = self.contacts.get(obj)
        if c is None:
            c = self.contacts[obj] = Contact(obj, tp, t, (vxp, vyp), (vx, vy), (xp, yp))
            if obj.endswith("_paddle"):
                c.paddle = self.paddles.at(obj[:-7], tp)
        c.dn += dn
        c.samples += 1
        c.t_last, c.v_after = t, (vx, vy)
        if not c.registered and c.dn >= self.cfg.min_contact_dv:
            c.registered = True
            self._on_contact(c)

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
        out.update(self._touching_paddles(t, x, y, lim))
        for o in self.others:
            p = self.ref.tracks[o].at(t, SAME_STEP)
            if p is None:
                continue
            dx, dy = x - p[0], y - p[1]
            d = math.hypot(dx, dy)
            if 0.0 < d < self.r + lim:
                out[f"puck:{o}"] = (dx / d, dy / d)
        return out

    def _touching_paddles(self, t, x, y, lim) -> dict:
        out = {}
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
        return out

    def _close(self, c: Contact) -> None:
        del self.contacts[c.obj]
        self._on_contact_closed(c)

    def _close_all(self) -> None:
        for c in list(self.contacts.values()):
            self._close(c)
