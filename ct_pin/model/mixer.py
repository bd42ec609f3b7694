"""Rotor mixing for one quadrotor, pure numpy.

A rotor k with thrust ``t_k >= 0`` along unit axis ``a_k`` at ``p_k`` (sensor frame S) applies
at the sensor origin the wrench ``t_k [a_k; p_k x a_k - spin_k c a_k]`` where ``c`` (m) is the
rotor's drag-to-thrust ratio: the drag torque opposes the rotor's spin.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ct_pin.model.geometry import DroneGeometry
from ct_pin.spatial import FloatArray


def rotor_wrench_matrix(drone: DroneGeometry, drag_coefficient: float) -> FloatArray:
    """Matrix B (6x4) with ``wrench_sensor_at_origin = B @ thrusts`` for one drone.

    Args:
        drone: the drone's geometry.
        drag_coefficient: rotor drag torque per unit thrust (m).
    """
    a = drone.axis_sensor_rotors
    p = drone.p_sensor_rotors
    torque = np.cross(p, a) - (drone.rotor_spin * drag_coefficient)[:, None] * a
    return np.vstack([a.T, torque.T])


def control_wrench_matrix(drone: DroneGeometry, drag_coefficient: float) -> FloatArray:
    """The 4x4 map from rotor thrusts to ``[T_collective, tau_x, tau_y, tau_z]`` about the CoM.

    Collective thrust is along the drone's thrust axis (mean rotor axis); torques are about the
    drone's CoM in S axes. Invert it to mix.
    """
    B = rotor_wrench_matrix(drone, drag_coefficient)
    axis = drone.axis_sensor_rotors.mean(axis=0)
    axis /= np.linalg.norm(axis)
    # torque about the CoM = torque about S origin - c x f
    c = drone.p_sensor_com
    torque_com = B[3:] - np.cross(c, B[:3].T).T
    return np.vstack([axis @ B[:3], torque_com])


def mixer_matrix(drone: DroneGeometry, drag_coefficient: float) -> FloatArray:
    """Inverse of :func:`control_wrench_matrix`: ``thrusts = M @ [T, tau_x, tau_y, tau_z]``.

    Raises:
        ValueError: if the rotor layout cannot produce independent roll, pitch and yaw torques.
    """
    A = control_wrench_matrix(drone, drag_coefficient)
    if abs(np.linalg.det(A)) < 1e-12:
        raise ValueError(f"{drone.name}: rotor layout gives a singular mixer")
    return np.asarray(np.linalg.inv(A), dtype=np.float64)


def rotor_thrust_bounds(
    thrust_min: float | npt.ArrayLike, thrust_max: float | npt.ArrayLike, n: int
) -> FloatArray:
    """Per-rotor thrust bounds ``[lo; hi]`` (N), shape (2, n, 4), drone-major like every thrust.

    Each bound is a number (every rotor), one number per drone, shape (n,) (its four rotors),
    or one per rotor, shape (n, 4). The values are copied as they are (no arithmetic), so
    bounds that agree give arrays of the very same numbers.

    Raises:
        ValueError: a bound of another shape, not finite, or ``hi <= lo`` for some rotor.
    """
    out = np.empty((2, n, 4))
    for j, (name, b) in enumerate((("thrust_min", thrust_min), ("thrust_max", thrust_max))):
        arr = np.asarray(b, dtype=np.float64)
        if arr.shape == (n,):
            arr = arr[:, None]
        elif arr.shape not in ((), (n, 4)):
            raise ValueError(f"{name} must be a number, ({n},) or ({n}, 4), got {arr.shape}")
        out[j] = arr
    if not np.all(np.isfinite(out)) or not np.all(out[1] > out[0]):
        raise ValueError(f"rotor bounds must be finite with thrust_max > thrust_min, got {out!r}")
    return out
