"""One control step, composed from the stages' compiled functions on the packed state.

Each stage's arithmetic lives once, in its domain module; this module only says which stage
reads and writes which segments of the packed state (:mod:`ct_pin.sim.layout`) and in what
order. The run loop (:mod:`ct_pin.sim.loop`) calls, per control step, around Pinocchio's
``aba`` (before) and the integrator (after):

- :func:`step_pinv` or :func:`step_qp`: the whole step in one call when the allocation and
  the drones' controllers are built in and nothing is estimated (the common case);
  :func:`step_pinv_estimate` and :func:`step_qp_estimate` the same with ``estimation:``;
- otherwise the parts, with a Python allocator or per-drone controller in between:
  :func:`sense` -> allocation (:func:`allocate_pinv`, :func:`allocate_qp` or Python) ->
  :func:`estimate_payload` (with ``estimation:``) -> :func:`control_drones` (built-in
  controllers), or :func:`prepare_readings` -> Python controllers -> :func:`apply_commands`.

Stages, in order (paper equations in brackets):

1. object state (broadcast):       :func:`ct_pin.signals.object_state_arrays`
2. true contact wrenches [11-13]:  :func:`ct_pin.plant.sensors.sensor_wrenches`
3. what the sensors report:        :func:`ct_pin.plant.sensors.measure_readings`
4. reference model [14-19]:        :func:`ct_pin.control.reference.reference_step`
5. object wrench [20]:             :func:`ct_pin.control.object_wrench.object_wrench`
6. allocation [21-22]:             :func:`ct_pin.control.allocation.pinv_allocate` or
                                   :func:`ct_pin.control.qp_structured.allocate_world`
                                   (per-drone beliefs: each drone's own F_o^d and its rows)
6b. payload estimation (optional): :func:`ct_pin.estimation.online.bank_sample` and, at the
                                   estimation rate, :func:`ct_pin.estimation.online.bank_solve`
7. each drone's reading:           :func:`ct_pin.control.drone.process_readings`
8. each drone [23-26], FL, mixer:  :func:`ct_pin.control.drone.drone_step`
9. motors, faults, joint wrench:   :func:`ct_pin.plant.dynamics.apply_thrusts`
10. statistics, the allocation's implied thrusts and the divergence check
    (:func:`record_statistics`, :func:`record_allocation`, :func:`state_check`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ct_pin.control.allocation import pinv_allocate, pinv_up_allocate
from ct_pin.control.drone import clip_rotor_commands, drone_step, process_readings
from ct_pin.control.object_wrench import object_wrench
from ct_pin.control.qp_structured import STATUS_NON_FINITE, allocate_world
from ct_pin.control.reference import reference_step
from ct_pin.control.trajectory import PIECE, trajectory_at
from ct_pin.estimation.online import EST_CENTRALISED, bank_sample, bank_solve, estimates_moved
from ct_pin.jit import njit
from ct_pin.plant.dynamics import apply_thrusts, rkmk_stage
from ct_pin.plant.sensors import measure_readings, sensor_wrenches
from ct_pin.signals import object_state_arrays
from ct_pin.sim.layout import Flag, Seg, Stat

#: Divergence codes of :func:`state_check`.
CHECK_OK, CHECK_NON_FINITE, CHECK_TILT, CHECK_BELOW_GROUND = 0, 1, 2, 3
CHECK_ENVELOPE, CHECK_WORKSPACE = 4, 5


@njit(cache=True, fastmath=False)
def _s(buf: np.ndarray, off: np.ndarray, seg: int) -> np.ndarray:
    """Segment ``seg`` of ``buf``, flat (a view; ``off[seg + 1]`` ends it)."""
    return buf[off[seg] : off[seg + 1]]


@njit(cache=True, fastmath=False)
def sense(
    q: np.ndarray,  # (7,) free-flyer configuration
    v: np.ndarray,  # (6,) local velocity
    a: np.ndarray,  # (6,) local acceleration under the thrusts now acting (pin.aba)
    buf: np.ndarray,  # the packed state (ct_pin.sim.layout)
    off: np.ndarray,  # its segment offsets
    flags: np.ndarray,  # int64 switches (Flag)
) -> None:
    """Stages 1-5: object state, true and measured F/T wrenches, reference, F_o^d.

    With a trajectory (``Flag.TRAJECTORY``) the reference model's desired position, yaw,
    velocity and acceleration (``GOAL``, ``GOAL_YAW``, ``GOAL_VEL``, ``GOAL_ACC``) are first
    evaluated from ``TRAJ`` at this step's time ``STATS[STEPS] * DT`` (the steps taken before
    this one); otherwise they keep the fixed goal and zeros.
    """
    n = flags[Flag.N]
    R = _s(buf, off, Seg.R).reshape((3, 3))
    eta, vel, omega = _s(buf, off, Seg.ETA), _s(buf, off, Seg.VEL), _s(buf, off, Seg.OMEGA)
    object_state_arrays(q, v, R, eta, vel, omega)
    f_body = _s(buf, off, Seg.F_TRUE_BODY).reshape((n, 6))
    f_true = _s(buf, off, Seg.F_TRUE).reshape((n, 6))
    sensor_wrenches(
        _s(buf, off, Seg.DRONE_INERTIA).reshape((n, 6, 6)),
        _s(buf, off, Seg.DRONE_GRAVITY).reshape((n, 6, 3)),
        _s(buf, off, Seg.ROTOR_WRENCH).reshape((n, 6, 4)),
        _s(buf, off, Seg.P_MOUNT).reshape((n, 3)),
        R, v, a, _s(buf, off, Seg.ACTUAL_THRUST).reshape((n, 4)), f_body, f_true,
    )  # fmt: skip
    stats = _s(buf, off, Seg.STATS)
    bias = _s(buf, off, Seg.BIAS).reshape((n, 6))
    measure_readings(
        f_body, f_true, R, _s(buf, off, Seg.R_BODY_SENSOR).reshape((n, 3, 3)),
        flags[Flag.NOISY] != 0, _s(buf, off, Seg.NOISE).reshape((n, 6)),
        _s(buf, off, Seg.NOISE_STD).reshape((n, 6)), bias,
        _s(buf, off, Seg.DROPOUT), flags[Flag.DELAY] != 0,
        _s(buf, off, Seg.FT_PREVIOUS).reshape((n, 6)),
        stats[Stat.DELAY_STARTED : Stat.DELAY_STARTED + 1],
        _s(buf, off, Seg.F_MEAS).reshape((n, 6)),
    )  # fmt: skip
    dt = _s(buf, off, Seg.DT)[0]
    if flags[Flag.DRIFTING]:  # a drifting bias, for the next step's reading
        drift = _s(buf, off, Seg.DRIFT).reshape((n, 6))
        for i in range(n):
            for k in range(6):
                bias[i, k] += drift[i, k] * dt
    acc, ref_vel = _s(buf, off, Seg.REF_ACC), _s(buf, off, Seg.REF_VEL)
    alpha = _s(buf, off, Seg.REF_ALPHA)
    goal, goal_yaw = _s(buf, off, Seg.GOAL), _s(buf, off, Seg.GOAL_YAW)
    goal_vel, goal_acc = _s(buf, off, Seg.GOAL_VEL), _s(buf, off, Seg.GOAL_ACC)
    if flags[Flag.TRAJECTORY]:
        traj = _s(buf, off, Seg.TRAJ)
        goal_yaw[0] = trajectory_at(
            traj.reshape((traj.shape[0] // PIECE, PIECE)), stats[Stat.STEPS] * dt, goal,
            goal_vel, goal_acc,
        )  # fmt: skip
    reference_step(
        eta, R, q[0:3], vel, omega, goal, goal_yaw[0], goal_vel, goal_acc,
        dt, _s(buf, off, Seg.REF_PARAMS),
        _s(buf, off, Seg.INERTIA_INV_BODY).reshape((3, 3)), flags[Flag.INTEGRAL] != 0,
        _s(buf, off, Seg.RDOT_OR), acc, ref_vel, _s(buf, off, Seg.REF_ETA), alpha,
        _s(buf, off, Seg.S_O), _s(buf, off, Seg.E_O),
    )  # fmt: skip
    object_wrench(
        R, ref_vel, acc, alpha, _s(buf, off, Seg.OBJ_INERTIA).reshape((6, 6)),
        _s(buf, off, Seg.OBJ_CG), _s(buf, off, Seg.GRAVITY_VEC),
        _s(buf, off, Seg.WRENCH_OBJ_DES),
    )  # fmt: skip


@njit(cache=True, fastmath=False)
def allocate_pinv(buf: np.ndarray, off: np.ndarray, flags: np.ndarray) -> None:
    """Stage 6 with the precomputed (weighted) pseudo-inverse (``PINV``).

    With per-drone beliefs (``Flag.BELIEFS``, decentralised estimation fed back) drone i
    computes its own F_o^d (eq. 20 with ``BELIEF_OBJ_INERTIA[i]``, ``BELIEF_OBJ_CG[i]`` and
    its own eq. 18 gains, ``BELIEF_ALPHA_SCALE[i]`` times the shared alpha, into
    ``BELIEF_WRENCH_OBJ_DES[i]``) and applies its own rows ``BELIEF_PINV_ROWS[i]`` of its own
    pseudo-inverse; ``UNALLOCATED`` is then 0 by definition.
    """
    n = flags[Flag.N]
    if flags[Flag.BELIEFS]:
        _allocate_beliefs(buf, off, n)
        return
    pinv_allocate(
        _s(buf, off, Seg.R).reshape((3, 3)), _s(buf, off, Seg.WRENCH_OBJ_DES),
        _s(buf, off, Seg.PINV).reshape((6 * n, 6)),
        _s(buf, off, Seg.F_DES).reshape((n, 6)),
    )  # fmt: skip
    if flags[Flag.TILTED]:  # tilted mounts: the allocation's part per unit up vector
        pinv_up_allocate(
            _s(buf, off, Seg.R).reshape((3, 3)), _s(buf, off, Seg.PINV_UP).reshape((6 * n, 3)),
            _s(buf, off, Seg.F_DES).reshape((n, 6)),
        )  # fmt: skip
    _s(buf, off, Seg.UNALLOCATED)[:] = 0.0


@njit(cache=True, fastmath=False)
def _allocate_beliefs(buf: np.ndarray, off: np.ndarray, n: int) -> None:
    """Each drone's F_i^d from its own belief (see :func:`allocate_pinv`)."""
    R = _s(buf, off, Seg.R).reshape((3, 3))
    ref_vel, acc = _s(buf, off, Seg.REF_VEL), _s(buf, off, Seg.REF_ACC)
    alpha, gvec = _s(buf, off, Seg.REF_ALPHA), _s(buf, off, Seg.GRAVITY_VEC)
    inertia = _s(buf, off, Seg.BELIEF_OBJ_INERTIA).reshape((n, 6, 6))
    cg = _s(buf, off, Seg.BELIEF_OBJ_CG).reshape((n, 3))
    rows = _s(buf, off, Seg.BELIEF_PINV_ROWS).reshape((n, 6, 6))
    fod = _s(buf, off, Seg.BELIEF_WRENCH_OBJ_DES).reshape((n, 6))
    fdes = _s(buf, off, Seg.F_DES).reshape((n, 6))
    alpha_scale = _s(buf, off, Seg.BELIEF_ALPHA_SCALE)
    alpha_i = np.empty(3)
    for i in range(n):
        # eq. 18's alpha is linear in kp_eta and kd_eta, which drone i's gain scaling rescales
        for k in range(3):
            alpha_i[k] = alpha[k] * alpha_scale[i]
        object_wrench(R, ref_vel, acc, alpha_i, inertia[i], cg[i], gvec, fod[i])
        # into its own row: a leading-axis slice of a C array is C, pinv_allocate's own type
        pinv_allocate(R, fod[i], rows[i], fdes[i : i + 1])
    _s(buf, off, Seg.UNALLOCATED)[:] = 0.0


