"""Tracking-error and torque bounds per interval of the superimposed grid (Sec. IV-C2,
IV-C3, IV-D, IV-E and Appendix C of the paper).

Controller and plant (CT + PD, Sec. IV-C)::

    tau  = M(q) (qdd_d + u) + N(q, qd) + tau_ext_c,      u = -K_p e - K_v ed,  e = q - q_d
    M_p(q) qdd + N(q, qd) + tau_ext = tau + tau_d        (plant; M_p = M + Delta M)
    =>  edd + K_v ed + K_p e = w := M_p^-1 tau_dist,
        tau_dist = (tau_ext_c - tau_ext) + tau_d - Delta M (qdd_d + u)      (eqs. 27-29)

``tau_ext_c`` is the modelled (centre) contact torque that the controller feeds forward
around the hit (eq. 27, Fig. 16c); its deviation ``tau_ext_eps``, a persistent disturbance
``|tau_d,i| <= d_i`` and the parametric part ``tau_par = -Delta M (qdd_d + u)`` (eq. 28) make up
``tau_dist`` (eq. 29). The motion is assumed to start with zero tracking error unless an
``initial_error`` bound is given.

Tracking-error bounds (eq. 30, made sound; :mod:`error_envelopes`): each joint's error is the
output of the critically damped filter ``1/(s + w_i)^2`` driven by ``w_i(t)``, bounded by the
convolution of ``|g|`` with ``W_i`` (an Abel sum over the grid intervals); the feedback
acceleration ``u`` is bounded the same way as one filter output (gain 1.27 instead of
``K_p ebar + K_v edbar``'s 2.47 for a constant disturbance). After a short contact the bound
decays with the filter instead of staying at the contact level (Fig. 16c).

The bounds of ``M_p^-1`` needed for ``W`` depend on ``[q] = [q_d] + [e]``, i.e. on the result
(and with Delta M, ``tau_par`` depends on ``u``). This is resolved by a certificate: guess
``e_g, ed_g`` (from a configuration-independent estimate of ``M^-1``), compute ``e, ed`` under
the hypothesis ``|e| <= e_g, |ed| <= ed_g``; if ``e < e_g`` and ``ed < ed_g`` strictly on every
interval, the hypothesis cannot be violated first (e, ed continuous, zero at the start), so the
bounds hold; else enlarge the guess and retry (8 times). Without a certificate the result has
``certified = False`` and infinite torque bounds (infeasible).

Torque bounds, per joint and interval, three methods:

* ``torque_bounds_analytic`` (eqs. 31-33): ``[M^-1]`` by ``adj([M]) / det([M])`` in interval
  arithmetic, ``[e]``, ``[ed]`` from it, ``[tau] = [M]([qdd_d] + [u]) + [N]([q], [qd]) +
  [tau_ext_c]`` with ``[q] = [q_d] + [e]``, ``[qd] = [qd_d] + [ed]``.
* ``torque_bounds_mixed`` (eqs. 38-39): as analytic, but ``[M^-1] subset +-sqrt(3) /
  lambda_min J_3`` with ``lambda_min`` the lower end of the Rohn enclosure of the eigenvalues
  of [M] (``intervals.rohn_eigenvalue_bounds``; plain eq. 39 is negative on most intervals
  of a fast motion of this arm, its diagonally scaled form is used as well, see there).
* ``torque_bounds_inf_norm`` (eqs. 34-37, Appendix C): ``||e_i|| <= G_i ||tau_dist||_2 /
  lambda_min`` and ``tau_i <= mbar_i (||qdd_d||_inf + ||u||_inf) + cbar_i (||qd_d||_inf +
  ||ed||_inf)^2 + gbar_i + fbar_i + |tau_ext_c,i|``, with element-wise magnitudes of M, the
  Coriolis coefficients, G and friction over the interval box (and the matrix version
  ``tau_bound_inf = max_i`` of those, eq. 37, Fig. 14's magenta curve).

All three bound the torque the controller commands (what saturates); the paper's eq. 37
additionally adds ``||tau_ext_dist||`` which the command does not contain.

The sampled loop (``loop``, :mod:`sampled_loop`): the cell's controller runs every 1 ms with
the torque held, on a semi-implicitly integrated plant, and tracks its interpolation of the
trajectory points; that loop has an error of its own even with an exact model (0.2-2 mrad,
with ``u`` a few hundredths of a Nm). Given its prediction per interval (``LoopOffsets``),
every method evaluates the torque on ``[q] = [q_d] + [e_loop] + [e]``,
``[qd] = [qd_d] + [ed_loop] + [ed]`` and ``[qdd_d] + [u_loop] + [u]``, where ``[e], [ed]``
and ``[u]`` are the certified (continuous-time) parts above: the error equations are
linear, so the two superpose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from volley_common import kernels
from volley_planner.bounds import intervals as ia
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.error_envelopes import (  # noqa: F401  (tracking_error_bounds: public here)
    U_GAIN,
    _initial_error_envelope,
    feedback_bounds,
    tracking_error_bounds,
)
from volley_planner.bounds.intervals import EPS, Interval, _up
from volley_planner.bounds.kinematic_bounds import KinematicBounds
from volley_planner.bounds.sampled_loop import LoopOffsets

PAPER_KP = (1369.0, 1089.0, 841.0)
PAPER_KV = (74.0, 66.0, 58.0)


@dataclass(frozen=True)
class PDGains:
    """Outer-loop PD gains of the CT + PD controller (critically damped, K_v = 2 sqrt(K_p))."""

    kp: np.ndarray = field(default_factory=lambda: np.array(PAPER_KP))
    kv: np.ndarray = field(default_factory=lambda: np.array(PAPER_KV))

    def __post_init__(self):
        kp = np.asarray(self.kp, float).reshape(3)
        kv = np.asarray(self.kv, float).reshape(3)
        if np.any(kp <= 0) or not np.allclose(kv, 2.0 * np.sqrt(kp), rtol=1e-9, atol=0):
            raise ValueError("the error bounds need critically damped gains K_v = 2 sqrt(K_p) > 0")
        object.__setattr__(self, "kp", kp)
        object.__setattr__(self, "kv", kv)

    @property
    def omega(self) -> np.ndarray:
        return np.sqrt(self.kp)


@dataclass(frozen=True)
class ContactDisturbance:
    """Short contact around the hit (eq. 27, Fig. 16c): on ``[t_start, t_end]`` the external
    joint torque lies in ``tau_center +- tau_radius``; the controller feeds ``tau_center``
    forward, the deviation acts as disturbance. ``tau_center, tau_radius``: ``(3,)`` or per
    grid interval ``(K, 3)`` (see ``contact_torque.contact_torque_from_force``)."""

    t_start: float
    t_end: float
    tau_center: np.ndarray
    tau_radius: np.ndarray


@dataclass(frozen=True)
class Disturbance:
    """Assumed disturbance: ``|tau_d,i(t)| <= tau_dist[i]`` at all times (eq. 29), an optional
    contact, an optional element-wise bound ``|Delta M_ij| <= delta_m[i, j]`` of the plant's
    mass-matrix error (eq. 28), and optional bounds ``(|e(0)|, |ed(0)|)`` of the initial
    tracking error (default: zero)."""

    tau_dist: np.ndarray = field(default_factory=lambda: np.zeros(3))
    contact: ContactDisturbance | None = None
    delta_m: np.ndarray | None = None
    initial_error: tuple | None = None

    def __post_init__(self):
        object.__setattr__(self, "tau_dist", np.broadcast_to(np.abs(np.asarray(self.tau_dist, float)), (3,)))
        if self.delta_m is not None:
            object.__setattr__(self, "delta_m", np.broadcast_to(np.abs(np.asarray(self.delta_m, float)), (3, 3)))


@dataclass
class TorqueBounds:
    """Result of one torque-bound method on the intervals of ``grid_times``.

    ``tau``: Interval (K, 3) of commanded joint torques; ``e``, ``ed``: (K, 3) bounds of
    ``|e|``, ``|ed|``; ``w``: (K, 3) bound of ``|M_p^-1 tau_dist|``; ``lambda_m``: Interval (K,)
    eigenvalue enclosure of [M] (mixed, inf-norm); ``tau_norm``: (K,) matrix-norm bound
    (inf-norm only); ``certified``: the error-bound certificate succeeded; ``loop``: the
    sampled loop's own error the bounds include (:mod:`sampled_loop`), or None."""

    method: str
    grid_times: np.ndarray
    tau: Interval
    e: np.ndarray
    ed: np.ndarray
    w: np.ndarray
    lambda_m: Interval | None = None
    tau_norm: np.ndarray | None = None
    certified: bool = True
    loop: LoopOffsets | None = None

    @property
    def e_total(self) -> np.ndarray:
        """``(K, 3)`` bound of the whole ``|e|``: the certified part plus the sampled loop's."""
        return self.e if self.loop is None else _up(self.e + self.loop.e.mag)

    @property
    def ed_total(self) -> np.ndarray:
        """``(K, 3)`` bound of the whole ``|ė|``."""
        return self.ed if self.loop is None else _up(self.ed + self.loop.ed.mag)

    @property
    def tau_abs_max(self) -> np.ndarray:
        """``(K, 3)`` bound of |tau|."""
        return self.tau.mag

    def feasible(self, tau_nom) -> np.ndarray:
        """Per interval and joint: ``[tau] subset [-tau_nom, tau_nom]``."""
        return (self.tau.lo >= -np.asarray(tau_nom)) & (self.tau.hi <= np.asarray(tau_nom))

    def margin(self, tau_nom) -> np.ndarray:
        """``tau_nom - |tau|`` bound per interval and joint (negative: possibly infeasible)."""
        return np.asarray(tau_nom) - self.tau.mag


