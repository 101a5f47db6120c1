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

All times are sim seconds. The node (referee_node) only turns messages into these calls;
its parameters are ``REFEREE_PARAMETERS``, which also give ``RefereeConfig`` its defaults.
The parts, one module each: ``contacts`` (contacts from the ground truth), ``rules`` (the
rally rules and the juggling count), ``hit_reports`` (each hit against its request),
``torque_audit`` (effort commands against the certified bounds), ``events``.

Several pucks (juggling)
------------------------
``Referee(cell, pucks=("puck", "puck2"))``: each puck has a game of its own -- its ground
truth and set_states, contacts, throws, rallies, faults, hits and hit reports -- while the
paddles, the hit requests, the torque check and the event list are shared. The pucks'
samples are processed in one time order (``processing_delay`` behind the newest sample of
any puck); a puck held for a late set_state holds them all (``contacts``).

Outputs with several pucks: ``score()`` keeps every key of the first puck as it is with
one puck and adds each other puck's keys prefixed ``<name>/`` (``puck2/throws``,
``puck2/hits/left``, ``puck2/hits_matched/left`` ...; the torque keys are not per puck),
and for every cell ``juggle/hits_in_a_row``, ``juggle/max_hits_in_a_row``,
``juggle/hits``. ``finish()`` keeps its top-level fields for the first puck and adds
``pucks`` ({name: that puck's summary}, every puck) and ``juggle`` ({hits, hits_in_a_row,
max_hits_in_a_row, faults: [{t, puck, rally, reason, loser, hits_in_a_row}]}). Events and
hit records of a cell with several pucks name their ``puck``.

