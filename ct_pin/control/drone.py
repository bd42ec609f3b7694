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
   ``phi^d = -theta_max FL(u_fy / f_s, -u_tau_phi / t_s)``, u in world axes. With
   ``controller.fl_inputs: feedback`` the torque inputs are ``u_tau - F_tau^d`` (the feedback
   only) and a level drone's demand along its thrust axis is read at the nominal share
   ``m_o g / n``.
4. Z axis (eq. 26): ``rddot_z^d = k_pz (u_fz - m_o g / n)``; thrust law ``paper``:
   ``T = (m_i + m_o/n)(g + rddot_z^d)``; ``feedforward``:
   ``T = m_i (g + rddot_or,z) + F_iz^d + (m_i + m_o/n) k_pz (u_fz - F_iz^d)``;
   both divided by ``cos(phi) cos(theta)``.
5. Attitude PD on the shared attitude (desired yaw 0) -> body torques (with ``fl_inputs:
   feedback`` plus the planned roll and pitch torques ``R^T F_tau^d``); with ``attitude_torque:
   couple`` the roll and pitch torques beyond the planned ones become a collective change (the
   drone's part of a couple across the payload, ``couple_distribution``); mixer -> 4 rotor
   thrusts, clipped to the drone's own rotor limits.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import numpy.typing as npt

from ct_pin.config.scenario import ControllerConfig
from ct_pin.control.fuzzy import FuzzyRuleBase, FuzzySurface, surface_lookup
from ct_pin.control.gains import (
    G_FORCE_SCALE,
    G_K,
    G_KD_ATT,
    G_KP_ATT,
    G_KPZ,
    G_OMEGA,
    G_PSI,
    G_TORQUE_SCALE,
    ControllerGains,
    DroneBodies,
    controller_gains,
)
from ct_pin.jit import njit, register_jitable
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.mixer import couple_distribution, mixer_matrix, rotor_thrust_bounds
from ct_pin.spatial import FloatArray


@functools.lru_cache(maxsize=8)
def fuzzy_surface(rule_base: FuzzyRuleBase, n_grid: int) -> FuzzySurface:
    """The precomputed control surface of a rule base (cached: building one: 0.5-0.7 s)."""
    return FuzzySurface(rule_base, n_grid=n_grid)


@dataclasses.dataclass(frozen=True)
class PayloadParameters:
    """The drone controllers' parameters that follow the believed payload's mass and CG.

    What :class:`DroneControllers` computes from the belief, and all that the estimator
    feedback (``ct_pin/sim/estimation.py``) recomputes when the belief changes.

    Attributes:
        gain_set: the gains for the believed payload
            (:func:`~ct_pin.control.gains.controller_gains`).
        m_share: ``m_i + m_o / n`` per drone (kg), (n,).
        d_body: the vectors from the believed CG to each mount, B axes (m), (n, 3).
        theta_max: the FL's largest tilt (rad).
        force_scale: the FL force input scale (N); automatic: ``(m_o / n) g theta_max``.
        torque_scale: the FL torque input scale per axis (roll, pitch) (N m), (2,);
            automatic: ``kp_att theta_max``.
        z_offset: eq. 26's ``m_o g / n`` (N).
        fl_scale: the FL inputs' scales, ``[1/f_s, 1/f_s, 1/t_s,pitch, -1/t_s,roll]``, (4,).
        gains: the kernel's gain vector (32,) (see :func:`drone_step`).
    """

    gain_set: ControllerGains
    m_share: FloatArray
    d_body: FloatArray
    theta_max: float
    force_scale: float
    torque_scale: FloatArray
    z_offset: float
    fl_scale: FloatArray
    gains: FloatArray


def payload_parameters(
    geometry: AssemblyGeometry,
    cfg: ControllerConfig,
    written: ControllerGains | None = None,
    drones: DroneBodies | None = None,
) -> PayloadParameters:
    """The controllers' parameters for the payload ``geometry`` believes in.

    Args:
        geometry: the believed assembly (payload mass in kg, CG in B in m, drones).
        cfg: the controller configuration.
        written: ``ControllerGains.from_config(cfg)`` when the caller keeps it (saves its
            rebuild on every change of the belief).
        drones: :func:`~ct_pin.control.gains.drone_bodies` of ``geometry``, likewise.
    """
    gains = controller_gains(cfg, geometry, written, drones)
    theta_max = float(np.deg2rad(cfg.fuzzy.theta_max_deg))
    vector, scales = np.empty(GAIN_VECTOR_SIZE), np.empty(3)
    gain_vector_into(
        gains.packed(), float(geometry.payload_mass), geometry.n, float(geometry.gravity),
        theta_max, vector, scales,
    )  # fmt: skip
    return PayloadParameters(
        gain_set=gains, m_share=geometry.drone_masses + geometry.payload_mass / geometry.n,
        d_body=geometry.d_body_cg_mounts, theta_max=theta_max, force_scale=float(scales[0]),
        torque_scale=scales[1:].copy(), z_offset=float(vector[24]), fl_scale=vector[18:22].copy(),
        gains=vector,
    )  # fmt: skip


#: Length of the drone kernel's gain vector (:func:`gain_vector_into`).
GAIN_VECTOR_SIZE = 32


@register_jitable
def gain_vector_into(
    gains: np.ndarray,  # (43,) the gains for the believed payload, packed (GAIN_PACK)
    payload_mass: float,  # m_o (kg)
    n: int,  # drones
    gravity: float,  # g (m/s^2)
    theta_max: float,  # the FL's largest tilt (rad)
    vector: np.ndarray,  # (32,) out: the kernel's gain vector (see :func:`drone_step`)
    scales: np.ndarray,  # (3,) out: the FL force scale (N), torque scales roll, pitch (N m)
) -> None:
    """:func:`payload_parameters`' arithmetic (plain Python, or inline in a kernel).

    ``[K, K Omega, K Psi, fl_scale (4), theta_max, kpz, z_offset, g, kp_att, kd_att]``. The
    automatic FL force scale is ``(m_o / n) g theta_max``; the torque scale per axis (roll,
    pitch) ``kp_att theta_max``, so u_tau passes through the FL's identity-like Z column and
    the PD returns u_tau as torque at zero angle error. The FL inputs are [pitch force, roll
    force, pitch torque, roll torque] from u's columns 0, 1, 4, 3; roll is mirrored
    (docs/design.md section 4.5).
    """
    force_scale = gains[G_FORCE_SCALE]
    if force_scale == 0.0:
        force_scale = (payload_mass / n) * gravity * theta_max
    scales[0] = force_scale
    for k in range(2):
        t = gains[G_TORQUE_SCALE + k]
        scales[1 + k] = t if t > 0.0 else gains[G_KP_ATT + k] * theta_max
    for k in range(6):
        K = gains[G_K + k]
        vector[k] = K
        vector[6 + k] = K * gains[G_OMEGA + k]
        vector[12 + k] = K * gains[G_PSI + k]
    vector[18] = 1.0 / force_scale
    vector[19] = 1.0 / force_scale
    vector[20] = 1.0 / scales[2]
    vector[21] = -1.0 / scales[1]
    vector[22] = theta_max
    vector[23] = gains[G_KPZ]
    vector[24] = payload_mass * gravity / n
    vector[25] = gravity
    for k in range(3):
        vector[26 + k] = gains[G_KP_ATT + k]
        vector[29 + k] = gains[G_KD_ATT + k]


class DroneControllers:
    """The parameters of the n built-in drone controllers (FL FT-FC or the linear map).

    The arithmetic is :func:`process_readings` (each drone's own reading processing) and
    :func:`drone_step` (eq. 23-26, FL, attitude PD, mixer); their state (the contact-error
    integrals, the last valid and the filtered readings) lives in the run loop's layout.

    Args:
        geometry: static knowledge every drone has (geometry, masses, n).
        cfg: controller configuration.
        rule_base: the FL rule base (Table 1 by default).
        thrust_min, thrust_max: rotor limits (N): a number (every rotor), one per drone (n,)
            or one per rotor (n, 4) (:func:`~ct_pin.model.mixer.rotor_thrust_bounds`).
        drag_coefficient: rotor drag per unit thrust (m), for the mixer.
    """

    def __init__(
        self,
        geometry: AssemblyGeometry,
        cfg: ControllerConfig,
        rule_base: FuzzyRuleBase,
        thrust_min: float | npt.ArrayLike,
        thrust_max: float | npt.ArrayLike,
        drag_coefficient: float,
        payload_mass_belief: float | None = None,
    ) -> None:
        self.n = geometry.n
        self.cfg = cfg
        g = geometry.gravity
        self.g = g
        if payload_mass_belief is not None:
            geometry = dataclasses.replace(geometry, payload_mass=payload_mass_belief, _cache={})
        # The gains for the believed payload: as written (gain_scaling: none) or rescaled from
        # the reference payload (payload; ct_pin/control/gains.py, docs/controller.md).
        #: each rotor's ``[thrust_min; thrust_max]`` (N), (2, n, 4): what its mixer output is
        #: clipped to (``ROTOR_BOUNDS`` of the run loop)
        self.thrust_bounds = rotor_thrust_bounds(thrust_min, thrust_max, self.n)
        pp = payload_parameters(geometry, cfg)
        gains = self.gain_set = pp.gain_set
        self.K = gains.K
        self.Omega = gains.Omega
        self.Psi = gains.Psi
        self.kpz = gains.kpz
        self.m_o = geometry.payload_mass
        self.m_i = geometry.drone_masses
        self.m_share = pp.m_share
        self.d_body = pp.d_body  # (n, 3)
        self.R_body_sensor = np.stack([d.R_body_sensor for d in geometry.drones])
        self.mixers = np.stack([mixer_matrix(d, drag_coefficient) for d in geometry.drones])
        #: each drone's collective per unit roll and pitch torque (B axes) of a couple across
        #: the payload (n, 2) (``attitude_torque: couple``; ``COUPLE`` of the run loop)
        self.couple = couple_distribution(list(geometry.drones), drag_coefficient)
        self.thrust_min, self.thrust_max = self.thrust_bounds[0], self.thrust_bounds[1]
        fz = cfg.fuzzy
        self.theta_max = pp.theta_max
        self.kp_att = gains.kp_att
        self.kd_att = gains.kd_att
        self.force_scale = pp.force_scale
        self.torque_scale = pp.torque_scale
        self.rule_base = rule_base
        self.z_offset = pp.z_offset
        self.fl_scale = pp.fl_scale
        if cfg.type == "fuzzy":
            surf = fuzzy_surface(rule_base, fz.grid)
            self.surface_values: FloatArray = np.ascontiguousarray(surf.values)
            lo, hi = rule_base.input_universe
            self.surface_range = np.array([lo, hi, (fz.grid - 1) / (hi - lo)])
        else:  # the linear map needs no surface
            self.surface_values = np.zeros((2, 2))
            self.surface_range = np.array([-1.0, 1.0, 1.0])
        # the FL's largest output |FL| (1 for the linear map), read at every derivation of a
        # QP's limits (feedback_thrust_allowance): a max over the surface's grid is 0.3 ms
        self._fl_max = float(np.max(np.abs(self.surface_values))) if cfg.type == "fuzzy" else 1.0
        #: the kernel's gain vector (see :func:`drone_step`)
        self.gains = pp.gains

    def feedback_thrust_allowance(self) -> float:
        """The most a drone's attitude loop adds to one rotor's thrust beyond its plan (N).

        The FL's pitch and roll demands are bounded by ``theta_max`` times the surface's
        largest output, so at zero attitude error the PD asks at most ``kp_att theta_max
        max|FL|`` on each axis; the mixer turns that into per-rotor thrust (the largest row
        sum over the roll and pitch columns, over all drones). The allocator keeps this much
        of each rotor's range free where the hover headroom allows (:func:`derived_margin
        <ct_pin.control.allocation.derived_margin>`).
        """
        torque = self.kp_att[:2] * self.theta_max * self._fl_max  # (2,) N m, roll and pitch
        per_rotor = np.abs(self.mixers[:, :, 1:3]) @ torque  # (n, 4) N
        return float(per_rotor.max())

    def filter_gain(self, dt: float) -> float:
        """The F/T low-pass filter's gain per control period ``dt`` (s); 0 without a filter."""
        tau = self.cfg.ft_filter_time_constant
        return 1.0 - math.exp(-dt / tau) if tau > 0 else 0.0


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
    gains: np.ndarray,  # (n, 32) row i drone i's DroneControllers.gains: K, K Omega, ...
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
    sat_out: np.ndarray,  # (n,) out: 1.0 where a rotor of the drone is at a bound
    thrust_bounds: np.ndarray,  # (2, n, 4) static: each rotor's [min; max] (N)
    keep_collective: bool,  # a drone out of its bounds gives up torque first
    fl_feedback: bool,  # controller.fl_inputs: feedback
    couple: np.ndarray,  # (n, 2) static: collective per unit roll, pitch torque (N / N m)
    as_couple: bool,  # controller.attitude_torque: couple
) -> None:
    """All drones' eq. 23-26, FL FT-FC, attitude PD and mixer (row i = drone i).

    The rotor commands are clipped to ``thrust_bounds`` (``DroneControllers.thrust_bounds``);
    with ``keep_collective`` a drone whose commands leave them first shrinks its torque demand
    (:func:`keep_collective_first`, ``controller.saturation``). With ``fl_feedback``
    (``controller.fl_inputs: feedback``) the planned roll and pitch torques go to the attitude
    torques 1:1 and the FL reads the torque feedback; a level drone's lateral inputs take its
    demand's part along the thrust axis at the nominal share ``m_o g / n``. With ``as_couple``
    (``controller.attitude_torque: couple``) drone i keeps the planned roll and pitch torques
    ``R^T F_tau^d`` on its own rotors and adds ``couple[i] . (tau - R^T F_tau^d)`` to its
    collective instead of the rest (:func:`~ct_pin.model.mixer.couple_distribution`).
    """
    n = F_des.shape[0]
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
    Rt = np.empty((3, 3))  # a tilted drone's mount tilt frame M, payload axes
    mf = np.empty(3)  # its planned rotor force in M axes
    planned = np.empty(2)  # a drone's planned roll and pitch contact torques, body axes
    for i in range(n):
        # drone i's own gains (rows agree unless each drone flies its own belief of the
        # payload, docs/estimation.md section 6); indexed, not sliced: no views per drone
        fs_p, fs_r, ts_p, ts_r = gains[i, 18], gains[i, 19], gains[i, 20], gains[i, 21]
        theta_max, kpz, z_off, g = gains[i, 22], gains[i, 23], gains[i, 24], gains[i, 25]
        # the drone's thrust axis a = R_BS e_z in payload axes; tilted: a_x or a_y nonzero
        a0, a1, a2 = R_body_sensor[i, 0, 2], R_body_sensor[i, 1, 2], R_body_sensor[i, 2, 2]
        tilted = a0 != 0.0 or a1 != 0.0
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
            u[k] = (
                F_des[i, k]
                - gains[i, k] * WTs[k]
                + gains[i, 6 + k] * dF
                + gains[i, 12 + k] * eta_F[i, k]
            )
            u_out[i, k] = u[k]
        # --- eq. 26 and the thrust law
        rz = kpz * (u[2] - z_off)
        rz_out[i] = rz
        if feedforward:
            fdz = F_des[i, 2]
            coll = m_i[i] * (g + rddot_or_z) + fdz + (m_share[i] * kpz) * (u[2] - fdz)
        else:
            coll = m_share[i] * (g + rz)
        # --- FL FT-FC (pitch; roll mirrored) on the lateral force demand in world axes
        fx, fy = u[0], u[1]
        if tilted:  # its level-equivalent lateral demand (docs/shapes.md, "Canted mounts")
            tilt_frame(a0, a1, a2, Rt)
            # the planned rotor force (contact force plus own weight) in payload axes, then in
            # the mount tilt frame M: across the thrust axis (mf[0], mf[1]) and along it (mf[2])
            rw2 = F_des[i, 2] + m_i[i] * g
            for r in range(3):
                cb[r] = R[0, r] * F_des[i, 0] + R[1, r] * F_des[i, 1] + R[2, r] * rw2
            for r in range(3):
                mf[r] = Rt[0, r] * cb[0] + Rt[1, r] * cb[1] + Rt[2, r] * cb[2]
            # a level drone asked (mf[0], mf[1]) across its axis and the vertical share a_z mf[2]
            # along it, read in world axes (the along-axis rest, the cant's sideways push, is
            # body-fixed and balanced by the allocation), plus the lateral feedback as it is
            mf[2] *= a2
            fx += R[0, 0] * mf[0] + R[0, 1] * mf[1] + R[0, 2] * mf[2] - F_des[i, 0]
            fy += R[1, 0] * mf[0] + R[1, 1] * mf[1] + R[1, 2] * mf[2] - F_des[i, 1]
        elif fl_feedback:
            # A level drone: the part of its demand along the thrust axis R e_z is the
            # collective's (eq. 26); read in world axes it leaks sin(tilt) of itself into the
            # lateral inputs. The FL's force scale (automatic: z_off theta_max) is written for
            # the nominal share z_off = m_o g / n, which tilts as the FL expects; a share far
            # from it (a lost drone's neighbours carry -6..+11 N) would read a tilt as a tilt
            # demand F_z / z_off times as large, of either sign. So the along-axis part is read
            # at z_off (docs/controller.md, "FL inputs of a drone off its share").
            along = R[0, 2] * u[0] + R[1, 2] * u[1] + R[2, 2] * u[2]
            fx += (z_off - along) * R[0, 2]
            fy += (z_off - along) * R[1, 2]
        torque_pitch, torque_roll = u[4], u[3]
        if fl_feedback:  # the planned torques go to the attitude torques 1:1 (below)
            torque_pitch -= F_des[i, 4]
            torque_roll -= F_des[i, 3]
        x = (fx * fs_p, fy * fs_r, torque_pitch * ts_p, torque_roll * ts_r)
        for k in range(4):
            v = x[k]
            fl_in_out[i, k] = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
        if linear:
            op = fl_in_out[i, 0] + fl_in_out[i, 2]
            orr = fl_in_out[i, 1] + fl_in_out[i, 3]
            op = -1.0 if op < -1.0 else (1.0 if op > 1.0 else op)
            orr = -1.0 if orr < -1.0 else (1.0 if orr > 1.0 else orr)
        else:
            op = surface_lookup(surface, lo, hi, inv_h, fl_in_out[i, 0], fl_in_out[i, 2])
            orr = surface_lookup(surface, lo, hi, inv_h, fl_in_out[i, 1], fl_in_out[i, 3])
        phi_d = -theta_max * orr
        theta_d = theta_max * op
        att_out[i, 0] = phi_d
        att_out[i, 1] = theta_d
        # the vertical demand over the thrust axis's vertical component (R a)_z: cos(phi)
        # cos(theta) for a level mount; its floor keeps the same ratio to the mount's a_z
        if tilted:
            tilt_i = R[2, 0] * a0 + R[2, 1] * a1 + R[2, 2] * a2
            if tilt_i < 0.5 * a2:
                tilt_i = 0.5 * a2
            coll /= tilt_i
        else:
            coll /= tilt
        # --- attitude PD (body axes), yaw demand fed forward, into sensor axes, mixer
        torque[0] = gains[i, 26] * (phi_d - phi) - gains[i, 29] * ob0
        torque[1] = gains[i, 27] * (theta_d - theta) - gains[i, 30] * ob1
        torque[2] = gains[i, 28] * yaw_err - gains[i, 31] * ob2 + R[2, 2] * u[5]
        if fl_feedback or as_couple:  # the planned roll and pitch contact torques, body axes
            for r in range(2):
                planned[r] = R[0, r] * F_des[i, 3] + R[1, r] * F_des[i, 4] + R[2, r] * F_des[i, 5]
        if fl_feedback:
            # the planned torques 1:1: through the FL and the PD a steady torque costs an
            # attitude error of torque / kp_att, which all drones share (docs/controller.md,
            # "FL inputs")
            for r in range(2):
                torque[r] += planned[r]
        if as_couple:
            # the roll and pitch torques beyond the planned contact torques as drone i's part of
            # a couple across the payload that every drone makes alike (a lever of the payload's
            # size, not of the drone's arms); the planned torques stay its own, as its F/T
            # feedback expects them
            for r in range(2):
                coll += couple[i, r] * (torque[r] - planned[r])
                torque[r] = planned[r]
        coll_out[i] = coll
        wc[0] = coll
        for r in range(3):
            wc[1 + r] = (
                R_body_sensor[i, 0, r] * torque[0]
                + R_body_sensor[i, 1, r] * torque[1]
                + R_body_sensor[i, 2, r] * torque[2]
            )
        for k in range(4):
            thrust_out[i, k] = (
                mixers[i, k, 0] * wc[0]
                + mixers[i, k, 1] * wc[1]
                + mixers[i, k, 2] * wc[2]
                + mixers[i, k, 3] * wc[3]
            )
        if keep_collective:
            keep_collective_first(
                mixers[i], wc[0], thrust_bounds[0, i], thrust_bounds[1, i], thrust_out[i]
            )
    clip_rotor_commands(thrust_out, thrust_bounds[0], thrust_bounds[1], sat_out)


