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
import numpy.typing as npt
import pinocchio as pin

from ct_pin.jit import njit
from ct_pin.model.mixer import rotor_wrench_matrix
from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import FloatArray, skew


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


class FtSensors:
    """All drones' F/T sensors, vectorised over drones.

    Everything is computed in the payload frame B with stacked per-drone matrices, so one
    reading of all n sensors costs a dozen numpy calls whatever n is. Wrenches are returned at
    each mount point (the sensor origin) in B axes; :meth:`to_world` rotates them.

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
        n = self.n = am.n
        g = am.geometry.gravity
        geo = am.geometry.drones
        inertia_b, gravity_b, rotor_b, to_mount = [], [], [], []
        for d, fr in zip(geo, am.drone_frames, strict=True):
            Y_b = fr.jMs.act(
                pin.Inertia(d.mass, d.p_sensor_com.copy(), d.inertia_sensor_com.copy())
            )
            inertia_b.append(Y_b.matrix())
            c = Y_b.lever  # drone CoM in B
            G = np.zeros((6, 3))
            G[:3] = d.mass * g * np.eye(3)
            G[3:] = d.mass * g * skew(c)
            gravity_b.append(G)
            B_s = rotor_wrench_matrix(d, drag_coefficient)  # at sensor origin, S axes
            X = np.zeros((6, 6))  # force transform S -> B origin
            X[:3, :3] = X[3:, 3:] = fr.jMs.rotation
            X[3:, :3] = skew(fr.jMs.translation) @ fr.jMs.rotation
            rotor_b.append(X @ B_s)
            T = np.eye(6)  # force transport from B origin to the mount, B axes
            T[3:, :3] = -skew(fr.jMs.translation)
            to_mount.append(T)
        # Per drone for the compiled kernel; the numpy path uses (6n, .) views of the same data.
        self._inertia_n = np.ascontiguousarray(np.stack(inertia_b))  # (n, 6, 6)
        self._gravity_n = np.ascontiguousarray(np.stack(gravity_b))  # (n, 6, 3)
        self.inertia_stack = self._inertia_n.reshape(6 * n, 6)
        self.gravity_stack = self._gravity_n.reshape(6 * n, 3)
        self._p_mount = np.ascontiguousarray(
            np.stack([fr.jMs.translation for fr in am.drone_frames])
        )
        self.rotor_stack = np.stack(rotor_b)  # (n, 6, 4), wrench at B origin
        self.to_mount = np.stack(to_mount)  # (n, 6, 6)
        self.R_body_sensor = np.stack([fr.jMs.rotation for fr in am.drone_frames])
        self._sensor_aligned = bool(np.allclose(self.R_body_sensor, np.eye(3)))
        self.noise = noise or FtNoise()
        self.rng = rng or np.random.default_rng(0)
        self._bias = np.concatenate([self.noise.force_bias, self.noise.torque_bias])
        self._std = np.array([self.noise.force_std] * 3 + [self.noise.torque_std] * 3)
        self._previous: FloatArray | None = None
        self._n6 = (n, 6)
        self._fault_bias: FloatArray | None = None
        self._fault_std: FloatArray | None = None
        self._dropout: npt.NDArray[np.bool_] | None = None

    def set_faults(
        self, bias: FloatArray, noise_std: FloatArray, dropout: npt.NDArray[np.bool_]
    ) -> None:
        """Set per-drone sensor faults (sensor axes).

        Args:
            bias: extra bias, shape (n, 6).
            noise_std: extra noise standard deviation, shape (n, 6).
            dropout: sensors that report NaN, shape (n,).
        """
        self._fault_bias = bias if bias.any() else None
        self._fault_std = noise_std if noise_std.any() else None
        self._dropout = dropout if dropout.any() else None

    def true_wrenches(
        self,
        R_world_body: FloatArray,
        v_body: FloatArray,
        a_body: FloatArray,
        thrusts: FloatArray,
    ) -> FloatArray:
        """Exact contact wrenches at each mount point, in payload (B) axes.

        ``F_i = rotors_i + weight_i - (I_i a + v x* I_i v)``, all at B's origin, then moved to
        the mount.

        Args:
            R_world_body: attitude (3, 3).
            v_body: root-joint spatial velocity, local axes (6,).
            a_body: root-joint spatial acceleration, local axes (6,) (from ``pin.aba``).
            thrusts: actual rotor thrusts (n, 4) (N).

        Returns:
            F_i at mount i in B axes, shape (n, 6).
        """
        n6 = self._n6
        Ia = (self.inertia_stack @ a_body).reshape(n6)
        h = (self.inertia_stack @ v_body).reshape(n6)
        # v x* h = -ad_v^T h; row-wise: h @ (-ad_v)
        ne = Ia - h @ pin.Motion(v_body).action
        rotor = np.einsum("nij,nj->ni", self.rotor_stack, thrusts)
        grav = (self.gravity_stack @ (-R_world_body[2])).reshape(n6)
        return np.einsum("nij,nj->ni", self.to_mount, rotor + grav - ne)

    def true_wrenches_both(
        self,
        R_world_body: FloatArray,
        v_body: FloatArray,
        a_body: FloatArray,
        thrusts: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`true_wrenches` and its :meth:`to_world`, in one compiled call when available.

        Returns:
            (F_i at the mounts in B axes, the same in world axes), each (n, 6).
        """
        if not True:
            body = self.true_wrenches(R_world_body, v_body, a_body, thrusts)
            return body, self.to_world(R_world_body, body)
        body = np.empty(self._n6)
        world = np.empty(self._n6)
        sensor_wrenches(
            self._inertia_n, self._gravity_n, self.rotor_stack, self._p_mount, R_world_body,
            v_body, a_body, thrusts, body, world,
        )  # fmt: skip
        return body, world

    def to_world(self, R_world_body: FloatArray, wrench_body: FloatArray) -> FloatArray:
        """Rotate B-axes wrenches (n, 6) into world axes (same points)."""
        return (wrench_body.reshape(-1, 3) @ R_world_body.T).reshape(wrench_body.shape)

    def _sensor_to_body(self, w_sensor: FloatArray) -> FloatArray:
        if self._sensor_aligned:
            return w_sensor
        f = np.einsum("nij,nj->ni", self.R_body_sensor, w_sensor[:, :3])
        t = np.einsum("nij,nj->ni", self.R_body_sensor, w_sensor[:, 3:])
        return np.concatenate([f, t], axis=1)

    def measure_from_true(
        self,
        R_world_body: FloatArray,
        true_body: FloatArray,
        true_world: FloatArray | None = None,
    ) -> FloatArray:
        """What the sensors report given the true wrenches at the mounts in B axes (n, 6).

        True wrench + bias + Gaussian noise (both in each sensor's own axes), optionally one
        sample late, rotated into world axes at each mount; shape (n, 6). ``true_world`` (the
        same wrenches in world axes), when given, saves the rotation of a perfect reading.
        """
        reading = true_body
        if self._std.any() or self._bias.any():
            err = self.rng.standard_normal(reading.shape) * self._std + self._bias
            reading = reading + self._sensor_to_body(err)
        if self._fault_bias is not None or self._fault_std is not None:
            err = np.zeros(reading.shape)
            if self._fault_std is not None:
                err += self.rng.standard_normal(reading.shape) * self._fault_std
            if self._fault_bias is not None:
                err += self._fault_bias
            reading = reading + self._sensor_to_body(err)
        if self._dropout is not None:
            reading = np.where(self._dropout[:, None], np.nan, reading)
        if reading is true_body and true_world is not None:
            world = true_world
        else:
            world = self.to_world(R_world_body, reading)
        if self.noise.delay_steps:
            previous, self._previous = self._previous, world
            if previous is not None:
                return previous
        return world


