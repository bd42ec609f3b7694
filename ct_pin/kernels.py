"""Compiled per-drone control kernel (numba), the fast path of :mod:`ct_pin.drone_controller`.

The loop body below is *one drone's* controller: it reads only row i of the per-drone arrays
plus the broadcast object state and reference, which makes the decentralisation explicit.
The numpy implementation in ``DroneControllers.step_reference`` is the reference path; the
tests check that both agree to round-off on random inputs and over whole runs.

If numba is not installed the module still imports and ``AVAILABLE`` is False; the controller
then uses the numpy path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

try:  # numba is a runtime dependency; keep import-time failures from breaking the package
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

    def njit(*args: Any, **kwargs: Any) -> Callable[[Any], Any]:  # type: ignore[no-redef]
        """Stand-in decorator when numba is missing (the kernel is then never called)."""

        def wrap(f: Any) -> Any:
            return f

        return wrap


@njit(cache=True, fastmath=False)
def _surface(values: np.ndarray, lo: float, hi: float, inv_h: float, x: float, y: float) -> float:
    """Bilinear lookup of ``values[torque_index, force_index]`` at (force x, torque y)."""
    last = values.shape[0] - 2
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    if y < lo:
        y = lo
    elif y > hi:
        y = hi
    s = (x - lo) * inv_h
    t = (y - lo) * inv_h
    i = int(s)
    if i > last:
        i = last
    j = int(t)
    if j > last:
        j = last
    s -= i
    t -= j
    v00 = values[j, i]
    v01 = values[j, i + 1]
    v10 = values[j + 1, i]
    v11 = values[j + 1, i + 1]
    return v00 + s * (v01 - v00) + t * ((v10 - v00) + s * (v11 - v10 - v01 + v00))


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
def reference_step(
    state_eta: np.ndarray,  # (3,) [phi, theta, psi]
    R: np.ndarray,  # (3, 3)
    r_o: np.ndarray,  # (3,)
    rdot_o: np.ndarray,  # (3,)
    omega: np.ndarray,  # (3,)
    r_goal: np.ndarray,  # (3,)
    rdot_goal: np.ndarray,  # (3,)
    psi_goal: float,
    dt: float,
    params: np.ndarray,  # (16,) kp(3) kd(3) kp_eta(3) kd_eta(3) lam(3) g
    inertia_inv_body: np.ndarray,  # (3, 3)
    integral: bool,
    rdot_or: np.ndarray,  # (3,) the integrator state, updated in place when integral
    out: np.ndarray,  # (24,) rddot(3) rdot_or(3) eta_or(3) alpha(3) s_o(6) e_o(3) pad(3)
) -> None:
    """Eq. 14-19 in one call (see :meth:`ct_pin.reference.ReferenceModel.update_reference`)."""
    g = params[15]
    for k in range(3):
        e = r_goal[k] - r_o[k]
        acc = params[k] * e + params[3 + k] * (rdot_goal[k] - rdot_o[k])
        out[k] = acc
        out[21 + k] = e
        if integral:
            rdot_or[k] += acc * dt
            out[3 + k] = rdot_or[k]
        else:
            out[3 + k] = params[12 + k] * e
    s, c = math.sin(psi_goal), math.cos(psi_goal)
    out[6] = (out[0] * s - out[1] * c) / g
    out[7] = (out[0] * c + out[1] * s) / g
    out[8] = psi_goal
    d_eta = np.empty(3)
    for k in range(3):
        d_eta[k] = out[6 + k] - state_eta[k]
    d_eta[2] = (d_eta[2] + math.pi) % (2.0 * math.pi) - math.pi
    torque = np.empty(3)
    for k in range(3):
        torque[k] = params[6 + k] * d_eta[k] - params[9 + k] * omega[k]
    # alpha = R I_body^-1 R^T torque
    tb = np.empty(3)
    for k in range(3):
        tb[k] = R[0, k] * torque[0] + R[1, k] * torque[1] + R[2, k] * torque[2]
    ab = np.empty(3)
    for k in range(3):
        ab[k] = (
            inertia_inv_body[k, 0] * tb[0]
            + inertia_inv_body[k, 1] * tb[1]
            + inertia_inv_body[k, 2] * tb[2]
        )
    for k in range(3):
        out[9 + k] = R[k, 0] * ab[0] + R[k, 1] * ab[1] + R[k, 2] * ab[2]
        out[12 + k] = rdot_o[k] - out[3 + k]
        out[15 + k] = omega[k]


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


@njit(cache=True, fastmath=False)
def _ad_half(th: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out = x + 0.5 ad_th x`` for motions ``th = [rho; w]``, ``x = [x_l; x_a]`` (6,)."""
    r0, r1, r2, w0, w1, w2 = th[0], th[1], th[2], th[3], th[4], th[5]
    l0, l1, l2, a0, a1, a2 = x[0], x[1], x[2], x[3], x[4], x[5]
    # ad_th x = [w x x_l + rho x x_a; w x x_a]
    out[0] = l0 + 0.5 * ((w1 * l2 - w2 * l1) + (r1 * a2 - r2 * a1))
    out[1] = l1 + 0.5 * ((w2 * l0 - w0 * l2) + (r2 * a0 - r0 * a2))
    out[2] = l2 + 0.5 * ((w0 * l1 - w1 * l0) + (r0 * a1 - r1 * a0))
    out[3] = a0 + 0.5 * (w1 * a2 - w2 * a1)
    out[4] = a1 + 0.5 * (w2 * a0 - w0 * a2)
    out[5] = a2 + 0.5 * (w0 * a1 - w1 * a0)


