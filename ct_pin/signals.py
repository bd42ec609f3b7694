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
    out = np.empty(21)
    object_state_arrays(q, v, out)
    return ObjectState(
        t=t, r_o=q[:3].copy(), eta=out[9:12], R_world_body=out[:9].reshape(3, 3),
        rdot_o=out[12:15], omega=out[15:18],
    )  # fmt: skip


@njit(cache=True, fastmath=False)
def object_state_arrays(q: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """R (9, row-major), eta [phi theta psi], world velocity and angular velocity (21 values)."""
    x, y, z, w = q[3], q[4], q[5], q[6]
    r00 = 1 - 2 * (y * y + z * z)
    r01 = 2 * (x * y - z * w)
    r02 = 2 * (x * z + y * w)
    r10 = 2 * (x * y + z * w)
    r11 = 1 - 2 * (x * x + z * z)
    r12 = 2 * (y * z - x * w)
    r20 = 2 * (x * z - y * w)
    r21 = 2 * (y * z + x * w)
    r22 = 1 - 2 * (x * x + y * y)
    out[0], out[1], out[2] = r00, r01, r02
    out[3], out[4], out[5] = r10, r11, r12
    out[6], out[7], out[8] = r20, r21, r22
    s = r21
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    out[9] = math.asin(s)
    out[10] = math.atan2(-r20, r22)
    out[11] = math.atan2(-r01, r11)
    for k in range(2):
        a0, a1, a2 = v[3 * k], v[3 * k + 1], v[3 * k + 2]
        out[12 + 3 * k] = r00 * a0 + r01 * a1 + r02 * a2
        out[13 + 3 * k] = r10 * a0 + r11 * a1 + r12 * a2
        out[14 + 3 * k] = r20 * a0 + r21 * a1 + r22 * a2
