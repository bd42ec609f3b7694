"""The closed loop: plant, sensors, reference, object wrench, allocation, drone controllers.

One control step (DESIGN.md section 2)::

    plant (q, v) -> object state (broadcast)      -> reference model (eq. 14-19)
                 -> F_i measured by each drone      object wrench F_o^d (eq. 20)
                                                     allocation F_i^d (eq. 21-22 or QP)
                                                     drone i: eq. 23-26, FL, attitude, mixer
    -> rotor thrusts -> plant substeps

:func:`run` writes a run directory (``config.yaml``, ``log.npz``, ``summary.json``) and never
loses it: a diverging run or Ctrl-C stops the loop, and what was simulated so far is written.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ct_pin.config.scenario import Scenario, scenario_to_dict
from ct_pin.control.allocation import AllocationLimits, Allocator, make_allocator
from ct_pin.control.drone import DroneControllers, DroneOutputs
from ct_pin.control.fuzzy import FuzzyRuleBase, load_rule_base, paper_rule_base
from ct_pin.control.object_wrench import ObjectWrench
from ct_pin.control.reference import ReferenceModel
from ct_pin.errors import SimulationError
from ct_pin.io import write_json, write_npz, write_yaml
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Plant, RotorParams
from ct_pin.plant.sensors import FtNoise, FtSensors
from ct_pin.signals import ObjectState, object_state
from ct_pin.sim import step as fused_kernels
from ct_pin.sim.faults import FaultInjector
from ct_pin.sim.loop import FusedLoop, fused_applies
from ct_pin.spatial import FloatArray, rotation_zxy


class ExitStatus(enum.StrEnum):
    """Why a run ended; the values read as reasons."""

    COMPLETED = "completed"
    TILT_LIMIT = "diverged: tilt beyond limit"
    NON_FINITE = "diverged: non-finite state"
    BELOW_GROUND = "diverged: payload below the ground plane"
    INTERRUPTED = "interrupted"
    ERROR = "error"


SETTLE_TOLERANCE_M = 0.05


@dataclass
class StepRecord:
    """Everything of one control step that the log may keep."""

    t: float
    q: FloatArray
    v_world: FloatArray
    omega_world: FloatArray
    eta: FloatArray
    ref: Any
    wrench_des_obj: FloatArray
    unallocated: FloatArray
    F_des: FloatArray
    F_meas: FloatArray
    F_true: FloatArray
    out: DroneOutputs
    thrusts: FloatArray
    alloc_time: float


class RunLog:
    """Preallocated, decimated time series of a run (``log.npz``).

    Arrays (n drones, T samples): ``t`` (T,) s; ``q`` (T, 7) free-flyer pose; ``position`` (T, 3)
    m; ``euler_zxy`` (T, 3) rad [phi theta psi]; ``velocity`` (T, 3) m/s and ``omega`` (T, 3)
    rad/s, world; ``goal`` (3,); ``ref_acc`` (T, 3), ``ref_vel`` (T, 3), ``ref_euler`` (T, 3);
    ``wrench_obj_des`` (T, 6) F_o^d about the CG, world; ``unallocated`` (T, 6);
    ``ft_des`` / ``ft_meas`` / ``ft_true`` (T, n, 6) contact wrenches at mounts, world;
    ``u`` (T, n, 6) eq. 24 inputs; ``fl_inputs`` (T, n, 4); ``attitude_des`` (T, n, 2)
    [phi^d theta^d]; ``rddot_z_des`` (T, n); ``thrust`` (T, n, 4) N; ``alloc_time`` (T,) s;
    ``saturated`` (T, n) bool; ``ft_held`` (T, n) bool.
    """

    def __init__(self, n: int, capacity: int) -> None:
        c = capacity
        self.n = n
        self.i = 0
        self.a: dict[str, np.ndarray] = {
            "t": np.zeros(c),
            "q": np.zeros((c, 7)),
            "position": np.zeros((c, 3)),
            "euler_zxy": np.zeros((c, 3)),
            "velocity": np.zeros((c, 3)),
            "omega": np.zeros((c, 3)),
            "ref_acc": np.zeros((c, 3)),
            "ref_vel": np.zeros((c, 3)),
            "ref_euler": np.zeros((c, 3)),
            "wrench_obj_des": np.zeros((c, 6)),
            "unallocated": np.zeros((c, 6)),
            "ft_des": np.zeros((c, n, 6)),
            "ft_meas": np.zeros((c, n, 6)),
            "ft_true": np.zeros((c, n, 6)),
            "u": np.zeros((c, n, 6)),
            "fl_inputs": np.zeros((c, n, 4)),
            "attitude_des": np.zeros((c, n, 2)),
            "rddot_z_des": np.zeros((c, n)),
            "thrust": np.zeros((c, n, 4)),
            "alloc_time": np.zeros(c),
            "saturated": np.zeros((c, n), dtype=bool),
            "ft_held": np.zeros((c, n), dtype=bool),
        }

    def append(self, r: StepRecord) -> None:
        """Store one record (silently ignores records past the capacity)."""
        i = self.i
        a = self.a
        if i >= a["t"].shape[0]:
            return
        a["t"][i] = r.t
        a["q"][i] = r.q
        a["position"][i] = r.q[:3]
        a["euler_zxy"][i] = r.eta
        a["velocity"][i] = r.v_world
        a["omega"][i] = r.omega_world
        a["ref_acc"][i] = r.ref.rddot_or
        a["ref_vel"][i] = r.ref.rdot_or
        a["ref_euler"][i] = r.ref.eta_or
        a["wrench_obj_des"][i] = r.wrench_des_obj
        a["unallocated"][i] = r.unallocated
        a["ft_des"][i] = r.F_des
        a["ft_meas"][i] = r.F_meas
        a["ft_true"][i] = r.F_true
        a["u"][i] = r.out.u
        a["fl_inputs"][i] = r.out.fl_inputs
        a["attitude_des"][i] = r.out.attitude_des
        a["rddot_z_des"][i] = r.out.rddot_z_des
        a["thrust"][i] = r.thrusts
        a["alloc_time"][i] = r.alloc_time
        a["saturated"][i] = r.out.saturated
        a["ft_held"][i] = r.out.ft_held
        self.i += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled part of every array."""
        return {k: v[: self.i] for k, v in self.a.items()}


