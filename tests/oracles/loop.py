"""The run loop again, staged in Python from the numpy oracles of :mod:`tests.oracles.stages`.

:func:`run_oracle` flies a scenario the way the package's loop does (same stage order, same
random draws, same divergence rules) but with every stage's arithmetic computed by the oracles
and with state of its own. It takes only *parameters* from :class:`ct_pin.sim.loop.Simulation`
(geometry, gains, static matrices, the initial state). Faults are evaluated from the scenario's
list at every step, without the package's event timeline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ct_pin.config.scenario import Scenario
from ct_pin.control.allocation import BOUND_TOL, AllocationLimits, QpAllocator, make_allocator
from ct_pin.control.reference import Reference
from ct_pin.sim.loop import Simulation, allocation_limits, tracking_envelope
from ct_pin.sim.records import DroneOutputs, RunLog, StepRecord
from ct_pin.spatial import FloatArray
from tests.oracles.stages import (
    OracleDrones,
    OraclePlant,
    OracleReference,
    object_state,
    object_wrench_rnea,
    sensor_to_body,
    to_world,
    trajectory_numpy,
    true_wrenches,
)


def bilinear(values: FloatArray, lo: float, hi: float, x: FloatArray, y: FloatArray) -> FloatArray:
    """Bilinear interpolation of ``values[y index, x index]`` on a regular grid, in numpy."""
    m = values.shape[0]
    h = (hi - lo) / (m - 1)
    s = (np.clip(x, lo, hi) - lo) / h
    t = (np.clip(y, lo, hi) - lo) / h
    i = np.minimum(np.floor(s).astype(int), m - 2)
    j = np.minimum(np.floor(t).astype(int), m - 2)
    s, t = s - i, t - j
    v00, v01 = values[j, i], values[j, i + 1]
    v10, v11 = values[j + 1, i], values[j + 1, i + 1]
    return (1 - t) * ((1 - s) * v00 + s * v01) + t * ((1 - s) * v10 + s * v11)


def pinv_world(
    R: FloatArray, wrench_world: FloatArray, K_body: FloatArray, K_up: FloatArray | None = None
) -> FloatArray:
    """``F_i^W = blockdiag(R, R) (K_i blockdiag(R, R)^T F_o^W + K_up_i R^T e_z)`` (n, 6)."""
    Rb = np.kron(np.eye(2), R)
    F_body = K_body @ (Rb.T @ wrench_world)
    if K_up is not None:  # tilted mounts
        F_body = F_body + K_up @ R[2]
    return (F_body.reshape(-1, 3) @ R.T).reshape(-1, 6)


@dataclass
class OracleRun:
    """The oracle's log (the arrays of ``log.npz``), exit reason and statistics."""

    log: dict[str, np.ndarray]
    exit: str
    stats: dict[str, Any]


def _faults_at(sc: Scenario, n: int, t: float, base_std: FloatArray, base_bias: FloatArray):
    """Effectiveness, stuck, bias, std, dropout at time t, from the fault list."""
    eff, stuck = np.ones((n, 4)), np.full((n, 4), np.nan)
    bias = np.tile(base_bias, (n, 1))
    var = np.tile(base_std**2, (n, 1))
    dropout = np.zeros(n, dtype=bool)
    for f in sc.faults:
        if not (t >= f.at and (f.duration <= 0 or t < f.at + f.duration)):
            continue
        i = f.drone - 1
        if f.kind == "rotor_effectiveness":
            eff[i, f.rotor - 1] = min(eff[i, f.rotor - 1], f.effectiveness)
        elif f.kind == "drone_lost":
            eff[i] = 0.0
        elif f.kind == "rotor_stuck":
            stuck[i, f.rotor - 1] = f.thrust
        elif f.kind == "sensor_bias":
            bias[i] += np.r_[f.force, f.torque]
        elif f.kind == "sensor_drift":
            bias[i] += (t - f.at) * np.r_[f.force, f.torque]
        elif f.kind == "sensor_noise":
            var[i] += np.array([f.force_std] * 3 + [f.torque_std] * 3) ** 2
        elif f.kind == "sensor_dropout":
            dropout[i] = True
    return eff, stuck, bias, np.sqrt(var), dropout


