"""Desired object wrench F_o^d, eq. 20: ``F_o^d = M_o pddot_or + C_o pdot_or + g_o``.

This is Pinocchio's RNEA on the payload alone (a free-flyer at the geometric centre whose
inertia carries the CG lever) at the measured pose, with the reference velocity
``[rdot_or; 0]`` and acceleration ``[rddot_or; alpha_or]``, written out for the compiled step
(:func:`object_wrench`); ``tests/test_object_wrench.py`` checks it against ``pin.rnea``. The
result is moved to the CG and expressed in world axes, the frame of the grasp matrix.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ct_pin.jit import njit, register_jitable
from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import FloatArray


class ObjectWrench:
    """The payload's inertia the controllers believe in (the arithmetic is :func:`object_wrench`).

    Args:
        am: the assembly.
        payload_inertia: the payload's inertia the controllers believe in (B frame); None for
            the URDF's.

    Attributes:
        inertia: the believed payload inertia at B's origin (``pin.Inertia``).
        spatial_inertia: its 6x6 matrix, B axes.
        p_body_cg: the believed CG in B (m), shape (3,).
        gravity: gravity, world (m/s^2), shape (3,).
    """

    def __init__(self, am: AssemblyModel, payload_inertia: pin.Inertia | None = None) -> None:
        self.inertia = am.payload_model.inertias[1] if payload_inertia is None else payload_inertia
        self.spatial_inertia: FloatArray = np.ascontiguousarray(self.inertia.matrix())
        self.p_body_cg: FloatArray = np.array(self.inertia.lever)
        self.gravity: FloatArray = np.array(am.model.gravity.linear)


@register_jitable
def spatial_inertia_into(
    mass: float,  # m (kg)
    p_cg: np.ndarray,  # (3,) the CG c in the frame's axes (m), from its origin
    inertia_cg: np.ndarray,  # (3, 3) the rotational inertia about the CG (kg m^2)
    out: np.ndarray,  # (6, 6) out: the spatial inertia at the origin, [linear; angular]
) -> None:
    """``pin.Inertia(mass, p_cg, inertia_cg).matrix()``, to round-off (not always to the bit).

    ``[[m 1, -m hat(c)], [m hat(c), I_c - m hat(c)^2]]`` (tested against Pinocchio).

    For the believed payload that on-line estimation's feedback rewrites in compiled code
    (``ct_pin.sim.estimation``); the model's own comes from Pinocchio (:class:`ObjectWrenchModel`).
    """
    x, y, z = p_cg[0], p_cg[1], p_cg[2]
    cc = x * x + y * y + z * z
    for j in range(6):
        for k in range(6):
            out[j, k] = 0.0
    for j in range(3):
        out[j, j] = mass
    mx, my, mz = mass * x, mass * y, mass * z
    out[3, 1], out[3, 2] = -mz, my  # m hat(c)
    out[4, 0], out[4, 2] = mz, -mx
    out[5, 0], out[5, 1] = -my, mx
    for j in range(3):
        for k in range(3):
            out[k, 3 + j] = out[3 + j, k]  # its transpose, -m hat(c)
            out[3 + j, 3 + k] = inertia_cg[j, k] - mass * p_cg[j] * p_cg[k]
        out[3 + j, 3 + j] += mass * cc


@register_jitable
def _row6(
    M: np.ndarray, r: int, x0: float, x1: float, x2: float, x3: float, x4: float, x5: float
) -> float:
    """Row r of the 6x6 ``M`` times ``x``, summed from 0 in column order."""
    s = 0.0
    s += M[r, 0] * x0
    s += M[r, 1] * x1
    s += M[r, 2] * x2
    s += M[r, 3] * x3
    s += M[r, 4] * x4
    s += M[r, 5] * x5
    return s


@njit(cache=True, fastmath=False)
def object_wrench(
    R: np.ndarray,  # (3, 3) broadcast R_world_body
    ref_vel: np.ndarray,  # (3,) rdot_or, world (m/s)
    ref_acc: np.ndarray,  # (3,) rddot_or, world (m/s^2)
    ref_alpha: np.ndarray,  # (3,) alpha_or, world (rad/s^2)
    I6: np.ndarray,  # (6, 6) believed payload spatial inertia at B's origin, B axes
    c: np.ndarray,  # (3,) believed CG in B (m)
    gvec: np.ndarray,  # (3,) gravity, world (m/s^2)
    out: np.ndarray,  # (6,) out: F_o^d about the CG, world axes (N, N m)
) -> None:
    """Eq. 20: ``tau = I (a_ref - g_local) + v_ref x* I v_ref`` in B, moved to the CG, to world.

    In scalars, no arrays: with per-drone beliefs each drone calls it every step, and each
    small array was a heap allocation (the same arithmetic in the same order as with them).
    """
    vl0 = R[0, 0] * ref_vel[0] + R[1, 0] * ref_vel[1] + R[2, 0] * ref_vel[2]
    vl1 = R[0, 1] * ref_vel[0] + R[1, 1] * ref_vel[1] + R[2, 1] * ref_vel[2]
    vl2 = R[0, 2] * ref_vel[0] + R[1, 2] * ref_vel[1] + R[2, 2] * ref_vel[2]
    w0 = w1 = w2 = 0.0  # omega_or = 0
    a0 = R[0, 0] * (ref_acc[0] - gvec[0]) + R[1, 0] * (ref_acc[1] - gvec[1])
    a0 += R[2, 0] * (ref_acc[2] - gvec[2])
    a1 = R[0, 1] * (ref_acc[0] - gvec[0]) + R[1, 1] * (ref_acc[1] - gvec[1])
    a1 += R[2, 1] * (ref_acc[2] - gvec[2])
    a2 = R[0, 2] * (ref_acc[0] - gvec[0]) + R[1, 2] * (ref_acc[1] - gvec[1])
    a2 += R[2, 2] * (ref_acc[2] - gvec[2])
    a3 = R[0, 0] * ref_alpha[0] + R[1, 0] * ref_alpha[1] + R[2, 0] * ref_alpha[2]
    a4 = R[0, 1] * ref_alpha[0] + R[1, 1] * ref_alpha[1] + R[2, 1] * ref_alpha[2]
    a5 = R[0, 2] * ref_alpha[0] + R[1, 2] * ref_alpha[1] + R[2, 2] * ref_alpha[2]
    h0 = _row6(I6, 0, vl0, vl1, vl2, w0, w1, w2)  # I v
    h1 = _row6(I6, 1, vl0, vl1, vl2, w0, w1, w2)
    h2 = _row6(I6, 2, vl0, vl1, vl2, w0, w1, w2)
    h3 = _row6(I6, 3, vl0, vl1, vl2, w0, w1, w2)
    h4 = _row6(I6, 4, vl0, vl1, vl2, w0, w1, w2)
    h5 = _row6(I6, 5, vl0, vl1, vl2, w0, w1, w2)
    f0 = _row6(I6, 0, a0, a1, a2, a3, a4, a5)  # I a
    f1 = _row6(I6, 1, a0, a1, a2, a3, a4, a5)
    f2 = _row6(I6, 2, a0, a1, a2, a3, a4, a5)
    f3 = _row6(I6, 3, a0, a1, a2, a3, a4, a5)
    f4 = _row6(I6, 4, a0, a1, a2, a3, a4, a5)
    f5 = _row6(I6, 5, a0, a1, a2, a3, a4, a5)
    f0 += w1 * h2 - w2 * h1
    f1 += w2 * h0 - w0 * h2
    f2 += w0 * h1 - w1 * h0
    f3 += w1 * h5 - w2 * h4 + vl1 * h2 - vl2 * h1
    f4 += w2 * h3 - w0 * h5 + vl2 * h0 - vl0 * h2
    f5 += w0 * h4 - w1 * h3 + vl0 * h1 - vl1 * h0
    # moment about the CG: m - c x f
    m0 = f3 - (c[1] * f2 - c[2] * f1)
    m1 = f4 - (c[2] * f0 - c[0] * f2)
    m2 = f5 - (c[0] * f1 - c[1] * f0)
    for r in range(3):
        out[r] = R[r, 0] * f0 + R[r, 1] * f1 + R[r, 2] * f2
        out[3 + r] = R[r, 0] * m0 + R[r, 1] * m1 + R[r, 2] * m2
