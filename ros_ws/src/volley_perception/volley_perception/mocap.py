"""Marker-based motion-capture emulator for the puck (pure numpy, seeded; no ROS).

What a real optical system (Vicon/OptiTrack) does to a rigid body, reduced to the table plane:

* ``N`` retro-reflective markers sit at fixed, deliberately asymmetric positions on the
  puck's top (``DEFAULT_MARKERS``: all pairwise distances differ, no rotational symmetry),
  so the yaw is observable and a subset of three still identifies the body.
* each visible marker is measured with isotropic Gaussian noise (``noise_sigma``, 0.5 mm);
* a marker drops out at random (``dropout_probability`` per marker and frame), whole frames
  drop in bursts (a Gilbert model: a burst starts with ``burst_probability`` per frame and
  lasts a geometric number of frames of mean ``burst_mean_frames``);
* occasionally a marker is reflected/merged to a wrong place (``outlier_probability``) and
  ghost points appear near the puck (Poisson, ``ghost_rate`` per frame);
* markers in the shadow of a paddle are occluded: inside the paddle's footprint grown by
  ``Occluder.margin`` (the paddle stands taller than the puck, cameras look obliquely);
* the system sees unlabelled points. The pose is a rigid-body fit: pair hypotheses
  (two observed points <-> two model markers with the same distance) are scored by how many
  model markers they explain within ``match_radius`` (RANSAC-like, vectorised, no prior
  pose needed, robust to ghosts and outliers), the best is refined by a 2-D Kabsch/Umeyama
  fit on its inliers. A pose is output only with at least ``min_markers`` matched markers
  and an RMS residual below ``max_residual``.

    emu = MocapEmulator(MocapConfig(seed=1))
    out = emu.capture(t_ns, x, y, yaw, occluders=[Occluder(px, py, phi, 0.08, 0.008)])
    if isinstance(out, MocapFrame): ...          # else a Dropout with .cause
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from volley_common.stamps import MAX_FUTURE_PARAMETERS
from volley_common.params import Param, ParameterSpec
from volley_description import ROBOTS
from volley_description.kinematics import wrap_angle

#: Marker positions in the puck frame (m). Radius 0.035 m puck; pairwise distances
#: 24.7, 26.2, 31.8, 36.6, 39.3, 43.7 mm (all distinct, so no symmetric mis-labelling).
DEFAULT_MARKERS = ((0.024, 0.0), (-0.006, 0.021), (-0.019, -0.008), (0.004, -0.017))

_NOISE = (
    Param("noise_sigma", 0.0005, "per-marker Gaussian noise per axis, m", range=(0.0, 0.01)),
    Param("dropout_probability", 0.02, "chance a marker is missed in a frame", range=(0.0, 1.0)),
    Param("burst_probability", 0.002, "chance per frame that a burst of lost frames starts", range=(0.0, 1.0)),
    Param("burst_mean_frames", 5.0, "mean length of a burst, frames (geometric)", range=(1.0, 1000.0)),
    Param("outlier_probability", 0.005, "chance a marker is reflected to a wrong place", range=(0.0, 1.0)),
    Param("outlier_distance_min", 0.003, "smallest outlier displacement, m", range=(0.0, 1.0)),
    Param("outlier_distance_max", 0.02, "largest outlier displacement, m", range=(0.0, 1.0)),
    Param("ghost_rate", 0.02, "mean ghost points per frame (Poisson)", range=(0.0, 100.0)),
    Param("ghost_radius", 0.06, "ghosts appear within this distance of the puck, m", range=(0.0, 1.0)),
)
_FIT = (
    Param("min_markers", 3, "publish a pose only with at least this many matched markers", range=(3, 16)),
    Param("match_radius", 0.0025, "a model marker matches an observed point this close, m", range=(1e-5, 0.05)),
    Param("max_residual", 0.0012, "drop a frame whose RMS rigid-fit residual exceeds this, m", range=(1e-5, 0.05)),
)
_TRACKER = (
    Param("occlusion", True, "hide markers in a paddle's shadow (needs /<robot>/joint_states)"),
    Param("occlusion_margin", 0.02, "markers within this of a paddle's footprint are hidden, m", range=(0.0, 0.5)),
    Param("robots", list(ROBOTS), "arms whose paddles can occlude the puck"),
    Param("seed", 0, "seed of all the noise"),
    Param(
        "time_reversal_resync",
        1000,
        "after this many consecutive time-reversed ground-truth messages accept the new time line "
        "(the sim was restarted)",
        range=(1, 10**9),
    ),
    Param("warn_throttle", 1.0, "wall seconds between repeated warnings about the same field", range=(0.0, 60.0)),
    Param("diagnostics_period", 1.0, "sim seconds between /diagnostics reports", range=(0.001, 60.0)),
    Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
)
#: The mocap_tracker node's parameters (volley_common.params): its declare_parameter calls,
#: docs/parameters.md and the defaults of ``MocapConfig``.
MOCAP_TRACKER_PARAMETERS = (
    ParameterSpec(
        Param(
            "puck",
            "puck",
            "the puck tracked: subscribes /sim/<puck>/ground_truth, publishes /mocap/<puck>/pose",
            constraints="a name of the form [a-z][a-z0-9_]*",
        ),
        Param("rate", 250.0, "capture rate in Hz of sim time (frames at multiples of 1/rate)", range=(1.0, 1000.0)),
        Param("latency", 0.004, "capture-to-publish latency, s of sim time", range=(0.0, 1.0)),
        Param(
            "marker_positions",
            [float(v) for m in DEFAULT_MARKERS for v in m],
            "marker (x, y) pairs in the puck frame, m, flattened; asymmetric",
        ),
        *_NOISE,
        *_FIT,
        *_TRACKER,
    )
    + MAX_FUTURE_PARAMETERS
)
_P = MOCAP_TRACKER_PARAMETERS

DROP_CAUSES = ("burst", "occlusion", "dropout", "fit")


@dataclass(frozen=True)
class MocapFrame:
    """One published pose: capture time (sim ns), pose in the table frame, markers used,
    RMS residual of the rigid fit (m)."""

    capture_time_ns: int
    x: float
    y: float
    yaw: float
    n_markers: int
    residual: float


@dataclass(frozen=True)
class Dropout:
    """A captured frame that yields no pose, and why (one of ``DROP_CAUSES``)."""

    capture_time_ns: int
    cause: str
    n_markers: int


@dataclass(frozen=True)
class Occluder:
    """A paddle seen from above: rectangle centred (x, y), long axis at ``angle`` (rad, table
    frame), half extents ``half_length`` x ``half_width``; markers within ``margin`` of it are
    hidden."""

    x: float
    y: float
    angle: float
    half_length: float
    half_width: float
    margin: float = 0.0

    def covers(self, pts: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        d = np.asarray(pts, float) - (self.x, self.y)
        u, v = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
        # distance from the rectangle (0 inside)
        du = np.maximum(np.abs(u) - self.half_length, 0.0)
        dv = np.maximum(np.abs(v) - self.half_width, 0.0)
        return np.hypot(du, dv) <= self.margin


@dataclass(frozen=True)
class MocapConfig:
    """The emulated system; defaults from ``MOCAP_TRACKER_PARAMETERS``."""

    markers: tuple = DEFAULT_MARKERS
    noise_sigma: float = _P.default("noise_sigma")  # m, per marker and axis
    dropout_probability: float = _P.default("dropout_probability")  # per marker and frame
    burst_probability: float = _P.default("burst_probability")  # per frame: a burst of lost frames starts
    burst_mean_frames: float = _P.default("burst_mean_frames")  # mean burst length (geometric)
    outlier_probability: float = _P.default("outlier_probability")  # per marker and frame: to a wrong place
    # m, range of the outlier displacement
    outlier_distance: tuple = (_P.default("outlier_distance_min"), _P.default("outlier_distance_max"))
    ghost_rate: float = _P.default("ghost_rate")  # mean ghost points per frame (Poisson)
    ghost_radius: float = _P.default("ghost_radius")  # m, ghosts appear within this of the puck centre
    min_markers: int = _P.default("min_markers")
    match_radius: float = _P.default("match_radius")  # m, a model marker matches an observed point this close
    max_residual: float = _P.default("max_residual")  # m, RMS fit residual above which the frame is dropped
    seed: int = _P.default("seed")

    @classmethod
    def from_parameters(cls, p: dict) -> MocapConfig:
        """The config of the tracker's parameter values (``MOCAP_TRACKER_PARAMETERS``), validated."""
        markers = p["marker_positions"]
        if len(markers) % 2 or len(markers) < 6:
            raise ValueError(f"marker_positions must be x, y pairs of at least 3 markers, got {len(markers)} values")
        names = [f for f in cls.__dataclass_fields__ if f not in ("markers", "outlier_distance")]
        return cls(
            markers=tuple(zip(markers[0::2], markers[1::2])),
            outlier_distance=(p["outlier_distance_min"], p["outlier_distance_max"]),
            **{f: p[f] for f in names},
        ).validate()

    def validate(self) -> "MocapConfig":
        m = np.asarray(self.markers, float)
        if m.ndim != 2 or m.shape[1] != 2 or len(m) < 3:
            raise ValueError(f"markers must be at least 3 (x, y) pairs, got shape {m.shape}")
        if not 3 <= self.min_markers <= len(m):
            raise ValueError(f"min_markers must be in [3, {len(m)}] (a rigid fit needs 3), got {self.min_markers}")
        for name in ("dropout_probability", "burst_probability", "outlier_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("noise_sigma", "ghost_rate", "ghost_radius"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.burst_mean_frames < 1:
            raise ValueError(f"burst_mean_frames must be >= 1, got {self.burst_mean_frames}")
        if self.match_radius <= 0 or self.max_residual <= 0:
            raise ValueError("match_radius and max_residual must be > 0")
        lo, hi = self.outlier_distance
        if not 0 <= lo <= hi:
            raise ValueError(f"outlier_distance must be (lo, hi) with 0 <= lo <= hi, got {self.outlier_distance}")
        return self


def rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def kabsch_2d(model: np.ndarray, observed: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Least-squares rigid transform (rotation angle, translation) with
    ``observed ≈ R(angle) @ model + t`` (2-D Kabsch/Umeyama, no scale), and the RMS residual."""
    cm, co = model.mean(axis=0), observed.mean(axis=0)
    a, b = model - cm, observed - co
    h = a.T @ b  # sum of a_i b_i^T
    angle = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    r = rot(angle)
    t = co - r @ cm
    res = observed - (model @ r.T + t)
    return angle, t, float(np.sqrt(np.mean(np.sum(res * res, axis=1))))


def fit_rigid_body(model: np.ndarray, points: np.ndarray, match_radius: float, pair_tolerance: float):
    """Match unlabelled ``points`` (K, 2) to ``model`` markers (N, 2) and fit the pose.

    Returns (angle, t, residual, matched model indices, matched point indices), or None when
    fewer than two points are seen or no hypothesis explains two markers."""
    k, n = len(points), len(model)
    if k < 2:
        return None
    ii, jj = np.triu_indices(k, 1)
    aa, bb = np.nonzero(~np.eye(n, dtype=bool))
    dp = np.linalg.norm(points[jj] - points[ii], axis=1)  # (P,)
    dm = np.linalg.norm(model[bb] - model[aa], axis=1)  # (M,)
    hp, hm = np.nonzero(np.abs(dp[:, None] - dm[None, :]) < pair_tolerance)
    if len(hp) == 0:
        return None
    pi, pj, ma, mb = points[ii[hp]], points[jj[hp]], model[aa[hm]], model[bb[hm]]
    vp, vm = pj - pi, mb - ma
    theta = np.arctan2(vp[:, 1], vp[:, 0]) - np.arctan2(vm[:, 1], vm[:, 0])
    c, s = np.cos(theta), np.sin(theta)
    mid_m = 0.5 * (ma + mb)
    t = 0.5 * (pi + pj) - np.stack([c * mid_m[:, 0] - s * mid_m[:, 1], s * mid_m[:, 0] + c * mid_m[:, 1]], 1)
    # every model marker under every hypothesis: (H, N, 2)
    mx = c[:, None] * model[None, :, 0] - s[:, None] * model[None, :, 1] + t[:, None, 0]
    my = s[:, None] * model[None, :, 0] + c[:, None] * model[None, :, 1] + t[:, None, 1]
    d = np.hypot(mx[:, :, None] - points[None, None, :, 0], my[:, :, None] - points[None, None, :, 1])  # (H,N,K)
    nearest = d.argmin(axis=2)
    dmin = np.take_along_axis(d, nearest[:, :, None], 2)[:, :, 0]
    inl = dmin < match_radius
    score = inl.sum(axis=1) - np.where(inl, dmin, 0.0).sum(axis=1) / (match_radius * n + 1e-12)
    best = int(np.argmax(score))
    m_idx = np.nonzero(inl[best])[0]
    p_idx = nearest[best, m_idx]
    if len(m_idx) < 2 or len(set(p_idx.tolist())) != len(p_idx):
        return None
    angle, tt, residual = kabsch_2d(model[m_idx], points[p_idx])
    return angle, tt, residual, m_idx, p_idx


@dataclass
class MocapEmulator:
    config: MocapConfig = field(default_factory=MocapConfig)

    def __post_init__(self):
        self.config.validate()
        self.model = np.asarray(self.config.markers, float)
        self.rng = np.random.default_rng(self.config.seed)
        self._burst_left = 0
        self.counters: Counter = Counter()

    def capture(self, capture_time_ns: int, x: float, y: float, yaw: float, occluders=()) -> MocapFrame | Dropout:
        """One camera frame of the puck at true pose (x, y, yaw), table frame."""
        cfg, rng = self.config, self.rng
        self.counters["captured"] += 1
        n = len(self.model)
        # Burst state (Gilbert model): the whole frame is lost.
        if self._burst_left == 0 and rng.random() < cfg.burst_probability:
            self._burst_left = int(rng.geometric(1.0 / cfg.burst_mean_frames))
        if self._burst_left > 0:
            self._burst_left -= 1
            return self._drop(capture_time_ns, "burst", 0)
        true_pts = self.model @ rot(yaw).T + (x, y)
        occluded = np.zeros(n, bool)
        for occ in occluders:
            occluded |= occ.covers(true_pts)
        dropped = rng.random(n) < cfg.dropout_probability
        visible = ~occluded & ~dropped
        pts = true_pts[visible] + rng.normal(0.0, cfg.noise_sigma, (int(visible.sum()), 2))
        # Outliers: a marker reflected/merged somewhere a few mm to cm away.
        out = rng.random(len(pts)) < cfg.outlier_probability
        if out.any():
            r = rng.uniform(*cfg.outlier_distance, out.sum())
            a = rng.uniform(-np.pi, np.pi, out.sum())
            pts[out] += np.stack([r * np.cos(a), r * np.sin(a)], 1)
            self.counters["outlier_markers"] += int(out.sum())
        n_ghosts = rng.poisson(cfg.ghost_rate) if cfg.ghost_rate > 0 else 0
        if n_ghosts:
            r = cfg.ghost_radius * np.sqrt(rng.random(n_ghosts))
            a = rng.uniform(-np.pi, np.pi, n_ghosts)
            ghosts = np.stack([x + r * np.cos(a), y + r * np.sin(a)], 1)
            pts = np.concatenate([pts, ghosts])
            self.counters["ghost_markers"] += int(n_ghosts)
        pts = pts[rng.permutation(len(pts))]  # the system sees unlabelled points
        n_true = int(visible.sum())
        if n_true < cfg.min_markers and len(pts) < cfg.min_markers:
            return self._drop(capture_time_ns, "occlusion" if occluded.any() else "dropout", n_true)
        fit = fit_rigid_body(self.model, pts, cfg.match_radius, pair_tolerance=2 * cfg.match_radius)
        if fit is None or len(fit[3]) < cfg.min_markers or fit[2] > cfg.max_residual:
            if n_true < cfg.min_markers:
                return self._drop(capture_time_ns, "occlusion" if occluded.any() else "dropout", n_true)
            return self._drop(capture_time_ns, "fit", 0 if fit is None else len(fit[3]))
        angle, t, residual, m_idx, _ = fit
        self.counters["published"] += 1
        return MocapFrame(
            int(capture_time_ns), float(t[0]), float(t[1]), float(wrap_angle(angle)), int(len(m_idx)), residual
        )

    def _drop(self, t_ns: int, cause: str, n: int) -> Dropout:
        self.counters[f"dropped/{cause}"] += 1
        return Dropout(int(t_ns), cause, n)
