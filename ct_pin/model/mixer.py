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


def couple_distribution(drones: list[DroneGeometry], drag_coefficient: float) -> FloatArray:
    """Each drone's collective per unit roll and pitch torque of a couple across the payload.

    Drone i's collective thrust ``c_i`` applies at B's origin the wrench ``c_i w_i`` (B axes),
    ``w_i`` the wrench of its mixer's collective column (rotor thrusts ``M_i[:, 0]``). The
    collectives ``delta_c = E [0; 0; 0; tau_x; tau_y]`` with ``E`` the pseudo-inverse of the
    5 x n matrix of the ``w_i``'s force and roll and pitch torque rows give the payload a
    roll and pitch torque ``(tau_x, tau_y)`` (B axes) with no net force, the smallest such
    collectives (least squares where the rows cannot all be met, as with tilted mounts; a
    couple is the same about every point, so the point does not matter). Row i, scaled by n,
    is what drone i adds to its collective per unit of its own torque demand when it assumes
    every drone demands the same (``controller.attitude_torque: couple``;
    ``docs/controller.md``, "Attitude torque as a couple").

    Args:
        drones: the assembly's drones (n), mount poses in B.
        drag_coefficient: rotor drag torque per unit thrust (m).

    Returns: (n, 2): collective (N) per N m of roll and of pitch torque, B axes.
    """
    n = len(drones)
    W = np.empty((5, n))
    for i, d in enumerate(drones):
        w_s = rotor_wrench_matrix(d, drag_coefficient) @ mixer_matrix(d, drag_coefficient)[:, 0]
        R, p = d.R_body_sensor, d.p_body_sensor
        force = R @ w_s[:3]
        torque = R @ w_s[3:] + np.cross(p, force)
        W[:3, i] = force
        W[3:, i] = torque[:2]
    E = np.linalg.pinv(W, rcond=1e-10)  # (n, 5)
    return np.ascontiguousarray(n * E[:, 3:5])
