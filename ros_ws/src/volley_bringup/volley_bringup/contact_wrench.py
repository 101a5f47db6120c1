"""The paddle contacts of a recorded run, from the sim's ``/sim/<robot>/paddle_wrench``
(``volley_sim.paddle_contact``: MuJoCo's contact forces, base frame, torque about the paddle
centre), against the planner's contact model (eq. 27's [F_ext], ``online_planner.hit_contact``).

A *contact* is a run of non-zero wrench samples of one paddle (one per 1 ms step; the sim
ends each run with a zero sample). Per contact: its peak force, duration, impulse, the lever
arm ``|M_z| / |F|`` (how far off the centre the push acts), the ratio of the tangential to
the normal force (friction) and its timing against the requested hit time: the newest
``/<robot>[/<puck>]/hit_request`` whose ``t_hit`` is within ``match_window`` of it. The paddle
angle phi of each sample (the face normal the model is built on) comes from the robot's
joint states, q1 + q2 + q3 of the newest state at or before the sample.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from volley_bringup.bags import BagReader

WRENCH = re.compile(r"^/sim/(left|right)/paddle_wrench$")
REQUEST = re.compile(r"^/(left|right)(/[^/]+)?/hit_request$")
DT = 1e-3
#: the planner parameters of the contact model (deformation_planner, eq. 27's [F_ext])
CONTACT_MODEL_KEYS = ("contact_force", "contact_friction", "contact_offset", "contact_before", "contact_after")


def _t(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


@dataclass
class PaddleContact:
    """One contact: ``t (n,)`` the steps' start times (s), ``force (n, 2)`` N and
    ``torque (n,)`` N m on the paddle (base frame), ``phi (n,)`` the paddle angle (rad),
    ``t_hit``: the requested hit time it answers (None: no request near it)."""

    robot: str
    t: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    phi: np.ndarray
    t_hit: float | None = None

    @property
    def normal(self) -> np.ndarray:
        """The push along the hitting face's inward normal, ``-F . n``, n = (-sin phi, cos phi)."""
        return self.force[:, 0] * np.sin(self.phi) - self.force[:, 1] * np.cos(self.phi)

    @property
    def tangential(self) -> np.ndarray:
        return -self.force[:, 0] * np.cos(self.phi) - self.force[:, 1] * np.sin(self.phi)

    def summary(self) -> dict:
        mag = np.hypot(self.force[:, 0], self.force[:, 1])
        strong = mag >= 0.05 * mag.max()  # the lever and friction ratio where the push is real
        out = {
            "robot": self.robot,
            "start": float(self.t[0]),
            "peak_force": float(mag.max()),
            "duration": float(self.t.size * DT),
            "impulse": float(np.hypot(*(self.force.sum(axis=0) * DT))),
            "peak_torque": float(np.abs(self.torque).max()),
            "lever": float((np.abs(self.torque[strong]) / mag[strong]).max()),
            "friction": float((np.abs(self.tangential[strong]) / np.maximum(self.normal[strong], 1e-12)).max()),
            "min_normal": float(self.normal.min()),
        }
        if self.t_hit is not None:
            centroid = float((self.t * mag).sum() / mag.sum())
            out.update(start_minus_t_hit=float(self.t[0] - self.t_hit), centroid_minus_t_hit=centroid - self.t_hit)
            out.update(end_minus_t_hit=float(self.t[-1] + DT - self.t_hit))
        return out


def read_contacts(path, match_window: float = 0.05) -> list[PaddleContact]:
    """The paddle contacts of the bag at ``path``, each with its requested hit time."""
    with BagReader(path) as bag:
        wrench = {t: WRENCH.match(t).group(1) for t in bag.topics if WRENCH.match(t)}
        if not wrench:
            raise ValueError(f"{path}: no /sim/<robot>/paddle_wrench topic (recorded before the sim published it?)")
        samples: dict[str, list] = {r: [] for r in wrench.values()}
        for m in bag.messages(list(wrench)):
            w = m.msg.wrench
            samples[wrench[m.topic]].append((_t(m.msg.header.stamp), w.force.x, w.force.y, w.torque.z))
        requests = _requested_hits(bag)
        phis = {r: _paddle_angles(bag, r) for r in samples}
    contacts = []
    for robot, rows in samples.items():
        for run in _runs(np.array(rows).reshape(-1, 4)):
            t = run[:, 0]
            c = PaddleContact(robot, t, run[:, 1:3], run[:, 3], _at(phis[robot], t))
            c.t_hit = _nearest(requests.get(robot, []), t[0], match_window)
            contacts.append(c)
    return sorted(contacts, key=lambda c: c.t[0])


