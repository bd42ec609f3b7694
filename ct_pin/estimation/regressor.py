"""The payload's Newton-Euler equation, linear in its inertial parameters (compiled).

The payload (mass m, CG r_G in the payload frame B, rotational inertia I_o about B's origin)
moves under the drones' contact wrenches and gravity. About B's origin and in B axes
(``docs/estimation.md`` section 1)::

    sum_i f_i                   = m (a_o - g) + (hat(alpha) + hat(w) hat(w)) (m r_G)
    sum_i (p_i x f_i + tau_i)   = -hat(a_o - g) (m r_G) + I_o alpha + w x I_o w

with a_o the (classical) acceleration of B's origin, w and alpha the angular velocity and
acceleration, g gravity, all in B axes, and f_i, tau_i drone i's contact wrench at its mount
p_i. Both sides are linear in ``theta = [m, m r_G (3), Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (I_o's
entries in Pinocchio's order, so :func:`body_regressor` equals ``pin.bodyRegressor``):
``Y(w, alpha, a_o, g) theta = w_o``, the summed contact wrench at B's origin.
"""

from __future__ import annotations

import numpy as np

from ct_pin.jit import njit
from ct_pin.spatial import FloatArray

#: Number of inertial parameters: ``[m, m r_G (3), I_o (6)]``.
N_PARAMS = 10
#: Parameters of mass and CG only: ``[m, m r_G (3)]``.
N_MASS_CG = 4


@njit(cache=True, fastmath=False)
def body_regressor(
    omega_body: np.ndarray,  # (3,) angular velocity, B axes (rad/s)
    alpha_body: np.ndarray,  # (3,) angular acceleration, B axes (rad/s^2)
    acc_body: np.ndarray,  # (3,) classical acceleration of B's origin, B axes (m/s^2)
    gravity_body: np.ndarray,  # (3,) gravity, B axes (m/s^2)
    Y: np.ndarray,  # (6, 10) out: the regressor, [force; torque about B's origin], B axes
) -> None:
    """The Newton-Euler regressor ``Y`` with ``Y theta`` = the payload's wrench at B's origin."""
    w0, w1, w2 = omega_body[0], omega_body[1], omega_body[2]
    a0, a1, a2 = alpha_body[0], alpha_body[1], alpha_body[2]
    e0 = acc_body[0] - gravity_body[0]
    e1 = acc_body[1] - gravity_body[1]
    e2 = acc_body[2] - gravity_body[2]
    Y[:, :] = 0.0
    # force rows: m (a_o - g) + (hat(alpha) + hat(w)^2) c, c = m r_G
    Y[0, 0], Y[1, 0], Y[2, 0] = e0, e1, e2
    Y[0, 1] = -(w1 * w1 + w2 * w2)
    Y[0, 2] = -a2 + w0 * w1
    Y[0, 3] = a1 + w0 * w2
    Y[1, 1] = a2 + w0 * w1
    Y[1, 2] = -(w0 * w0 + w2 * w2)
    Y[1, 3] = -a0 + w1 * w2
    Y[2, 1] = -a1 + w0 * w2
    Y[2, 2] = a0 + w1 * w2
    Y[2, 3] = -(w0 * w0 + w1 * w1)
    # torque rows: c x (a_o - g) = -hat(a_o - g) c
    Y[3, 2], Y[3, 3] = e2, -e1
    Y[4, 1], Y[4, 3] = -e2, e0
    Y[5, 1], Y[5, 2] = e1, -e0
    # I_o alpha + w x I_o w, with I_o x = L(x) [Ixx Ixy Iyy Ixz Iyz Izz]:
    #   L(x) = [[x0 x1 0 x2 0 0], [0 x0 x1 0 x2 0], [0 0 0 x0 x1 x2]]
    Lw = np.zeros((3, 6))
    Lw[0, 0], Lw[0, 1], Lw[0, 3] = w0, w1, w2
    Lw[1, 1], Lw[1, 2], Lw[1, 4] = w0, w1, w2
    Lw[2, 3], Lw[2, 4], Lw[2, 5] = w0, w1, w2
    Y[3, 4], Y[3, 5], Y[3, 7] = a0, a1, a2
    Y[4, 5], Y[4, 6], Y[4, 8] = a0, a1, a2
    Y[5, 7], Y[5, 8], Y[5, 9] = a0, a1, a2
    for k in range(6):  # + hat(w) L(w)
        Y[3, 4 + k] += w1 * Lw[2, k] - w2 * Lw[1, k]
        Y[4, 4 + k] += w2 * Lw[0, k] - w0 * Lw[2, k]
        Y[5, 4 + k] += w0 * Lw[1, k] - w1 * Lw[0, k]