@njit(cache=True, fastmath=False)
def rkmk_stage(stage: int, h: float, v: np.ndarray, k: np.ndarray, ws: np.ndarray) -> None:
    """The arithmetic of one Runge-Kutta-Munthe-Kaas stage (see ``Plant.step_reference``).

    ``ws`` (9, 6) rows: 0 theta (tangent vector at q of the next stage), 1 the next stage's
    velocity, 2 d2, 3 d3, 4 k1, 5 k2, 6 k3, 7 the final tangent increment, 8 the new velocity.
    ``k`` is the acceleration (``pin.aba``) of the stage just evaluated (1-4).
    """
    if stage == 1:
        c = 0.5 * h
        for j in range(6):
            ws[4, j] = k[j]
            ws[0, j] = c * v[j]
            ws[1, j] = v[j] + c * k[j]
    elif stage == 2 or stage == 3:
        _ad_half(ws[0], ws[1], ws[stage])  # d2 or d3
        c = 0.5 * h if stage == 2 else h
        for j in range(6):
            ws[3 + stage, j] = k[j]
            ws[0, j] = c * ws[stage, j]
            ws[1, j] = v[j] + c * k[j]
    else:
        d4 = np.empty(6)
        _ad_half(ws[0], ws[1], d4)
        c = h / 6.0
        for j in range(6):
            ws[7, j] = c * (v[j] + 2.0 * (ws[2, j] + ws[3, j]) + d4[j])
            ws[8, j] = v[j] + c * (ws[4, j] + 2.0 * (ws[5, j] + ws[6, j]) + k[j])


@njit(cache=True, fastmath=False)
def apply_thrusts(
    cmd: np.ndarray,  # (n, 4) commanded thrusts (N)
    limits: np.ndarray,  # (3,) thrust_min, thrust_max, lag gain (0: no lag)
    thrusts: np.ndarray,  # (n, 4) motor state (after lag, before faults), updated in place
    effectiveness: np.ndarray,  # (n, 4)
    actual: np.ndarray,  # (n, 4) out: thrusts produced (after faults)
    B_joint: np.ndarray,  # (6, 4n) rotor thrusts -> root-joint wrench
    fext: np.ndarray,  # (6,) out: root-joint wrench (Pinocchio's external force)
) -> None:
    """``Plant.apply_command`` (without stuck rotors) and the root-joint wrench, in one call."""
    n = cmd.shape[0]
    tmin, tmax, lag = limits[0], limits[1], limits[2]
    for i in range(n):
        for k in range(4):
            c = min(max(cmd[i, k], tmin), tmax)
            if lag != 0.0:
                thrusts[i, k] = thrusts[i, k] + lag * (c - thrusts[i, k])
            else:
                thrusts[i, k] = c
            actual[i, k] = thrusts[i, k] * effectiveness[i, k]
    for r in range(6):
        s = 0.0
        for i in range(n):
            for k in range(4):
                s += B_joint[r, 4 * i + k] * actual[i, k]
        fext[r] = s


