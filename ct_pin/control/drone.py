"""Per-drone controllers, eq. 23-26 and section 5.4, vectorised across drones.

Decentralisation: row i of every array here belongs to drone i, and every operation is
row-wise: drone i's output depends only on the broadcast object state and reference, its own
desired wrench (which every drone can compute from shared data) and its own F/T reading. No
operation mixes rows; ``tests/test_drone_controller.py`` checks that changing one drone's F/T
reading leaves every other drone's command unchanged.

Per drone, one control step:

1. ``dF = F^d - F`` (contact-wrench error), ``eta_F += dF dt`` (its integral).
2. ``s_i = W_i^T s_o - Omega dF - Psi eta_F`` (eq. 23), ``u_i = F^d - K s_i`` (eq. 24).
3. FL FT-FC: pitch ``theta^d = theta_max FL(u_fx / f_s, u_tau_theta / t_s)``; roll is mirrored so a
   +y demand meets the quadrant a +x demand meets in pitch:
   ``phi^d = -theta_max FL(u_fy / f_s, -u_tau_phi / t_s)``.
4. Z axis (eq. 26): ``rddot_z^d = k_pz (u_fz - m_o g / n)``; thrust law ``paper``:
   ``T = (m_i + m_o/n)(g + rddot_z^d)``; ``feedforward``:
   ``T = m_i (g + rddot_or,z) + F_iz^d + (m_i + m_o/n) k_pz (u_fz - F_iz^d)``;
   both divided by ``cos(phi) cos(theta)``.
5. Attitude PD on the shared attitude (desired yaw 0) -> body torques; mixer -> 4 rotor thrusts,
   clipped to the rotor limits.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ct_pin.config.scenario import ControllerConfig
from ct_pin.control.fuzzy import FuzzyRuleBase, FuzzySurface, _surface, mamdani_exact
from ct_pin.control.reference import Reference
from ct_pin.jit import njit
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.mixer import mixer_matrix
from ct_pin.signals import ObjectState
from ct_pin.spatial import FloatArray, skew


@functools.lru_cache(maxsize=8)
def fuzzy_surface(rule_base: FuzzyRuleBase, n_grid: int) -> FuzzySurface:
    """The precomputed control surface of a rule base (cached: building it takes ~1 s)."""
    return FuzzySurface(rule_base, n_grid=n_grid)


@dataclass(frozen=True)
class DroneOutputs:
    """What the drones command at one control step (row i = drone i).

    Attributes:
        thrust_cmd: rotor thrust commands after clipping (N), shape (n, 4).
        u: eq. 24 inputs ``[u_fx u_fy u_fz u_tau_phi u_tau_theta u_tau_psi]``, world axes, (n, 6).
        fl_inputs: normalised FL inputs ``[pitch force, roll force, pitch torque, roll torque]``
            after saturation to the universe, shape (n, 4).
        attitude_des: ``[phi^d, theta^d]`` (rad), shape (n, 2).
        rddot_z_des: eq. 26 desired vertical acceleration (m/s^2), shape (n,).
        collective: collective thrust (N), shape (n,).
        saturated: any rotor of the drone at a bound, shape (n,), bool.
        ft_held: the drone's F/T reading was not finite and the last valid one was used,
            shape (n,), bool.
    """

    thrust_cmd: FloatArray
    u: FloatArray
    fl_inputs: FloatArray
    attitude_des: FloatArray
    rddot_z_des: FloatArray
    collective: FloatArray
    saturated: npt.NDArray[np.bool_]
    ft_held: npt.NDArray[np.bool_]


class DroneControllers:
    """The n decentralised drone controllers (state: contact-error integrals, last valid F/T).

    Args:
        geometry: static knowledge every drone has (geometry, masses, n).
        cfg: controller configuration.
        rule_base: the FL rule base (Table 1 by default).
        thrust_min, thrust_max: rotor limits (N).
        drag_coefficient: rotor drag per unit thrust (m), for the mixer.
    """

    def __init__(
        self,
        geometry: AssemblyGeometry,
        cfg: ControllerConfig,
        rule_base: FuzzyRuleBase,
        thrust_min: float,
        thrust_max: float,
        drag_coefficient: float,
        payload_mass_belief: float | None = None,
    ) -> None:
        self.n = geometry.n
        self.cfg = cfg
        g = geometry.gravity
        self.g = g
        gains = cfg.gains
        self.K = np.asarray(gains.K)
        self.Omega = np.asarray(gains.Omega)
        self.Psi = np.asarray(gains.Psi)
        self.kpz = gains.kpz
        self.m_o = geometry.payload_mass if payload_mass_belief is None else payload_mass_belief
        self.m_i = geometry.drone_masses
        self.m_share = self.m_i + self.m_o / self.n
        self.d_body = geometry.d_body_cg_mounts  # (n, 3)
        self.R_body_sensor = np.stack([d.R_body_sensor for d in geometry.drones])
        self.mixers = np.stack([mixer_matrix(d, drag_coefficient) for d in geometry.drones])
        self.thrust_min, self.thrust_max = thrust_min, thrust_max
        fz = cfg.fuzzy
        self.theta_max = np.deg2rad(fz.theta_max_deg)
        self.kp_att = np.asarray(cfg.attitude.kp)
        self.kd_att = np.asarray(cfg.attitude.kd)
        self.force_scale = fz.force_scale or (self.m_o / self.n) * g * self.theta_max
        # Torque scale per axis (roll, pitch): kp_att theta_max, so u_tau passes through the
        # FL's identity-like Z column and the PD returns u_tau as torque at zero angle error.
        self.torque_scale = (
            np.full(2, fz.torque_scale) if fz.torque_scale else self.kp_att[:2] * self.theta_max
        )
        self.rule_base = rule_base
        self._fl: Callable[[FloatArray, FloatArray], FloatArray]
        if cfg.type == "fuzzy":
            if fz.evaluation == "surface":
                self._fl = fuzzy_surface(rule_base, fz.grid)
            else:
                self._fl = lambda a, b: mamdani_exact(rule_base, a, b)
        self.eta_F = np.zeros((self.n, 6))
        self.last_ft = np.full((self.n, 6), np.nan)
        # Precomputed for the hot path (all row-wise).
        self._K_Omega = self.K * self.Omega
        self._K_Psi = self.K * self.Psi
        # s_ang x (R d_i) = R (s_ang_B x d_i) = R (-hat(d_i)) s_ang_B, stacked over drones.
        self._minus_hat_d = np.vstack([-skew(d) for d in self.d_body])  # (3n, 3)
        # FL inputs [pitch force, roll force, pitch torque, roll torque] from u's columns.
        self._fl_cols = np.array([0, 1, 4, 3])
        self._fl_scale = np.array(
            [
                1.0 / self.force_scale,
                1.0 / self.force_scale,
                1.0 / self.torque_scale[1],
                -1.0 / self.torque_scale[0],
            ]
        )
        self._att_sign = np.array([-self.theta_max, self.theta_max])
        self._z_offset = self.m_o * self.g / self.n
        self._sensor_aligned = bool(np.allclose(self.R_body_sensor, np.eye(3)))
        self._no_fault = np.zeros(self.n, dtype=bool)
        self._ft_alpha = 0.0  # set by set_control_period when a filter is configured
        self._ft_filtered: FloatArray | None = None
        self._wrench_cmd = np.zeros((self.n, 4))
        self._err = np.zeros((self.n, 3))
        self._thrust_mid = 0.5 * (thrust_min + thrust_max)
        self._thrust_half = 0.5 * (thrust_max - thrust_min) - 1e-12
        # The compiled kernel: surface lookup (or the linear map) plus everything above.
        self._use_kernel = (
            True
            and cfg.implementation == "compiled"
            and (cfg.type == "linear" or fz.evaluation == "surface")
        )
        if cfg.type == "fuzzy" and fz.evaluation == "surface":
            surf = fuzzy_surface(rule_base, fz.grid)
            self._surface_values = np.ascontiguousarray(surf.values)
            lo, hi = rule_base.input_universe
            self._surface_range = np.array([lo, hi, (fz.grid - 1) / (hi - lo)])
        else:
            self._surface_values = np.zeros((2, 2))
            self._surface_range = np.array([-1.0, 1.0, 0.5])
        self._gains = np.concatenate(
            [
                self.K,
                self._K_Omega,
                self._K_Psi,
                self._fl_scale,
                [self.theta_max, self.kpz, self._z_offset, self.g, thrust_min, thrust_max],
                self.kp_att,
                self.kd_att,
            ]
        )

    def set_control_period(self, dt: float) -> None:
        """Fix the control period (s), which sets the F/T filter's gain."""
        tau = self.cfg.ft_filter_time_constant
        self._ft_alpha = 1.0 - math.exp(-dt / tau) if tau > 0 else 0.0

    def reset(self) -> None:
        """Zero the contact-error integrals and forget the last valid readings."""
        self.eta_F[:] = 0.0
        self.last_ft[:] = np.nan
        self._ft_filtered = None

    def fl(self, x_force: FloatArray, x_torque: FloatArray) -> FloatArray:
        """The FL FT-FC (or the linear baseline) on normalised inputs; output in [-1, 1]."""
        if self.cfg.type == "linear":
            return np.clip(np.clip(x_force, -1, 1) + np.clip(x_torque, -1, 1), -1.0, 1.0)
        return np.asarray(self._fl(x_force, x_torque))

    def step(
        self,
        state: ObjectState,
        ref: Reference,
        F_des_world: FloatArray,
        F_meas_world: FloatArray,
        dt: float,
    ) -> DroneOutputs:
        """One control step of every drone (row-wise; see the module docstring).

        Uses the compiled kernel (:mod:`ct_pin.kernels`) when it applies, else
        :meth:`step_reference`. Arguments and result as for :meth:`step_reference`.
        """
        if not self._use_kernel:
            return self.step_reference(state, ref, F_des_world, F_meas_world, dt)
        F_meas, bad = self._filter_readings(F_des_world, F_meas_world)
        n = self.n
        out = DroneOutputs(
            thrust_cmd=np.empty((n, 4)),
            u=np.empty((n, 6)),
            fl_inputs=np.empty((n, 4)),
            attitude_des=np.empty((n, 2)),
            rddot_z_des=np.empty(n),
            collective=np.empty(n),
            saturated=np.empty(n, dtype=np.bool_),
            ft_held=bad,
        )
        drone_step(
            F_des_world, F_meas, self.eta_F, ref.s_o, state.R_world_body, state.eta,
            state.omega, float(ref.rddot_or[2]), dt, self.d_body, self.R_body_sensor,
            self.mixers, self.m_i, self.m_share, self._gains, self._surface_values,
            self._surface_range, self.cfg.type == "linear", self.cfg.thrust_law == "feedforward",
            out.thrust_cmd, out.u, out.fl_inputs, out.attitude_des, out.rddot_z_des,
            out.collective, out.saturated,
        )  # fmt: skip
        return out

    def _filter_readings(
        self, F_des_world: FloatArray, F_meas_world: FloatArray
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Each drone's own processing of its reading (row-wise).

        A non-finite reading is replaced by the drone's last valid one; then the optional
        first-order low-pass filter (``ft_filter_time_constant``).
        """
        if math.isfinite(float(F_meas_world.sum())):
            self.last_ft = F_meas_world
            F_meas, bad = F_meas_world, self._no_fault
        else:
            bad = np.asarray(~np.isfinite(F_meas_world).all(axis=1))
            F_meas = np.where(bad[:, None], self.last_ft, F_meas_world)
            # Before any valid reading exists, trust the desired wrench (zero error).
            F_meas = np.where(np.isfinite(F_meas), F_meas, F_des_world)
            self.last_ft = np.where(bad[:, None], self.last_ft, F_meas_world)
        if self._ft_alpha:
            if self._ft_filtered is None:
                self._ft_filtered = F_meas.copy()
            else:
                self._ft_filtered += self._ft_alpha * (F_meas - self._ft_filtered)
            return self._ft_filtered, bad
        return F_meas, bad

    def step_reference(
        self,
        state: ObjectState,
        ref: Reference,
        F_des_world: FloatArray,
        F_meas_world: FloatArray,
        dt: float,
    ) -> DroneOutputs:
        """One control step of every drone in numpy (the reference path; row-wise).

        Args:
            state: broadcast object state.
            ref: broadcast reference (each drone computes the same).
            F_des_world: desired contact wrenches F_i^d, world axes at mounts, (n, 6).
            F_meas_world: each drone's own F/T reading, world axes at its mount, (n, 6).
            dt: control period (s).
        """
        F_meas, bad = self._filter_readings(F_des_world, F_meas_world)

        R = state.R_world_body
        s_o = ref.s_o
        n = self.n
        # W_i^T s_o = [s_lin + s_ang x d_i; s_ang] (eq. 23's first term)
        WTs = np.empty((n, 6))
        WTs[:, :3] = s_o[:3] + (self._minus_hat_d @ (s_o[3:] @ R)).reshape(n, 3) @ R.T
        WTs[:, 3:] = s_o[3:]
        dF = F_des_world - F_meas
        self.eta_F += dF * dt
        # u = F^d - K s_i with s_i = W_i^T s_o - Omega dF - Psi eta_F   (eq. 23-24)
        u = F_des_world - self.K * WTs + self._K_Omega * dF + self._K_Psi * self.eta_F

        # FL FT-FC: pitch from (u_fx, u_tau_theta); roll mirrored from (u_fy, -u_tau_phi).
        # (np.minimum/np.maximum: np.clip costs a few microseconds more on small arrays)
        X = np.minimum(np.maximum(u.take(self._fl_cols, axis=1) * self._fl_scale, -1.0), 1.0)
        out = self.fl(X[:, :2].T.ravel(), X[:, 2:].T.ravel())  # [pitch (n); roll (n)]
        att_des = out.reshape(2, n)[::-1].T * self._att_sign  # [phi^d, theta^d]

        # Z axis, eq. 26, and the thrust law.
        u_fz = u[:, 2]
        rz = self.kpz * (u_fz - self._z_offset)
        phi, theta, psi = state.eta
        tilt = max(math.cos(phi) * math.cos(theta), 0.5)
        if self.cfg.thrust_law == "paper":
            collective = self.m_share * (self.g + rz)
        else:
            # The drone's own weight and inertia, then its contact-force demand passed 1:1.
            f_dz = F_des_world[:, 2]
            collective = (
                self.m_i * (self.g + ref.rddot_or[2])
                + f_dz
                + (self.m_share * self.kpz) * (u_fz - f_dz)
            )
        collective = collective / tilt

        # Attitude PD on the shared attitude, body axes; yaw torque demand fed forward.
        err = self._err
        err[:, :2] = att_des
        err[:, 0] -= phi
        err[:, 1] -= theta
        err[:, 2] = -((psi + math.pi) % (2 * math.pi) - math.pi)
        torque_b = self.kp_att * err - self.kd_att * (state.omega @ R)
        torque_b[:, 2] += R[2, 2] * u[:, 5]
        wrench_cmd = self._wrench_cmd
        wrench_cmd[:, 0] = collective
        if self._sensor_aligned:
            wrench_cmd[:, 1:] = torque_b
        else:
            wrench_cmd[:, 1:] = np.einsum("nji,nj->ni", self.R_body_sensor, torque_b)
        thrusts = np.matmul(self.mixers, wrench_cmd[:, :, None])[:, :, 0]
        clipped = np.minimum(np.maximum(thrusts, self.thrust_min), self.thrust_max)
        saturated = (np.abs(thrusts - self._thrust_mid) >= self._thrust_half).any(axis=1)
        return DroneOutputs(
            thrust_cmd=clipped,
            u=u,
            fl_inputs=X,
            attitude_des=att_des,
            rddot_z_des=rz,
            collective=collective,
            saturated=saturated,
            ft_held=bad,
        )


@njit(cache=True, fastmath=False)
def drone_step(
    F_des: np.ndarray,  # (n, 6) desired contact wrenches, world axes
    F_meas: np.ndarray,  # (n, 6) own F/T readings (already fault-filtered), world axes
    eta_F: np.ndarray,  # (n, 6) contact-error integrals, updated in place
    s_o: np.ndarray,  # (6,) broadcast velocity error
    R: np.ndarray,  # (3, 3) broadcast attitude
    eta: np.ndarray,  # (3,) broadcast [phi, theta, psi]
    omega: np.ndarray,  # (3,) broadcast angular velocity, world
    rddot_or_z: float,  # broadcast reference vertical acceleration
    dt: float,
    d_body: np.ndarray,  # (n, 3) static: CG -> mount, payload axes
    R_body_sensor: np.ndarray,  # (n, 3, 3) static
    mixers: np.ndarray,  # (n, 4, 4) static
    m_i: np.ndarray,  # (n,) static drone masses
    m_share: np.ndarray,  # (n,) static m_i + m_o / n
    gains: np.ndarray,  # (27,) see pack_gains
    surface: np.ndarray,  # (m, m) FL surface values [torque, force]
    surface_range: np.ndarray,  # (3,) lo, hi, inv_h
    linear: bool,
    feedforward: bool,
    thrust_out: np.ndarray,  # (n, 4)
    u_out: np.ndarray,  # (n, 6)
    fl_in_out: np.ndarray,  # (n, 4)
    att_out: np.ndarray,  # (n, 2)
    rz_out: np.ndarray,  # (n,)
    coll_out: np.ndarray,  # (n,)
    sat_out: np.ndarray,  # (n,) bool
) -> None:
    """All drones' eq. 23-26, FL FT-FC, attitude PD and mixer (row i = drone i)."""
    n = F_des.shape[0]
    K = gains[0:6]
    KO = gains[6:12]
    KP = gains[12:18]
    fs_p, fs_r, ts_p, ts_r = gains[18], gains[19], gains[20], gains[21]
    theta_max, kpz, z_off, g = gains[22], gains[23], gains[24], gains[25]
    tmin, tmax = gains[26], gains[27]
    kp_att = gains[28:31]
    kd_att = gains[31:34]
    lo, hi, inv_h = surface_range[0], surface_range[1], surface_range[2]
    phi, theta, psi = eta[0], eta[1], eta[2]
    # shared quantities: s_ang in body axes, body rates, tilt compensation, yaw error
    wb0 = s_o[3] * R[0, 0] + s_o[4] * R[1, 0] + s_o[5] * R[2, 0]
    wb1 = s_o[3] * R[0, 1] + s_o[4] * R[1, 1] + s_o[5] * R[2, 1]
    wb2 = s_o[3] * R[0, 2] + s_o[4] * R[1, 2] + s_o[5] * R[2, 2]
    ob0 = omega[0] * R[0, 0] + omega[1] * R[1, 0] + omega[2] * R[2, 0]
    ob1 = omega[0] * R[0, 1] + omega[1] * R[1, 1] + omega[2] * R[2, 1]
    ob2 = omega[0] * R[0, 2] + omega[1] * R[1, 2] + omega[2] * R[2, 2]
    tilt = math.cos(phi) * math.cos(theta)
    if tilt < 0.5:
        tilt = 0.5
    yaw_err = -((psi + math.pi) % (2.0 * math.pi) - math.pi)
    u = np.empty(6)
    WTs = np.empty(6)
    cb = np.empty(3)
    torque = np.empty(3)
    wc = np.empty(4)
    for i in range(n):
        # --- W_i^T s_o = [s_lin + s_ang x d_i; s_ang]: (s_ang_B x d_B) rotated to world
        d0, d1, d2 = d_body[i, 0], d_body[i, 1], d_body[i, 2]
        cb[0] = wb1 * d2 - wb2 * d1
        cb[1] = wb2 * d0 - wb0 * d2
        cb[2] = wb0 * d1 - wb1 * d0
        for r in range(3):
            WTs[r] = s_o[r] + R[r, 0] * cb[0] + R[r, 1] * cb[1] + R[r, 2] * cb[2]
            WTs[3 + r] = s_o[3 + r]
        # --- eq. 23-24
        for k in range(6):
            dF = F_des[i, k] - F_meas[i, k]
            eta_F[i, k] += dF * dt
            u[k] = F_des[i, k] - K[k] * WTs[k] + KO[k] * dF + KP[k] * eta_F[i, k]
            u_out[i, k] = u[k]
        # --- FL FT-FC (pitch; roll mirrored)
        x = (u[0] * fs_p, u[1] * fs_r, u[4] * ts_p, u[3] * ts_r)
        for k in range(4):
            v = x[k]
            fl_in_out[i, k] = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
        if linear:
            op = fl_in_out[i, 0] + fl_in_out[i, 2]
            orr = fl_in_out[i, 1] + fl_in_out[i, 3]
            op = -1.0 if op < -1.0 else (1.0 if op > 1.0 else op)
            orr = -1.0 if orr < -1.0 else (1.0 if orr > 1.0 else orr)
        else:
            op = _surface(surface, lo, hi, inv_h, fl_in_out[i, 0], fl_in_out[i, 2])
            orr = _surface(surface, lo, hi, inv_h, fl_in_out[i, 1], fl_in_out[i, 3])
        phi_d = -theta_max * orr
        theta_d = theta_max * op
        att_out[i, 0] = phi_d
        att_out[i, 1] = theta_d
        # --- eq. 26 and the thrust law
        rz = kpz * (u[2] - z_off)
        rz_out[i] = rz
        if feedforward:
            fdz = F_des[i, 2]
            coll = m_i[i] * (g + rddot_or_z) + fdz + (m_share[i] * kpz) * (u[2] - fdz)
        else:
            coll = m_share[i] * (g + rz)
        coll /= tilt
        coll_out[i] = coll
        # --- attitude PD (body axes), yaw demand fed forward, into sensor axes, mixer
        torque[0] = kp_att[0] * (phi_d - phi) - kd_att[0] * ob0
        torque[1] = kp_att[1] * (theta_d - theta) - kd_att[1] * ob1
        torque[2] = kp_att[2] * yaw_err - kd_att[2] * ob2 + R[2, 2] * u[5]
        wc[0] = coll
        for r in range(3):
            wc[1 + r] = (
                R_body_sensor[i, 0, r] * torque[0]
                + R_body_sensor[i, 1, r] * torque[1]
                + R_body_sensor[i, 2, r] * torque[2]
            )
        sat = False
        for k in range(4):
            t = (
                mixers[i, k, 0] * wc[0]
                + mixers[i, k, 1] * wc[1]
                + mixers[i, k, 2] * wc[2]
                + mixers[i, k, 3] * wc[3]
            )
            if t <= tmin + 1e-12:
                sat = True
                t = max(t, tmin)
            elif t >= tmax - 1e-12:
                sat = True
                t = min(t, tmax)
            thrust_out[i, k] = t
        sat_out[i] = sat
