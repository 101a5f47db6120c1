"""The air-table simulation without ROS: MuJoCo stepping, torque application with
clipping, puck state injection, resets and health checks, each with counters.

The node (air_table_sim_node) only turns messages into calls of ``AirTableSim`` and its
counters into diagnostics; everything here is testable without an rclpy context.

The cell has one puck, ``puck``, unless ``pucks`` names more (``AirTableSim(pucks=("puck",
"puck2"))``, for juggling): every puck has the same physical spec, its own rest position,
and collides with the boards, the net, the paddles and the other pucks. ``set_puck_state``
and ``puck_state`` take the puck's name (default ``"puck"``).

Time is an integer step counter (1 step = ``timestep`` = 1 ms): stamps derived from it are
exact, and a reset restores the physical state but never moves time backwards, so
``/clock`` stays monotonic (DESIGN.md §6).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import mujoco
import numpy as np

from volley_description import DEFAULT_PUCKS, ROBOTS, joint_names, load_cell


_BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


class CommandError(ValueError):
    """A message that cannot be applied; ``field`` names the offending field."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


@dataclass
class PuckState:
    """Planar puck state in the table frame."""

    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    wz: float


@dataclass
class SimCounters:
    steps: int = 0
    resets: int = 0
    instabilities: int = 0
    clips: Counter = field(default_factory=Counter)  # joint name -> clipped commands
    rejected: Counter = field(default_factory=Counter)  # "topic: reason" -> count
    missed: Counter = field(default_factory=Counter)  # robot -> steps without a command


