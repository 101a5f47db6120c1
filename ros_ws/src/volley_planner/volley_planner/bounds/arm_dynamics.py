"""Closed-form dynamics of the cell's planar 3R arm (eq. 21) and its interval extensions.

    tau = M(q) qdd + N(q, qd),   N = C(q, qd) qd + G(q) + F(qd)

Link i (length l_i, mass m_i, centre of mass at r_i along the link, inertia I_i about the
COM's z axis), rotor armature a_i on joint i, viscous friction b_i, optional Coulomb
friction f_i; in-plane gravity vector ``g = (g_x, g_y)`` in the robot base frame (for the
cell: (g sin(alpha), 0), the base x axis points down the slope). With the constants

    alpha1 = I1 + m1 r1^2 + (m2 + m3) l1^2,  alpha2 = I2 + m2 r2^2 + m3 l2^2,  alpha3 = I3 + m3 r3^2
    beta12 = (m2 r2 + m3 l2) l1,  beta23 = m3 r3 l2,  beta13 = m3 r3 l1
    gamma1 = m1 r1 + (m2 + m3) l1,  gamma2 = m2 r2 + m3 l2,  gamma3 = m3 r3

and the absolute link angles ``th1 = q1, th2 = q1 + q2, th3 = q1 + q2 + q3`` (th3 = phi) and
absolute angular velocities ``w1, w2, w3`` (w3 = phidot):

    M33 = alpha3 + a3
    M23 = alpha3 + beta23 c3
    M22 = alpha2 + alpha3 + 2 beta23 c3 + a2
    M13 = alpha3 + beta23 c3 + beta13 c23
    M12 = alpha2 + alpha3 + beta12 c2 + 2 beta23 c3 + beta13 c23
    M11 = alpha1 + alpha2 + alpha3 + 2 beta12 c2 + 2 beta23 c3 + 2 beta13 c23 + a1

    (C qd)_1 = -beta12 s2 qd2 (w1 + w2) - beta23 s3 qd3 (w2 + w3) - beta13 s23 (qd2 + qd3)(w1 + w3)
    (C qd)_2 =  beta12 s2 w1^2 + beta13 s23 w1^2 - beta23 s3 qd3 (w2 + w3)
    (C qd)_3 =  beta13 s23 w1^2 + beta23 s3 w2^2

    G3 = gamma3 (g_x sin th3 - g_y cos th3),  G2 = gamma2 (g_x sin th2 - g_y cos th2) + G3,
    G1 = gamma1 (g_x sin th1 - g_y cos th1) + G2;     F = B qd + f sign(qd)

(c2 = cos q2, s23 = sin(q2 + q3), ...). ``ArmDynamics.from_cell`` takes the numbers from
cell.yaml, the same ones volley_description compiles into MuJoCo and Pinocchio; the tests
check M, C qd, G against Pinocchio's crba (with armature), nonLinearEffects and
computeGeneralizedGravity.

The interval extensions evaluate the same expressions in outward-rounded interval
arithmetic; the trigonometric factors get their exact ranges (``intervals.cos``), so the
only overestimation is the dependency between the factors of one expression.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from volley_common import kernels
from volley_planner.bounds import dynamics_kernels as dk
from volley_planner.bounds import intervals as ia
from volley_planner.bounds.intervals import Interval


@dataclass(frozen=True)
class ArmDynamics:
    """Rigid-body model of the planar 3R arm (see the module docstring for the formulae)."""

    link_lengths: np.ndarray
    link_masses: np.ndarray
    link_com: np.ndarray
    link_izz: np.ndarray
    armature: np.ndarray = field(default_factory=lambda: np.zeros(3))
    viscous_friction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    coulomb_friction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self):
        for name in (
            "link_lengths",
            "link_masses",
            "link_com",
            "link_izz",
            "armature",
            "viscous_friction",
            "coulomb_friction",
        ):
            v = np.asarray(getattr(self, name), float).reshape(-1)
            if v.shape != (3,):
                raise ValueError(f"{name} must have 3 entries, got {v.shape}")
            object.__setattr__(self, name, v)
        g = np.asarray(self.gravity, float).reshape(-1)
        if g.shape != (2,):
            raise ValueError("gravity must be the in-plane vector (g_x, g_y)")
        object.__setattr__(self, "gravity", g)
        l, m, r, i = self.link_lengths, self.link_masses, self.link_com, self.link_izz
        object.__setattr__(
            self,
            "alpha",
            np.array(
                [
                    i[0] + m[0] * r[0] ** 2 + (m[1] + m[2]) * l[0] ** 2,
                    i[1] + m[1] * r[1] ** 2 + m[2] * l[1] ** 2,
                    i[2] + m[2] * r[2] ** 2,
                ]
            ),
        )
        object.__setattr__(
            self,
            "beta",
            np.array(
                [
                    (m[1] * r[1] + m[2] * l[1]) * l[0],  # beta12: cos q2
                    m[2] * r[2] * l[1],  # beta23: cos q3
                    m[2] * r[2] * l[0],
                ]
            ),
        )  # beta13: cos(q2 + q3)
        object.__setattr__(
            self, "gamma", np.array([m[0] * r[0] + (m[1] + m[2]) * l[0], m[1] * r[1] + m[2] * l[1], m[2] * r[2]])
        )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_cell(cls, cell) -> "ArmDynamics":
        """The cell's arm (both arms are mirror images with identical joint-space dynamics
        in their own base frames). Gravity: ``g sin(tilt)`` along the base x axis."""
        a = cell.params["arm"]
        t = cell.params["table"]
        g_plane = float(t["gravity"]) * np.sin(np.radians(float(t["tilt_deg"])))
        return cls(
            link_lengths=a["link_lengths"],
            link_masses=a["link_masses"],
            link_com=a["link_com"],
            link_izz=a["link_izz"],
            armature=a.get("armature", [0, 0, 0]),
            viscous_friction=a.get("viscous_friction", [0, 0, 0]),
            coulomb_friction=a.get("coulomb_friction", [0, 0, 0]),
            gravity=[g_plane, 0.0],
        )

    def scaled(self, mass_scale: float) -> "ArmDynamics":
        """Every link mass and inertia scaled (the model-mismatch experiments of eq. 28;
        armature and friction unchanged, like ``build_arm_model(mass_scale=...)``)."""
        return ArmDynamics(
            self.link_lengths,
            self.link_masses * mass_scale,
            self.link_com,
            self.link_izz * mass_scale,
            self.armature,
            self.viscous_friction,
            self.coulomb_friction,
            self.gravity,
        )

    @cached_property
    def typical_inverse_mass(self) -> tuple[float, np.ndarray]:
        """``(min lambda(M), max_q |M^-1| element-wise)`` over a grid of configurations (M
        depends on q2, q3 only). A starting guess for the error-bound certificate of
        :mod:`volley_planner.bounds.torque_bounds`, not a bound."""
        g = np.linspace(-np.pi, np.pi, 49)
        q2, q3 = np.meshgrid(g, g)
        q = np.stack([np.zeros(q2.size), q2.ravel(), q3.ravel()], -1)
        m = self.mass_matrix(q)
        return float(np.linalg.eigvalsh(m)[:, 0].min()), np.abs(np.linalg.inv(m)).max(axis=0)

    @cached_property
    def kernel_parameters(self) -> np.ndarray:
        """The model as the one float64 vector the compiled kernels take (layout in
        :mod:`dynamics_kernels`)."""
        a1, a2, a3 = self.alpha
        ar = self.armature
        const = np.array([a1 + a2 + a3 + ar[0], a2 + a3, a3, a2 + a3 + ar[1], a3, a3 + ar[2]])
        flag = [1.0 if np.any(self.coulomb_friction) else 0.0]
        parts = [self.alpha, self.beta, self.gamma, ar, self.viscous_friction, self.coulomb_friction, self.gravity]
        return np.ascontiguousarray(np.concatenate(parts + [flag, const]), dtype=float)

    # ------------------------------------------------------------------ point evaluation
    def mass_matrix(self, q) -> np.ndarray:
        """M(q), ``(..., 3, 3)``."""
        q = np.asarray(q, float)
        c2, c3, c23 = np.cos(q[..., 1]), np.cos(q[..., 2]), np.cos(q[..., 1] + q[..., 2])
        a1, a2, a3 = self.alpha
        b12, b23, b13 = self.beta
        ar = self.armature
        m33 = np.full_like(c2, a3 + ar[2])
        m23 = a3 + b23 * c3
        m22 = a2 + a3 + 2 * b23 * c3 + ar[1]
        m13 = a3 + b23 * c3 + b13 * c23
        m12 = a2 + a3 + b12 * c2 + 2 * b23 * c3 + b13 * c23
        m11 = a1 + a2 + a3 + 2 * b12 * c2 + 2 * b23 * c3 + 2 * b13 * c23 + ar[0]
        return ia._stack(
            [ia._stack([m11, m12, m13], -1), ia._stack([m12, m22, m23], -1), ia._stack([m13, m23, m33], -1)], -2
        )

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, qd) qd, ``(..., 3)``."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        s2, s3, s23 = np.sin(q[..., 1]), np.sin(q[..., 2]), np.sin(q[..., 1] + q[..., 2])
        w1 = qd[..., 0]
        w2 = w1 + qd[..., 1]
        w3 = w2 + qd[..., 2]
        b12, b23, b13 = self.beta
        t3 = b23 * s3 * qd[..., 2] * (w2 + w3)
        h1 = -b12 * s2 * qd[..., 1] * (w1 + w2) - t3 - b13 * s23 * (qd[..., 1] + qd[..., 2]) * (w1 + w3)
        h2 = (b12 * s2 + b13 * s23) * w1 * w1 - t3
        h3 = b13 * s23 * w1 * w1 + b23 * s3 * w2 * w2
        return ia._stack([h1, h2, h3], -1)

    def gravity_torque(self, q) -> np.ndarray:
        """G(q), ``(..., 3)``."""
        q = np.asarray(q, float)
        th = np.cumsum(q, axis=-1)
        gx, gy = self.gravity
        p = self.gamma * (gx * np.sin(th) - gy * np.cos(th))
        return np.cumsum(p[..., ::-1], axis=-1)[..., ::-1]

    def friction(self, qd) -> np.ndarray:
        """F(qd) = B qd + f sign(qd)."""
        qd = np.asarray(qd, float)
        return self.viscous_friction * qd + self.coulomb_friction * np.sign(qd)

    def nonlinear(self, q, qd, friction: bool = True) -> np.ndarray:
        """N(q, qd) = C qd + G + F (eq. 21)."""
        n = self.coriolis(q, qd) + self.gravity_torque(q)
        return n + self.friction(qd) if friction else n

    def inverse_dynamics(self, q, qd, qdd, friction: bool = True) -> np.ndarray:
        """tau = M(q) qdd + N(q, qd)."""
        m = self.mass_matrix(q)
        return np.einsum("...ij,...j->...i", m, np.asarray(qdd, float)) + self.nonlinear(q, qd, friction)

    def forward_dynamics(self, q, qd, tau, friction: bool = True) -> np.ndarray:
        """qdd = M^-1 (tau - N)."""
        m = self.mass_matrix(q)
        return np.linalg.solve(m, (np.asarray(tau, float) - self.nonlinear(q, qd, friction))[..., None])[..., 0]

    # ------------------------------------------------------------------ interval extensions
    # M entries (m11, m12, m13, m22, m23, m33) = const + L @ (beta12 c2, beta23 c3, beta13 c23)
    _M_LIN = ia.LinearMap(
        [[2.0, 2.0, 2.0], [1.0, 2.0, 1.0], [0.0, 1.0, 1.0], [0.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]
    )
    _M_FULL = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])
    # (C qd) = _C_LIN @ (S12 A, S23 B, S13 C, (S12 + S13) w1^2, S13 w1^2, S23 w2^2) with
    # A = qd2 (w1 + w2), B = qd3 (w2 + w3), C = (qd2 + qd3)(w1 + w3), S12 = beta12 s2, ...
    _C_LIN = ia.LinearMap(
        [[-1.0, -1.0, -1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0, 1.0]]
    )
    _QD_LEFT = ia.LinearMap([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 1.0]])  # qd2, qd3, qd2+qd3
    _W_RIGHT = ia.LinearMap([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0], [1.0, 0.0, 1.0]])  # w1+w2, w2+w3, w1+w3
    _G_CUM = ia.LinearMap(np.triu(np.ones((3, 3))))  # G_i = sum_{k>=i} p_k
    _CUM = ia.LinearMap(np.tril(np.ones((3, 3))))  # absolute angles

    def _m_entries(self, c: Interval) -> Interval:
        a1, a2, a3 = self.alpha
        ar = self.armature
        const = np.array([a1 + a2 + a3 + ar[0], a2 + a3, a3, a2 + a3 + ar[1], a3, a3 + ar[2]])
        return self._M_LIN(c * self.beta) + const  # (..., 6)

    @staticmethod
    def _relative_angles(q: Interval) -> Interval:
        """(q2, q3, q2 + q3), ``(..., 3)``."""
        q23 = q[..., 1] + q[..., 2]
        return ia._new(
            ia._stack([q.lo[..., 1], q.lo[..., 2], q23.lo], -1), ia._stack([q.hi[..., 1], q.hi[..., 2], q23.hi], -1)
        )

    def mass_matrix_interval(self, q: Interval) -> Interval:
        """[M]([q]) ``(..., 3, 3)``: M's entries with the exact ranges of c2, c3, c23."""
        if kernels.compiled():
            lead = q.shape[:-1]
            lo, hi = (dk.contiguous(x.reshape(-1, 3)) for x in (q.lo, q.hi))
            m_lo, m_hi = dk.mass_kernel(lo, hi, self.kernel_parameters)
            return ia._new(m_lo.reshape(lead + (3, 3)), m_hi.reshape(lead + (3, 3)))
        ent = self._m_entries(ia.cos(self._relative_angles(q)))
        return ent[..., self._M_FULL]

    @staticmethod
    def absolute_velocities_interval(qd: Interval, omega: Interval | None = None) -> Interval:
        """[w] = [qd1, qd1 + qd2, qd1 + qd2 + qd3] (intersected with ``omega`` if given)."""
        w = ArmDynamics._CUM(qd)
        return w if omega is None else w.intersect(omega)

    @staticmethod
    def absolute_angles_interval(q: Interval, theta: Interval | None = None) -> Interval:
        """[theta] = [q1, q1 + q2, q1 + q2 + q3] (intersected with ``theta`` if given)."""
        th = ArmDynamics._CUM(q)
        return th if theta is None else th.intersect(theta)

    def _coriolis_from(self, s_rel: Interval, qd: Interval, w: Interval) -> Interval:
        sn = s_rel * self.beta  # S12, S23, S13
        f1 = self._S_SEL(sn)
        abc = self._QD_LEFT(qd) * self._W_RIGHT(w)
        wsq = w[..., [0, 0, 1]].sqr()
        f2 = ia._new(np.concatenate([abc.lo, wsq.lo], -1), np.concatenate([abc.hi, wsq.hi], -1))
        return self._C_LIN(f1 * f2)

    _S_SEL = ia.LinearMap([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 1.0], [0, 0, 1.0], [0, 1.0, 0]])

    def _gravity_from(self, c_abs: Interval, s_abs: Interval) -> Interval:
        gx, gy = self.gravity
        p = s_abs * (gx * self.gamma)
        if gy != 0.0:
            p = p - c_abs * (gy * self.gamma)
        return self._G_CUM(p)

    def coriolis_interval(self, q: Interval, qd: Interval, omega: Interval | None = None) -> Interval:
        """[C qd]([q], [qd]). ``omega``: optional tighter enclosure of the absolute angular
        velocities (w1, w2, w3); intersected with the one implied by ``qd``."""
        w = self.absolute_velocities_interval(qd, omega)
        return self._coriolis_from(ia.sin(self._relative_angles(q)), qd, w)

    def gravity_interval(self, q: Interval, theta: Interval | None = None) -> Interval:
        """[G]([q]). ``theta``: optional tighter enclosure of the absolute angles."""
        c, s = ia.cos_sin(self.absolute_angles_interval(q, theta))
        return self._gravity_from(c, s)

    def friction_interval(self, qd: Interval) -> Interval:
        f = qd * self.viscous_friction
        if np.any(self.coulomb_friction):
            # sign is monotone non-decreasing: its range over [lo, hi] is [sign lo, sign hi]
            f = f + Interval(np.sign(qd.lo), np.sign(qd.hi)) * self.coulomb_friction
        return f

    def nonlinear_interval(
        self,
        q: Interval,
        qd: Interval,
        omega: Interval | None = None,
        theta: Interval | None = None,
        friction: bool = True,
    ) -> Interval:
        """[N]([q], [qd]) = [C qd] + [G] + [F] (eq. 21). ``omega``, ``theta``: enclosures of
        the absolute link velocities/angles used instead of the ones implied by ``qd``, ``q``
        (pass them when they are tighter, e.g. from :class:`KinematicBounds`)."""
        if (
            kernels.compiled()
            and friction
            and omega is not None
            and theta is not None
            and q.shape == qd.shape == omega.shape == theta.shape
        ):
            lead = q.shape[:-1]
            args = [dk.contiguous(x.reshape(-1, 3)) for v in (q, qd, omega, theta) for x in (v.lo, v.hi)]
            lo, hi = dk.nonlinear_kernel(*args, self.kernel_parameters)
            return ia._new(lo.reshape(lead + (3,)), hi.reshape(lead + (3,)))
        w = self.absolute_velocities_interval(qd) if omega is None else omega
        th = self.absolute_angles_interval(q) if theta is None else theta
        rel = self._relative_angles(q)
        # one trigonometric call: sin of (q2, q3, q23), cos and sin of (th1, th2, th3)
        half = 0.5 * np.pi
        lo = np.concatenate([rel.lo - half, th.lo, th.lo - half], -1)
        hi = np.concatenate([rel.hi - half, th.hi, th.hi - half], -1)
        trig = ia.cos(ia._new(lo, hi))
        n = self._coriolis_from(trig[..., 0:3], qd, w) + self._gravity_from(trig[..., 3:6], trig[..., 6:9])
        return n + self.friction_interval(qd) if friction else n

    def coriolis_norm_coefficients(self, q: Interval) -> np.ndarray:
        """``cbar (..., 3)`` with ``|(C(q, qd) qd)_i| <= cbar_i ||qd||_inf^2`` for all q in [q]
        (Appendix C): the sums of |coefficients| of the quadratic forms above, with the
        magnitudes of the sines over [q]."""
        s = ia.sin(self._relative_angles(q)).mag
        s2, s3, s23 = s[..., 0], s[..., 1], s[..., 2]
        b12, b23, b13 = self.beta
        # monomial |coefficient| sums: qd2 (w1+w2) = 2 qd1 qd2 + qd2^2 -> 3; qd3 (w2+w3) -> 5;
        # (qd2+qd3)(w1+w3) -> 8; w1^2 -> 1; w2^2 -> 4
        c1 = 3 * b12 * s2 + 5 * b23 * s3 + 8 * b13 * s23
        c2 = b12 * s2 + b13 * s23 + 5 * b23 * s3
        c3 = b13 * s23 + 4 * b23 * s3
        return np.nextafter(np.stack([c1, c2, c3], -1) * (1 + 16 * ia.EPS), np.inf)