# ---------------------------------------------------------------------- interval M^-1
def inverse_mass_matrix_adj_det(m: Interval) -> Interval:
    """``[M^-1] = adj([M]) / det([M])`` element-wise in interval arithmetic (eq. 31), for
    symmetric 3x3 ``[M]`` ``(..., 3, 3)``. Infinite where ``[det]`` contains 0."""
    m11, m12, m13 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m22, m23, m33 = m[..., 1, 1], m[..., 1, 2], m[..., 2, 2]
    p = ia.stack([m22, m12, m12, m11, m11, m11], -1) * ia.stack([m33, m33, m23, m33, m23, m22], -1)
    sq = ia.stack([m23, m13, m12], -1).sqr()
    r = ia.stack([m13, m13, m12], -1) * ia.stack([m23, m22, m13], -1)
    # cofactors: A11 = m22 m33 - m23^2, A12 = m13 m23 - m12 m33, A13 = m12 m23 - m13 m22,
    #            A22 = m11 m33 - m13^2, A23 = m12 m13 - m11 m23, A33 = m11 m22 - m12^2
    a11 = p[..., 0] - sq[..., 0]
    a12 = r[..., 0] - p[..., 1]
    a13 = p[..., 2] - r[..., 1]
    a22 = p[..., 3] - sq[..., 1]
    a23 = r[..., 2] - p[..., 4]
    a33 = p[..., 5] - sq[..., 2]
    det = (ia.stack([m11, m12, m13], -1) * ia.stack([a11, a12, a13], -1)).sum(-1)
    inv_det = det.reciprocal()
    adj = ia.stack([ia.stack([a11, a12, a13], -1), ia.stack([a12, a22, a23], -1), ia.stack([a13, a23, a33], -1)], -2)
    return adj * Interval(inv_det.lo[..., None, None], inv_det.hi[..., None, None])