# --------------------------------------------------------------------------- the fused loop
# Segments of the packed arrays of ct_pin.fused.FusedLoop: ``off[X]`` is the offset of
# segment X in its array (par: static parameters, st: loop state, out: this step's outputs).
# Packing keeps the per-step call to a handful of arguments (numba's dispatch costs ~0.1 us
# per argument, more than the arithmetic of a whole step for n = 3).
P_INERTIA, P_GRAVITY, P_ROTOR, P_PMOUNT, P_RBS, P_REFPAR, P_IINV, P_OBJI = 0, 1, 2, 3, 4, 5, 6, 7
P_OBJC, P_K, P_DBODY, P_MIXERS, P_MI, P_MSHARE, P_GAINS, P_SURF = 8, 9, 10, 11, 12, 13, 14, 15
P_SRANGE, P_BJOINT, P_GOAL, P_SCAL, P_EFF, P_GVEC = 16, 17, 18, 19, 20, 21
S_THRUST, S_ACTUAL, S_ETAF, S_RDOTOR, S_LASTFT, S_FILT, S_PREV, S_STATS = (
    22, 23, 24, 25, 26, 27, 28, 29,
)  # fmt: skip
O_STATE, O_REF, O_FOD, O_FDES, O_FMEAS, O_FTRUE, O_CMD, O_U, O_FLIN = (
    30, 31, 32, 33, 34, 35, 36, 37, 38,
)  # fmt: skip
O_ATT, O_RZ, O_COLL, O_SAT, O_HELD, O_FBODY, O_FUSE = 39, 40, 41, 42, 43, 44, 45
N_SEGMENTS = 46
# flags
F_N, F_M, F_MODE, F_NOISE, F_DELAY, F_INTEGRAL, F_LINEAR, F_FF = 0, 1, 2, 3, 4, 5, 6, 7
# par[P_SCAL + k]
SC_PSI_GOAL, SC_DT, SC_TMIN, SC_TMAX, SC_LAG, SC_FT_ALPHA = 0, 1, 2, 3, 4, 5
# st[S_STATS + k]
ST_STEPS, ST_SAT_STEPS, ST_MAX_YAW, ST_PEAK, ST_HELD, ST_FILT_INIT, ST_PREV_INIT, ST_TILT = (
    0, 1, 2, 3, 4, 5, 6, 7,
)  # fmt: skip
N_STATS = 8


