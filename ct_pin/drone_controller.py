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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ct_pin.config import ControllerConfig
from ct_pin.fuzzy import FuzzyRuleBase, FuzzySurface, mamdani_exact
from ct_pin.geometry import AssemblyGeometry
from ct_pin.mixer import mixer_matrix
from ct_pin.reference import Reference
from ct_pin.sensors import ObjectState
from ct_pin.spatial import FloatArray, cross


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
        fl_inputs: normalised FL inputs ``[pitch force, pitch torque, roll force, roll torque]``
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
        self.last_ft_valid = False

    def reset(self) -> None:
        """Zero the contact-error integrals and forget the last valid readings."""
        self.eta_F[:] = 0.0
        self.last_ft[:] = np.nan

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

        Args:
            state: broadcast object state.
            ref: broadcast reference (each drone computes the same).
            F_des_world: desired contact wrenches F_i^d, world axes at mounts, (n, 6).
            F_meas_world: each drone's own F/T reading, world axes at its mount, (n, 6).
            dt: control period (s).
        """
        # Fault tolerance: hold a drone's last valid reading when the new one is not finite.
        bad: npt.NDArray[np.bool_] = np.asarray(~np.isfinite(F_meas_world).all(axis=1))
        F_meas = F_meas_world
        if bad.any():
            F_meas = np.where(bad[:, None], self.last_ft, F_meas_world)
            # Before any valid reading exists, trust the desired wrench (zero error).
            F_meas = np.where(np.isfinite(F_meas), F_meas, F_des_world)
        self.last_ft = np.where(bad[:, None], self.last_ft, F_meas_world)

        R = state.R_world_body
        d_world = self.d_body @ R.T  # (n, 3)
        s_o = ref.s_o
        # W_i^T s_o = [s_lin + s_ang x d_i; s_ang]
        WTs = np.empty((self.n, 6))
        WTs[:, :3] = s_o[:3] + cross(s_o[3:], d_world)
        WTs[:, 3:] = s_o[3:]
        dF = F_des_world - F_meas
        self.eta_F += dF * dt
        s_i = WTs - self.Omega * dF - self.Psi * self.eta_F  # eq. 23
        u = F_des_world - self.K * s_i  # eq. 24

        # FL FT-FC, pitch and (mirrored) roll.
        xf_p = np.clip(u[:, 0] / self.force_scale, -1.0, 1.0)
        xt_p = np.clip(u[:, 4] / self.torque_scale[1], -1.0, 1.0)
        xf_r = np.clip(u[:, 1] / self.force_scale, -1.0, 1.0)
        xt_r = np.clip(-u[:, 3] / self.torque_scale[0], -1.0, 1.0)
        out = self.fl(np.concatenate([xf_p, xf_r]), np.concatenate([xt_p, xt_r]))
        theta_d = self.theta_max * out[: self.n]
        phi_d = -self.theta_max * out[self.n :]

        # Z axis, eq. 26, and the thrust law.
        rz = self.kpz * (u[:, 2] - self.m_o * self.g / self.n)
        phi, theta, psi = state.eta
        tilt = max(np.cos(phi) * np.cos(theta), 0.5)
        if self.cfg.thrust_law == "paper":
            collective = self.m_share * (self.g + rz)
        else:
            # The drone's own weight and inertia, then its contact-force demand passed 1:1.
            collective = (
                self.m_i * (self.g + ref.rddot_or[2])
                + F_des_world[:, 2]
                + self.m_share * self.kpz * (u[:, 2] - F_des_world[:, 2])
            )
        collective = collective / tilt

        # Attitude PD on the shared attitude, body axes; yaw torque demand fed forward.
        omega_b = R.T @ state.omega
        err = np.stack(
            [phi_d - phi, theta_d - theta, np.full(self.n, -((psi + np.pi) % (2 * np.pi) - np.pi))],
            axis=1,
        )
        torque_b = self.kp_att * err - self.kd_att * omega_b
        torque_b[:, 2] += (R.T @ np.array([0.0, 0.0, 1.0]))[2] * u[:, 5]
        torque_s = np.einsum("nji,nj->ni", self.R_body_sensor, torque_b)  # into sensor axes
        wrench_cmd = np.concatenate([collective[:, None], torque_s], axis=1)
        thrusts = np.einsum("nij,nj->ni", self.mixers, wrench_cmd)
        clipped = np.clip(thrusts, self.thrust_min, self.thrust_max)
        saturated = (
            (thrusts <= self.thrust_min + 1e-12) | (thrusts >= self.thrust_max - 1e-12)
        ).any(axis=1)
        return DroneOutputs(
            thrust_cmd=clipped,
            u=u,
            fl_inputs=np.stack([xf_p, xt_p, xf_r, xt_r], axis=1),
            attitude_des=np.stack([phi_d, theta_d], axis=1),
            rddot_z_des=rz,
            collective=collective,
            saturated=saturated,
            ft_held=bad,
        )