@njit(cache=True, fastmath=False)
def sensor_wrenches(
    inertia: np.ndarray,  # (n, 6, 6) drone spatial inertia at B's origin, B axes
    gravity: np.ndarray,  # (n, 6, 3) weight wrench at B's origin per unit "down" vector
    rotor: np.ndarray,  # (n, 6, 4) rotor wrench at B's origin per unit thrust
    p_mount: np.ndarray,  # (n, 3) mount points in B
    R: np.ndarray,  # (3, 3) attitude
    v: np.ndarray,  # (6,) B's spatial velocity, local
    a: np.ndarray,  # (6,) B's spatial acceleration, local
    thrusts: np.ndarray,  # (n, 4)
    out_body: np.ndarray,  # (n, 6) F_i at mount i, B axes
    out_world: np.ndarray,  # (n, 6) the same in world axes
) -> None:
    """Every drone's contact wrench, ``rotors + weight - (I a + v x* I v)`` moved to its mount."""
    n = inertia.shape[0]
    down0, down1, down2 = -R[2, 0], -R[2, 1], -R[2, 2]
    vl0, vl1, vl2, w0, w1, w2 = v[0], v[1], v[2], v[3], v[4], v[5]
    h = np.empty(6)
    f = np.empty(6)
    for i in range(n):
        for r in range(6):
            hi = 0.0
            ia = 0.0
            for c in range(6):
                hi += inertia[i, r, c] * v[c]
                ia += inertia[i, r, c] * a[c]
            h[r] = hi
            g = gravity[i, r, 0] * down0 + gravity[i, r, 1] * down1 + gravity[i, r, 2] * down2
            t = 0.0
            for k in range(4):
                t += rotor[i, r, k] * thrusts[i, k]
            f[r] = t + g - ia
        # v x* h = [w x h_lin; w x h_ang + v_lin x h_lin]
        f[0] -= w1 * h[2] - w2 * h[1]
        f[1] -= w2 * h[0] - w0 * h[2]
        f[2] -= w0 * h[1] - w1 * h[0]
        f[3] -= w1 * h[5] - w2 * h[4] + vl1 * h[2] - vl2 * h[1]
        f[4] -= w2 * h[3] - w0 * h[5] + vl2 * h[0] - vl0 * h[2]
        f[5] -= w0 * h[4] - w1 * h[3] + vl0 * h[1] - vl1 * h[0]
        # to the mount: tau -= p x f
        p0, p1, p2 = p_mount[i, 0], p_mount[i, 1], p_mount[i, 2]
        f[3] -= p1 * f[2] - p2 * f[1]
        f[4] -= p2 * f[0] - p0 * f[2]
        f[5] -= p0 * f[1] - p1 * f[0]
        for r in range(6):
            out_body[i, r] = f[r]
        for r in range(3):
            out_world[i, r] = R[r, 0] * f[0] + R[r, 1] * f[1] + R[r, 2] * f[2]
            out_world[i, 3 + r] = R[r, 0] * f[3] + R[r, 1] * f[4] + R[r, 2] * f[5]
