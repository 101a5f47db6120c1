"""The joint-space reference a controller tracks: validated trajectories interpolated with
quintic Hermite segments (exact positions, velocities and accelerations at the points),
and the splice rule "a new trajectory replaces the rest of the current one from the time
it starts" (issue #4). Pure numpy: no ROS types here.

Times are integer nanoseconds of sim time, like message stamps, so a trajectory's start
and the joint-state stamps compare exactly.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np


class TrajectoryError(ValueError):
    """A trajectory the controller must reject; ``field`` names the offending field."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field


@dataclass
class DesiredState:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


def quintic_hermite_coefficients(h: float, p0, v0, a0, p1, v1, a1) -> np.ndarray:
    """Power-basis coefficients c[0..5] (in time since the segment start) of the quintic
    with the given position, velocity and acceleration at both ends of a segment of
    duration ``h``. Arrays broadcast over joints: returns shape (6, n_joints)."""
    p0, v0, a0, p1, v1, a1 = (np.asarray(x, float) for x in (p0, v0, a0, p1, v1, a1))
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h * h) / (2 * h**3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h * h) / (2 * h**4)
    c5 = (12 * dp - 6 * (v1 + v0) * h - (a0 - a1) * h * h) / (2 * h**5)
    return np.stack([p0, v0, 0.5 * a0, c3, c4, c5])


class JointTrajectory:
    """A validated joint trajectory: points at absolute times ``times_ns`` with q, q̇, q̈.

    Before its first point it is undefined (the splice rule never asks); after its last
    point it holds the last position with zero velocity and acceleration (the safe
    setpoint of DESIGN.md §7)."""

    def __init__(self, times_ns, positions, velocities, accelerations):
        self.times_ns = np.asarray(times_ns, dtype=np.int64)
        self.q = np.asarray(positions, float)
        self.qd = np.asarray(velocities, float)
        self.qdd = np.asarray(accelerations, float)
        t = (self.times_ns - self.times_ns[0]) * 1e-9
        self._t = t
        self._coeffs = [
            quintic_hermite_coefficients(
                t[i + 1] - t[i], self.q[i], self.qd[i], self.qdd[i], self.q[i + 1], self.qd[i + 1], self.qdd[i + 1]
            )
            for i in range(len(t) - 1)
        ]

    @property
    def start_ns(self) -> int:
        return int(self.times_ns[0])

    @property
    def end_ns(self) -> int:
        return int(self.times_ns[-1])

    def sample(self, t_ns: int) -> DesiredState:
        if t_ns >= self.end_ns or len(self._coeffs) == 0:
            return DesiredState(self.q[-1].copy(), np.zeros_like(self.q[-1]), np.zeros_like(self.q[-1]))
        t = (t_ns - self.start_ns) * 1e-9
        i = min(max(bisect.bisect_right(self._t, t) - 1, 0), len(self._coeffs) - 1)
        c = self._coeffs[i]
        s = t - self._t[i]
        q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        qd = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
        qdd = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
        return DesiredState(q, qd, qdd)


def hold(q) -> JointTrajectory:
    """A one-point trajectory that holds ``q`` forever."""
    q = np.asarray(q, float)
    z = np.zeros_like(q)
    return JointTrajectory([0], [q], [z], [z])


def move_to(t_ns: int, q0, qd0, q1, duration: float) -> JointTrajectory:
    """A quintic from (q0, q̇0, 0) at ``t_ns`` to (q1, 0, 0) ``duration`` s later: how the
    controller (re)synchronises to the measured state and returns to rest smoothly."""
    z = np.zeros(len(q1))
    return JointTrajectory([t_ns, t_ns + int(duration * 1e9)], [q0, q1], [qd0, z], [z, z])