@njit(cache=True, fastmath=False)
def fused_sense(
    q: np.ndarray,  # (7,) free-flyer configuration
    v: np.ndarray,  # (6,) local velocity
    a: np.ndarray,  # (6,) local acceleration under the thrusts now acting (pin.aba)
    err: np.ndarray,  # (n, 6) sensor-axes reading error this step (noise + bias), if F_NOISE
    par: np.ndarray,
    st: np.ndarray,
    out: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,  # (6,) Pinocchio's root-joint force, written by the act part
) -> None:
    """Object state, F/T readings, reference and F_o^d (then allocation and drones).

    With ``flags[F_MODE] == 0`` it goes on with the precomputed (weighted) pseudo-inverse
    allocation and :func:`fused_act`.

    The same arithmetic as the staged loop (``Simulation.control_step``); see ct_pin/fused.py.
    """
    n = flags[F_N]
    ost = out[off[O_STATE] : off[O_STATE] + 21]
    object_state_arrays(q, v, ost)
    R = ost[0:9].reshape((3, 3))
    # --- true contact wrenches at the mounts (body and world axes)
    fb = out[off[O_FBODY] : off[O_FBODY] + 6 * n].reshape((n, 6))
    ftrue = out[off[O_FTRUE] : off[O_FTRUE] + 6 * n].reshape((n, 6))
    sensor_wrenches(
        par[off[P_INERTIA] : off[P_INERTIA] + 36 * n].reshape((n, 6, 6)),
        par[off[P_GRAVITY] : off[P_GRAVITY] + 18 * n].reshape((n, 6, 3)),
        par[off[P_ROTOR] : off[P_ROTOR] + 24 * n].reshape((n, 6, 4)),
        par[off[P_PMOUNT] : off[P_PMOUNT] + 3 * n].reshape((n, 3)),
        R, v, a,
        st[off[S_ACTUAL] : off[S_ACTUAL] + 4 * n].reshape((n, 4)),
        fb, ftrue,
    )  # fmt: skip
    # --- what the sensors report (world axes), optionally one sample late
    fmeas = out[off[O_FMEAS] : off[O_FMEAS] + 6 * n].reshape((n, 6))
    stats = st[off[S_STATS] : off[S_STATS] + N_STATS]
    if flags[F_NOISE]:
        rbs = par[off[P_RBS] : off[P_RBS] + 9 * n].reshape((n, 3, 3))
        rd = np.empty(6)
        for i in range(n):
            for r in range(3):
                rd[r] = fb[i, r] + (
                    rbs[i, r, 0] * err[i, 0] + rbs[i, r, 1] * err[i, 1] + rbs[i, r, 2] * err[i, 2]
                )
                rd[3 + r] = fb[i, 3 + r] + (
                    rbs[i, r, 0] * err[i, 3] + rbs[i, r, 1] * err[i, 4] + rbs[i, r, 2] * err[i, 5]
                )
            for r in range(3):
                fmeas[i, r] = R[r, 0] * rd[0] + R[r, 1] * rd[1] + R[r, 2] * rd[2]
                fmeas[i, 3 + r] = R[r, 0] * rd[3] + R[r, 1] * rd[4] + R[r, 2] * rd[5]
    else:
        fmeas[:, :] = ftrue
    if flags[F_DELAY]:
        prev = st[off[S_PREV] : off[S_PREV] + 6 * n].reshape((n, 6))
        if stats[ST_PREV_INIT] != 0.0:
            for i in range(n):
                for k in range(6):
                    x = prev[i, k]
                    prev[i, k] = fmeas[i, k]
                    fmeas[i, k] = x
        else:
            prev[:, :] = fmeas
            stats[ST_PREV_INIT] = 1.0
    # --- reference model (eq. 14-19) and the desired object wrench (eq. 20)
    sc = par[off[P_SCAL] : off[P_SCAL] + 6]
    ref = out[off[O_REF] : off[O_REF] + 24]
    reference_step(
        ost[9:12], R, q[0:3], ost[12:15], ost[15:18], par[off[P_GOAL] : off[P_GOAL] + 3],
        np.zeros(3), sc[SC_PSI_GOAL], sc[SC_DT], par[off[P_REFPAR] : off[P_REFPAR] + 16],
        par[off[P_IINV] : off[P_IINV] + 9].reshape((3, 3)), flags[F_INTEGRAL] != 0,
        st[off[S_RDOTOR] : off[S_RDOTOR] + 3], ref,
    )  # fmt: skip
    _object_wrench(
        R, ref, par[off[P_OBJI] : off[P_OBJI] + 36].reshape((6, 6)),
        par[off[P_OBJC] : off[P_OBJC] + 3], par[off[P_GVEC] : off[P_GVEC] + 3],
        out[off[O_FOD] : off[O_FOD] + 6],
    )  # fmt: skip
    if flags[F_MODE] != 0:
        return
    # --- allocation: F_i^B = K [R^T f; R^T tau], rotated back to world
    pinv_allocate(
        R, out[off[O_FOD] : off[O_FOD] + 6], par[off[P_K] : off[P_K] + 36 * n].reshape((6 * n, 6)),
        out[off[O_FDES] : off[O_FDES] + 6 * n].reshape((n, 6)),
    )  # fmt: skip
    fused_act(par, st, out, off, flags, fext)