# ---------------------------------------------------------------------- shared pieces
def _contact_profile(times, contact: ContactDisturbance | None):
    """Per interval: disturbance radius (K, 3) and the fed-forward torque interval (K, 3)
    (hull with 0 on intervals only partly inside the contact window)."""
    k = times.size - 1
    if contact is None:
        z = np.zeros((k, 3))
        return z, Interval(z)
    a, b = times[:-1], times[1:]
    overlap = (a <= contact.t_end) & (b >= contact.t_start)  # closed window and intervals
    inside = (a >= contact.t_start) & (b <= contact.t_end)
    c = np.broadcast_to(np.asarray(contact.tau_center, float), (k, 3))
    r = np.broadcast_to(np.abs(np.asarray(contact.tau_radius, float)), (k, 3))
    radius = np.where(overlap[:, None], r, 0.0)
    cc = np.where(overlap[:, None], c, 0.0)
    lo = np.where(inside[:, None], cc, np.minimum(cc, 0.0))
    hi = np.where(inside[:, None], cc, np.maximum(cc, 0.0))
    return radius, Interval(lo, hi)


class _Setup:
    """What all methods share for one motion and disturbance."""

    def __init__(
        self, kin: KinematicBounds, dyn: ArmDynamics, gains: PDGains, dist: Disturbance, loop: LoopOffsets | None = None
    ):
        self.kin, self.dyn, self.gains, self.dist, self.loop = kin, dyn, gains, dist, loop
        self.times = kin.grid.times
        self.contact_radius, self.tau_ext_c = _contact_profile(self.times, dist.contact)
        self.d_ext = self.contact_radius + dist.tau_dist  # (K, 3)
        # the reference boxes the certified error is added to: [q_d], [qd_d], [qdd_d], shifted
        # by the sampled loop's own error and PD action (sampled_loop) where it is modelled
        self.q_ref, self.theta_ref = kin.q, kin.theta
        self.qd_ref, self.omega_ref = kin.qd, kin.omega
        self.acc_ref = kin.qdd
        if loop is not None:
            self.q_ref = kin.q + loop.e
            self.theta_ref = kin.theta + ArmDynamics.absolute_angles_interval(loop.e)
            self.qd_ref = kin.qd + loop.ed
            self.omega_ref = kin.omega + ArmDynamics.absolute_velocities_interval(loop.ed)
            self.acc_ref = kin.qdd + loop.u
        self.qdd_mag = self.acc_ref.mag  # |qdd_d + u_loop|
        self.zero = (
            (not np.any(self.d_ext))
            and (dist.delta_m is None or not np.any(dist.delta_m))
            and (dist.initial_error is None or not np.any(dist.initial_error))
        )

    def d_total(self, e_g, ed_g):
        """(K, 3) bound of |tau_dist| under the hypothesis |e| <= e_g, |ed| <= ed_g."""
        if self.dist.delta_m is None:
            return self.d_ext
        v = self.qdd_mag + self.gains.kp * e_g + self.gains.kv * ed_g  # |qdd_d + u|
        return _up(self.d_ext + _up(v @ self.dist.delta_m.T) * (1 + 8 * EPS))

    def q_box(self, e):
        """[q] = [q_d] + [-e, e] and the absolute angles."""
        ei = Interval.symmetric(e)
        q = self.q_ref + ei
        ce = np.cumsum(e, axis=-1) * (1 + 4 * EPS)
        theta = self.theta_ref + Interval.symmetric(ce)
        return q, theta

    def qd_box(self, ed):
        qd = self.qd_ref + Interval.symmetric(ed)
        ce = np.cumsum(ed, axis=-1) * (1 + 4 * EPS)
        omega = self.omega_ref + Interval.symmetric(ce)
        return qd, omega

    def plant_mass_matrix(self, m: Interval) -> Interval:
        if self.dist.delta_m is None:
            return m
        return m + Interval.symmetric(self.dist.delta_m)


