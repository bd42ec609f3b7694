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
