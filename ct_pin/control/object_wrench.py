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
    """Eq. 20: ``tau = I (a_ref - g_local) + v_ref x* I v_ref`` in B, moved to the CG, to world."""
    vb = np.empty(6)
    ab = np.empty(6)
    for k in range(3):
        vb[k] = R[0, k] * ref_vel[0] + R[1, k] * ref_vel[1] + R[2, k] * ref_vel[2]
        vb[3 + k] = 0.0  # omega_or = 0
        ab[k] = R[0, k] * (ref_acc[0] - gvec[0]) + R[1, k] * (ref_acc[1] - gvec[1])
        ab[k] += R[2, k] * (ref_acc[2] - gvec[2])
        ab[3 + k] = R[0, k] * ref_alpha[0] + R[1, k] * ref_alpha[1] + R[2, k] * ref_alpha[2]
    h = np.empty(6)
    f = np.empty(6)
    for r in range(6):
        sh = 0.0
        sf = 0.0
        for k in range(6):
            sh += I6[r, k] * vb[k]
            sf += I6[r, k] * ab[k]
        h[r] = sh
        f[r] = sf
    vl0, vl1, vl2, w0, w1, w2 = vb[0], vb[1], vb[2], vb[3], vb[4], vb[5]
    f[0] += w1 * h[2] - w2 * h[1]
    f[1] += w2 * h[0] - w0 * h[2]
    f[2] += w0 * h[1] - w1 * h[0]
    f[3] += w1 * h[5] - w2 * h[4] + vl1 * h[2] - vl2 * h[1]
    f[4] += w2 * h[3] - w0 * h[5] + vl2 * h[0] - vl0 * h[2]
    f[5] += w0 * h[4] - w1 * h[3] + vl0 * h[1] - vl1 * h[0]
    # moment about the CG: m - c x f
    m0 = f[3] - (c[1] * f[2] - c[2] * f[1])
    m1 = f[4] - (c[2] * f[0] - c[0] * f[2])
    m2 = f[5] - (c[0] * f[1] - c[1] * f[0])
    for r in range(3):
        out[r] = R[r, 0] * f[0] + R[r, 1] * f[1] + R[r, 2] * f[2]
        out[3 + r] = R[r, 0] * m0 + R[r, 1] * m1 + R[r, 2] * m2