class AirTableSim:
    """MuJoCo cell stepped at a fixed 1 ms, with the arms' torques held between commands."""

    def __init__(self, cell_file: str | None = None, robots=ROBOTS, pucks=DEFAULT_PUCKS):
        self.cell = load_cell(cell_file or None, pucks=pucks)  # validates the puck names
        self.pucks = self.cell.pucks
        self.model = self.cell.model
        self.data = self.cell.make_data()
        self.dt = float(self.model.opt.timestep)
        self.dt_ns = int(round(self.dt * 1e9))
        self.robots = tuple(robots)
        for r in self.robots:
            joint_names(r)  # validates
        self.tau_nom = self.cell.tau_nom
        self.torque = {r: np.zeros(3) for r in ROBOTS}  # applied (clipped) torque per arm
        self.braked: dict[str, np.ndarray] = {}  # robot -> position its brake holds
        arm = self.cell.params["arm"]
        self._brake_gains = (float(arm["brake_kp"]), float(arm["brake_kv"]))
        self._mass = np.zeros((self.model.nv, self.model.nv))
        self.counters = SimCounters()
        self.step_index = 0
        t = self.cell.params["table"]
        self._x_lim = t["width"] / 2 - self.cell.params["puck"]["radius"]
        self._y_lim = (self.cell.params["puck"]["radius"], t["length"] - self.cell.params["puck"]["radius"])
        self._puck_diameter = 2.0 * self.cell.params["puck"]["radius"]

    # --- time --------------------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        return self.step_index * self.dt_ns

    # --- commands ----------------------------------------------------------------------
    def parse_effort(self, robot: str, names, efforts) -> np.ndarray:
        """Validate an effort command for ``robot`` and return it in joint order 1..3.

        Raises CommandError naming the field: unknown or duplicate joint names, sizes that
        do not match, NaN/inf efforts."""
        expected = joint_names(robot)
        names = list(names)
        efforts = np.asarray(list(efforts), dtype=float)
        if len(names) != len(efforts):
            raise CommandError("effort", f"{len(efforts)} values for {len(names)} names")
        if sorted(names) != sorted(expected):
            unknown = [n for n in names if n not in expected]
            missing = [n for n in expected if n not in names]
            raise CommandError("name", f"expected {expected}, unknown {unknown}, missing {missing}")
        if not np.all(np.isfinite(efforts)):
            raise CommandError("effort", "contains NaN or inf")
        order = [names.index(n) for n in expected]
        return efforts[order]

    def apply_effort(self, robot: str, tau: np.ndarray) -> list[int]:
        """Hold ``tau`` on the arm until the next command; clip to +/- tau_nom.

        Returns the indices of clipped joints (also counted)."""
        clipped = np.clip(tau, -self.tau_nom, self.tau_nom)
        idx = [i for i in range(3) if clipped[i] != tau[i]]
        for i in idx:
            self.counters.clips[f"{robot}_joint_{i + 1}"] += 1
        self.torque[robot] = clipped
        self.braked.pop(robot, None)
        return idx

    def engage_brake(self, robot: str) -> None:
        """Hold ``robot``'s arm where it is, as a drive does when its commands stop: from now
        on each step applies ``M (K_p (q_b - q) - K_v qd) + bias`` (brake_kp / brake_kv of
        cell.yaml, MuJoCo's own model), clipped to tau_nom, until the next command."""
        self.braked[robot] = self.arm_state(robot)[0]

    def _brake_torque(self, robot: str) -> np.ndarray:
        dof = self.cell.arms[robot].dof
        q, qd = self.arm_state(robot)
        mujoco.mj_fullM(self.model, self.data, self._mass)
        kp, kv = self._brake_gains
        acc = kp * (self.braked[robot] - q) - kv * qd
        tau = self._mass[np.ix_(dof, dof)] @ acc + self.data.qfrc_bias[dof]
        return np.clip(tau, -self.tau_nom, self.tau_nom)

    def count_miss(self, robot: str) -> None:
        self.counters.missed[robot] += 1

    def reject(self, topic: str, err: CommandError) -> None:
        self.counters.rejected[f"{topic}: {err.field}"] += 1

    # --- puck --------------------------------------------------------------------------
    def set_puck_state(self, s: PuckState, puck: str = "puck") -> None:
        """Place the puck ``puck``; raises CommandError for non-finite values, a pose off the
        table, an implausible speed or (with several pucks) a pose overlapping another puck,
        and ValueError for a puck the cell does not have. Other pucks are not touched."""
        idx = self.cell.puck_index(puck)
        vals = [s.x, s.y, s.yaw, s.vx, s.vy, s.wz]
        if not all(math.isfinite(v) for v in vals):
            raise CommandError("pose/twist", "contains NaN or inf")
        if abs(s.x) > self._x_lim or not self._y_lim[0] <= s.y <= self._y_lim[1]:
            raise CommandError("pose.position", f"({s.x:.3f}, {s.y:.3f}) is not on the table")
        if math.hypot(s.vx, s.vy) > 20.0 or abs(s.wz) > 200.0:
            raise CommandError("twist", "implausibly fast (> 20 m/s or > 200 rad/s)")
        for other in self.pucks:
            if other == puck:
                continue
            o = self.cell.puck_index(other).qpos
            if math.hypot(s.x - self.data.qpos[o[0]], s.y - self.data.qpos[o[1]]) < self._puck_diameter:
                raise CommandError(
                    "pose.position",
                    f"({s.x:.3f}, {s.y:.3f}) overlaps puck {other!r} at "
                    f"({self.data.qpos[o[0]]:.3f}, {self.data.qpos[o[1]]:.3f})",
                )
        self.data.qpos[idx.qpos] = [s.x, s.y, s.yaw]
        self.data.qvel[idx.dof] = [s.vx, s.vy, s.wz]
        mujoco.mj_forward(self.model, self.data)

    def puck_state(self, puck: str = "puck") -> PuckState:
        """State of the puck ``puck`` (table frame); ValueError for an unknown puck."""
        idx = self.cell.puck_index(puck)
        q = self.data.qpos[idx.qpos]
        v = self.data.qvel[idx.dof]
        return PuckState(*(float(a) for a in q), *(float(a) for a in v))

    # --- arms --------------------------------------------------------------------------
    def arm_state(self, robot: str) -> tuple[np.ndarray, np.ndarray]:
        idx = self.cell.arms[robot]
        return self.data.qpos[idx.qpos].copy(), self.data.qvel[idx.dof].copy()

    # --- stepping ----------------------------------------------------------------------
    def reset(self) -> None:
        """Arms at rest, every puck at its rest position, torques zero. Time goes on."""
        self.cell.reset_data(self.data)
        for r in ROBOTS:
            self.torque[r] = np.zeros(3)
        for r in self.braked:
            self.braked[r] = self.arm_state(r)[0]
        self.counters.resets += 1

    def step(self) -> str | None:
        """Advance one timestep with the held torques. Returns None, or a description of
        the instability that forced a reset (the step still counts: time advances)."""
        for r in self.braked:
            self.torque[r] = self._brake_torque(r)
        for r in ROBOTS:
            self.data.ctrl[self.cell.arms[r].ctrl] = self.torque[r]
        # MuJoCo itself resets the data when it meets a bad qpos/qvel/qacc and only raises
        # a warning counter; compare the counters so no such event passes silently.
        warnings_before = [self.data.warning[w].number for w in _BAD_STATE_WARNINGS]
        mujoco.mj_step(self.model, self.data)
        self.step_index += 1
        self.counters.steps += 1
        problem = None
        raised = [w.name for w, n in zip(_BAD_STATE_WARNINGS, warnings_before) if self.data.warning[w].number > n]
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            problem = "non-finite state (NaN/inf in qpos/qvel)"
            if len(self.pucks) > 1:  # say which puck went bad (the reset puts all back)
                idx = {n: self.cell.puck_index(n) for n in self.pucks}
                bad = [
                    n
                    for n, i in idx.items()
                    if not (np.all(np.isfinite(self.data.qpos[i.qpos])) and np.all(np.isfinite(self.data.qvel[i.dof])))
                ]
                problem += f" (pucks: {', '.join(bad) or 'none'})"
        elif raised:
            problem = f"MuJoCo reported an unstable state ({', '.join(raised)})"
        if problem:
            self.counters.instabilities += 1
            self.reset()
        return problem
