"""Hit reports of one puck's game (no ROS): each registered paddle contact compared with the
hit request it answered, and the contact windows around the hits that the torque audit
counts apart.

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

Several pucks
-------------
Hit requests carry no puck. A contact of puck P with robot Q's paddle is compared with the
latest (by arrival) request of Q within ``hit_match_window`` whose hit position is nearest
to P: for each candidate request, the requested paddle centre (table frame) is compared
with every puck's ground-truth position at the request's t_hit, and the request belongs to
the nearest puck (a puck not heard within 20 ms of t_hit takes no part; no puck heard: the
request may match any puck). With one puck this is the rule above. A hit report waits until
every candidate's t_hit + ``hit_match_window`` has passed.
"""

from __future__ import annotations

import math

import numpy as np

from volley_description.kinematics import wrap_angle

from .contacts import Contact, PaddleSample

#: s: a puck's ground truth this close to a request's t_hit locates it (request -> puck)
NEAR_STAMP = 0.02


def _closest_approach(samples: list, x) -> PaddleSample | None:
    """The point of the paddle's path nearest to the requested position ``x`` (base frame):
    the nearest sample, refined on the segments to its neighbours (linear in time between
    1 ms samples). Why refined: a motion's 1 ms grid ends at t_hit, which lies a fraction of
    a sim step off the sampled stamps, so the nearest sample alone quantises the timing
    error to whole steps plus that fraction."""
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


def request_puck(req, paddles, tracks: dict) -> str | None:
    """The puck a hit request was for: of ``tracks`` (name -> contacts.PuckTrack), the one
    nearest to the requested paddle centre at the request's t_hit (None: no puck heard then)."""
    cx, cy = paddles.to_table(req.robot, float(req.x[0]), float(req.x[1]))
    best = None
    for name, track in tracks.items():
        p = track.at(req.t_hit, NEAR_STAMP)
        if p is None:
            continue
        d = math.hypot(p[0] - cx, p[1] - cy)
        if best is None or d < best[0]:
            best = (d, name)
    return best[1] if best else None


def _errors(s: PaddleSample, req) -> dict:
    x, xd = np.asarray(req.x, float), np.asarray(req.xd, float)
    return {
        "position_error_mm": 1e3 * math.hypot(s.x[0] - x[0], s.x[1] - x[1]),
        "orientation_error": float(wrap_angle(s.x[2] - x[2])),
        "velocity_error": math.hypot(s.xd[0] - xd[0], s.xd[1] - xd[1]),
        "angular_velocity_error": float(s.xd[2] - xd[2]),
    }


class HitReports:
    """The hits of one puck's game, a part of ``rules.PuckGame``: the contacts awaiting their
    report (``_open_hits``), the finished reports (``hits``) and the contact windows the
    torque audit asks about (``near_contact``). Uses the game's ``ref``, ``cfg``,
    ``paddles``, ``others``, ``name``, ``contacts``, ``impulses`` and ``_emit``."""

    def _init_hits(self) -> None:
        self.hits: list[dict] = []  # finalised hit reports
        self._open_hits: list = []  # (contact, record) awaiting their report

    def _open_hit(self, c: Contact, rec: dict) -> None:
        c.hit_index = len(self._open_hits)
        self._open_hits.append((c, rec))

    def _on_contact_closed(self, c: Contact) -> None:
        if c.hit_index is not None:
            self._open_hits[c.hit_index][1]["closed"] = True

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
            if not self.others or request_puck(req, self.paddles, self.ref.tracks) in (self.name, None):
                return req
        return None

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
            rec["at_contact"] = _errors(at_contact, req)
        w = self.cfg.hit_match_window
        closest = _closest_approach(self.paddles.window(rec["robot"], req.t_hit - w, req.t_hit + w), req.x)
        if closest is not None:
            rec["at_closest"] = _errors(closest, req)
            rec["timing_error_ms"] = 1e3 * (closest.t - req.t_hit)

    def near_contact(self, robot: str, t: float) -> bool:
        """Whether ``t`` lies in the guard window around a contact of this puck with
        ``robot``'s paddle (finished hits, hits awaiting their report, a contact under way)
        or around an unexplained impulse in ``robot``'s half (``torque_audit``)."""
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

    def hit_stats(self, robot) -> dict:
        return hit_error_stats([h for h in self.hits if h["robot"] == robot])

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
