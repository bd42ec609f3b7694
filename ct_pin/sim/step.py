"""Compiled kernels of the fused loop (:mod:`ct_pin.sim.loop`): one call per control step.

They reuse the per-stage kernels of :mod:`ct_pin.kernels` (sensors, reference model, drones,
motors) on slices of three packed arrays, and add the object wrench (Pinocchio's free-flyer
RNEA written out), the pinv allocation, the compiled QP allocation (:mod:`.qp_structured`),
the reading processing and the divergence check.
"""

from __future__ import annotations

import math

import numpy as np

from ct_pin.control.drone import drone_step
from ct_pin.control.fuzzy import _surface
from ct_pin.control.qp_structured import STATUS_NON_FINITE, allocate_world
from ct_pin.control.reference import reference_step
from ct_pin.jit import njit
from ct_pin.plant.dynamics import apply_thrusts
from ct_pin.plant.sensors import sensor_wrenches
from ct_pin.signals import object_state_arrays

AVAILABLE = True  # numba is a dependency; kept for the callers that still ask

__all__ = ["AVAILABLE"]


# Segments of the packed arrays of ct_pin.sim.loop.FusedLoop: ``off[X]`` is the offset of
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
O_ATT, O_RZ, O_COLL, O_SAT, O_HELD, O_FBODY, O_FUSE, O_UNALLOC = 39, 40, 41, 42, 43, 44, 45, 46
N_SEGMENTS = 47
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
    allocation and :func:`fused_act`; with 1 the caller allocates (Python) and calls
    :func:`fused_act`. The same arithmetic as the staged loop (``Simulation.control_step``).
    """
    _sense(q, v, a, err, par, st, out, off, flags)
    if flags[F_MODE] != 0:
        return
    n = flags[F_N]
    ost = out[off[O_STATE] : off[O_STATE] + 21]
    pinv_allocate(
        ost[0:9].reshape((3, 3)), out[off[O_FOD] : off[O_FOD] + 6],
        par[off[P_K] : off[P_K] + 36 * n].reshape((6 * n, 6)),
        out[off[O_FDES] : off[O_FDES] + 6 * n].reshape((n, 6)),
    )  # fmt: skip
    fused_act(par, st, out, off, flags, fext)


@njit(cache=True, fastmath=False)
def fused_sense_qp(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    err: np.ndarray,
    par: np.ndarray,
    st: np.ndarray,
    out: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,
    rows: np.ndarray,  # the compiled QP (qp_structured.KernelData)
    limits: np.ndarray,
    drone: np.ndarray,
    params: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    scratch: np.ndarray,
    thrusts: np.ndarray,  # (n, 4) out: the QP's implied rotor thrusts
    active: np.ndarray,  # (n, 4) int8 out: active rotor bounds
    info: np.ndarray,  # (4,) int64 out: stage steps and codes
) -> int:
    """:func:`fused_sense` with the thrust-bounded QP allocation compiled in the same call.

    The allocation is :func:`ct_pin.control.qp_structured.allocate_world`, the kernel behind
    ``QpAllocator(solver="structured")``; a non-finite demand falls back to the weighted
    pseudo-inverse (packed as ``P_K``), as ``QpAllocator`` does. Returns the QP's status
    (``qp_kernel.STATUS_*``).
    """
    _sense(q, v, a, err, par, st, out, off, flags)
    n = flags[F_N]
    ost = out[off[O_STATE] : off[O_STATE] + 21]
    R = ost[0:9].reshape((3, 3))
    fod = out[off[O_FOD] : off[O_FOD] + 6]
    fdes = out[off[O_FDES] : off[O_FDES] + 6 * n].reshape((n, 6))
    unalloc = out[off[O_UNALLOC] : off[O_UNALLOC] + 6]
    status = allocate_world(
        rows, limits, drone, params, ws_f, ws_i, ws_b, scratch, R, fod, fdes, unalloc,
        thrusts, active, info,
    )  # fmt: skip
    if status == STATUS_NON_FINITE:
        pinv_allocate(R, fod, par[off[P_K] : off[P_K] + 36 * n].reshape((6 * n, 6)), fdes)
        unalloc[:] = 0.0
    fused_act(par, st, out, off, flags, fext)
    return status


@njit(cache=True, fastmath=False)
def _sense(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    err: np.ndarray,
    par: np.ndarray,
    st: np.ndarray,
    out: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
) -> None:
    """Object state, true and measured F/T wrenches, reference model, F_o^d."""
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
    apply_thrusts(  # thrust_min, thrust_max, lag gain: consecutive in P_SCAL
        cmd, sc[SC_TMIN : SC_TMIN + 3], st[off[S_THRUST] : off[S_THRUST] + 4 * n].reshape((n, 4)),
        par[off[P_EFF] : off[P_EFF] + 4 * n].reshape((n, 4)),
        st[off[S_ACTUAL] : off[S_ACTUAL] + 4 * n].reshape((n, 4)),
        par[off[P_BJOINT] : off[P_BJOINT] + 24 * n].reshape((6, 4 * n)), fext,
    )  # fmt: skip
    # --- statistics of the step (as ct_pin.sim.run keeps them)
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
    lim = sc[SC_TMIN : SC_TMIN + 3]  # thrust_min, thrust_max, lag gain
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