@njit(cache=True, fastmath=False)
def estimate_payload(
    q: np.ndarray,  # (7,) free-flyer configuration
    v: np.ndarray,  # (6,) local velocity
    a: np.ndarray,  # (6,) local acceleration under the thrusts now acting (pin.aba)
    buf: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
) -> int:
    """Stage 6b: this step's sample for every payload estimator, and their solve at the rate.

    From control step ``Flag.EST_START`` on (``STATS[STEPS]`` counts the steps before this
    one) every ``Flag.EST_SAMPLE_EVERY``-th step adds a sample (``F_MEAS``, ``F_DES`` after
    the allocation; ``estimation.sample_hz``, every step by default); every
    ``Flag.EST_EVERY``-th step solves into ``EST_THETA`` and ``EST_EXCITATION`` (a multiple
    of the former, so every solve follows a sample).
    Returns 1 when this step solved and some estimate moved by more than the feedback's
    tolerances since it was last fed back (``EST_FED``; :func:`estimates_moved`): the
    feedback is due. Else 0.
    """
    k = int(_s(buf, off, Seg.STATS)[Stat.STEPS]) - flags[Flag.EST_START]
    if k < 0:
        return 0
    sample = k % flags[Flag.EST_SAMPLE_EVERY] == 0
    solve = (k + 1) % flags[Flag.EST_EVERY] == 0
    if not (sample or solve):  # most steps at sample_hz below the control rate: no views
        return 0
    n = flags[Flag.N]
    law, p = flags[Flag.ESTIMATION], flags[Flag.EST_PARAMS]
    scale, row_scale = _s(buf, off, Seg.EST_SCALE), _s(buf, off, Seg.EST_ROW_SCALE)
    config = _s(buf, off, Seg.EST_CONFIG)
    belief = _s(buf, off, Seg.EST_THETA_BELIEF).reshape((n, 10))
    info = _s(buf, off, Seg.EST_INFO).reshape((n, 10, 10))
    vec = _s(buf, off, Seg.EST_VEC).reshape((n, 10))
    if sample:
        bank_sample(
            _s(buf, off, Seg.R).reshape((3, 3)), v, a, law, p, _s(buf, off, Seg.GRAVITY_VEC),
            _s(buf, off, Seg.P_MOUNT).reshape((n, 3)), _s(buf, off, Seg.F_MEAS).reshape((n, 6)),
            _s(buf, off, Seg.F_DES).reshape((n, 6)), flags[Flag.BELIEFS] != 0,
            _s(buf, off, Seg.BELIEF_WRENCH_OBJ_DES).reshape((n, 6)),
            _s(buf, off, Seg.BELIEF_OBJ_CG).reshape((n, 3)),
            _s(buf, off, Seg.EST_SHARE).reshape((n, 6, 6)), scale, row_scale, config[0], belief,
            info, vec, _s(buf, off, Seg.EST_SAMPLES), _s(buf, off, Seg.EST_WORK),
            _s(buf, off, Seg.EST_THETA).reshape((n, 10)), config[4],
        )  # fmt: skip
    if solve:
        bank_solve(
            1 if law == EST_CENTRALISED else n, p, scale, config[1], belief, info, vec,
            _s(buf, off, Seg.EST_THETA).reshape((n, 10)),
            _s(buf, off, Seg.EST_EXCITATION).reshape((n, 2)),
        )  # fmt: skip
        ok, moved = np.empty(n), np.empty(n)
        due = estimates_moved(
            1 if law == EST_CENTRALISED else n, _s(buf, off, Seg.EST_THETA).reshape((n, 10)),
            _s(buf, off, Seg.EST_FED).reshape((n, 4)), config[2], config[3], ok, moved,
        )  # fmt: skip
        return 1 if due else 0
    return 0