@njit(cache=True, fastmath=False)
def pinv_allocate(R: np.ndarray, fod: np.ndarray, K: np.ndarray, fdes: np.ndarray) -> None:
    """The pinv allocation: ``F^d`` (n, 6) world from F_o^d (6,) world.

    ``F_i^B = K_i [R^T f; R^T tau]`` with the body-frame (weighted) pseudo-inverse ``K``
    (6n, 6), rotated back to world.
    """
    n = fdes.shape[0]
    z = np.empty(6)
    for c in range(3):
        z[c] = R[0, c] * fod[0] + R[1, c] * fod[1] + R[2, c] * fod[2]
        z[3 + c] = R[0, c] * fod[3] + R[1, c] * fod[4] + R[2, c] * fod[5]
    yb = np.empty(6)
    for i in range(n):
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += K[6 * i + r, c] * z[c]
            yb[r] = s
        for r in range(3):
            fdes[i, r] = R[r, 0] * yb[0] + R[r, 1] * yb[1] + R[r, 2] * yb[2]
            fdes[i, 3 + r] = R[r, 0] * yb[3] + R[r, 1] * yb[4] + R[r, 2] * yb[5]


@njit(cache=True, fastmath=False)
def _object_wrench(
    R: np.ndarray,
    ref: np.ndarray,
    I6: np.ndarray,
    c: np.ndarray,
    gvec: np.ndarray,
    out: np.ndarray,
) -> None:
    """Eq. 20 as Pinocchio's RNEA computes it on the payload-only free-flyer.

    ``tau = I (a_ref - g_local) + v_ref x* I v_ref`` in B, moved to the CG, rotated to world.
    """
    vb = np.empty(6)
    ab = np.empty(6)
    for k in range(3):
        vb[k] = R[0, k] * ref[3] + R[1, k] * ref[4] + R[2, k] * ref[5]  # rdot_or
        vb[3 + k] = 0.0  # omega_or = 0
        ab[k] = R[0, k] * (ref[0] - gvec[0]) + R[1, k] * (ref[1] - gvec[1])
        ab[k] += R[2, k] * (ref[2] - gvec[2])
        ab[3 + k] = R[0, k] * ref[9] + R[1, k] * ref[10] + R[2, k] * ref[11]  # alpha
    h = np.empty(6)
    f = np.empty(6)
    for r in range(6):
        sh = 0.0
        sf = 0.0
        for k in range(6):
            sh += I6[r, k] * vb[k]
            sf += I6[r, k] * ab[k]
        h[r] = sh
        f[r] = sf
    vl0, vl1, vl2, w0, w1, w2 = vb[0], vb[1], vb[2], vb[3], vb[4], vb[5]
    f[0] += w1 * h[2] - w2 * h[1]
    f[1] += w2 * h[0] - w0 * h[2]
    f[2] += w0 * h[1] - w1 * h[0]
    f[3] += w1 * h[5] - w2 * h[4] + vl1 * h[2] - vl2 * h[1]
    f[4] += w2 * h[3] - w0 * h[5] + vl2 * h[0] - vl0 * h[2]
    f[5] += w0 * h[4] - w1 * h[3] + vl0 * h[1] - vl1 * h[0]
    # moment about the CG: m - c x f
    m0 = f[3] - (c[1] * f[2] - c[2] * f[1])
    m1 = f[4] - (c[2] * f[0] - c[0] * f[2])
    m2 = f[5] - (c[0] * f[1] - c[1] * f[0])
    for r in range(3):
        out[r] = R[r, 0] * f[0] + R[r, 1] * f[1] + R[r, 2] * f[2]
        out[3 + r] = R[r, 0] * m0 + R[r, 1] * m1 + R[r, 2] * m2


