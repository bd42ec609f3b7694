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