@dataclass
class RunResult:
    """A finished (or stopped) run.

    Attributes:
        summary: the ``summary.json`` content.
        log: the time series (see :class:`RunLog`).
        out_dir: where it was written, or None.
    """

    summary: dict[str, Any]
    log: dict[str, np.ndarray]
    out_dir: Path | None


def load_rules(sc: Scenario) -> FuzzyRuleBase:
    """The scenario's FL rule base (``paper`` or a YAML path relative to the scenario)."""
    if sc.controller.fuzzy.rules == "paper":
        return paper_rule_base()
    p = Path(sc.controller.fuzzy.rules)
    if not p.is_absolute() and sc.source:
        p = Path(sc.source).parent / p
    return load_rule_base(p)


def allocation_limits(sc: Scenario, controllers: DroneControllers) -> AllocationLimits:
    """Allocator limits from the scenario; torque bound auto = the FL torque universe."""
    a = sc.allocator
    torque_max = a.torque_max or float(np.min(controllers.torque_scale))
    return AllocationLimits(
        thrust_min=sc.rotors.thrust_min,
        thrust_max=sc.rotors.thrust_max,
        margin=a.margin,
        drag_coefficient=sc.rotors.drag_coefficient,
        torque_max=torque_max if a.type == "qp" else None,
        lateral_force_max=a.lateral_force_max or None,
        force_weight=a.force_weight,
        torque_weight=a.torque_weight,
        slack_weight=a.slack_weight,
        solver=a.solver,
    )