@njit(cache=True, fastmath=False)
def keep_collective_first(
    mixer: np.ndarray,  # (4, 4) the drone's mixer: rotor thrusts from [collective; torques]
    collective: float,  # the drone's collective thrust demand (N)
    lo: np.ndarray,  # (4,) its rotors' lowest thrusts (N)
    hi: np.ndarray,  # (4,) its rotors' highest thrusts (N)
    thrust: np.ndarray,  # (4,) in: the mixer's commands (N); out: the commands to clip (N)
) -> float:
    """Shrink one drone's torque demand until its rotor commands fit; returns the scale in [0, 1].

    ``thrust = c + t`` where ``c`` is the collective's part (the mixer's first column times
    ``collective``) and ``t`` the torques' part. The largest ``s`` in [0, 1] with every rotor
    of ``c + s t`` inside ``[lo, hi]`` is kept (rotors that the collective alone puts outside
    are left to the clip that follows). Why (docs/controller.md, "Saturation"): a drone rigidly
    mounted on a payload tilts the whole assembly, so its attitude torques buy little, while
    each rotor clipped on its own cuts the drone's thrust in the lift the payload hangs on.
    A drone inside its bounds keeps its commands unchanged (``s = 1``).
    """
    s = 1.0
    for k in range(4):
        c = mixer[k, 0] * collective
        t = thrust[k] - c
        if c < lo[k] or c > hi[k]:
            continue
        if t > 0.0 and c + t > hi[k]:
            s = min(s, (hi[k] - c) / t)
        elif t < 0.0 and c + t < lo[k]:
            s = min(s, (lo[k] - c) / t)
    if s < 1.0:
        for k in range(4):
            c = mixer[k, 0] * collective
            thrust[k] = c + s * (thrust[k] - c)
    return s


