"""Pure numpy spatial algebra: skew matrices, Z-X-Y Euler angles, wrench transport.

Conventions (docs/conventions.md): wrenches are 6-vectors ``[force; torque]`` (linear part
first); a wrench "at P" has its torque taken about point P; angles in radians.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise cross product of (..., 3) arrays (cheaper than ``np.cross`` on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def skew(v: FloatArray) -> FloatArray:
    """Return the 3x3 matrix ``hat(v)`` with ``hat(v) @ a == np.cross(v, a)``.

    Args:
        v: vector, shape (3,).
    """
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]], dtype=np.float64)


def rotation_zxy(psi: float, phi: float, theta: float) -> FloatArray:
    """Rotation matrix of the paper's eq. 4, ``R = Rz(psi) @ Rx(phi) @ Ry(theta)``.

    Args:
        psi: yaw (rad).
        phi: roll (rad).
        theta: pitch (rad).

    Returns:
        R_world_body, shape (3, 3).
    """
    cps, sps = np.cos(psi), np.sin(psi)
    cph, sph = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    return np.array(
        [
            [cps * cth - sph * sps * sth, -cph * sps, cps * sth + sph * sps * cth],
            [cth * sps + cps * sph * sth, cph * cps, sps * sth - cps * cth * sph],
            [-cph * sth, sph, cph * cth],
        ]
    )


def euler_zxy(R_world_body: FloatArray) -> FloatArray:
    """Z-X-Y Euler angles of a rotation matrix, the inverse of :func:`rotation_zxy`.

    Returns:
        ``[phi, theta, psi]`` (roll, pitch, yaw; rad), shape (3,). Roll lies in
        [-pi/2, pi/2]; pitch and yaw in (-pi, pi].
    """
    R = R_world_body.tolist()  # plain floats: math is much cheaper than numpy on scalars
    phi = math.asin(max(-1.0, min(1.0, R[2][1])))
    theta = math.atan2(-R[2][0], R[2][2])
    psi = math.atan2(-R[0][1], R[1][1])
    return np.array([phi, theta, psi])


def rotation_from_quat_xyzw(q: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) of unit quaternions ``[x, y, z, w]`` (..., 4), vectorised."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def tilt_angle(R_world_body: FloatArray) -> float:
    """Angle (rad) between the body z axis and the world z axis."""
    return float(np.arccos(np.clip(R_world_body[2, 2], -1.0, 1.0)))


def transport_wrench(wrench_at_a: FloatArray, p_a_minus_b: FloatArray) -> FloatArray:
    """Move a wrench's reference point from A to B (same axes).

    Args:
        wrench_at_a: ``[f; tau_a]``, shape (6,) or (..., 6).
        p_a_minus_b: position of A relative to B in the wrench's axes, shape (3,) or (..., 3).

    Returns:
        ``[f; tau_a + (p_a - p_b) x f]``, same shape as ``wrench_at_a``.
    """
    out = np.array(wrench_at_a, dtype=np.float64, copy=True)
    out[..., 3:] += cross(np.asarray(p_a_minus_b, dtype=np.float64), out[..., :3])
    return out


def rotate_wrench(R: FloatArray, wrench: FloatArray) -> FloatArray:
    """Express wrenches (shape (..., 6)) in rotated axes: ``R @ f, R @ tau``."""
    w = np.asarray(wrench, dtype=np.float64)
    return np.concatenate([w[..., :3] @ R.T, w[..., 3:] @ R.T], axis=-1)