class Simulation:
    """All the pieces of one scenario, ready to step.

    Args:
        sc: the validated scenario.
        model: an already-loaded assembly (else loaded from ``sc.urdf_path``).
    """

    def __init__(self, sc: Scenario, model: AssemblyModel | None = None) -> None:
        self.sc = sc
        self.am = model or AssemblyModel(sc.urdf_path)
        true_geo = self.am.geometry
        # What the controllers believe (model mismatch); the plant always uses the URDF.
        geo, belief_inertia = belief_geometry(sc, true_geo)
        r = sc.rotors
        self.plant = Plant(
            self.am,
            RotorParams(r.thrust_min, r.thrust_max, r.drag_coefficient, r.time_constant),
            sc.sim_dt,
            sc.integrator,
            sc.controller.implementation,
        )
        s = sc.sensors
        self.rng = np.random.default_rng(sc.seed)
        self.sensors = FtSensors(
            self.am,
            r.drag_coefficient,
            FtNoise(
                s.force_noise_std, s.torque_noise_std, s.force_bias, s.torque_bias, s.delay_steps
            ),
            self.rng,
        )
        g = sc.controller.gains
        self.reference = ReferenceModel(
            np.array(g.kp),
            np.array(g.kd),
            np.array(g.kp_eta),
            np.array(g.kd_eta),
            geo.payload_inertia_cg,
            sc.controller.reference_velocity,
            np.array(g.lam),
            geo.gravity,
        )
        self.object_wrench = ObjectWrench(self.am, belief_inertia)
        self.controllers = DroneControllers(
            geo, sc.controller, load_rules(sc), r.thrust_min, r.thrust_max, r.drag_coefficient
        )
        self.allocator: Allocator = make_allocator(
            sc.allocator.type, geo, allocation_limits(sc, self.controllers)
        )
        ini = sc.initial_state
        R0 = rotation_zxy(ini.euler_zxy[2], ini.euler_zxy[0], ini.euler_zxy[1])
        q0 = pin.SE3ToXYZQUAT(pin.SE3(R0, np.array(ini.position)))
        v0 = np.concatenate([R0.T @ np.array(ini.velocity), R0.T @ np.array(ini.angular_velocity)])
        self.plant.set_state(q0, v0)
        # Start at hover thrust so the first F/T reading is meaningful.
        self.plant.apply_command(self.hover_thrusts())
        self.goal = np.array(sc.goal.position)
        self.control_dt = 1.0 / sc.rates.control_hz
        self.controllers.set_control_period(self.control_dt)
        self._max_tilt = math.radians(sc.limits.max_tilt_deg)
        self.stage_times: dict[str, float] | None = None
        self.faults = FaultInjector(
            sc.faults, sc.fault_detection, self.plant, self.sensors, self.allocator, sc.source
        )

    def hover_thrusts(self) -> FloatArray:
        """Per-rotor thrust if every rotor carried an equal share of the total weight (n, 4)."""
        w = self.am.total_mass * self.am.geometry.gravity / (4 * self.am.n)
        return np.full((self.am.n, 4), w)

    def control_step(self) -> StepRecord:
        """Sense, control and integrate one control period.

        With ``self.stage_times`` set to a dict, the wall time of each stage (``sensors``,
        ``reference``, ``allocation``, ``drones``, ``plant``) is added to it (benchmarks).
        """
        timing = self.stage_times
        if timing is not None:
            t0 = time.perf_counter()
        p = self.plant
        q, v, t = p.q, p.v, p.t
        self.faults.update(t)
        state: ObjectState = object_state(q, v, t)
        R = state.R_world_body
        thrusts_now = p.actual_thrusts
        a = p.acceleration(q, v, p.body_wrench(thrusts_now))
        F_true_s, F_true = self.sensors.true_wrenches_both(R, v, a, thrusts_now)
        F_meas = self.sensors.measure_from_true(R, F_true_s, F_true)
        if timing is not None:
            t1 = time.perf_counter()
        ref = self.reference.update(state, self.goal, self.sc.goal.yaw, self.control_dt)
        F_o_d = self.object_wrench.desired(q, state, ref)
        if timing is not None:
            t2 = time.perf_counter()
        res = self.allocator.allocate(R, F_o_d)
        if timing is not None:
            t3 = time.perf_counter()
        out = self.controllers.step(state, ref, res.wrenches_world, F_meas, self.control_dt)
        if timing is not None:
            t4 = time.perf_counter()
        for _ in range(self.sc.substeps):
            p.step(out.thrust_cmd)
        if timing is not None:
            t5 = time.perf_counter()
            for key, dt in (
                ("sensors", t1 - t0),
                ("reference", t2 - t1),
                ("allocation", t3 - t2),
                ("drones", t4 - t3),
                ("plant", t5 - t4),
            ):
                timing[key] = timing.get(key, 0.0) + dt
        return StepRecord(
            t=t,
            q=q,
            v_world=state.rdot_o,
            omega_world=state.omega,
            eta=state.eta,
            ref=ref,
            wrench_des_obj=F_o_d,
            unallocated=res.unallocated_world,
            F_des=res.wrenches_world,
            F_meas=F_meas,
            F_true=F_true,
            out=out,
            thrusts=out.thrust_cmd,
            alloc_time=res.solve_time_s,
        )

    def check(self) -> tuple[ExitStatus | None, float]:
        """The divergence checks on the plant's current state.

        Returns:
            The reason to stop (None if fine) and the current tilt angle (rad).
        """
        q, v = self.plant.q, self.plant.v
        if not math.isfinite(float(q.sum() + v.sum())):
            return ExitStatus.NON_FINITE, math.nan
        # cos(tilt) = R[2, 2] = 1 - 2 (qx^2 + qy^2)
        qx, qy = float(q[3]), float(q[4])
        tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
        if tilt > self._max_tilt:
            return ExitStatus.TILT_LIMIT, tilt
        if q[2] < self.sc.limits.ground_z:
            return ExitStatus.BELOW_GROUND, tilt
        return None, tilt