def build_trajectory(
    joint_order: list[str],
    names,
    start_ns: int,
    times_from_start_ns,
    positions,
    velocities,
    accelerations,
    joint_range=None,
) -> JointTrajectory:
    """Validate a JointTrajectory message's content and build it in ``joint_order``.

    Raises TrajectoryError naming the field: joint names (unknown, missing, duplicate),
    empty points, sizes, NaN/inf, non-increasing times, positions outside ``joint_range``."""
    names = list(names)
    if len(set(names)) != len(names) or sorted(names) != sorted(joint_order):
        raise TrajectoryError("joint_names", f"expected {joint_order}, got {names}")
    n = len(times_from_start_ns)
    if n == 0:
        raise TrajectoryError("points", "empty")
    order = [names.index(j) for j in joint_order]
    arrays = []
    for label, values in (("positions", positions), ("velocities", velocities), ("accelerations", accelerations)):
        for i, v in enumerate(values):
            if len(v) != len(joint_order):
                raise TrajectoryError(f"points[{i}].{label}", f"{len(v)} values for {len(joint_order)} joints")
        a = np.asarray([list(v) for v in values], float).reshape(n, len(joint_order))[:, order]
        bad = np.argwhere(~np.isfinite(a))
        if len(bad):
            raise TrajectoryError(f"points[{bad[0][0]}].{label}", "contains NaN or inf")
        arrays.append(a)
    tfs = np.asarray(times_from_start_ns, dtype=np.int64)
    if tfs[0] < 0:
        raise TrajectoryError("points[0].time_from_start", "negative")
    steps = np.diff(tfs)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 1
        raise TrajectoryError(f"points[{i}].time_from_start", "not after the previous point")
    if joint_range is not None:
        lo, hi = np.asarray(joint_range, float).T
        out = np.argwhere((arrays[0] < lo) | (arrays[0] > hi))
        if len(out):
            i, j = out[0]
            raise TrajectoryError(
                f"points[{i}].positions",
                f"{joint_order[j]} = {arrays[0][i, j]:.3f} rad outside [{lo[j]:.2f}, {hi[j]:.2f}]",
            )
    return JointTrajectory(start_ns + tfs, *arrays)


class Reference:
    """The desired motion as a sequence of trajectories spliced in time."""

    def __init__(self, initial: JointTrajectory):
        self.current = initial
        self.pending: list[JointTrajectory] = []  # accepted, starting later than now

    def desired(self, t_ns: int) -> DesiredState:
        while self.pending and self.pending[0].start_ns <= t_ns:
            self.current = self.pending.pop(0)
        return self.current.sample(t_ns)

    def desired_at(self, t_ns: int) -> DesiredState:
        """What the reference will command at ``t_ns`` given what is accepted so far."""
        traj = self.current
        for p in self.pending:
            if p.start_ns <= t_ns:
                traj = p
        return traj.sample(t_ns)

    def splice(
        self, traj: JointTrajectory, now_ns: int, tol_position: float, tol_velocity: float, max_start_lag_ns: int
    ) -> None:
        """Accept ``traj`` from its first point on, if it starts no earlier than
        ``max_start_lag_ns`` before ``now_ns`` and is continuous (within tolerances) with
        the reference at its start; raises TrajectoryError otherwise (nothing changes)."""
        if traj.start_ns < now_ns - max_start_lag_ns:
            raise TrajectoryError("header.stamp", f"starts {(now_ns - traj.start_ns) / 1e6:.1f} ms in the past")
        here = self.desired_at(traj.start_ns)
        dq = np.abs(traj.q[0] - here.q).max()
        dv = np.abs(traj.qd[0] - here.qd).max()
        if dq > tol_position:
            raise TrajectoryError(
                "points[0].positions", f"jumps {dq:.4f} rad from the current reference (tolerance {tol_position})"
            )
        if dv > tol_velocity:
            raise TrajectoryError(
                "points[0].velocities", f"jumps {dv:.3f} rad/s from the current reference (tolerance {tol_velocity})"
            )
        self.pending = [p for p in self.pending if p.start_ns < traj.start_ns] + [traj]
