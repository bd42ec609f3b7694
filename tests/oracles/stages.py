"""Numpy oracles of each stage of a control step (see the package docstring).

Each function or class takes the *parameters* of the package's parts (geometry, gains, static
matrices, which are not arithmetic of the step) and recomputes the step's arithmetic in numpy or
with Pinocchio's own algorithms (``pin.rnea``, ``pin.Motion.action``, ``pin.Quaternion``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import mamdani_exact
from ct_pin.control.reference import Reference, ReferenceModel
from ct_pin.model.urdf import payload_only_model
from ct_pin.plant.dynamics import Plant
from ct_pin.plant.sensors import FtSensors
from ct_pin.signals import ObjectState
from ct_pin.spatial import FloatArray, euler_zxy, skew


def object_state(q: FloatArray, v: FloatArray, t: float) -> ObjectState:
    """The broadcast state via Pinocchio's quaternion and ct_pin.spatial.euler_zxy."""
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    return ObjectState(
        t=t, r_o=np.array(q[:3]), eta=euler_zxy(R), R_world_body=R, rdot_o=R @ v[:3],
        omega=R @ v[3:],
    )  # fmt: skip


def true_wrenches(
    s: FtSensors, R: FloatArray, v: FloatArray, a: FloatArray, thrusts: FloatArray
) -> FloatArray:
    """Eq. 11-13 at each mount, B axes (n, 6): ``rotors + weight - (I a + v x* I v)``."""
    n = s.inertia.shape[0]
    I_stack = s.inertia.reshape(6 * n, 6)
    Ia = (I_stack @ a).reshape(n, 6)
    h = (I_stack @ v).reshape(n, 6)
    ne = Ia - h @ pin.Motion(v).action  # v x* h = -ad_v^T h
    rotor = np.einsum("nij,nj->ni", s.rotor, thrusts)
    grav = (s.gravity.reshape(6 * n, 3) @ (-R[2])).reshape(n, 6)
    return np.einsum("nij,nj->ni", s.to_mount, rotor + grav - ne)


def to_world(R: FloatArray, wrench_body: FloatArray) -> FloatArray:
    """Rotate B-axes wrenches (n, 6) into world axes."""
    return (wrench_body.reshape(-1, 3) @ R.T).reshape(wrench_body.shape)


def sensor_to_body(s: FtSensors, w_sensor: FloatArray) -> FloatArray:
    """Sensor-axes wrenches (n, 6) into B axes."""
    f = np.einsum("nij,nj->ni", s.R_body_sensor, w_sensor[:, :3])
    t = np.einsum("nij,nj->ni", s.R_body_sensor, w_sensor[:, 3:])
    return np.concatenate([f, t], axis=1)