Bookkeeping
-----------
``score()`` is a flat dict of counters (the /referee/score KeyValues), ``finish()`` the
summary: score, rallies, hits, torque statistics per robot and per plan, events, and
``hit_accuracy``: the hit errors (mean, median, max) of every robot and puck together. What
the referee could not see is counted, not guessed: ``missed_samples`` (ground-truth steps
lost on the way, from the stamps and the cell's timestep), per robot missed effort
commands, ``t_first`` (the first ground truth heard; a throw applied shortly before it
still counts at that sample), ``set_state_not_applied`` (a set_state never seen in the
ground truth, e.g. rejected by the sim), ``unexplained_impulses`` (a velocity change with
nothing in touch).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from volley_common.params import Param, ParameterSpec
from volley_common.stamps import MAX_FUTURE_PARAMETERS
from volley_description import ROBOTS

# the cell's rule for puck names (MJCF names and ROS topic tokens): one source of truth
from volley_description.mjcf import DEFAULT_PUCKS, validate_pucks

from .contacts import Paddles, PuckTrack
from .events import Event, RefereeInputError
from .hit_reports import hit_error_stats
from .rules import Juggle, PuckGame
from .torque_audit import FeasibilityRecord, TorqueAudit, parse_feasibility

__all__ = [
    "DEFAULT_PUCKS",
    "REFEREE_PARAMETERS",
    "Event",
    "FeasibilityRecord",
    "Referee",
    "RefereeConfig",
    "RefereeInputError",
    "hit_error_stats",
    "parse_feasibility",
    "referee_setup",
    "validate_pucks",
]


#: the referee's rules (RefereeConfig), then what only the node uses
RULE_PARAMETERS = ParameterSpec(
    Param(
        "contact_tolerance",
        0.003,
        "m beyond the puck radius at which the puck still touches an object",
        range=(0.0, 0.05),
    ),
    Param(
        "step_dv_threshold",
        5e-4,
        "m/s: normal velocity residual per sample that counts as a contact impulse",
        range=(1e-6, 1.0),
    ),
    Param(
        "min_contact_dv",
        0.05,
        "m/s: accumulated normal velocity change that registers a contact (a hit)",
        range=(1e-4, 10.0),
    ),
    Param("merge_gap", 0.010, "s: impulses on one object closer in time than this are one contact", range=(1e-3, 1.0)),
    Param(
        "jump_tolerance", 0.005, "m: a position off its velocity by more is a teleport (throw/reset)", range=(1e-4, 1.0)
    ),
    Param(
        "max_sample_gap", 0.1, "s: a longer gap in the ground truth restarts the contact tracking", range=(1e-3, 10.0)
    ),
    Param("min_throw_speed", 0.1, "m/s: a slower set_state is a placement, not a throw", range=(0.0, 20.0)),
    Param(
        "set_state_window", 0.5, "s of sim time a set_state may take to show in the ground truth", range=(1e-3, 10.0)
    ),
    Param("set_state_tolerance", 0.01, "m and m/s: match of a set_state with the ground truth", range=(1e-4, 1.0)),
    Param(
        "set_state_hold",
        2.5,
        "s of a puck's ground truth an unexplained teleport waits for a late set_state "
        "(0: none; the torque check waits with it)",
        range=(0.0, 5.0),
    ),
    Param(
        "hit_match_window",
        0.05,
        "s: a hit request matches a contact when |t_hit - t_contact| is within this",
        range=(1e-3, 1.0),
    ),
    Param(
        "processing_delay",
        0.02,
        "s of sim time the ground truth is held back for late joint states/set_states",
        range=(0.0, 1.0),
    ),
    Param("rally_timeout", 10.0, "s of sim time without a hit that end a rally", range=(0.1, 1e4)),
    Param("torque_tolerance", 1e-6, "Nm beyond a certified bound that is still inside it (rounding)", range=(0.0, 1.0)),
    Param(
        "contact_guard_before",
        0.002,
        "s before a paddle contact from which torques count apart (contact)",
        range=(0.0, 0.5),
    ),
    Param(
        "contact_guard_after",
        0.2,
        "s after a paddle contact until which torques count apart (the CT+PD loop's "
        "answer: 2 % of it left after 0.2 s with kp = 841)",
        range=(0.0, 1.0),
    ),
    Param(
        "held_guard_after",
        0.2,
        "s after a step whose command the sim did not apply as sent (held after a lockstep "
        "miss, or clipped) until which torques count apart",
        range=(0.0, 1.0),
    ),
    Param(
        "torque_check_delay",
        0.2,
        "s of sim time an effort command waits for its plan's feasibility record",
        range=(0.0, 10.0),
    ),
    Param(
        "torque_check_max_wait",
        5.0,
        "s of sim time an effort command waits at most for the ground truth and joint "
        "states that judge it, when one of them lags (then it is checked without them)",
        range=(0.0, 60.0),
    ),
    Param("history", 1.0, "s of paddle history kept for the hit comparison", range=(0.1, 60.0)),
)
NODE_PARAMETERS = ParameterSpec(
    Param("summary_file", "", "JSON summary written at the end of the run (also on SIGINT/SIGTERM); empty: none"),
    Param(
        "score_period",
        0.1,
        "s of sim time between /referee/score messages (also sent on every event)",
        range=(0.001, 60.0),
    ),
    Param("robots", list(ROBOTS), "robots to referee (their joint states, requests, efforts, plans)"),
    Param(
        "pucks",
        list(DEFAULT_PUCKS),
        "pucks to referee: /sim/<name>/ground_truth and /sim/<name>/set_state "
        "each; unique names of the form [a-z][a-z0-9_]*, the first one's score "
        "keys unprefixed, the others' prefixed '<name>/'",
        constraints="non-empty list of unique names [a-z][a-z0-9_]*",
    ),
    Param("check_torques", True, "check effort commands against the certified bounds of /<robot>/feasibility"),
    Param("max_events", 20000, "events kept in the summary file (all are counted and logged)", range=(0, 10**7)),
    Param("log_hits", True, "log a line per hit report (request vs actual paddle state)"),
    Param(
        "time_reversal_resync",
        1000,
        "after this many consecutive time-reversed ground-truth messages follow "
        "the new time line (the sim was restarted)",
        range=(1, 10**9),
    ),
    Param("warn_throttle", 1.0, "wall seconds between repeated warnings about the same field", range=(0.0, 60.0)),
    Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
)
#: every parameter of the referee node, in declaration order
REFEREE_PARAMETERS = RULE_PARAMETERS + NODE_PARAMETERS + MAX_FUTURE_PARAMETERS
_D = REFEREE_PARAMETERS.default


@dataclass(frozen=True)
class RefereeConfig:
    """The rules' parameters (their meaning: ``REFEREE_PARAMETERS``)."""

    contact_tolerance: float = _D("contact_tolerance")
    step_dv_threshold: float = _D("step_dv_threshold")
    min_contact_dv: float = _D("min_contact_dv")
    merge_gap: float = _D("merge_gap")
    jump_tolerance: float = _D("jump_tolerance")
    max_sample_gap: float = _D("max_sample_gap")
    min_throw_speed: float = _D("min_throw_speed")
    set_state_window: float = _D("set_state_window")
    set_state_tolerance: float = _D("set_state_tolerance")
    set_state_hold: float = _D("set_state_hold")
    hit_match_window: float = _D("hit_match_window")
    processing_delay: float = _D("processing_delay")
    rally_timeout: float = _D("rally_timeout")
    torque_tolerance: float = _D("torque_tolerance")
    contact_guard_before: float = _D("contact_guard_before")
    contact_guard_after: float = _D("contact_guard_after")
    held_guard_after: float = _D("held_guard_after")
    torque_check_delay: float = _D("torque_check_delay")
    torque_check_max_wait: float = _D("torque_check_max_wait")
    history: float = _D("history")
    max_events: int = _D("max_events")

    def validate(self) -> "RefereeConfig":
        for k, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"referee parameter {k} must be a finite non-negative number, got {v!r}")
        if self.min_contact_dv <= 0 or self.merge_gap <= 0:
            raise ValueError("min_contact_dv and merge_gap must be positive")
        return self


