"""Sensors: the broadcast object state (one GPS/IMU) and each drone's F/T sensor (eq. 11-13).

The F/T sensor of drone i measures the wrench the drone applies to the payload at its mount,
which is (DESIGN.md section 1)::

    F_i = wrench_rotors_i + wrench_gravity_i - (I_i a_i + v_i x* I_i v_i)

with ``wrench_gravity_i`` the drone's weight (pointing down), ``I_i`` its spatial inertia and
``a_i``, ``v_i`` the spatial acceleration and velocity of its sensor frame. Readings are
returned in world axes at the mount point (the convention of F_i in docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ct_pin.mixer import rotor_wrench_matrix
from ct_pin.model import AssemblyModel
from ct_pin.spatial import FloatArray, cross, euler_zxy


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
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    return ObjectState(
        t=t,
        r_o=np.array(q[:3]),
        eta=euler_zxy(R),
        R_world_body=R,
        rdot_o=R @ v[:3],
        omega=R @ v[3:],
    )


@dataclass(frozen=True)
class FtNoise:
    """F/T sensor imperfections, in each sensor's own axes.

    Attributes:
        force_std: Gaussian noise standard deviation (N).
        torque_std: Gaussian noise standard deviation (N m).
        force_bias: constant bias (N), shape (3,).
        torque_bias: constant bias (N m), shape (3,).
        delay_steps: readings lag by this many control steps (0 or 1).
    """

    force_std: float = 0.0
    torque_std: float = 0.0
    force_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    delay_steps: int = 0


def _motion_action(M: pin.SE3) -> FloatArray:
    return np.array(M.action)


class FtSensors:
    """All drones' F/T sensors, vectorised over drones.

    Args:
        am: the assembly.
        drag_coefficient: rotor drag torque per unit thrust (m), as in the plant.
        noise: sensor imperfections.
        rng: random generator for the noise (seeded by the caller).
    """

    def __init__(
        self,
        am: AssemblyModel,
        drag_coefficient: float,
        noise: FtNoise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.am = am
        self.n = am.n
        g = am.geometry.gravity
        geo = am.geometry.drones
        # Sensor-frame motion from root-joint motion: v_S = X_S @ v_B.
        self.X_sensor_body = np.stack([_motion_action(fr.jMs.inverse()) for fr in am.drone_frames])
        self.R_body_sensor = np.stack([fr.jMs.rotation for fr in am.drone_frames])
        self.inertia_sensor = np.stack([d.spatial_inertia_sensor for d in geo])
        self.B_rotor = np.stack([rotor_wrench_matrix(d, drag_coefficient) for d in geo])
        self.weight = np.array([d.mass * g for d in geo])
        self.p_sensor_com = np.stack([d.p_sensor_com for d in geo])
        self.noise = noise or FtNoise()
        self.rng = rng or np.random.default_rng(0)
        self._bias = np.concatenate([self.noise.force_bias, self.noise.torque_bias])
        self._std = np.array([self.noise.force_std] * 3 + [self.noise.torque_std] * 3)
        self._previous: FloatArray | None = None

    def true_wrenches(
        self,
        R_world_body: FloatArray,
        v_body: FloatArray,
        a_body: FloatArray,
        thrusts: FloatArray,
    ) -> FloatArray:
        """Exact contact wrenches in each sensor's axes, at each sensor origin.

        Args:
            R_world_body: attitude (3, 3).
            v_body: root-joint spatial velocity, local axes (6,).
            a_body: root-joint spatial acceleration, local axes (6,) (from ``pin.aba``).
            thrusts: actual rotor thrusts (n, 4) (N).

        Returns:
            F_i in sensor axes S_i, shape (n, 6).
        """
        vS = self.X_sensor_body @ v_body  # (n, 6)
        aS = self.X_sensor_body @ a_body
        h = np.einsum("nij,nj->ni", self.inertia_sensor, vS)  # momentum [lin; ang]
        Ia = np.einsum("nij,nj->ni", self.inertia_sensor, aS)
        w, vl = vS[:, 3:], vS[:, :3]
        ne = Ia
        ne[:, :3] += cross(w, h[:, :3])
        ne[:, 3:] += cross(w, h[:, 3:]) + cross(vl, h[:, :3])
        rotor = np.einsum("nij,nj->ni", self.B_rotor, thrusts)
        # Gravity in sensor axes: R_SW (0, 0, -m g), at the CoM.
        down_S = -(R_world_body @ self.R_body_sensor).transpose(0, 2, 1)[:, :, 2]  # (n, 3)
        fg = down_S * self.weight[:, None]
        grav = np.concatenate([fg, cross(self.p_sensor_com, fg)], axis=1)
        return rotor + grav - ne

    def to_world(self, R_world_body: FloatArray, wrench_sensor: FloatArray) -> FloatArray:
        """Rotate sensor-axes wrenches (n, 6) into world axes (same points)."""
        R_ws = R_world_body @ self.R_body_sensor  # (n, 3, 3)
        f = np.einsum("nij,nj->ni", R_ws, wrench_sensor[:, :3])
        t = np.einsum("nij,nj->ni", R_ws, wrench_sensor[:, 3:])
        return np.concatenate([f, t], axis=1)

    def measure_from_true(self, R_world_body: FloatArray, true_sensor: FloatArray) -> FloatArray:
        """What the sensors report given the true wrenches in sensor axes (n, 6).

        True wrench + bias + Gaussian noise (sensor axes), optionally one sample late, rotated
        into world axes at each mount; shape (n, 6).
        """
        reading = true_sensor
        if self._std.any():
            reading = reading + self.rng.standard_normal(reading.shape) * self._std
        if self._bias.any():
            reading = reading + self._bias
        world = self.to_world(R_world_body, reading)
        if self.noise.delay_steps:
            previous, self._previous = self._previous, world
            if previous is not None:
                return previous
        return world
