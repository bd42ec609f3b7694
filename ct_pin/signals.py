"""What the stages of a control step pass to each other: the broadcast object state.

One GPS/IMU on the payload measures its pose and twist and broadcasts them to every drone
(:class:`ObjectState`); :func:`object_state_arrays` is the compiled conversion from Pinocchio's
free-flyer state, used by the run loop and by :func:`object_state`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ct_pin.jit import njit
from ct_pin.spatial import FloatArray


@dataclass(frozen=True)
class ObjectState:
    """What the single GPS/IMU broadcasts to every drone.

    Attributes:
        t: time (s).
        r_o: position of the payload frame's origin (geometric centre), world (m), shape (3,).
        eta: Z-X-Y Euler angles ``[phi, theta, psi]`` (rad), shape (3,).
        R_world_body: attitude, shape (3, 3).
        rdot_o: velocity of the geometric centre, world (m/s), shape (3,).
        omega: angular velocity, world axes (rad/s), shape (3,).
    """

    t: float
    r_o: FloatArray
    eta: FloatArray
    R_world_body: FloatArray
    rdot_o: FloatArray
    omega: FloatArray


def object_state(q: FloatArray, v: FloatArray, t: float) -> ObjectState:
    """Object state from the Pinocchio free-flyer state (q (7,), local v (6,))."""
    R, eta, rdot, omega = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)
    object_state_arrays(q, v, R, eta, rdot, omega)
    return ObjectState(t=t, r_o=q[:3].copy(), eta=eta, R_world_body=R, rdot_o=rdot, omega=omega)


@njit(cache=True, fastmath=False)
def rotation_from_quaternion(q: np.ndarray, R: np.ndarray) -> None:
    """``R_world_body`` (3, 3, written) from the free-flyer ``q = [x y z qx qy qz qw]``."""
    x, y, z, w = q[3], q[4], q[5], q[6]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, fastmath=False)
def object_state_arrays(
    q: np.ndarray,  # (7,) free-flyer configuration [x y z qx qy qz qw]
    v: np.ndarray,  # (6,) local spatial velocity [v_B; omega_B]
    R: np.ndarray,  # (3, 3) out: R_world_body
    eta: np.ndarray,  # (3,) out: Z-X-Y Euler angles [phi theta psi] (rad)
    rdot: np.ndarray,  # (3,) out: velocity of B's origin, world (m/s)
    omega: np.ndarray,  # (3,) out: angular velocity, world (rad/s)
) -> None:
    """The broadcast object state from Pinocchio's free-flyer state (``R = Rz Rx Ry``)."""
    rotation_from_quaternion(q, R)
    s = min(1.0, max(-1.0, R[2, 1]))
    eta[0] = math.asin(s)
    eta[1] = math.atan2(-R[2, 0], R[2, 2])
    eta[2] = math.atan2(-R[0, 1], R[1, 1])
    for r in range(3):
        rdot[r] = R[r, 0] * v[0] + R[r, 1] * v[1] + R[r, 2] * v[2]
        omega[r] = R[r, 0] * v[3] + R[r, 1] * v[4] + R[r, 2] * v[5]