def referee_setup(values: dict) -> tuple[RefereeConfig, list, list]:
    """The node's declared parameter values as (config, robots, pucks); ValueError naming
    the parameter for robots or pucks that are not a list of distinct known names."""
    robots = list(values["robots"])
    for r in robots:
        if r not in ROBOTS:
            raise ValueError(f"parameter robots: unknown robot {r!r}; expected some of {ROBOTS}")
    if len(set(robots)) != len(robots) or not robots:
        raise ValueError(f"parameter robots must name each robot once, got {robots}")
    try:
        pucks = list(validate_pucks(values["pucks"]))
    except ValueError as err:
        raise ValueError(f"parameter {err}") from None
    cfg = RefereeConfig(**{p.name: values[p.name] for p in RULE_PARAMETERS}, max_events=values["max_events"])
    try:
        cfg.validate()
    except ValueError as err:
        raise ValueError(f"parameters: {err}") from None
    return cfg, robots, pucks


class Referee:
    """Feed it timestamped samples in any interleaving (each topic in stamp order); it
    processes the ground truth ``processing_delay`` behind the newest sample (of any puck).

    ``pucks``: the puck names (default the single ``puck``); ``puck=`` of add_puck and
    add_set_state names one (default: the first). Attributes of the single-puck referee
    (``counts``, ``per``, ``rally``, ``rallies``, ``hits``, ...) are the first puck's;
    ``games[name]`` holds each puck's, ``audit`` the torque check."""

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
        self.paddles = Paddles(cell, self.robots, history)
        self.tracks = {name: PuckTrack(history) for name in self.pucks}
        self.latest_any = -math.inf  # newest ground-truth stamp of any puck
        self.requests = {r: [] for r in self.robots}
        self.events: list[Event] = []
        self._new: list[Event] = []
        self.n_events = 0
        self.juggle = Juggle(self.cfg.max_events)
        self.games = {name: PuckGame(self, name) for name in self.pucks}
        self.first = self.games[self.pucks[0]]
        self.audit = TorqueAudit(self.cfg, self.robots, self.dt, self)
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
    # --- the torque audit's state ------------------------------------------------------------
    torque = property(lambda self: self.audit.torque)
    efforts = property(lambda self: self.audit.efforts)
    plans = property(lambda self: self.audit.plans)
    plan_stats = property(lambda self: self.audit.plan_stats)

    def _game(self, puck) -> PuckGame:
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
        """The torque the sim applied over the step that ended at ``t`` (torque_audit)."""
        self.audit.add_applied(robot, t, tau)

    def add_effort(self, robot: str, t: float, tau) -> None:
        """An effort command of ``robot`` stamped ``t`` (torque_audit)."""
        self.audit.add_effort(robot, t, tau)

    def add_feasibility(self, rec: FeasibilityRecord) -> None:
        """A plan's feasibility record (``parse_feasibility``; torque_audit)."""
        self.audit.add_feasibility(rec)

    def add_trajectory_status(
        self, robot: str, t_start: float, accepted: bool, received_at: float | None = None, synchronised: bool = False
    ) -> None:
        """The controller's answer to the trajectory starting at ``t_start``, or its
        synchronisation at ``t_start`` (torque_audit)."""
        self.audit.add_trajectory_status(robot, t_start, accepted, received_at, synchronised)

    # --- what the torque audit asks of the games ----------------------------------------------
    def ground_truth_heard(self) -> float | None:
        """The oldest of the pucks' newest ground-truth stamps (None: no puck heard yet)."""
        heard = [g.latest_t for g in self.games.values() if g.latest_t > -math.inf]
        return min(heard) if heard else None

    def contacts_known_until(self) -> float:
        """Up to where every contact window of the torque check is known: before the
        guard of a contact at the teleport a held puck waits at."""
        held = [g.pending[0][0] for g in self.games.values() if g.held_at is not None and g.pending]
        return min(held) - self.cfg.contact_guard_before - self.dt if held else math.inf

    def _near_contact(self, robot: str, t: float) -> bool:
        """Whether ``t`` lies in the guard window around a paddle contact of ``robot`` with
        any puck (finished hits, hits awaiting their report, a contact under way)."""
        return any(g.near_contact(robot, t) for g in self.games.values())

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

    # --- reports -----------------------------------------------------------------------------
    def score(self) -> dict:
        """Flat counters (the /referee/score KeyValues): the first puck's keys and the torque
        keys as with one puck, then every other puck's keys prefixed ``<name>/``, then
        ``juggle/...``."""
        out = self.first.score_head()
        for r in self.robots:
            out.update(self.first.score_hits(r))
            out.update(self.audit.score(r))
        for name in self.pucks[1:]:
            for k, v in self.games[name].score().items():
                out[f"{name}/{k}"] = v
        j = self.juggle
        out["juggle/hits_in_a_row"] = j.hits_in_a_row
        out["juggle/max_hits_in_a_row"] = j.max_hits_in_a_row
        out["juggle/hits"] = j.hits
        return out

    def restart_time(self) -> None:
        """The sim's time line restarted (a new sim process): settle what the old one left,
        end the rallies and forget the old time line's samples and plans."""
        self._process(math.inf, hold=False)
        for r in self.robots:
            self.audit.restart(r)
            self.paddles.clear(r)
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
            self.audit.check(r, math.inf)
        for g in self.games.values():
            g.settle(force_hits=True)
            g.counts["set_state_not_applied"] += len(g.pending_set)
            g.pending_set = []
        pucks = {name: g.summary() for name, g in self.games.items()}
        first = pucks[self.pucks[0]]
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
            "juggle": self.juggle.summary(),
        }
        return self.finished