@njit(cache=True, fastmath=False)
def wrenches_to_body(
    R: np.ndarray,  # (3, 3) R_world_body
    wrenches_world: np.ndarray,  # (k, 6) contact wrenches at the mounts, world (N, N m)
    p_body_mounts: np.ndarray,  # (k, 3) the mounts in B (m)
    at_mount: np.ndarray,  # (k, 6) out: the same wrenches at their mounts, B axes
    at_origin: np.ndarray,  # (6,) out: their sum moved to B's origin, B axes
) -> None:
    """Rotate contact wrenches into B and sum them about B's origin."""
    at_origin[:] = 0.0
    for i in range(wrenches_world.shape[0]):
        for r in range(3):
            f = 0.0
            t = 0.0
            for k in range(3):
                f += R[k, r] * wrenches_world[i, k]
                t += R[k, r] * wrenches_world[i, 3 + k]
            at_mount[i, r] = f
            at_mount[i, 3 + r] = t
        p = p_body_mounts[i]
        f0, f1, f2 = at_mount[i, 0], at_mount[i, 1], at_mount[i, 2]
        at_origin[0] += f0
        at_origin[1] += f1
        at_origin[2] += f2
        at_origin[3] += at_mount[i, 3] + p[1] * f2 - p[2] * f1
        at_origin[4] += at_mount[i, 4] + p[2] * f0 - p[0] * f2
        at_origin[5] += at_mount[i, 5] + p[0] * f1 - p[1] * f0


def theta_from_inertia(mass: float, p_body_cg: FloatArray, inertia_cg: FloatArray) -> FloatArray:
    """``theta = [m, m r_G, I_o]`` from mass (kg), CG in B (m, (3,)), inertia about the CG (B axes).

    ``I_o = I_cg + m (|r_G|^2 1 - r_G r_G^T)`` (parallel axes); returns shape (10,).
    """
    c = np.asarray(p_body_cg, dtype=np.float64)
    I_o = np.asarray(inertia_cg, dtype=np.float64) + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array(
        [mass, *(mass * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
    )


def inertia_from_theta(theta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """The inverse of :func:`theta_from_inertia`: mass (kg), CG in B (m), inertia about the CG.

    A non-positive mass gives a NaN CG and inertia (the CG is ``m r_G / m``).
    """
    m = float(theta[0])
    c = theta[1:4] / m if m > 0 else np.full(3, np.nan)
    i = theta[4:10]
    I_o = np.array([[i[0], i[1], i[3]], [i[1], i[2], i[4]], [i[3], i[4], i[5]]])
    return m, c, I_o - m * (c @ c * np.eye(3) - np.outer(c, c))


def body_motion(
    q: FloatArray, v: FloatArray, a: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``R_world_body`` and the B-axes motion from Pinocchio's free-flyer ``(q, v, a)``.

    Args:
        q: ``[x y z qx qy qz qw]`` (7,).
        v: local velocity ``[v; w]`` (6,).
        a: local spatial acceleration ``[a; alpha]`` (6,) (``pin.aba``).

    Returns:
        ``R_world_body`` (3, 3); ``omega_body``, ``alpha_body`` and ``acc_body``, the classical
        acceleration of B's origin ``a_lin + w x v_lin`` (Pinocchio's spatial acceleration
        omits ``w x v``), each (3,), B axes.
    """
    x, y, z, w = q[3], q[4], q[5], q[6]
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    omega = np.array(v[3:6], dtype=np.float64)
    acc = np.asarray(a[:3]) + np.cross(omega, v[:3])
    return R, omega, np.array(a[3:6], dtype=np.float64), acc