def _certified_errors(setup: _Setup, w_from_mass, estimate_w):
    """Certificate loop (module docstring). ``w_from_mass(m_interval, d)`` -> (K, 3) bound of
    |M_p^-1 d|; ``estimate_w(d)`` -> point estimate. Returns
    ``(e, ed, w, m_interval, certified)`` with [M] evaluated on the hypothesis box."""
    times, gains, init = setup.times, setup.gains, setup.dist.initial_error
    k = times.size - 1
    if setup.zero:
        z = np.zeros((k, 3))
        m = setup.dyn.mass_matrix_interval(setup.q_ref)
        return z, z, z, m, True
    if init is not None and not np.any(setup.d_ext) and setup.dist.delta_m is None:
        # Only an initial error: w = M_p^-1 tau_dist = 0 whatever [M] is, so the error is the
        # free response and its envelope is the bound -- no hypothesis, no convolution (the
        # K x K envelope matrices of a new grid cost most of a certificate pass).
        e0, ed0 = _initial_error_envelope(times, gains.omega, *init)
        e, ed = _up(e0), _up(ed0)
        z = np.zeros((k, 3))
        return e, ed, z, setup.dyn.mass_matrix_interval(setup.q_box(e)[0]), True
    d0 = setup.d_total(np.zeros((k, 3)), np.zeros((k, 3)))
    # guess: the steady-state gains applied to the running maximum of the estimated W (no
    # convolution needed for a guess), plus the free response of the initial error
    w_run = np.maximum.accumulate(estimate_w(d0), axis=0)
    e_g = 1.25 * w_run / gains.kp + 1e-12
    ed_g = 1.25 * w_run * (2.0 / np.e) / gains.omega + 1e-12
    if init is not None:
        e0, ed0 = _initial_error_envelope(times, gains.omega, *init)
        e_g, ed_g = e_g + 1.25 * e0, ed_g + 1.25 * ed0
    for _ in range(8):
        q, _theta = setup.q_box(e_g)
        m = setup.dyn.mass_matrix_interval(q)
        d = setup.d_total(e_g, ed_g)
        w = w_from_mass(setup.plant_mass_matrix(m), d)
        e, ed = tracking_error_bounds(times, w, gains, init)
        if np.all(e < e_g) and np.all(ed < ed_g):
            return e, ed, w, m, True
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(ed))):
            break
        e_g = np.maximum(1.5 * e, e_g) + 1e-12
        ed_g = np.maximum(1.5 * ed, ed_g) + 1e-12
    inf = np.full((k, 3), np.inf)
    return inf, inf, inf, setup.dyn.mass_matrix_interval(setup.q_ref), False


