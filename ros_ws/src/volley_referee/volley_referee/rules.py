"""The rules of the game of one puck (no ROS): throws, returns, faults, landings, the end of
a rally, and the juggling count shared by every puck. Each puck's game (``PuckGame``) is
its contact tracking (``contacts``) and its hit reports (``hit_reports``) with these rules
on top.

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

Several pucks
-------------
Each puck has a game of its own, by the rules above, exactly as if it were alone. The other
pucks are objects too (``puck:<name>``, discs of the puck's radius, from their ground truth
at the same stamp): a collision between two pucks is a ``puck_contact`` event of each
(counted in ``counts["puck_contacts"]``), no fault, no hit, and not an unexplained impulse.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from volley_description import ROBOTS

from .contacts import Contact, ContactTracker
from .events import Event
from .hit_reports import HitReports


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


class Juggle:
    """The juggling count of the cell, shared by every puck's game (module docstring)."""

    def __init__(self, max_faults: int):
        self.max_faults = max_faults
        self.hits = 0
        self.hits_in_a_row = 0
        self.max_hits_in_a_row = 0
        self.faults: list[dict] = []

    def hit(self) -> None:
        self.hits += 1
        self.hits_in_a_row += 1
        self.max_hits_in_a_row = max(self.max_hits_in_a_row, self.hits_in_a_row)

    def fault(self, t: float, puck: str, rally: int, reason: str, loser) -> None:
        if len(self.faults) < self.max_faults:
            self.faults.append(
                {
                    "t": t,
                    "puck": puck,
                    "rally": rally,
                    "reason": reason,
                    "loser": loser,
                    "hits_in_a_row": self.hits_in_a_row,
                }
            )
        self.hits_in_a_row = 0

    def summary(self) -> dict:
        return {
            "hits": self.hits,
            "hits_in_a_row": self.hits_in_a_row,
            "max_hits_in_a_row": self.max_hits_in_a_row,
            "faults": list(self.faults),
        }


class PuckGame(HitReports, ContactTracker):
    """The game of one puck: its ground truth, contacts, throws, rally, faults and hits (the
    rules of the module docstring). The paddles, the requests, the torque audit, the
    juggling count and the events are the Referee's, shared by every puck."""

    def __init__(self, ref, name: str):
        ContactTracker.__init__(self, ref, name)
        self._init_hits()
        #: added to the events and hit records of a cell with several pucks
        self.label = {"puck": name} if len(ref.pucks) > 1 else {}
        self.rally: _Rally | None = None
        self.rallies: list = []
        self.counts = {"throws": 0, "placements": 0, "resets": 0, **self.counts, "landed": 0}
        if self.others:
            self.counts["puck_contacts"] = 0
        self.per = {
            who: {"hits": 0, "returns": 0, "net_faults": 0, "outs": 0, "reach_overs": 0}
            for who in (*self.robots, "thrower")
        }

    def _emit(self, kind: str, t: float, robot=None, /, **data) -> Event:
        return self.ref._emit(kind, t, robot, **self.label, **data)

    # --- what the contact tracking saw --------------------------------------------------------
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

    def _on_teleport(self, t, x, y) -> None:
        if self.rally is not None:
            self._end_rally(t, "reset", None)
        self._emit("reset", t, None, x=x, y=y)

    def _on_cross(self, t, x_before, x_after, y_cross) -> None:
        r = self.rally
        if r is None:
            return
        if _half(x_before) == r.hitter_half:
            r.crossed = y_cross > self.net_h
        elif _half(x_after) == r.hitter_half:
            r.crossed = False

    def _after_sample(self, t) -> None:
        if self.rally is not None and t - self.rally.t_last_hit > self.cfg.rally_timeout:
            self._end_rally(t, "timeout", None)

    def _on_contact(self, c: Contact) -> None:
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
            self._on_landed(t, r, x)
        elif c.obj == "board_top":
            self._fault("out", t, r.hitter, cause="top board", x=x)
        elif c.obj == f"board_{_other(r.hitter_half)}":
            self._fault("out", t, r.hitter, cause=f"{c.obj} (behind the opponent)", y=y)

    # --- rules -------------------------------------------------------------------------------
    def _on_landed(self, t, r: _Rally, x) -> None:
        half = _half(x)
        self.counts["landed"] += 1
        self._emit("landed", t, half, rally=r.index, x=x, half=half)
        if half == r.hitter_half:
            self._fault("net_fault", t, r.hitter, cause="landed on own side", x=x)
        else:
            if r.hitter != "thrower":
                self._return_ok(t, r, "landed")
            self._end_rally(t, "landed" if r.hitter != "thrower" else "not_returned", half)

    def _fault(self, kind: str, t: float, who: str, **data) -> None:
        key = {"net_fault": "net_faults", "out": "outs", "reach_over": "reach_overs"}[kind]
        self.per[who][key] += 1
        self._emit(kind, t, who, rally=self.rally.index, **data)
        self._end_rally(t, kind, who)

    def _return_ok(self, t, r: _Rally, how: str) -> None:
        r.length += 1
        self.per[r.hitter]["returns"] += 1
        self._emit("return_ok", t, r.hitter, rally=r.index, rally_length=r.length, by=how)

    def _on_hit(self, c: Contact) -> None:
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
        self._open_hit(c, rec)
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
        self.ref.juggle.hit()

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
        self.ref.juggle.fault(t, self.name, r.index, reason, loser)

    # --- reports -----------------------------------------------------------------------------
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
