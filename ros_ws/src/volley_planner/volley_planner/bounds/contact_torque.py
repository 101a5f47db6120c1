"""The hit's contact as an external joint torque (eq. 27): ``[J^T]`` of the 3R arm over
interval link angles and ``[tau_ext] = [J^T][F_ext]`` for a wrench box in the base frame,
as the centre and radius a :class:`torque_bounds.ContactDisturbance` takes."""

from __future__ import annotations

import numpy as np

from volley_planner.bounds import intervals as ia
from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import KinematicBounds


def jacobian_transpose_interval(link_lengths, theta: Interval) -> Interval:
    """``[J^T]`` ``(..., 3, 3)`` of the 3R arm over the absolute link angles ``theta``."""
    l1, l2, l3 = (float(v) for v in link_lengths)
    c, s = ia.cos_sin(theta)
    sx = [s[..., 0] * l1, s[..., 1] * l2, s[..., 2] * l3]
    cx = [c[..., 0] * l1, c[..., 1] * l2, c[..., 2] * l3]
    one = Interval(np.ones(theta.shape[:-1]))
    jx = [-(sx[0] + sx[1] + sx[2]), -(sx[1] + sx[2]), -sx[2]]
    jy = [cx[0] + cx[1] + cx[2], cx[1] + cx[2], cx[2]]
    # J^T row i = (J_x,i, J_y,i, 1)
    return ia.stack([ia.stack([jx[i], jy[i], one], -1) for i in range(3)], -2)


def contact_torque_from_force(kin: KinematicBounds, link_lengths, force_lo, force_hi, angle_margin: float = 0.02):
    """Eq. 27: ``[tau_ext] = [J^T]([q]) [F_ext]`` per interval for an external wrench
    ``F = (F_x, F_y, M_z)`` in ``[force_lo, force_hi]`` (base frame), as ``(center, radius)``,
    each ``(K, 3)``, for :class:`ContactDisturbance`. ``[q]`` is ``[q_d]`` with the absolute
    link angles widened by ``angle_margin`` (rad), which must cover the tracking error (the
    error bounds are computed after the contact torque; check ``cumsum(e) <= angle_margin``)."""
    jt = jacobian_transpose_interval(link_lengths, kin.theta.widen(absolute=angle_margin))
    f = Interval(
        np.broadcast_to(np.asarray(force_lo, float), kin.q.shape),
        np.broadcast_to(np.asarray(force_hi, float), kin.q.shape),
    )
    tau = ia.matvec(jt, f)
    return tau.mid, tau.rad