def feedback_radius(setup: _Setup, e, ed, w, envelopes=None) -> np.ndarray:
    """(K, 3) bound of ``|u|`` on the certified errors: the filter bound of
    :func:`error_envelopes.feedback_bounds` from ``W``, never above ``K_p e + K_v ed``
    (``envelopes``: the compiled path's, if already computed)."""
    gains = setup.gains
    u = _up(gains.kp * e + gains.kv * ed)
    if not np.any(w):
        return u
    k = setup.times.size - 1
    fb = feedback_bounds(setup.times, np.broadcast_to(w, (k, 3)), gains, setup.dist.initial_error, envelopes)
    return np.minimum(u, fb)


def _torque_analytic_form(setup: _Setup, m: Interval, e, ed, u_rad) -> Interval:
    """Eq. 32 with eq. 33: ``[M]([qdd_d] + [u]) + [N]([q], [qd]) + [tau_ext_c]``."""
    a = setup.acc_ref + Interval.symmetric(u_rad)
    q, theta = setup.q_box(e)
    qd, omega = setup.qd_box(ed)
    n = setup.dyn.nonlinear_interval(q, qd, omega, theta)
    return ia.matvec(m, a) + n + setup.tau_ext_c


def _unbounded(shape) -> Interval:
    return Interval(np.full(shape, -np.inf), np.full(shape, np.inf))