@njit(cache=True, fastmath=False)
def tilt_frame(a0: float, a1: float, a2: float, out: np.ndarray) -> None:
    """The mount tilt frame M of a drone whose thrust axis is ``a`` (payload axes, unit).

    ``out`` (3, 3) is written with the smallest rotation B <- M that takes ``e_z`` to ``a``
    (about ``e_z x a``, by ``acos(a_z)``; no twist about the axis): M's z is the thrust axis,
    its x and y are the payload's x and y tilted with it. ``a = e_z`` (a level or only yawed
    mount) gives the identity. Needs ``a_z > -1`` (not upside down).
    """
    h = 1.0 / (1.0 + a2)
    out[0, 0] = 1.0 - a0 * a0 * h
    out[0, 1] = -a0 * a1 * h
    out[0, 2] = a0
    out[1, 0] = -a0 * a1 * h
    out[1, 1] = 1.0 - a1 * a1 * h
    out[1, 2] = a1
    out[2, 0] = -a0
    out[2, 1] = -a1
    out[2, 2] = a2


@njit(cache=True, fastmath=False)
def clip_rotor_commands(
    cmd: np.ndarray,  # (n, 4) rotor commands (N), clipped in place
    tmin: np.ndarray,  # (n, 4) each rotor's lowest thrust (N)
    tmax: np.ndarray,  # (n, 4) each rotor's highest thrust (N)
    sat: np.ndarray,  # (n,) out
) -> None:
    """Clip rotor commands (n, 4) to each rotor's ``[tmin, tmax]`` (N) in place; flag drones.

    ``sat[i]`` = 1.0 where a rotor of drone i is at a bound (within 1e-12 N), else 0.0.
    """
    for i in range(cmd.shape[0]):
        at = False
        for k in range(4):
            t = cmd[i, k]
            lo, hi = tmin[i, k], tmax[i, k]
            if t <= lo + 1e-12:
                at = True
                t = max(t, lo)
            elif t >= hi - 1e-12:
                at = True
                t = min(t, hi)
            cmd[i, k] = t
        sat[i] = 1.0 if at else 0.0