def _runs(rows: np.ndarray) -> list[np.ndarray]:
    """Runs of non-zero samples, split at a zero sample or a gap of more than one step."""
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    live = np.any(rows[:, 1:] != 0.0, axis=1)
    out, start = [], None
    for i in range(rows.shape[0] + 1):
        on = i < rows.shape[0] and live[i] and (start is None or rows[i, 0] - rows[i - 1, 0] < 1.5 * DT)
        if on and start is None:
            start = i
        elif not on and start is not None:
            out.append(rows[start:i])
            start = i if i < rows.shape[0] and live[i] else None
    return out


def _requested_hits(bag) -> dict[str, list[float]]:
    topics = {t: REQUEST.match(t).group(1) for t in bag.topics if REQUEST.match(t)}
    out: dict[str, list[float]] = {}
    for m in bag.messages(list(topics)):
        if m.msg is None or not m.msg.points:
            continue
        d = m.msg.points[0].time_from_start
        out.setdefault(topics[m.topic], []).append(_t(m.msg.header.stamp) + d.sec + d.nanosec * 1e-9)
    return out


def _paddle_angles(bag, robot: str) -> tuple[np.ndarray, np.ndarray]:
    t, phi = [], []
    for m in bag.messages([f"/{robot}/joint_states"]):
        if m.msg is not None and len(m.msg.position) == 3:
            t.append(_t(m.msg.header.stamp))
            phi.append(float(np.sum(m.msg.position)))
    if not t:
        raise ValueError(f"no /{robot}/joint_states in the bag: the paddle angle is unknown")
    return np.array(t), np.array(phi)


def _at(series: tuple[np.ndarray, np.ndarray], t: np.ndarray) -> np.ndarray:
    """The newest value at or before each ``t`` (the state the step started from)."""
    ts, v = series
    i = np.clip(np.searchsorted(ts, t + 1e-7, side="right") - 1, 0, ts.size - 1)
    return v[i]


def _nearest(t_hits: list[float], t: float, window: float) -> float | None:
    best = min(t_hits, key=lambda th: abs(th - t), default=None)
    return best if best is not None and abs(best - t) <= window else None


def contact_model(params_file=None, **change):
    """The planner's contact model (an ``OnlineConfig``) as a parameter file sets it (default:
    the shipped deformation_planner.yaml), with ``change`` on top."""
    import yaml

    from volley_bringup.cells import config_file
    from volley_planner.online.config import OnlineConfig

    path = Path(params_file) if params_file else config_file("deformation_planner.yaml")
    p = yaml.safe_load(path.read_text())["/**/deformation_planner"]["ros__parameters"]
    return OnlineConfig(**{**{k: p[k] for k in CONTACT_MODEL_KEYS}, **change})


def outside_model(contact: PaddleContact, cfg) -> np.ndarray:
    """Per sample: how far (fx, fy, M_z) lies outside the contact model's box at that sample's
    paddle angle (``online_planner.contact_box`` of ``cfg``), the largest of the three
    components' excess (0 inside)."""
    from volley_planner.online.online_planner import contact_box

    out = np.zeros(contact.t.size)
    for i, phi in enumerate(contact.phi):
        box = contact_box(float(phi), cfg)
        v = np.array([*contact.force[i], contact.torque[i]])
        out[i] = max(0.0, float(np.max(np.maximum(box.force_lo - v, v - box.force_hi))))
    return out


def model_excess(contacts: list[PaddleContact], cfg) -> np.ndarray:
    """:func:`outside_model` of every sample of ``contacts``, in one array."""
    return np.concatenate([outside_model(c, cfg) for c in contacts]) if contacts else np.zeros(0)


def percentiles(values, qs=(50, 95, 100)) -> list[float]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    return [float(np.percentile(v, q)) for q in qs] if v.size else [math.nan] * len(qs)