def _compiled_methods() -> tuple:
    """The methods with a compiled path (``torque_kernels``, imported on first use: it
    imports this module)."""
    from volley_planner.bounds import torque_kernels

    return torque_kernels.METHODS


def _bound_method(core):
    """The public form ``(kin, dyn, gains, disturbance, loop) -> TorqueBounds`` of a bound method
    ``core(setup)``, run with floating-point warnings silenced: uncertifiable cases produce
    inf/NaN on purpose (reported through ``certified`` and infinite bounds). With the compiled
    kernels selected (``volley_common.kernels``) the methods of ``torque_kernels.METHODS``
    run there instead; ``core`` is the numpy reference."""

    def method(
        kin: KinematicBounds,
        dyn: ArmDynamics,
        gains: PDGains = PDGains(),
        disturbance: Disturbance = Disturbance(),
        loop: LoopOffsets | None = None,
    ) -> TorqueBounds:
        if kernels.compiled() and name in _compiled_methods():
            from volley_planner.bounds import torque_kernels

            return torque_kernels.bounds(name, kin, dyn, gains, disturbance, loop)
        with np.errstate(all="ignore"):
            return core(_Setup(kin, dyn, gains, disturbance, loop))

    name = core.__name__.removeprefix("torque_bounds_")

    method.__name__, method.__qualname__, method.__doc__ = core.__name__, core.__qualname__, core.__doc__
    return method


def _w_analytic(mp: Interval, d) -> np.ndarray:
    """Eq. 31: ``w_i = sum_j mag([M_p^-1]_ij) d_j`` with ``[M_p^-1]`` by adj/det, (K, 3)."""
    return _up(np.einsum("kij,kj->ki", inverse_mass_matrix_adj_det(mp).mag, d) * (1 + 8 * EPS))


def _w_mixed(mp: Interval, d, store: dict) -> np.ndarray:
    """Eq. 38: ``w = sqrt(3) / lambda_min([M_p]) sum_j d_j`` (K, 1); the Rohn enclosure of
    eq. 39 is kept in ``store['lam']``."""
    lam = ia.rohn_eigenvalue_bounds(mp)
    store["lam"] = lam
    with np.errstate(divide="ignore"):
        inv = np.where(lam.lo > 0, _up(np.sqrt(3.0) * (1 + 2 * EPS) / lam.lo), np.inf)
    return _up(inv[:, None] * _up(d.sum(axis=-1, keepdims=True) * (1 + 4 * EPS)))


# ---------------------------------------------------------------------- the three methods
@_bound_method
def torque_bounds_analytic(setup: _Setup) -> TorqueBounds:
    """Analytic bounds (eqs. 30-33): ``[M^-1]`` by adj/det (eq. 31), certified ``[e], [ed]``,
    ``[tau] = [M]([qdd_d] + [u]) + [N] + tau_ext_c``."""

    minv_typ = setup.dyn.typical_inverse_mass[1]
    e, ed, w, m, ok = _certified_errors(setup, _w_analytic, lambda d: d @ minv_typ.T)
    tau = _torque_analytic_form(setup, m, e, ed, feedback_radius(setup, e, ed, w)) if ok else _unbounded(e.shape)
    return TorqueBounds("analytic", setup.times, tau, e, ed, w, certified=ok, loop=setup.loop)


