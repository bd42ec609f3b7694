"""Sensors: the broadcast object state (one GPS/IMU) and each drone's F/T sensor (eq. 11-13).

The F/T sensor of drone i measures the wrench the drone applies to the payload at its mount,
which is (``docs/design.md`` section 1)::

    F_i = wrench_rotors_i + wrench_gravity_i - (I_i a_i + v_i x* I_i v_i)

with ``wrench_gravity_i`` the drone's weight (pointing down), ``I_i`` its spatial inertia and
``a_i``, ``v_i`` the spatial acceleration and velocity of its sensor frame
(:func:`sensor_wrenches`). What a sensor reports (:func:`measure_readings`) adds bias and
Gaussian noise in the sensor's own axes, can drop out (NaN) and can arrive one control step
late. Readings are in world axes at the mount point (the convention of F_i in
docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ct_pin.jit import njit
from ct_pin.model.mixer import rotor_wrench_matrix
from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import skew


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

    The static per-drone matrices of eq. 11-13 in the payload frame B; the arithmetic is
    :func:`sensor_wrenches` and :func:`measure_readings`.

    Args:
        am: the assembly.
        drag_coefficient: rotor drag torque per unit thrust (m), as in the plant.
        noise: sensor imperfections.
    """

    def __init__(
        self,
        am: AssemblyModel,
        drag_coefficient: float,
        noise: FtNoise | None = None,
    ) -> None:
        self.am = am
        self.n = am.n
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
        #: per drone: spatial inertia at B's origin (n, 6, 6), weight wrench per unit "down"
        #: (n, 6, 3), rotor wrench per unit thrust (n, 6, 4), all at B's origin in B axes
        self.inertia = np.ascontiguousarray(np.stack(inertia_b))
        self.gravity = np.ascontiguousarray(np.stack(gravity_b))
        self.rotor = np.ascontiguousarray(np.stack(rotor_b))
        #: mount points in B (n, 3), force transports B origin -> mount (n, 6, 6), sensor axes
        self.p_mount = np.ascontiguousarray(
            np.stack([fr.jMs.translation for fr in am.drone_frames])
        )
        self.to_mount = np.stack(to_mount)
        self.R_body_sensor = np.ascontiguousarray(
            np.stack([fr.jMs.rotation for fr in am.drone_frames])
        )
        self.noise = noise or FtNoise()
        #: noise standard deviation and bias of every sensor, sensor axes, shape (6,)
        self.std = np.array([self.noise.force_std] * 3 + [self.noise.torque_std] * 3)
        self.bias = np.concatenate([self.noise.force_bias, self.noise.torque_bias])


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


@njit(cache=True, fastmath=False)
def measure_readings(
    F_body: np.ndarray,  # (n, 6) true contact wrenches at the mounts, B axes
    F_world: np.ndarray,  # (n, 6) the same in world axes
    R: np.ndarray,  # (3, 3) R_world_body
    R_body_sensor: np.ndarray,  # (n, 3, 3) sensor axes in B
    noisy: bool,  # add noise and bias
    noise: np.ndarray,  # (n, 6) this step's standard normal draws
    std: np.ndarray,  # (n, 6) noise standard deviation, sensor axes
    bias: np.ndarray,  # (n, 6) bias, sensor axes
    dropout: np.ndarray,  # (n,) 1: the sensor reports NaN
    delay: bool,  # readings arrive one control step late
    previous: np.ndarray,  # (n, 6) state: the previous step's readings
    started: np.ndarray,  # (1,) state: 1 once a previous reading exists
    out: np.ndarray,  # (n, 6) out: the readings, world axes at the mounts
) -> None:
    """What the F/T sensors report: ``F + R_BS (std * noise + bias)``, to world, maybe late."""
    n = F_body.shape[0]
    if noisy:
        e = np.empty(6)
        rd = np.empty(6)
        for i in range(n):
            for k in range(6):
                e[k] = noise[i, k] * std[i, k] + bias[i, k]
            for r in range(3):
                rd[r] = F_body[i, r] + (
                    R_body_sensor[i, r, 0] * e[0]
                    + R_body_sensor[i, r, 1] * e[1]
                    + R_body_sensor[i, r, 2] * e[2]
                )
                rd[3 + r] = F_body[i, 3 + r] + (
                    R_body_sensor[i, r, 0] * e[3]
                    + R_body_sensor[i, r, 1] * e[4]
                    + R_body_sensor[i, r, 2] * e[5]
                )
            for r in range(3):
                out[i, r] = R[r, 0] * rd[0] + R[r, 1] * rd[1] + R[r, 2] * rd[2]
                out[i, 3 + r] = R[r, 0] * rd[3] + R[r, 1] * rd[4] + R[r, 2] * rd[5]
    else:  # element loops, not ``out[:, :] = F_world`` (docs/performance.md, "Cold start")
        for i in range(n):
            for k in range(6):
                out[i, k] = F_world[i, k]
    for i in range(n):
        if dropout[i] != 0.0:
            for k in range(6):
                out[i, k] = np.nan
    if delay:
        if started[0] != 0.0:
            for i in range(n):
                for k in range(6):
                    x = previous[i, k]
                    previous[i, k] = out[i, k]
                    out[i, k] = x
        else:
            for i in range(n):
                for k in range(6):
                    previous[i, k] = out[i, k]
            started[0] = 1.0