def belief_geometry(
    sc: Scenario, geo: AssemblyGeometry
) -> tuple[AssemblyGeometry, pin.Inertia | None]:
    """The geometry the controllers believe in, and the believed payload inertia (or None).

    ``belief.payload_mass`` (0: the URDF's) and ``belief.cg_error`` (added to the true CG)
    change only what the controllers, the reference model, the object wrench and the allocator
    use; the rotational inertia about the CG is kept.
    """
    b = sc.belief
    if b.payload_mass == 0.0 and not any(b.cg_error):
        return geo, None
    mass = b.payload_mass or geo.payload_mass
    cg = geo.p_body_cg + np.array(b.cg_error)
    believed = dataclasses.replace(geo, payload_mass=mass, p_body_cg=cg, _cache={})
    return believed, pin.Inertia(mass, cg.copy(), geo.payload_inertia_cg.copy())


def summarize(
    sc: Scenario,
    n: int,
    log: dict[str, np.ndarray],
    stats: dict[str, Any],
    status: ExitStatus,
    wall_time: float,
) -> dict[str, Any]:
    """Compute ``summary.json`` from a run's log and per-step statistics."""
    t = log["t"]
    goal = np.array(sc.goal.position)
    err = np.linalg.norm(log["position"] - goal, axis=1) if len(t) else np.array([np.nan])
    sim_time = float(stats["sim_time"])
    final_err = float(stats["final_error"])
    above = np.nonzero(err > SETTLE_TOLERANCE_M)[0]
    if final_err > SETTLE_TOLERANCE_M or status != ExitStatus.COMPLETED:
        settle: float | None = None
    elif len(above) == 0:
        settle = 0.0
    else:
        settle = float(t[min(above[-1] + 1, len(t) - 1)])
    last = t >= (t[-1] - 5.0) if len(t) else np.zeros(0, bool)
    df = (log["ft_true"] - log["ft_des"])[last] if len(t) else np.zeros((0, n, 6))
    rms_f = float(np.sqrt(np.mean(np.sum(df[..., :3] ** 2, axis=-1)))) if df.size else None
    rms_t = float(np.sqrt(np.mean(np.sum(df[..., 3:] ** 2, axis=-1)))) if df.size else None
    return {
        "scenario": sc.name,
        "allocator": sc.allocator.type,
        "controller": sc.controller.type,
        "thrust_law": sc.controller.thrust_law,
        "n_drones": n,
        "duration_s": sim_time,
        "requested_duration_s": sc.duration,
        "exit_status": str(status),
        "final_position_error_m": final_err,
        "settle_time_s": settle,
        "max_abs_yaw_rad": float(stats["max_abs_yaw"]),
        "max_tilt_rad": float(stats["max_tilt"]),
        "peak_rotor_thrust_N": float(stats["peak_thrust"]),
        "rotor_thrust_max_N": sc.rotors.thrust_max,
        "saturated_fraction": float(stats["saturated_steps"] / max(stats["steps"], 1)),
        "contact_wrench_rms_error_last_5s": {"force_N": rms_f, "torque_Nm": rms_t},
        "allocation_time_s": {
            "mean": float(stats["alloc_time_sum"] / max(stats["steps"], 1)),
            "max": float(stats["alloc_time_max"]),
        },
        "ft_readings_held": int(stats["ft_held"]),
        "wall_time_s": wall_time,
        "real_time_factor": sim_time / wall_time if wall_time > 0 else None,
    }