@njit(cache=True, fastmath=False)
def fused_act(
    par: np.ndarray,
    st: np.ndarray,
    out: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,
) -> None:
    """The drones' part of a step, the motors and the step statistics.

    Each drone's reading processing, eq. 23-26 + FL + attitude + mixer; the rotor command
    applied to the motors and the root-joint wrench written to ``fext``.
    """
    n = flags[F_N]
    m = flags[F_M]
    sc = par[off[P_SCAL] : off[P_SCAL] + 6]
    stats = st[off[S_STATS] : off[S_STATS] + N_STATS]
    fdes = out[off[O_FDES] : off[O_FDES] + 6 * n].reshape((n, 6))
    fmeas = out[off[O_FMEAS] : off[O_FMEAS] + 6 * n].reshape((n, 6))
    fuse = out[off[O_FUSE] : off[O_FUSE] + 6 * n].reshape((n, 6))
    last = st[off[S_LASTFT] : off[S_LASTFT] + 6 * n].reshape((n, 6))
    held = out[off[O_HELD] : off[O_HELD] + n]
    # --- a non-finite reading: the drone's last valid one (else its desired wrench)
    n_held = 0
    for i in range(n):
        ok = True
        for k in range(6):
            if not math.isfinite(fmeas[i, k]):
                ok = False
        held[i] = 0.0 if ok else 1.0
        for k in range(6):
            if ok:
                fuse[i, k] = fmeas[i, k]
                last[i, k] = fmeas[i, k]
            else:
                x = last[i, k]
                fuse[i, k] = x if math.isfinite(x) else fdes[i, k]
        if not ok:
            n_held += 1
    alpha = sc[SC_FT_ALPHA]
    if alpha != 0.0:
        filt = st[off[S_FILT] : off[S_FILT] + 6 * n].reshape((n, 6))
        if stats[ST_FILT_INIT] == 0.0:
            filt[:, :] = fuse
            stats[ST_FILT_INIT] = 1.0
        else:
            for i in range(n):
                for k in range(6):
                    filt[i, k] += alpha * (fuse[i, k] - filt[i, k])
        fuse[:, :] = filt
    # --- the drones
    ost = out[off[O_STATE] : off[O_STATE] + 21]
    ref = out[off[O_REF] : off[O_REF] + 24]
    cmd = out[off[O_CMD] : off[O_CMD] + 4 * n].reshape((n, 4))
    sat = np.empty(n, dtype=np.bool_)
    drone_step(
        fdes, fuse, st[off[S_ETAF] : off[S_ETAF] + 6 * n].reshape((n, 6)), ref[12:18],
        ost[0:9].reshape((3, 3)), ost[9:12], ost[15:18], ref[2], sc[SC_DT],
        par[off[P_DBODY] : off[P_DBODY] + 3 * n].reshape((n, 3)),
        par[off[P_RBS] : off[P_RBS] + 9 * n].reshape((n, 3, 3)),
        par[off[P_MIXERS] : off[P_MIXERS] + 16 * n].reshape((n, 4, 4)),
        par[off[P_MI] : off[P_MI] + n], par[off[P_MSHARE] : off[P_MSHARE] + n],
        par[off[P_GAINS] : off[P_GAINS] + 34],
        par[off[P_SURF] : off[P_SURF] + m * m].reshape((m, m)),
        par[off[P_SRANGE] : off[P_SRANGE] + 3], flags[F_LINEAR] != 0, flags[F_FF] != 0,
        cmd, out[off[O_U] : off[O_U] + 6 * n].reshape((n, 6)),
        out[off[O_FLIN] : off[O_FLIN] + 4 * n].reshape((n, 4)),
        out[off[O_ATT] : off[O_ATT] + 2 * n].reshape((n, 2)), out[off[O_RZ] : off[O_RZ] + n],
        out[off[O_COLL] : off[O_COLL] + n], sat,
    )  # fmt: skip
    # --- the motors and the root-joint wrench
    lim = np.empty(3)
    lim[0], lim[1], lim[2] = sc[SC_TMIN], sc[SC_TMAX], sc[SC_LAG]
    apply_thrusts(
        cmd, lim, st[off[S_THRUST] : off[S_THRUST] + 4 * n].reshape((n, 4)),
        par[off[P_EFF] : off[P_EFF] + 4 * n].reshape((n, 4)),
        st[off[S_ACTUAL] : off[S_ACTUAL] + 4 * n].reshape((n, 4)),
        par[off[P_BJOINT] : off[P_BJOINT] + 24 * n].reshape((6, 4 * n)), fext,
    )  # fmt: skip
    # --- statistics of the step (as ct_pin.simulation.run keeps them)
    osat = out[off[O_SAT] : off[O_SAT] + n]
    any_sat = False
    peak = cmd[0, 0]
    for i in range(n):
        osat[i] = 1.0 if sat[i] else 0.0
        any_sat = any_sat or sat[i]
        for k in range(4):
            if cmd[i, k] > peak:
                peak = cmd[i, k]
    stats[ST_STEPS] += 1.0
    if any_sat:
        stats[ST_SAT_STEPS] += 1.0
    psi = abs(ost[11])
    if psi > stats[ST_MAX_YAW]:
        stats[ST_MAX_YAW] = psi
    if peak > stats[ST_PEAK]:
        stats[ST_PEAK] = peak
    stats[ST_HELD] += n_held