def trajectory_numpy(
    pieces: FloatArray, t: float
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """The desired trajectory at t from its pieces, with ``numpy.polynomial`` (the package's
    evaluator is a compiled Horner loop with a bisection): ``(r_d, rdot_d, rddot_d, psi_d)``.

    The piece is the last that starts at or before t (``searchsorted``), its local time
    clipped to the piece (``ct_pin.control.trajectory``).
    """
    from numpy.polynomial import polynomial as P  # noqa: N812 - numpy's own idiom

    i = max(int(np.searchsorted(pieces[:, 0], t, side="right")) - 1, 0)
    tau = float(np.clip(t - pieces[i, 0], 0.0, pieces[i, 1]))
    coef = pieces[i, 2:].reshape(4, -1)
    x = np.array([P.polyval(tau, c) for c in coef])
    v = np.array([P.polyval(tau, P.polyder(c)) for c in coef])
    a = np.array([P.polyval(tau, P.polyder(c, 2)) for c in coef])
    return x[:3], v[:3], a[:3], float(x[3])


class OracleReference:
    """Eq. 14-19 in numpy, with its own integrator state.

    Eq. 14 with the desired trajectory: ``rddot_or = rddot_d + kp e_o + kd (rdot_d - rdot_o)``;
    ``lambda``: ``rdot_or = rdot_d + Lambda e_o`` (a fixed goal: ``rdot_d = rddot_d = 0``).
    """

    def __init__(self, model: ReferenceModel) -> None:
        p = model.params
        self.kp, self.kd, self.kp_eta, self.kd_eta, self.lam = (
            p[3 * k : 3 * k + 3] for k in range(5)
        )
        self.g = p[15]
        self.integral = model.integral
        self.inertia_inv_body = model.inertia_inv_body
        self.rdot_or = np.zeros(3)

    def update(
        self,
        state: ObjectState,
        r_goal: FloatArray,
        psi_goal: float,
        dt: float,
        rdot_goal: FloatArray | None = None,
        rddot_goal: FloatArray | None = None,
    ) -> Reference:
        v_d = np.zeros(3) if rdot_goal is None else np.asarray(rdot_goal)
        a_d = np.zeros(3) if rddot_goal is None else np.asarray(rddot_goal)
        e_o = r_goal - state.r_o
        rddot = self.kp * e_o + self.kd * (v_d - state.rdot_o) + a_d  # eq. 14
        if self.integral:
            self.rdot_or = self.rdot_or + rddot * dt
            rdot_or = self.rdot_or
        else:
            rdot_or = self.lam * e_o + v_d
        s, c = math.sin(psi_goal), math.cos(psi_goal)
        ax, ay = float(rddot[0]), float(rddot[1])
        eta_or = np.array([(ax * s - ay * c) / self.g, (ax * c + ay * s) / self.g, psi_goal])
        omega_or = np.zeros(3)
        R = state.R_world_body
        d_eta = eta_or - state.eta
        d_eta[2] = (d_eta[2] + math.pi) % (2 * math.pi) - math.pi
        torque = self.kp_eta * d_eta + self.kd_eta * (omega_or - state.omega)
        alpha = R @ (self.inertia_inv_body @ (torque @ R))  # I_world^-1 = R I_body^-1 R^T
        s_o = np.concatenate([state.rdot_o - rdot_or, state.omega - omega_or])  # eq. 19
        return Reference(rddot, rdot_or.copy(), eta_or, alpha, omega_or, s_o, e_o)


def object_wrench_rnea(
    inertia: pin.Inertia, gravity: pin.Motion, q: FloatArray, R: FloatArray, ref: Reference
) -> FloatArray:
    """Eq. 20 with ``pin.rnea`` on a payload-only model, moved to the CG, world axes (6,)."""
    model = payload_only_model(inertia, gravity)
    data = model.createData()
    v_ref = (np.stack((ref.rdot_or, ref.omega_or)) @ R).ravel()
    a_ref = (np.stack((ref.rddot_or, ref.alpha_or)) @ R).ravel()
    tau = pin.rnea(model, data, q, v_ref, a_ref)  # wrench at B origin, B axes
    f_b = tau[:3]
    m_cg_b = tau[3:] - np.cross(np.asarray(inertia.lever), f_b)
    return (np.stack((f_b, m_cg_b)) @ R.T).ravel()


class OracleDrones:
    """Every drone's reading processing and eq. 23-26, FL, attitude, mixer, in numpy.

    ``fl``: the FL evaluation, ``(x_force, x_torque) -> output``; default the exact Mamdani
    inference of the controllers' rule base (the package flies a bilinear lookup of its surface).
    """

    def __init__(
        self,
        c: DroneControllers,
        control_dt: float,
        fl: Callable[[FloatArray, FloatArray], FloatArray] | None = None,
    ) -> None:
        self.c = c
        n = self.n = c.n
        self.eta_F = np.zeros((n, 6))
        self.last_ft = np.full((n, 6), np.nan)
        self.filtered: FloatArray | None = None
        self.alpha = c.filter_gain(control_dt)
        self.fl = fl or (lambda a, b: mamdani_exact(c.rule_base, a, b))
        self.minus_hat_d = np.vstack([-skew(d) for d in c.d_body])  # (3n, 3)
        # each drone's mount tilt frame M: the rotation about e_z x a by the angle between
        # e_z and the thrust axis a = R_BS e_z, by Pinocchio's exponential map
        self.tilt = np.tile(np.eye(3), (n, 1, 1))
        for i in range(n):
            a = c.R_body_sensor[i][:, 2]
            axis = np.cross([0.0, 0.0, 1.0], a)
            if np.linalg.norm(axis) > 0:
                angle = math.atan2(np.linalg.norm(axis), a[2])
                self.tilt[i] = pin.exp3(axis / np.linalg.norm(axis) * angle)
        self.tilted = ~np.all(self.tilt == np.eye(3), axis=(1, 2))

    def readings(self, F_des: FloatArray, F_meas: FloatArray) -> tuple[FloatArray, np.ndarray]:
        bad = ~np.isfinite(F_meas).all(axis=1)
        used = np.where(bad[:, None], self.last_ft, F_meas)
        used = np.where(np.isfinite(used), used, F_des)
        self.last_ft = np.where(bad[:, None], self.last_ft, F_meas)
        if self.alpha:
            if self.filtered is None:
                self.filtered = used.copy()
            else:
                self.filtered = self.filtered + self.alpha * (used - self.filtered)
            used = self.filtered.copy()
        return used, bad

    def step(
        self, state: ObjectState, ref: Reference, F_des: FloatArray, F_used: FloatArray, dt: float
    ) -> dict[str, FloatArray]:
        c, n = self.c, self.n
        R, s_o = state.R_world_body, ref.s_o
        WTs = np.empty((n, 6))  # W_i^T s_o = [s_lin + s_ang x d_i; s_ang]
        WTs[:, :3] = s_o[:3] + (self.minus_hat_d @ (s_o[3:] @ R)).reshape(n, 3) @ R.T
        WTs[:, 3:] = s_o[3:]
        dF = F_des - F_used
        self.eta_F = self.eta_F + dF * dt
        u = F_des - c.K * (WTs - c.Omega * dF - c.Psi * self.eta_F)  # eq. 23-24
        rz = c.kpz * (u[:, 2] - c.z_offset)  # eq. 26
        if c.cfg.thrust_law == "paper":
            coll = c.m_share * (c.g + rz)
        else:
            f_dz = F_des[:, 2]
            coll = c.m_i * (c.g + ref.rddot_or[2]) + f_dz + c.m_share * c.kpz * (u[:, 2] - f_dz)
        # tilted mounts: the level-equivalent lateral demand. The planned rotor force (contact
        # force plus own weight) in payload axes, then in the tilt frame M; a level drone asked
        # its across-axis part and the vertical share a_z (along-axis part) of it, in world
        # axes, plus the lateral feedback u_f - F^d
        a_z = c.R_body_sensor[:, 2, 2]
        plan_world = F_des[:, :3] + np.outer(c.m_i * c.g, [0.0, 0.0, 1.0])
        plan_m = np.einsum("nji,nj->ni", self.tilt, plan_world @ R)
        level_eq = np.concatenate([plan_m[:, :2], (a_z * plan_m[:, 2])[:, None]], axis=1)
        lateral = (level_eq @ R.T)[:, :2] + u[:, :2] - F_des[:, :2]
        fl_u = u.copy()
        fl_u[:, :2] = np.where(self.tilted[:, None], lateral, u[:, :2])
        fl_feedback = c.cfg.fl_inputs == "feedback"
        if fl_feedback:
            # level mounts: the demand's component along the thrust axis R e_z read at the
            # nominal share m_o g / n (u with that component replaced, in world axes)
            axis_world = R[:, 2]
            at_share = u[:, :3] + np.outer(c.z_offset - u[:, :3] @ axis_world, axis_world)
            fl_u[:, :2] = np.where(self.tilted[:, None], lateral, at_share[:, :2])
            # the FL sees the torque feedback only; the plan goes to the PD's output
            fl_u[:, 3:5] -= F_des[:, 3:5]
        X = np.clip(fl_u[:, [0, 1, 4, 3]] * c.fl_scale, -1.0, 1.0)
        if c.cfg.type == "linear":
            pitch = np.clip(X[:, 0] + X[:, 2], -1, 1)
            roll = np.clip(X[:, 1] + X[:, 3], -1, 1)
        else:
            pitch = np.asarray(self.fl(X[:, 0], X[:, 2]))
            roll = np.asarray(self.fl(X[:, 1], X[:, 3]))
        att = np.stack([-c.theta_max * roll, c.theta_max * pitch], axis=1)
        phi, theta, psi = state.eta
        # the vertical demand over the thrust axis's vertical component (R a)_z (level:
        # cos phi cos theta), floored at half the mount's own a_z
        axis_z = (c.R_body_sensor[:, :, 2] @ R.T)[:, 2]
        level_tilt = max(math.cos(phi) * math.cos(theta), 0.5)
        coll = coll / np.where(self.tilted, np.maximum(axis_z, 0.5 * a_z), level_tilt)
        err = np.zeros((n, 3))
        err[:, 0] = att[:, 0] - phi
        err[:, 1] = att[:, 1] - theta
        err[:, 2] = -((psi + math.pi) % (2 * math.pi) - math.pi)
        torque_b = c.kp_att * err - c.kd_att * (state.omega @ R)
        torque_b[:, 2] += R[2, 2] * u[:, 5]
        if fl_feedback:
            torque_b[:, :2] += (F_des[:, 3:] @ R)[:, :2]
        torque_s = np.einsum("nji,nj->ni", c.R_body_sensor, torque_b)
        wc = np.concatenate([coll[:, None], torque_s], axis=1)
        thrust = np.einsum("nij,nj->ni", c.mixers, wc)
        sat = ((thrust <= c.thrust_min + 1e-12) | (thrust >= c.thrust_max - 1e-12)).any(axis=1)
        return {
            "thrust": np.clip(thrust, c.thrust_min, c.thrust_max), "u": u, "fl_inputs": X,
            "attitude_des": att, "rddot_z_des": rz, "collective": coll, "saturated": sat,
        }  # fmt: skip


class OraclePlant:
    """RKMK4 and semi-implicit Euler in numpy around ``pin.aba``, with motors and faults."""

    def __init__(self, plant: Plant, q: FloatArray, v: FloatArray) -> None:
        self.model, self.data = plant.model, plant.am.model.createData()
        self.B = plant.B_joint
        self.dt, self.integrator = plant.dt, plant.integrator
        self.tmin, self.tmax = plant.motors.bounds  # each rotor's own, (n, 4) each
        self.lag = float(plant.motors.params[0])
        n = plant.n
        self.q, self.v, self.t = q.copy(), v.copy(), 0.0
        self.motor = np.zeros((n, 4))
        self.actual = np.zeros((n, 4))
        self.effectiveness = np.ones((n, 4))
        self.stuck = np.full((n, 4), np.nan)

    def apply_command(self, cmd: FloatArray) -> None:
        c = np.clip(cmd, self.tmin, self.tmax)
        self.motor = self.motor + self.lag * (c - self.motor) if self.lag else c
        self.actual = np.where(np.isnan(self.stuck), self.motor * self.effectiveness, self.stuck)

    def acceleration(self, q: FloatArray, v: FloatArray) -> FloatArray:
        fext = pin.StdVec_Force()
        fext.append(pin.Force.Zero())
        fext.append(pin.Force(self.B @ self.actual.reshape(-1)))
        return np.asarray(pin.aba(self.model, self.data, q, v, np.zeros(6), fext))

    def step(self) -> None:
        model, q, v, h = self.model, self.q, self.v, self.dt
        acc = self.acceleration
        if self.integrator == "euler":
            self.v = v + h * acc(q, v)
            self.q = pin.integrate(model, q, self.v * h)
        else:  # RKMK4 with dexp^-1 truncated after the bracket term
            Motion = pin.Motion
            k1 = acc(q, v)
            th = (0.5 * h) * v
            v2 = v + (0.5 * h) * k1
            k2 = acc(pin.integrate(model, q, th), v2)
            d2 = v2 + 0.5 * (Motion(th).action @ v2)
            th = (0.5 * h) * d2
            v3 = v + (0.5 * h) * k2
            k3 = acc(pin.integrate(model, q, th), v3)
            d3 = v3 + 0.5 * (Motion(th).action @ v3)
            th = h * d3
            v4 = v + h * k3
            k4 = acc(pin.integrate(model, q, th), v4)
            d4 = v4 + 0.5 * (Motion(th).action @ v4)
            self.q = pin.integrate(model, q, (h / 6.0) * (v + 2.0 * (d2 + d3) + d4))
            self.v = v + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        self.t += h