@njit(cache=True, fastmath=False)
def process_readings(
    F_meas: np.ndarray,  # (n, 6) what each drone's sensor reports, world axes
    F_des: np.ndarray,  # (n, 6) each drone's allocated wrench, world axes
    alpha: float,  # low-pass gain per step (0: no filter)
    last: np.ndarray,  # (n, 6) state: each drone's last finite reading (NaN before one)
    filtered: np.ndarray,  # (n, 6) state: each drone's filtered reading
    started: np.ndarray,  # (1,) state: 1 once the filters hold a value
    used: np.ndarray,  # (n, 6) out: the reading each drone's controller uses
    held: np.ndarray,  # (n,) out: 1 where the reading was not finite and was held
) -> int:
    """Each drone's own processing of its reading (row-wise); returns the count held.

    A reading with a non-finite component is replaced by the drone's last finite one (before
    any, by its desired wrench: zero error); then the optional first-order low-pass filter.
    """
    n = F_meas.shape[0]
    n_held = 0
    for i in range(n):
        ok = True
        for k in range(6):
            if not math.isfinite(F_meas[i, k]):
                ok = False
        held[i] = 0.0 if ok else 1.0
        for k in range(6):
            if ok:
                used[i, k] = F_meas[i, k]
                last[i, k] = F_meas[i, k]
            else:
                x = last[i, k]
                used[i, k] = x if math.isfinite(x) else F_des[i, k]
        if not ok:
            n_held += 1
    if alpha != 0.0:
        if started[0] == 0.0:
            for i in range(n):  # loops, not a slice copy (docs/performance.md, "Cold start")
                for k in range(6):
                    filtered[i, k] = used[i, k]
            started[0] = 1.0
        else:
            for i in range(n):
                for k in range(6):
                    filtered[i, k] += alpha * (used[i, k] - filtered[i, k])
        for i in range(n):
            for k in range(6):
                used[i, k] = filtered[i, k]
    return n_held