@njit(cache=True, fastmath=False)
def state_check(q: np.ndarray, v: np.ndarray, limits: np.ndarray, stats: np.ndarray) -> int:
    """``Simulation.check`` in one call: 0 fine, 1 non-finite, 2 tilt limit, 3 below ground.

    ``limits`` = [max tilt (rad), ground z (m)]; the tilt's running maximum goes to
    ``stats[ST_TILT]``.
    """
    s = 0.0
    for k in range(7):
        s += q[k]
    for k in range(6):
        s += v[k]
    if not math.isfinite(s):
        return 1
    qx, qy = q[3], q[4]
    tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
    if tilt > stats[ST_TILT]:
        stats[ST_TILT] = tilt
    if tilt > limits[0]:
        return 2
    if q[2] < limits[1]:
        return 3
    return 0


@njit(cache=True, fastmath=False)
def fused_stage_repeat(
    stage: int,
    reps: int,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    par: np.ndarray,
    st: np.ndarray,
    out: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,
) -> float:
    """Run one stage of the fused step ``reps`` times on the loop's buffers (benchmarks).

    Stages: 0 object state + true F/T wrenches, 1 reference model, 2 object wrench, 3 pinv
    allocation, 4 drone controllers (FL lookup included), 5 the FL lookups alone (2n), 6
    motors + root-joint wrench. Timing ``reps`` against ``0`` repetitions from Python gives the
    cost inside compiled code, without the dispatch. Returns a checksum (keeps the work).
    """
    n = flags[F_N]
    m = flags[F_M]
    ost = out[off[O_STATE] : off[O_STATE] + 21]
    R = ost[0:9].reshape((3, 3))
    ref = out[off[O_REF] : off[O_REF] + 24]
    sc = par[off[P_SCAL] : off[P_SCAL] + 6]
    fdes = out[off[O_FDES] : off[O_FDES] + 6 * n].reshape((n, 6))
    cmd = out[off[O_CMD] : off[O_CMD] + 4 * n].reshape((n, 4))
    surf = par[off[P_SURF] : off[P_SURF] + m * m].reshape((m, m))
    srange = par[off[P_SRANGE] : off[P_SRANGE] + 3]
    fl_in = out[off[O_FLIN] : off[O_FLIN] + 4 * n].reshape((n, 4))
    acc = 0.0
    rdot_or = np.zeros(3)
    eta_f = np.zeros((n, 6))
    thr = np.zeros((n, 4))
    actual = np.zeros((n, 4))
    sat = np.empty(n, dtype=np.bool_)
    lim = np.empty(3)
    lim[0], lim[1], lim[2] = sc[SC_TMIN], sc[SC_TMAX], sc[SC_LAG]
    for _ in range(reps):
        if stage == 0:
            object_state_arrays(q, v, ost)
            sensor_wrenches(
                par[off[P_INERTIA] : off[P_INERTIA] + 36 * n].reshape((n, 6, 6)),
                par[off[P_GRAVITY] : off[P_GRAVITY] + 18 * n].reshape((n, 6, 3)),
                par[off[P_ROTOR] : off[P_ROTOR] + 24 * n].reshape((n, 6, 4)),
                par[off[P_PMOUNT] : off[P_PMOUNT] + 3 * n].reshape((n, 3)),
                R, v, a, st[off[S_ACTUAL] : off[S_ACTUAL] + 4 * n].reshape((n, 4)),
                out[off[O_FBODY] : off[O_FBODY] + 6 * n].reshape((n, 6)),
                out[off[O_FTRUE] : off[O_FTRUE] + 6 * n].reshape((n, 6)),
            )  # fmt: skip
            acc += out[off[O_FTRUE]]
        elif stage == 1:
            reference_step(
                ost[9:12], R, q[0:3], ost[12:15], ost[15:18], par[off[P_GOAL] : off[P_GOAL] + 3],
                np.zeros(3), sc[SC_PSI_GOAL], sc[SC_DT], par[off[P_REFPAR] : off[P_REFPAR] + 16],
                par[off[P_IINV] : off[P_IINV] + 9].reshape((3, 3)), flags[F_INTEGRAL] != 0,
                rdot_or, ref,
            )  # fmt: skip
            acc += ref[0]
        elif stage == 2:
            _object_wrench(
                R, ref, par[off[P_OBJI] : off[P_OBJI] + 36].reshape((6, 6)),
                par[off[P_OBJC] : off[P_OBJC] + 3], par[off[P_GVEC] : off[P_GVEC] + 3],
                out[off[O_FOD] : off[O_FOD] + 6],
            )  # fmt: skip
            acc += out[off[O_FOD]]
        elif stage == 3:
            pinv_allocate(
                R, out[off[O_FOD] : off[O_FOD] + 6],
                par[off[P_K] : off[P_K] + 36 * n].reshape((6 * n, 6)), fdes,
            )  # fmt: skip
            acc += fdes[0, 0]
        elif stage == 4:
            drone_step(
                fdes, out[off[O_FUSE] : off[O_FUSE] + 6 * n].reshape((n, 6)), eta_f, ref[12:18],
                R, ost[9:12], ost[15:18], ref[2], sc[SC_DT],
                par[off[P_DBODY] : off[P_DBODY] + 3 * n].reshape((n, 3)),
                par[off[P_RBS] : off[P_RBS] + 9 * n].reshape((n, 3, 3)),
                par[off[P_MIXERS] : off[P_MIXERS] + 16 * n].reshape((n, 4, 4)),
                par[off[P_MI] : off[P_MI] + n], par[off[P_MSHARE] : off[P_MSHARE] + n],
                par[off[P_GAINS] : off[P_GAINS] + 34], surf, srange, flags[F_LINEAR] != 0,
                flags[F_FF] != 0, cmd, out[off[O_U] : off[O_U] + 6 * n].reshape((n, 6)), fl_in,
                out[off[O_ATT] : off[O_ATT] + 2 * n].reshape((n, 2)),
                out[off[O_RZ] : off[O_RZ] + n], out[off[O_COLL] : off[O_COLL] + n], sat,
            )  # fmt: skip
            acc += cmd[0, 0]
        elif stage == 5:
            for i in range(n):
                acc += _surface(surf, srange[0], srange[1], srange[2], fl_in[i, 0], fl_in[i, 2])
                acc += _surface(surf, srange[0], srange[1], srange[2], fl_in[i, 1], fl_in[i, 3])
        else:
            apply_thrusts(
                cmd, lim, thr, par[off[P_EFF] : off[P_EFF] + 4 * n].reshape((n, 4)), actual,
                par[off[P_BJOINT] : off[P_BJOINT] + 24 * n].reshape((6, 4 * n)), fext,
            )  # fmt: skip
            acc += fext[0]
    return acc


#: Names of the stages of :func:`fused_stage_repeat`, in order.
FUSED_STAGES = (
    "sensors (object state + F/T)",
    "reference",
    "object wrench",
    "allocation (pinv)",
    "drone controllers (FL incl.)",
    "FL lookups",
    "motors",
)