@_bound_method
def torque_bounds_mixed(setup: _Setup) -> TorqueBounds:
    """Mixed bounds (eqs. 38-39): the analytic form of eq. 32 with
    ``[M^-1] subset [-1, 1] sqrt(3) / lambda_min J_3`` (eq. 38), ``lambda_min`` the lower end of
    the Rohn enclosure (eq. 39) of the plant's [M] on the interval."""
    store: dict = {}
    lam_typ = setup.dyn.typical_inverse_mass[0]

    def estimate(d):
        return np.repeat(np.sqrt(3.0) / lam_typ * d.sum(axis=-1, keepdims=True), 3, axis=1)

    e, ed, w, m, ok = _certified_errors(setup, lambda mp, d: _w_mixed(mp, d, store), estimate)
    lam = store["lam"] if "lam" in store else ia.rohn_eigenvalue_bounds(setup.plant_mass_matrix(m))
    tau = _torque_analytic_form(setup, m, e, ed, feedback_radius(setup, e, ed, w)) if ok else _unbounded(e.shape)
    return TorqueBounds("mixed", setup.times, tau, e, ed, w, lambda_m=lam, certified=ok, loop=setup.loop)


@_bound_method
def torque_bounds_inf_norm(setup: _Setup) -> TorqueBounds:
    """Infinity-norm bounds (eqs. 34-37, Appendix C), per joint and as the matrix norm."""
    store = {}

    def w_from_mass(mp, d):
        lam = ia.rohn_eigenvalue_bounds(mp)
        store["lam"] = lam
        with np.errstate(divide="ignore"):
            inv = np.where(lam.lo > 0, _up(1.0 / lam.lo), np.inf)
        dn = _up(np.sqrt(np.einsum("ki,ki->k", d, d)) * (1 + 4 * EPS))  # ||tau_dist||_2
        return _up(np.repeat((inv * dn)[:, None], 3, axis=1))

    lam_typ = setup.dyn.typical_inverse_mass[0]

    def estimate(d):
        return np.repeat((np.linalg.norm(d, axis=1) / lam_typ)[:, None], 3, axis=1)

    e, ed, w, m, ok = _certified_errors(setup, w_from_mass, estimate)
    lam = store["lam"] if "lam" in store else ia.rohn_eigenvalue_bounds(setup.plant_mass_matrix(m))
    q, theta = setup.q_box(e)
    mbar = _up(m.mag.sum(axis=-1) * (1 + 4 * EPS))  # (K, 3) row sums
    cbar = setup.dyn.coriolis_norm_coefficients(q)
    gbar = setup.dyn.gravity_interval(q, theta).mag
    u_inf = _up(feedback_radius(setup, e, ed, w).max(axis=-1)) if ok else np.full(e.shape[0], np.inf)
    qdd_inf = setup.qdd_mag.max(axis=-1)
    qd_mag = setup.qd_ref.mag
    v_inf = _up((qd_mag + ed).max(axis=-1))
    fbar = _up(setup.dyn.viscous_friction * (qd_mag + ed) + setup.dyn.coulomb_friction)
    ext = setup.tau_ext_c.mag
    acc = _up((qdd_inf + u_inf) * (1 + 2 * EPS))
    tau_i = _up((mbar * acc[:, None] + cbar * _up(v_inf * v_inf)[:, None] + gbar + fbar + ext) * (1 + 8 * EPS))
    tau_norm = _up(
        (mbar.max(-1) * acc + cbar.max(-1) * v_inf * v_inf + gbar.max(-1) + fbar.max(-1) + ext.max(-1)) * (1 + 8 * EPS)
    )
    if not ok:
        tau_i = np.full(e.shape, np.inf)
        tau_norm = np.full(e.shape[0], np.inf)
    return TorqueBounds(
        "inf_norm",
        setup.times,
        Interval(-tau_i, tau_i),
        e,
        ed,
        w,
        lambda_m=lam,
        tau_norm=tau_norm,
        certified=ok,
        loop=setup.loop,
    )


TORQUE_BOUND_METHODS = {
    "analytic": torque_bounds_analytic,
    "inf_norm": torque_bounds_inf_norm,
    "mixed": torque_bounds_mixed,
}