@njit(cache=True, fastmath=False)
def allocate_qp(
    buf: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    rows: np.ndarray,  # the compiled QP's model and workspace (qp_structured.KernelData)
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
    """Stage 6 with the thrust-bounded QP (``QpAllocator(solver="structured")``).

    A non-finite demand falls back to the weighted pseudo-inverse in ``PINV``, as
    ``QpAllocator`` does. Returns the QP's status (``qp_structured.STATUS_*``).
    """
    n = flags[Flag.N]
    R = _s(buf, off, Seg.R).reshape((3, 3))
    fod = _s(buf, off, Seg.WRENCH_OBJ_DES)
    fdes = _s(buf, off, Seg.F_DES).reshape((n, 6))
    unalloc = _s(buf, off, Seg.UNALLOCATED)
    status = allocate_world(
        rows, limits, drone, params, ws_f, ws_i, ws_b, scratch, R, fod, fdes, unalloc,
        thrusts, active, info,
    )  # fmt: skip
    if status == STATUS_NON_FINITE:
        pinv_allocate(R, fod, _s(buf, off, Seg.PINV).reshape((6 * n, 6)), fdes)
        if flags[Flag.TILTED]:
            pinv_up_allocate(R, _s(buf, off, Seg.PINV_UP).reshape((6 * n, 3)), fdes)
        unalloc[:] = 0.0
    else:  # the QP's implied thrusts are record_allocation's (round-off): not computed twice
        implied = _s(buf, off, Seg.IMPLIED_THRUST).reshape((n, 4))
        for i in range(n):
            for k in range(4):
                implied[i, k] = thrusts[i, k]
        _s(buf, off, Seg.IMPLIED_STEP)[0] = _s(buf, off, Seg.STATS)[Stat.STEPS] + 1.0
    return status


# inlined in numba's IR: a level less of relinking its callees (docs/performance.md)
@njit(cache=True, fastmath=False, inline="always")
def prepare_readings(buf: np.ndarray, off: np.ndarray, flags: np.ndarray) -> None:
    """Stage 7: each drone's own reading processing (hold a non-finite one, filter)."""
    n = flags[Flag.N]
    stats = _s(buf, off, Seg.STATS)
    stats[Stat.HELD] += process_readings(
        _s(buf, off, Seg.F_MEAS).reshape((n, 6)),
        _s(buf, off, Seg.F_DES).reshape((n, 6)), _s(buf, off, Seg.FT_ALPHA)[0],
        _s(buf, off, Seg.LAST_FT).reshape((n, 6)),
        _s(buf, off, Seg.FT_FILTERED).reshape((n, 6)),
        stats[Stat.FILTER_STARTED : Stat.FILTER_STARTED + 1],
        _s(buf, off, Seg.F_USED).reshape((n, 6)), _s(buf, off, Seg.HELD),
    )  # fmt: skip


# inlined in numba's IR: a level less of relinking its callees (docs/performance.md)
@njit(cache=True, fastmath=False, inline="always")
def _actuate(buf: np.ndarray, off: np.ndarray, flags: np.ndarray, fext: np.ndarray) -> None:
    """Stages 9-10: the rotor commands to the motors and the joint force; statistics."""
    n = flags[Flag.N]
    cmd = _s(buf, off, Seg.THRUST_CMD).reshape((n, 4))
    apply_thrusts(
        cmd, _s(buf, off, Seg.MOTOR), _s(buf, off, Seg.ROTOR_BOUNDS).reshape((2, n, 4)),
        _s(buf, off, Seg.MOTOR_THRUST).reshape((n, 4)),
        _s(buf, off, Seg.EFFECTIVENESS).reshape((n, 4)),
        _s(buf, off, Seg.STUCK).reshape((n, 4)),
        _s(buf, off, Seg.ACTUAL_THRUST).reshape((n, 4)),
        _s(buf, off, Seg.B_JOINT).reshape((6, 4 * n)), fext,
    )  # fmt: skip
    record_statistics(
        cmd, _s(buf, off, Seg.SATURATED), _s(buf, off, Seg.ETA)[2],
        _s(buf, off, Seg.STATS),
    )  # fmt: skip
    record_allocation(buf, off, flags)


@njit(cache=True, fastmath=False)
def control_drones(buf: np.ndarray, off: np.ndarray, flags: np.ndarray, fext: np.ndarray) -> None:
    """Stages 7-10 with the built-in drone controllers (FL FT-FC or the linear map)."""
    n = flags[Flag.N]
    m = flags[Flag.M]
    prepare_readings(buf, off, flags)
    R = _s(buf, off, Seg.R).reshape((3, 3))
    drone_step(
        _s(buf, off, Seg.F_DES).reshape((n, 6)),
        _s(buf, off, Seg.F_USED).reshape((n, 6)),
        _s(buf, off, Seg.ETA_F).reshape((n, 6)), _s(buf, off, Seg.S_O), R,
        _s(buf, off, Seg.ETA), _s(buf, off, Seg.OMEGA), _s(buf, off, Seg.REF_ACC)[2],
        _s(buf, off, Seg.DT)[0], _s(buf, off, Seg.D_BODY).reshape((n, 3)),
        _s(buf, off, Seg.R_BODY_SENSOR).reshape((n, 3, 3)),
        _s(buf, off, Seg.MIXERS).reshape((n, 4, 4)), _s(buf, off, Seg.M_I),
        _s(buf, off, Seg.M_SHARE), _s(buf, off, Seg.GAINS).reshape((n, 32)),
        _s(buf, off, Seg.SURFACE).reshape((m, m)), _s(buf, off, Seg.SURFACE_RANGE),
        flags[Flag.LINEAR] != 0, flags[Flag.FEEDFORWARD] != 0,
        _s(buf, off, Seg.THRUST_CMD).reshape((n, 4)),
        _s(buf, off, Seg.U).reshape((n, 6)),
        _s(buf, off, Seg.FL_INPUTS).reshape((n, 4)),
        _s(buf, off, Seg.ATT_DES).reshape((n, 2)), _s(buf, off, Seg.RZ_DES),
        _s(buf, off, Seg.COLLECTIVE), _s(buf, off, Seg.SATURATED),
        _s(buf, off, Seg.ROTOR_BOUNDS).reshape((2, n, 4)), flags[Flag.KEEP_COLLECTIVE] != 0,
        flags[Flag.FL_FEEDBACK] != 0, _s(buf, off, Seg.COUPLE).reshape((n, 2)),
        flags[Flag.COUPLE] != 0,
    )  # fmt: skip
    _actuate(buf, off, flags, fext)


@njit(cache=True, fastmath=False)
def apply_commands(buf: np.ndarray, off: np.ndarray, flags: np.ndarray, fext: np.ndarray) -> None:
    """Stages 9-10 after controllers that wrote ``THRUST_CMD`` from Python (clipped here)."""
    n = flags[Flag.N]
    bounds = _s(buf, off, Seg.ROTOR_BOUNDS).reshape((2, n, 4))
    clip_rotor_commands(
        _s(buf, off, Seg.THRUST_CMD).reshape((n, 4)), bounds[0], bounds[1],
        _s(buf, off, Seg.SATURATED),
    )  # fmt: skip
    _actuate(buf, off, flags, fext)


@njit(cache=True, fastmath=False)
def step_pinv(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    buf: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,  # (6,) out: Pinocchio's root-joint force for the next integration
) -> None:
    """A whole control step with the pseudo-inverse and the built-in drone controllers."""
    sense(q, v, a, buf, off, flags)
    allocate_pinv(buf, off, flags)
    control_drones(buf, off, flags, fext)


@njit(cache=True, fastmath=False)
def step_pinv_estimate(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    buf: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,  # (6,) out: Pinocchio's root-joint force for the next integration
) -> int:
    """:func:`step_pinv` with stage 6b, the payload estimation (``estimation:``), in one call.

    A kernel of its own, so that only a run that estimates compiles the estimation stage;
    one call instead of the parts saves their dispatch. The estimation runs while
    ``flags[Flag.ESTIMATION]`` is set. Returns :func:`estimate_payload`'s flag: 1 when the
    feedback is due (0 while the estimation flag is clear).
    """
    sense(q, v, a, buf, off, flags)
    allocate_pinv(buf, off, flags)
    solved = 0
    if flags[Flag.ESTIMATION]:
        solved = estimate_payload(q, v, a, buf, off, flags)
    control_drones(buf, off, flags, fext)
    return solved


@njit(cache=True, fastmath=False)
def step_qp(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    buf: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,
    rows: np.ndarray,
    limits: np.ndarray,
    drone: np.ndarray,
    params: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    scratch: np.ndarray,
    thrusts: np.ndarray,
    active: np.ndarray,
    info: np.ndarray,
) -> int:
    """A whole control step with the structured QP and the built-in drone controllers."""
    sense(q, v, a, buf, off, flags)
    status = allocate_qp(
        buf, off, flags, rows, limits, drone, params, ws_f, ws_i, ws_b, scratch, thrusts,
        active, info,
    )  # fmt: skip
    control_drones(buf, off, flags, fext)
    return status


@njit(cache=True, fastmath=False)
def step_qp_estimate(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    buf: np.ndarray,
    off: np.ndarray,
    flags: np.ndarray,
    fext: np.ndarray,
    rows: np.ndarray,
    limits: np.ndarray,
    drone: np.ndarray,
    params: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    scratch: np.ndarray,
    thrusts: np.ndarray,
    active: np.ndarray,
    info: np.ndarray,
) -> int:
    """:func:`step_qp` with stage 6b, the payload estimation (``estimation:``), in one call.

    A kernel of its own, like :func:`step_pinv_estimate` (only a run that estimates with the
    QP compiles it). Returns ``2 status + solved``: the QP's status (:func:`allocate_qp`) and
    :func:`estimate_payload`'s flag (1 when the feedback is due; 0 while the estimation flag
    is clear), packed in one integer so that the call returns no tuple.
    """
    sense(q, v, a, buf, off, flags)
    status = allocate_qp(
        buf, off, flags, rows, limits, drone, params, ws_f, ws_i, ws_b, scratch, thrusts,
        active, info,
    )  # fmt: skip
    solved = 0
    if flags[Flag.ESTIMATION]:
        solved = estimate_payload(q, v, a, buf, off, flags)
    control_drones(buf, off, flags, fext)
    return 2 * status + solved


@njit(cache=True, fastmath=False)
def record_statistics(
    cmd: np.ndarray,  # (n, 4) this step's rotor commands (N)
    saturated: np.ndarray,  # (n,) 1.0 where a drone has a rotor at a bound
    psi: float,  # yaw (rad)
    stats: np.ndarray,  # the STATS segment (Stat), updated in place
) -> None:
    """The run statistics of one control step (steps, saturation, peak thrust, yaw)."""
    any_sat = False
    peak = cmd[0, 0]
    for i in range(cmd.shape[0]):
        any_sat = any_sat or saturated[i] != 0.0
        for k in range(4):
            if cmd[i, k] > peak:
                peak = cmd[i, k]
    stats[Stat.STEPS] += 1.0
    if any_sat:
        stats[Stat.SATURATED_STEPS] += 1.0
    if abs(psi) > stats[Stat.MAX_ABS_YAW]:
        stats[Stat.MAX_ABS_YAW] = abs(psi)
    if peak > stats[Stat.PEAK_THRUST]:
        stats[Stat.PEAK_THRUST] = peak


@njit(cache=True, fastmath=False)
def record_allocation(buf: np.ndarray, off: np.ndarray, flags: np.ndarray) -> None:
    """This step's implied rotor thrusts of the allocation, and their bound statistics.

    Whatever allocated ``F_DES`` (compiled, Python or a plug-in), the static thrusts it asks of
    drone i's rotors are ``t_i = A_i F_i^B + C_i z_B`` with ``F_i^B`` its contact wrench in B
    axes and ``z_B = R^T e_z`` (``IMPLIED_THRUST_MAP``; ``docs/allocation.md`` section 3).
    They go to ``IMPLIED_THRUST`` (N). ``STATS[BOUND_STEPS]`` counts the steps with a thrust
    within the tolerance ``ALLOC_BOX[8n]`` of, or beyond, the allocator's box
    ``EFFECTIVENESS * [ALLOC_BOX[4i + k], ALLOC_BOX[4n + 4i + k]]`` of rotor k of drone i;
    ``STATS[MAX_BOUND_VIOLATION]`` keeps the largest distance (N) of a thrust outside the
    physical box ``EFFECTIVENESS * ROTOR_BOUNDS`` (each rotor's own). A non-finite allocation
    counts in neither. An allocation that wrote ``IMPLIED_THRUST`` itself this step (the
    structured QP computes the same thrusts to round-off; ``IMPLIED_STEP`` holds the step,
    counted by :func:`record_statistics` before this) is only checked.
    """
    n = flags[Flag.N]
    R = _s(buf, off, Seg.R).reshape((3, 3))
    fdes = _s(buf, off, Seg.F_DES).reshape((n, 6))
    T = _s(buf, off, Seg.IMPLIED_THRUST_MAP).reshape((n, 4, 9))
    eff = _s(buf, off, Seg.EFFECTIVENESS).reshape((n, 4))
    out = _s(buf, off, Seg.IMPLIED_THRUST).reshape((n, 4))
    box = _s(buf, off, Seg.ALLOC_BOX)
    tol = box[8 * n]
    bounds = _s(buf, off, Seg.ROTOR_BOUNDS).reshape((2, n, 4))
    stats = _s(buf, off, Seg.STATS)
    given = _s(buf, off, Seg.IMPLIED_STEP)[0] == stats[Stat.STEPS]
    at_bound = False
    worst = 0.0
    for i in range(n):
        for k in range(4):
            if given:
                t = out[i, k]
            else:
                t = 0.0
                for a in range(3):  # [R^T f; R^T tau; R^T e_z] component a, times its columns
                    fa = R[0, a] * fdes[i, 0] + R[1, a] * fdes[i, 1] + R[2, a] * fdes[i, 2]
                    ta = R[0, a] * fdes[i, 3] + R[1, a] * fdes[i, 4] + R[2, a] * fdes[i, 5]
                    t += T[i, k, a] * fa + T[i, k, 3 + a] * ta + T[i, k, 6 + a] * R[2, a]
                out[i, k] = t
            e = eff[i, k]
            if t >= e * box[4 * n + 4 * i + k] - tol or t <= e * box[4 * i + k] + tol:
                at_bound = True
            beyond = max(t - e * bounds[1, i, k], e * bounds[0, i, k] - t)
            if beyond > worst:
                worst = beyond
    if at_bound:
        stats[Stat.BOUND_STEPS] += 1.0
    if worst > stats[Stat.MAX_BOUND_VIOLATION]:
        stats[Stat.MAX_BOUND_VIOLATION] = worst


@njit(cache=True, fastmath=False)
def state_check(q: np.ndarray, v: np.ndarray, buf: np.ndarray, off: np.ndarray) -> int:
    """The divergence checks on the state after a step: a ``CHECK_*`` code.

    ``LIMITS`` = [max tilt (rad), ground z (m), max distance of B's origin from ``GOAL`` (m),
    workspace lower corner (3), upper corner (3) (m)], in the order checked; the tilt's
    running maximum goes to ``STATS[MAX_TILT]``. ``cos(tilt) = R[2, 2] = 1 - 2 (qx^2 + qy^2)``.
    """
    s = 0.0
    for k in range(7):
        s += q[k]
    for k in range(6):
        s += v[k]
    if not math.isfinite(s):
        return CHECK_NON_FINITE
    qx, qy = q[3], q[4]
    tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
    stats = _s(buf, off, Seg.STATS)
    if tilt > stats[Stat.MAX_TILT]:
        stats[Stat.MAX_TILT] = tilt
    limits = _s(buf, off, Seg.LIMITS)
    if tilt > limits[0]:
        return CHECK_TILT
    if q[2] < limits[1]:
        return CHECK_BELOW_GROUND
    # The tracking envelope: distance from the current goal (GOAL; a trajectory moves it).
    goal = _s(buf, off, Seg.GOAL)
    e2 = 0.0
    for k in range(3):
        e2 += (q[k] - goal[k]) ** 2
    if e2 > limits[2] * limits[2]:
        return CHECK_ENVELOPE
    for k in range(3):
        if q[k] < limits[3 + k] or q[k] > limits[6 + k]:
            return CHECK_WORKSPACE
    return CHECK_OK


def kernel(name: str) -> Any:
    """The compiled function a simulation calls from Python by ``name`` (numba's dispatcher).

    A stage of this module, the plant's ``rkmk_stage`` or the estimation feedback's
    ``shared_belief`` and ``own_beliefs`` (:meth:`ct_pin.sim.loop.Simulation.compile_plan`
    names them).
    """
    if name in ("shared_belief", "own_beliefs"):  # runs without estimation never need them
        from ct_pin.sim import estimation

        return getattr(estimation, name)
    return rkmk_stage if name == "rkmk_stage" else globals()[name]