_EXIT_BY_CODE = {
    1: ExitStatus.NON_FINITE,
    2: ExitStatus.TILT_LIMIT,
    3: ExitStatus.BELOW_GROUND,
}


def _run_fused(
    fused: FusedLoop,
    steps: int,
    decim: int,
    log: RunLog,
    on_step: Callable[[Simulation, StepRecord], None] | None,
    bar: Any,
) -> ExitStatus:
    """The step loop of :func:`run` on the fused path; statistics stay in ``fused.stats``."""
    step, record, sim = fused.step, fused.record, fused.sim
    # A callback with a ``wants(t)`` method (the live viewer) gets a record only when it would
    # use one, and the run's last step in any case; building one costs more than a step.
    wants = getattr(on_step, "wants", None)
    passed = -1
    status = ExitStatus.COMPLETED
    try:
        for k in range(steps):
            code = step()
            if k % decim == 0:
                log.append(record())
            if on_step is not None and (wants is None or wants(fused.t)):
                on_step(sim, record(copy=True))
                passed = k
            if bar is not None and k % 1000 == 0:
                bar.update(min(1000, steps - bar.n))
            if code:
                status = _EXIT_BY_CODE[code]
                break
    finally:
        last = int(fused.stats[fused_kernels.ST_STEPS]) - 1
        if on_step is not None and wants is not None and last >= 0 and passed != last:
            on_step(sim, record(copy=True))
    return status


def default_out_dir(sc: Scenario, root: str | Path = "runs") -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>/`` (with a suffix if it exists)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{sc.name}-{stamp}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = Path(f"{base}-{k}")
    return out


