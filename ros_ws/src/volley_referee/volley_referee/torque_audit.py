"""The torque audit of the referee (no ROS): every effort command against the certified
bounds of the plan in force (the planner's ``/<robot>/feasibility`` records, decoded by
``volley_common.feasibility``, whose ``plan_in_force`` says which plan the arm follows).

Torque check (Sec. IV: the planner certifies [τ] per interval, eqs. 32-39)
----------------------------------------------------------------------------
A ``feasibility`` record with verdict ``execute`` carries the certified commanded-torque
enclosure [lo, hi] per interval of its ``bounds.t`` edges. A later execute plan replaces
the earlier one from its t_start on (a ``stop`` verdict publishes no motion, so the earlier
plan goes on). Each effort command stamped t in [t_start, t_final] of the plan in force, or
up to the last edge of its bounds where they go on past t_final (the certified hold after the
plan, ``feasibility.certified_until``), is checked joint by joint against its interval (t on an edge: the later interval; the last edge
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
the plan before it; counted as ``plans_late_at_controller``). When the controller
synchronises (a restart: its ``synchronised`` status at t) every plan before t is gone: the
commands from t on come from its own return to rest and are counted apart
(``dropped_by_controller``) until a new plan starts. Reported per robot and
per plan: checked samples, violations, max excess (Nm), the worst sample; samples in force of
no plan or outside the plan's bound grid are counted apart. With the model the planner
assumes this must stay at zero violations.

Counted apart as well, each with its own max excess, because the certificate the planner
publishes does not cover them by construction: the samples at a plan's own t_start and,
unless its bounds certify the hold after it, t_final (``boundary``: the commanded
acceleration jumps there between the hold and the motion, the bounds hold on the open
intervals), and the samples from
``contact_guard_before`` before a paddle contact of that robot (with any puck) until
``contact_guard_after`` after it (``during_contact``: the puck's push and the CT+PD loop's
answer to it; the planner's eq. 27 contact term is off by default, deformation_planner
``certify_contact``). The answer decays as the loop's error does: critically damped, the
slowest joint (k_p = 841, ω_n = 29 rad/s) keeps (1 + ω_n t) e^(-ω_n t) of a push -- 57 %
50 ms later, 2 % 200 ms later -- so both guards after a disturbance default to 0.2 s (with
50 ms, joint 3 left its bounds in the samples right after the guard of a hit). An
unexplained impulse of the puck in a robot's half counts as such a contact for the torque
check: nothing but that robot's paddle or arm can push the puck there, and a paddle contact
is unexplained when its touch was not seen (an unseen return's push would otherwise count
as Nm outside the bounds).

Counted apart too (``after_held``, with its max excess): the samples from a step whose command
the sim did not apply as sent until ``held_guard_after`` after it. In lockstep a controller
that does not answer within the sim's ``lockstep_timeout`` has its last torque held for the
step (its late answer is rejected as stale), and a command beyond tau_nom is clipped; the
certificate assumes each command is applied for its own 1 ms step, so the tracking error
such a step leaves, and the PD torque that answers it, are outside its model (a controller
that misses tens of steps in a row on a loaded host sends its next commands up to about a
newton-metre outside their bounds). Such a step is known from the torque the sim reports as
applied (the ``effort`` of the next ``joint_states``: ``add_applied``) when it differs from
the command, or, for a step whose command never came, when it is the command before. A
joint_states without efforts (not this sim) gives no applied torques and no held steps; one
heard after its step's command was checked (the referee behind on that topic) is dropped, not
taken for a step without a command (at rest the torque repeats: every such step would
look held).

With several pucks the check is still one over all robots: the ``during_contact`` windows
come from the paddle contacts of every puck (finished hits, hits awaiting their report,
contacts under way). ``boundary`` samples are counted apart first, as with one puck.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from volley_common import feasibility
from volley_common.feasibility import TIME_EPS

from .events import RefereeInputError

APPLIED_KEPT = 5000  # steps of applied torques kept (5 s; the check runs 0.2 s behind)


def _same(a, b) -> bool:
    """Two torque triples equal to rounding (a command and the torque the sim applied)."""
    return max(abs(x - y) for x, y in zip(a, b)) <= 1e-9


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


def _robot_stats() -> dict:
    """A robot's counters of the audit (the summary's ``torque``; module docstring)."""
    return {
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
        "dropped_by_controller": 0,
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


class TorqueAudit:
    """The torque check of every refereed robot (module docstring). ``ref`` is the Referee
    whose games give the contact windows: ``ground_truth_heard()``, ``contacts_known_until()``,
    ``_near_contact(robot, t)``; violations go out through its ``_emit``."""

    def __init__(self, cfg, robots: tuple, dt: float, ref):
        self.cfg, self.robots, self.dt, self.ref = cfg, robots, dt, ref
        self.plans = {r: [] for r in robots}
        self.plan_stats: dict = {}
        self.efforts = {r: [] for r in robots}
        # controller answers (t_start, accepted, received_at) whose record has not come yet
        self._answers = {r: [] for r in robots}
        self._synchronised = {r: [] for r in robots}  # sim times the controller dropped every plan
        self.torque = {r: _robot_stats() for r in robots}
        # torques the sim applied, by step index (add_applied), and the recent held steps
        self.applied: dict = {r: {} for r in robots}
        self._applied_newest: dict = {r: -math.inf for r in robots}  # newest joint_states stamp with efforts
        self.held: dict = {r: [] for r in robots}  # sorted step times
        self._last_command: dict = {r: None for r in robots}  # of the checked samples
        self._last_step: dict = {r: -1 << 62 for r in robots}  # step index of the last checked one

    # --- input -------------------------------------------------------------------------------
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
                self.check(robot, until)

    def _check_until(self, robot: str, t: float) -> float:
        """Up to where ``robot``'s commands can be checked once the one stamped ``t`` is in:
        ``torque_check_delay`` behind it (for its plan's feasibility record), behind the
        ground truth of every puck heard (the contact windows) and behind the joint states
        with efforts (the held steps) -- a reliable stream can stall for seconds on a loaded
        host while the others flow (module docstring) -- but at most
        ``torque_check_max_wait`` behind ``t``."""
        cfg, st = self.cfg, self.torque[robot]
        until = t - cfg.torque_check_delay
        heard = self.ref.ground_truth_heard()
        if heard is not None:
            gt = heard - max(cfg.torque_check_delay, cfg.processing_delay + cfg.contact_guard_before)
            if gt < until:
                st["waited_ground_truth_max"] = max(st["waited_ground_truth_max"], until - gt)
                until = gt
        if self._applied_newest[robot] > -math.inf:
            ap = self._applied_newest[robot] - max(cfg.torque_check_delay, self.dt)
            if ap < until:
                st["waited_joint_states_max"] = max(st["waited_joint_states_max"], t - cfg.torque_check_delay - ap)
                until = ap
        until = min(until, self.ref.contacts_known_until())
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
        self, robot: str, t_start: float, accepted: bool, received_at: float | None = None, synchronised: bool = False
    ) -> None:
        """The controller's answer to a trajectory starting at ``t_start`` (its
        /<robot>/trajectory_status), which reached it at sim time ``received_at``. A refused
        plan never ran: the plan before it stays in force for the torque check. An accepted
        one that arrived after its start is in force from the step after ``received_at``
        (module docstring). ``synchronised``: the controller dropped every plan at ``t_start``."""
        if robot not in self.plans:
            raise RefereeInputError("status.name", f"robot {robot!r} is not refereed ({self.robots})")
        if synchronised:
            bisect.insort(self._synchronised[robot], float(t_start))
            return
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

    # --- the check ---------------------------------------------------------------------------
    def _plan_at(self, robot, t):
        return feasibility.plan_in_force(self.plans[robot], t, start=lambda rec: rec.in_force)

    def _dropped(self, robot: str, since: float, t: float) -> bool:
        """Whether the controller synchronised in [``since``, ``t``]: the plan in force from
        ``since`` was gone by ``t`` (syncs before every sample still to come are forgotten)."""
        syncs = self._synchronised[robot]
        i = bisect.bisect_left(syncs, since - TIME_EPS)
        return i < len(syncs) and syncs[i] <= t + TIME_EPS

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

    def check(self, robot: str, until: float) -> None:
        """Check ``robot``'s effort commands stamped up to ``until`` (inf: all of them), in
        time order, and forget the plans no later command can be in force of."""
        buf = self.efforts[robot]
        n = 0
        for t, tau in buf:
            if t > until:
                break
            n += 1
            self._replay_applied(robot, t, tau)
            self._check_sample(robot, t, tau)
        if n:
            del buf[:n]
        if not math.isfinite(until):
            self.applied[robot].clear()
        # Plans that ended before every sample still to come: the last of them (arrival
        # order) supersedes all earlier ones for those samples and leaves them uncovered.
        plans = self.plans[robot]
        ended = [i for i, p in enumerate(plans) if feasibility.certified_until(p.t_final, p.edges) < until]
        if ended and ended[-1] > 0:
            del plans[: ended[-1]]

    def _replay_applied(self, robot: str, t: float, tau: tuple) -> None:
        """The held steps up to the command ``tau`` stamped ``t``: a step no command reached
        whose applied torque is the command before, and this step if the torque the sim
        applied is not ``tau`` (held because its answer came late, or clipped)."""
        applied = self.applied[robot]
        step = int(round(t / self.dt))
        last = self._last_command[robot]
        while applied and next(iter(applied)) < step:
            k = next(iter(applied))
            kept = applied.pop(k)
            if last is not None and _same(kept, last):
                self._held_step(robot, k * self.dt)
        done = applied.pop(step, None)
        if done is not None and not _same(done, tau):
            self._held_step(robot, t)
        self._last_command[robot], self._last_step[robot] = tau, step

    def _check_sample(self, robot: str, t: float, tau: tuple) -> None:
        """One command against the interval of the plan in force at ``t`` (t on an edge: the
        later interval), or counted apart (module docstring)."""
        st = self.torque[robot]
        plan = self._plan_at(robot, t)
        if plan is None or t > feasibility.certified_until(plan.t_final, plan.edges) + TIME_EPS:
            st["unplanned"] += 1
            return
        if self._dropped(robot, plan.in_force, t):
            st["dropped_by_controller"] += 1
            return
        e = plan.edges
        if t < e[0] - TIME_EPS or t > e[-1] + TIME_EPS:
            st["outside_bounds_grid"] += 1
            return
        k = min(max(int(np.searchsorted(e, t + TIME_EPS, side="right")) - 1, 0), e.size - 2)
        lo, hi = plan.lo[k], plan.hi[k]
        excess = max(max(lo[j] - tau[j], tau[j] - hi[j]) for j in range(3))
        apart = self._apart(robot, t, plan)
        if apart is not None:
            st[apart] += 1
            st[f"{apart}_max_excess"] = max(st[f"{apart}_max_excess"], excess)
            return
        ps = self.plan_stats[(robot, plan.plan_id)]
        st["checked"] += 1
        ps["checked"] += 1
        if excess > self.cfg.torque_tolerance:
            self._violation(robot, t, tau, plan, k, excess)

    def _apart(self, robot: str, t: float, plan: FeasibilityRecord) -> str | None:
        """Why a sample the certificate does not cover is counted apart, or None: at the
        plan's own ends, during a contact, or after a held step (in that order)."""
        ends = (
            (plan.in_force,) if feasibility.certifies_hold(plan.t_final, plan.edges) else (plan.in_force, plan.t_final)
        )
        if min(abs(t - x) for x in ends) < 0.5e-3:
            return "boundary"
        if self.ref._near_contact(robot, t):
            return "during_contact"
        if self._after_held(robot, t):
            return "after_held"
        return None

    def _violation(self, robot: str, t: float, tau: tuple, plan: FeasibilityRecord, k: int, excess: float) -> None:
        """A command outside interval ``k`` of ``plan``: counted, the first of each plan an
        event, the worst kept."""
        st, ps = self.torque[robot], self.plan_stats[(robot, plan.plan_id)]
        lo, hi = plan.lo[k], plan.hi[k]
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
            self.ref._emit("torque_violation", t, robot, **worst)
        if excess > st["max_excess"]:
            st["max_excess"], st["worst"] = excess, worst
        ps["max_excess"] = max(ps["max_excess"], excess)

    # --- reports and restarts ----------------------------------------------------------------
    def score(self, robot: str) -> dict:
        """``robot``'s torque keys of /referee/score."""
        st = self.torque[robot]
        return {
            f"efforts/{robot}": st["received"],
            f"torque_checked/{robot}": st["checked"],
            f"torque_violations/{robot}": st["violations"],
            f"torque_max_excess/{robot}": st["max_excess"],
            f"torque_during_contact/{robot}": st["during_contact"],
            f"torque_during_contact_max_excess/{robot}": st["during_contact_max_excess"],
            f"torque_boundary/{robot}": st["boundary"],
            f"torque_after_held/{robot}": st["after_held"],
            f"torque_after_held_max_excess/{robot}": st["after_held_max_excess"],
            f"held_steps/{robot}": st["held_steps"],
        }

    def restart(self, robot: str) -> None:
        """Forget ``robot``'s plans and its place on the old time line (else the new one's
        applied torques would all look heard after their check, and every plan late); check
        everything still waiting first."""
        self.check(robot, math.inf)
        self.plans[robot].clear()
        self.applied[robot].clear()
        self.held[robot].clear()
        self._applied_newest[robot] = -math.inf
        self._last_command[robot], self._last_step[robot] = None, -1 << 62