def run_oracle(sc: Scenario, qp_solver: str | None = None) -> OracleRun:
    """Fly ``sc`` with the oracles (see the module docstring).

    Args:
        sc: the scenario.
        qp_solver: for ``allocator.type: qp``, the qpsolvers backend that allocates (default:
            the scenario's solver, ``daqp`` in place of the package's ``structured``).
    """
    sim = Simulation(sc)  # parameters only
    n, dt = sim.n, sim.control_dt
    plant = OraclePlant(sim.plant, sim.plant.q, sim.plant.v)
    plant.apply_command(sim.hover_thrusts())
    c = sim.controllers
    fl = None
    if sc.controller.type == "fuzzy":
        lo, hi = c.rule_base.input_universe
        fl = lambda x, y: bilinear(c.surface_values, lo, hi, x, y)  # noqa: E731
    drones = OracleDrones(c, dt, fl)
    ref_model = OracleReference(sim.reference)
    ow_inertia = sim.object_wrench.inertia
    gravity = sim.am.model.gravity
    if sc.allocator.type == "qp":
        limits: AllocationLimits = allocation_limits(sc, c, sim.geometry)
        solver = qp_solver or ("daqp" if limits.solver == "structured" else limits.solver)
        allocator: Any = QpAllocator(sim.geometry, _with_solver(limits, solver))
        K_body = K_up = None
    else:
        allocator = None
        pinv_allocator = make_allocator(
            sc.allocator.type, sim.geometry, allocation_limits(sc, c, sim.geometry)
        )
        K_body = getattr(pinv_allocator, "K_body", None)
        K_up = getattr(pinv_allocator, "K_up_body", None)  # tilted mounts
        K_up = K_up if K_up is not None and np.any(K_up) else None
    informed = np.ones((n, 4))
    rng = np.random.default_rng(sc.seed)
    s = sim.sensors
    noisy = bool(s.std.any() or s.bias.any()) or any(
        f.kind in ("sensor_noise", "sensor_bias", "sensor_drift") for f in sc.faults
    )
    previous: FloatArray | None = None
    steps = round(sc.duration * sc.rates.control_hz)
    decim = max(1, round(sc.rates.control_hz / sc.rates.log_hz))
    log = RunLog(n, steps // decim + 2)
    max_tilt_rad = math.radians(sc.limits.max_tilt_deg)
    envelope = tracking_envelope(sc)
    ws_lo = np.array(sc.limits.workspace_min) - sc.limits.workspace_margin
    ws_hi = np.array(sc.limits.workspace_max) + sc.limits.workspace_margin
    r = sc.rotors
    # the QP's own box keeps its margins; the pseudo-inverses report against the physical box
    above = allocator.limits.margin if allocator is not None else 0.0
    below = allocator.limits.lower_margin if allocator is not None else 0.0
    box_tol = BOUND_TOL * (r.thrust_max - r.thrust_min)
    stats = {"steps": 0, "saturated_steps": 0, "peak": 0.0, "held": 0, "max_tilt": 0.0,
             "bound_steps": 0, "max_bound_violation": 0.0}  # fmt: skip
    exit_reason = "completed"
    rec = None
    for k in range(steps):
        q, v, t = plant.q, plant.v, plant.t
        eff, stuck, bias, std, dropout = _faults_at(sc, n, t, s.std, s.bias)
        plant.effectiveness, plant.stuck = eff, stuck
        if allocator is not None and sc.fault_detection.inform_allocator:
            known, *_ = _faults_at(sc, n, t - sc.fault_detection.delay, s.std, s.bias)
            if not np.array_equal(known, informed):
                informed = known
                allocator.set_drone_health(known)
        state = object_state(q, v, t)
        R = state.R_world_body
        a = plant.acceleration(q, v)
        F_body = true_wrenches(s, R, v, a, plant.actual)
        F_true = to_world(R, F_body)
        reading = F_body
        if noisy:
            reading = F_body + sensor_to_body(s, rng.standard_normal((n, 6)) * std + bias)
        reading = np.where(dropout[:, None], np.nan, reading)
        F_meas = to_world(R, reading)
        if sc.sensors.delay_steps:
            previous, F_meas = F_meas, (F_meas if previous is None else previous)
        r_d, v_d, a_d, psi_d = sim.goal, np.zeros(3), np.zeros(3), sc.goal.yaw
        if sim.trajectory is not None:  # the desired trajectory at the k-th control period
            r_d, v_d, a_d, psi_d = trajectory_numpy(sim.trajectory.pieces, k * dt)
        ref = ref_model.update(state, r_d, psi_d, dt, v_d, a_d)
        F_o = object_wrench_rnea(ow_inertia, gravity, q, R, ref)
        unallocated = np.zeros(6)
        if allocator is None:
            assert K_body is not None
            F_des = pinv_world(R, F_o, K_body, K_up)
            implied = pinv_allocator.allocate(R, F_o).rotor_thrusts
        else:
            res = allocator.allocate(R, F_o)
            F_des, unallocated = res.wrenches_world, res.unallocated_world
            implied = res.rotor_thrusts
        # the implied thrusts against the allocator's box and the physical one (true health)
        at = (implied >= eff * (r.thrust_max - above) - box_tol) | (
            implied <= eff * (r.thrust_min + below) + box_tol
        )
        stats["bound_steps"] += bool(at.any())
        beyond = np.maximum(implied - eff * r.thrust_max, eff * r.thrust_min - implied)
        stats["max_bound_violation"] = max(stats["max_bound_violation"], float(beyond.max()))
        F_used, held = drones.readings(F_des, F_meas)
        out = drones.step(state, ref, F_des, F_used, dt)
        for _ in range(sc.substeps):
            plant.apply_command(out["thrust"])
            plant.step()
        stats["steps"] += 1
        stats["saturated_steps"] += bool(out["saturated"].any())
        stats["peak"] = max(stats["peak"], float(out["thrust"].max()))
        stats["held"] += int(held.sum())
        rec = StepRecord(
            t=t, q=q, v_world=state.rdot_o, omega_world=state.omega, eta=state.eta,
            ref=Reference(ref.rddot_or, ref.rdot_or, ref.eta_or, ref.alpha_or, ref.omega_or,
                          ref.s_o, ref.e_o),
            wrench_des_obj=F_o, unallocated=unallocated, F_des=F_des, F_meas=F_meas,
            F_true=F_true,
            out=DroneOutputs(out["thrust"], out["u"], out["fl_inputs"], out["attitude_des"],
                             out["rddot_z_des"], out["collective"], out["saturated"], held),
            thrusts=out["thrust"], alloc_time=0.0, desired_position=r_d, desired_velocity=v_d,
            desired_acceleration=a_d, desired_yaw=psi_d,
        )  # fmt: skip
        if k % decim == 0:
            log.append(rec)
        qn, vn = plant.q, plant.v
        if not np.all(np.isfinite(qn)) or not np.all(np.isfinite(vn)):
            exit_reason = "diverged: non-finite state"
            break
        R_new = object_state(qn, vn, 0.0).R_world_body
        tilt = math.acos(max(-1.0, min(1.0, float(R_new[2, 2]))))
        stats["max_tilt"] = max(stats["max_tilt"], tilt)
        if tilt > max_tilt_rad:
            exit_reason = "diverged: tilt beyond limit"
            break
        if qn[2] < sc.limits.ground_z:
            exit_reason = "diverged: payload below the ground plane"
            break
        if np.linalg.norm(qn[:3] - r_d) > envelope:  # from this step's goal (GOAL)
            exit_reason = "diverged: payload left the tracking envelope"
            break
        if np.any(qn[:3] < ws_lo) or np.any(qn[:3] > ws_hi):
            exit_reason = "diverged: payload left the workspace"
            break
    if rec is not None and (log.i == 0 or log.a["t"][log.i - 1] != rec.t):
        log.append(rec)
    arrays = log.arrays()
    arrays["goal"] = sim.goal
    return OracleRun(arrays, exit_reason, stats)


def _with_solver(limits: AllocationLimits, solver: str) -> AllocationLimits:
    import dataclasses

    return dataclasses.replace(limits, solver=solver)