def run(
    sc: Scenario,
    out_dir: str | Path | None = None,
    progress: bool = False,
    on_step: Callable[[Simulation, StepRecord], None] | None = None,
    model: AssemblyModel | None = None,
) -> RunResult:
    """Simulate a scenario to its end (or until it diverges or is interrupted).

    Args:
        sc: the scenario.
        out_dir: where to write ``config.yaml``, ``log.npz`` and ``summary.json`` (None: keep
            everything in memory only).
        progress: show a progress bar on stderr.
        on_step: called after every control step (live viewers); must be cheap.
        model: a preloaded assembly model.

    Returns:
        The summary, the log and the output directory.
    """
    out = Path(out_dir) if out_dir is not None else None
    sim = Simulation(sc, model)  # bad input fails here, before anything is written
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_yaml(out / "config.yaml", scenario_to_dict(sc))
    n = sim.am.n
    control_hz = sc.rates.control_hz
    steps = round(sc.duration * control_hz)
    decim = max(1, round(control_hz / sc.rates.log_hz))
    log = RunLog(n, steps // decim + 2)
    stats: dict[str, Any] = {
        "steps": 0,
        "saturated_steps": 0,
        "max_tilt": 0.0,
        "max_abs_yaw": 0.0,
        "peak_thrust": 0.0,
        "alloc_time_sum": 0.0,
        "alloc_time_max": 0.0,
        "ft_held": 0,
        "sim_time": 0.0,
        "final_error": float("nan"),
    }
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc=sc.name, mininterval=0.5, leave=False)
    status = ExitStatus.COMPLETED
    crash: Exception | None = None
    wall0 = time.perf_counter()
    rec: StepRecord | None = None
    fused = FusedLoop(sim) if fused_applies(sim)[0] else None
    try:
        if fused is not None:
            status = _run_fused(fused, steps, decim, log, on_step, bar)
            rec = fused.record() if fused.stats[fused_kernels.ST_STEPS] > 0 else None
        else:
            for k in range(steps):
                rec = sim.control_step()
                bad, tilt = sim.check()
                stats["steps"] += 1
                if rec.out.saturated.any():
                    stats["saturated_steps"] += 1
                psi = abs(float(rec.eta[2]))
                if psi > stats["max_abs_yaw"]:
                    stats["max_abs_yaw"] = psi
                if tilt > stats["max_tilt"]:
                    stats["max_tilt"] = tilt
                peak = float(rec.thrusts.max())
                if peak > stats["peak_thrust"]:
                    stats["peak_thrust"] = peak
                stats["alloc_time_sum"] += rec.alloc_time
                if rec.alloc_time > stats["alloc_time_max"]:
                    stats["alloc_time_max"] = rec.alloc_time
                if rec.out.ft_held.any():
                    stats["ft_held"] += int(rec.out.ft_held.sum())
                if k % decim == 0:
                    log.append(rec)
                if on_step is not None:
                    on_step(sim, rec)
                if bar is not None and k % 1000 == 0:
                    bar.update(min(1000, steps - bar.n))
                if bad is not None:
                    status = bad
                    break
    except KeyboardInterrupt:
        status = ExitStatus.INTERRUPTED
        if fused is not None and fused.stats[fused_kernels.ST_STEPS] > 0:
            rec = fused.record()
    except Exception as exc:  # a bug or a numerical failure: save what we have, then re-raise
        status = ExitStatus.ERROR
        crash = exc
    finally:
        if bar is not None:
            bar.close()
    if fused is not None:
        fs = fused.stats
        stats.update(
            steps=int(fs[fused_kernels.ST_STEPS]),
            saturated_steps=int(fs[fused_kernels.ST_SAT_STEPS]),
            max_abs_yaw=float(fs[fused_kernels.ST_MAX_YAW]),
            peak_thrust=float(fs[fused_kernels.ST_PEAK]),
            ft_held=int(fs[fused_kernels.ST_HELD]),
            max_tilt=float(fs[fused_kernels.ST_TILT]),
            alloc_time_sum=fused.alloc_time_sum,
            alloc_time_max=fused.alloc_time_max,
        )
    wall = time.perf_counter() - wall0
    if rec is not None and (log.i == 0 or log.a["t"][log.i - 1] != rec.t):
        log.append(rec)  # always keep the last step
    stats["sim_time"] = sim.plant.t
    q_end = sim.plant.q
    stats["final_error"] = (
        float(np.linalg.norm(q_end[:3] - sim.goal)) if np.all(np.isfinite(q_end)) else float("nan")
    )
    arrays = log.arrays()
    arrays["goal"] = sim.goal
    summary = summarize(sc, n, arrays, stats, status, wall)
    summary["fault_events"] = [{"t": e.t, "event": e.description} for e in sim.faults.events]
    if crash is not None:
        summary["exit_status"] = f"{ExitStatus.ERROR}: {type(crash).__name__}: {crash}"
    if out is not None:
        write_npz(out / "log.npz", arrays)
        write_json(out / "summary.json", summary)
    if crash is not None:
        raise SimulationError(
            f"the run stopped with {type(crash).__name__}: {crash}"
            + (f" (log and summary kept in {out})" if out is not None else "")
        ) from crash
    return RunResult(summary, arrays, out)


__all__ = [
    "ExitStatus",
    "RunLog",
    "RunResult",
    "Simulation",
    "SimulationError",
    "run",
    "summarize",
]
