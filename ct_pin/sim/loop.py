"""The one run loop: a scenario's parts on one packed state, stepped one control period at a time.

:class:`Simulation` builds every part of a scenario (plant, sensors, reference model, object
wrench, allocator, drone controllers, faults), lays their parameters and state out in one packed
array (:mod:`ct_pin.sim.layout`) and steps it. A control step is (``docs/design.md`` section 5)::

    faults (when one is due)  ->  pin.aba (the acceleration the F/T sensors feel)
    ->  the compiled step (ct_pin.sim.step), with a Python allocator or per-drone
        controllers between its parts where the scenario has them
    ->  the estimator feedback (Python), after a step whose estimators solved
    ->  the integrator (RKMK4 or semi-implicit Euler; Pinocchio's aba and integrate)
    ->  the divergence check

Every scenario runs in this loop: faults, both integrators, every allocator (the compiled
pseudo-inverse and structured QP, OSQP and daqp, plug-ins) and every controller (the built-in
FL FT-FC and linear map, plug-ins). The summary says which parts ran compiled
(:meth:`Simulation.describe`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ct_pin import jit
from ct_pin.config import schema
from ct_pin.config.scenario import Scenario, check_thrust_law
from ct_pin.control.allocation import (
    BOUND_TOL,
    STRUCTURED,
    AllocationLimits,
    Allocator,
    PinvAllocator,
    QpAllocator,
    WeightedPinvAllocator,
    derived_margin,
    implied_thrust_map,
    make_allocator,
)
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import FuzzyRuleBase, load_rule_base, paper_rule_base
from ct_pin.control.interfaces import DroneKnowledge, DroneObservation
from ct_pin.control.object_wrench import ObjectWrench
from ct_pin.control.plugins import BUILTIN_CONTROLLERS, load_plugin
from ct_pin.control.reference import Reference, ReferenceModel
from ct_pin.control.trajectory import from_config as trajectory_from_config
from ct_pin.errors import ConfigError
from ct_pin.io import available_cores
from ct_pin.model.feasibility import hover_feasibility
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Motors, Plant, RotorParams
from ct_pin.plant.rail import RailMotion, RailPlant
from ct_pin.plant.sensors import FtNoise, FtSensors
from ct_pin.signals import ObjectState
from ct_pin.sim import step as S  # noqa: N812 - the compiled step
from ct_pin.sim.estimation import OnlineEstimation
from ct_pin.sim.faults import FaultInjector, FaultTargets
from ct_pin.sim.layout import ALLOC_PINV, ALLOC_PYTHON, ALLOC_QP, Flag, Layout, Seg, Stat
from ct_pin.sim.records import DroneOutputs, StepRecord
from ct_pin.spatial import FloatArray, rotation_zxy

#: Environment switch: ``0`` never starts a compile helper (:mod:`ct_pin.sim.precompile`).
COMPILE_HELPER_SWITCH = "CT_PIN_COMPILE_HELPER"


def cold_start_aids() -> bool:
    """Whether a first run's compile takes its short cuts: the quick tier, the switch not ``0``.

    Flying in parts (:meth:`Simulation.compile`) and compile helpers; the test suite turns
    them off but where it tests them, so that it covers the whole-step kernels.
    """
    return os.environ.get(COMPILE_HELPER_SWITCH, "1") != "0" and jit.TIER == "quick"


def compile_helper_wanted() -> bool:
    """Whether to start a compile helper.

    :func:`cold_start_aids`, and a core free of other helpers (``compare``'s on the QP takes
    the second of two).
    """
    return cold_start_aids() and available_cores() >= 2 + jit.CompileHelper.running()


#: CPU seconds that compiling each part of a step takes at the quick tier on an empty cache
#: (measured on the project's 2-core machine, ``docs/performance.md``, "Cold start"; only
#: their ratios matter): how :meth:`Simulation._compile_split` shares them with a helper.
COMPILE_CPU_S = {
    "allocate_qp": 21.0, "estimate_payload": 8.7, "control_drones": 7.0, "sense": 5.8,
    "apply_commands": 2.5, "allocate_pinv": 1.9, "prepare_readings": 1.5,
    "rkmk_stage": 0.7, "state_check": 0.6, "shared_belief": 7.5,
    "own_beliefs": 3.0,
}  # fmt: skip
#: What a compile helper spends before its first compile (CPU s): its start and the compiled
#: stages' imports.
HELPER_START_CPU_S = 0.7

#: ``Simulation._fast`` of a run stepped by :func:`~ct_pin.sim.step.step_pinv_estimate` or
#: :func:`~ct_pin.sim.step.step_qp_estimate` (the others: ``ALLOC_PINV`` for ``step_pinv``,
#: ``ALLOC_QP`` for ``step_qp``, -1 in parts).
WHOLE_PINV_ESTIMATE, WHOLE_QP_ESTIMATE = -2, -3
#: The whole-step kernel (:mod:`ct_pin.sim.step`) of each ``Simulation._fast`` but -1 (parts).
WHOLE_STEP_KERNELS = {
    ALLOC_PINV: "step_pinv",
    WHOLE_PINV_ESTIMATE: "step_pinv_estimate",
    ALLOC_QP: "step_qp",
    WHOLE_QP_ESTIMATE: "step_qp_estimate",
}


def load_rules(sc: Scenario) -> FuzzyRuleBase:
    """The scenario's FL rule base (``paper`` or a YAML path relative to the scenario)."""
    if sc.controller.fuzzy.rules == "paper":
        return paper_rule_base()
    p = Path(sc.controller.fuzzy.rules)
    if not p.is_absolute() and sc.source:
        p = Path(sc.source).parent / p
    return load_rule_base(p)


def rotor_bounds(sc: Scenario, n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Every drone's ``(thrust_min, thrust_max)`` (N), each a tuple of n, drone 1 first.

    The shared ``rotors`` limits and the ``rotors.per_drone`` entries
    (:meth:`~ct_pin.config.scenario.RotorConfig.drone_bounds`).

    Raises:
        ConfigError: a ``rotors.per_drone`` name the URDF's n drones do not have.
    """
    with schema.located(sc.source or "<scenario>", "rotors"):
        return sc.rotors.drone_bounds(n)


def allocation_margin(
    sc: Scenario, geo: AssemblyGeometry, controllers: DroneControllers
) -> tuple[float, float]:
    """The QP's thrust margins (N), above and below: ``allocator.margin``, or derived when null.

    Derived (:func:`~ct_pin.control.allocation.derived_margin`) from the drones' feedback
    allowance and the static hover headroom of the believed payload (``geo``); with drones
    that differ, the common headroom every rotor keeps from its own drone's bounds (the
    tightest rotor decides: one margin for every rotor, conservative for the others).
    """
    a, r = sc.allocator, sc.rotors
    if a.margin is not None:
        return float(a.margin), float(a.margin)
    if a.type in ("pinv", "weighted_pinv"):
        return 0.0, 0.0  # only the QP keeps a margin; skip the LPs
    lo, hi = rotor_bounds(sc, geo.n)
    hover = hover_feasibility(geo, lo, hi, r.drag_coefficient)
    return derived_margin(
        controllers.feedback_thrust_allowance(),
        hover.thrust_max - hover.min_max_thrust,
        hover.max_min_thrust - hover.thrust_min,
        shared_bounds=hover.drone_thrust_max is None,
    )


def allocation_limits(
    sc: Scenario, controllers: DroneControllers, geo: AssemblyGeometry
) -> AllocationLimits:
    """Allocator limits from the scenario; torque bound auto = the FL torque universe.

    ``geo``: the geometry the allocator believes in (for a derived margin).
    """
    a = sc.allocator
    torque_max = a.torque_max or float(np.min(controllers.torque_scale))
    margin, margin_below = allocation_margin(sc, geo, controllers)
    lo, hi = rotor_bounds(sc, geo.n)
    return AllocationLimits(
        thrust_min=sc.rotors.thrust_min,
        thrust_max=sc.rotors.thrust_max,
        drone_thrust_min=lo,
        drone_thrust_max=hi,
        margin=margin,
        margin_below=margin_below,
        drag_coefficient=sc.rotors.drag_coefficient,
        torque_max=torque_max if a.type == "qp" else None,
        lateral_force_max=a.lateral_force_max or None,
        force_weight=a.force_weight,
        torque_weight=a.torque_weight,
        slack_weight=a.slack_weight,
        solver=a.solver,
    )


#: A QP's limits are derived again for the believed payload (estimation's feedback) once the
#: belief moved by more than this since they last were: relative mass, CG distance (m)
#: (:meth:`Simulation.believe_allocator`). The derivation solves three LPs and builds a new
#: allocator (about 4 ms in a flight, against 0.1 ms for a rebuild that keeps them), and the
#: margin it gives moves slowly with the belief: on ``upper_bound_cg_wrong`` 0.9 mN per mm of
#: CG (0.142 to 0.226 N over 96 mm), so 2 cm moves it by under 0.4 % of the 4.6 N bound
#: (docs/estimation.md, "The QP with the belief fed back").
LIMITS_MASS_TOL, LIMITS_CG_TOL_M = 0.03, 0.02

#: The tracking envelope's default radius (``limits.max_position_error: 0``): the larger of
#: this distance (m) and :data:`ENVELOPE_FACTOR` times the initial distance to the goal.
ENVELOPE_MIN_M = 1.0
ENVELOPE_FACTOR = 2.0


def tracking_envelope(sc: Scenario) -> float:
    """The largest distance of the payload from its current goal before a run diverges (m).

    ``limits.max_position_error``, or by default ``max(ENVELOPE_MIN_M, ENVELOPE_FACTOR *
    |goal.position - initial_state.position|)`` (``docs/reliability.md``, "Verdicts").
    """
    if sc.limits.max_position_error > 0.0:
        return float(sc.limits.max_position_error)
    d0 = float(np.linalg.norm(np.subtract(sc.goal.position, sc.initial_state.position)))
    return max(ENVELOPE_MIN_M, ENVELOPE_FACTOR * d0)


def final_error_bound(sc: Scenario, arrival_s: float, flown_s: float) -> float | None:
    """The largest distance from the goal a completed run may end at (m), or None: not judged.

    ``arrival_s``: when the reference reaches its goal (s; 0 for a fixed goal, a trajectory's
    end time); ``flown_s``: the simulated time at the end (s). A run is judged once it has flown
    ``limits.arrival_time`` past that arrival, against ``limits.max_final_error`` (0: never;
    ``docs/reliability.md``, "Verdicts").
    """
    lim = sc.limits
    if lim.max_final_error <= 0.0 or flown_s < arrival_s + lim.arrival_time - 1e-9:
        return None
    return float(lim.max_final_error)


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


def rail_motion(sc: Scenario, am: AssemblyModel) -> RailMotion | None:
    """The moving mass's prescribed motion (``payload.rail``); None for a rigid payload.

    Raises:
        ConfigError: a motion for a URDF without a rail, or one that leaves the rail's limits.
    """
    rc = sc.payload.rail
    if am.rail is None:
        if rc.motion != "none":
            raise ConfigError(
                f"is {rc.motion!r}, but {am.urdf_path.name} has no rail (a prismatic joint "
                "'payload_rail' carrying a moving mass, docs/urdf.md)",
                sc.source or None,
                "payload.rail.motion",
            )
        return None
    motion = RailMotion.from_config(rc)
    lo, hi = motion.span
    if lo < am.rail.lower - 1e-12 or hi > am.rail.upper + 1e-12:
        raise ConfigError(
            f"moves the mass over [{lo:g}, {hi:g}] m, beyond the limits [{am.rail.lower:g}, "
            f"{am.rail.upper:g}] m of joint '{am.rail.joint}' in {am.urdf_path.name}",
            sc.source or None,
            "payload.rail.distance",
        )
    return motion


class Simulation:
    """All the parts of one scenario on one packed state, ready to step.

    Args:
        sc: the validated scenario.
        model: an already-loaded assembly (else loaded from ``sc.urdf_path``).

    Attributes:
        layout: the packed state's layout; ``buf`` the packed state itself.
        plant, sensors, reference, object_wrench, allocator, controllers, faults: the parts.
        t: time at the start of the last step (s).
    """

    def __init__(self, sc: Scenario, model: AssemblyModel | None = None) -> None:
        check_thrust_law(sc)  # a Scenario built in Python skips the loaders' check
        self.sc = sc
        am = self.am = model or AssemblyModel.from_scenario(sc)
        n = self.n = am.n
        # What the controllers believe (model mismatch); the plant always uses the URDF.
        geo, belief_inertia = belief_geometry(sc, am.geometry)
        self.geometry = geo
        c = sc.controller
        builtin_controller = c.type in BUILTIN_CONTROLLERS
        rules = load_rules(sc) if c.type == "fuzzy" else paper_rule_base()
        r = sc.rotors
        lo, hi = self.thrust_bounds = rotor_bounds(sc, n)
        self.controllers = DroneControllers(geo, c, rules, lo, hi, r.drag_coefficient)
        m = self.controllers.surface_values.shape[0]
        ini = sc.initial_state
        # the reference trajectory (None: a fixed goal), evaluated in the compiled step
        self.trajectory = trajectory_from_config(sc.trajectory, ini.position, ini.euler_zxy[2])
        # when the reference reaches its goal (s): where the final bound's arrival time starts
        self.arrival_s = 0.0 if self.trajectory is None else self.trajectory.end_time
        pieces = 0 if self.trajectory is None else self.trajectory.pieces.shape[0]
        L = self.layout = Layout(n, m, pieces)
        buf = self.buf = L.allocate()
        self.off = L.off
        V = self._v = lambda seg: L.view(buf, seg)
        motors = Motors(
            V(Seg.MOTOR), V(Seg.MOTOR_THRUST), V(Seg.ACTUAL_THRUST), V(Seg.EFFECTIVENESS),
            V(Seg.STUCK), V(Seg.ROTOR_BOUNDS),
        )  # fmt: skip
        rotor_params = RotorParams(
            r.thrust_min, r.thrust_max, r.drag_coefficient, r.time_constant, lo, hi
        )
        #: the moving mass's motion (payload.rail), None for a rigid payload
        self.rail = rail_motion(sc, am)
        self.plant: Plant = (
            Plant(am, rotor_params, sc.sim_dt, sc.integrator, motors)
            if self.rail is None
            else RailPlant(am, rotor_params, sc.sim_dt, sc.integrator, motors, self.rail)
        )
        self._rail_s = 0.0  # the rail position at the start of the last step (m)
        s = sc.sensors
        self.rng = np.random.default_rng(sc.seed)
        self.sensors = FtSensors(
            am,
            r.drag_coefficient,
            FtNoise(
                s.force_noise_std, s.torque_noise_std, s.force_bias, s.torque_bias, s.delay_steps
            ),
        )
        # The same gains as the drones': as written, or rescaled to the believed payload.
        g = self.controllers.gain_set
        self.reference = ReferenceModel(
            g.kp, g.kd, g.kp_eta, g.kd_eta,
            geo.payload_inertia_cg, c.reference_velocity, g.lam, geo.gravity,
        )  # fmt: skip
        self.object_wrench = ObjectWrench(am, belief_inertia)
        self.allocator: Any = self._make_allocator(sc, geo)
        self._limits_belief = (geo.payload_mass, np.array(geo.p_body_cg))  # its limits' payload
        self.control_dt = 1.0 / sc.rates.control_hz
        self.goal = np.array(sc.goal.position)
        self._write_parameters()
        self.faults = FaultInjector(
            sc.faults, sc.fault_detection, n,
            FaultTargets(V(Seg.EFFECTIVENESS), V(Seg.STUCK), V(Seg.BIAS), V(Seg.DRIFT),
                         V(Seg.NOISE_STD), V(Seg.DROPOUT)),
            self.sensors.std, self.sensors.bias, self.allocator, sc.source,
        )  # fmt: skip
        # --- which parts run compiled
        self._qp: tuple[np.ndarray, ...] | None = None
        al = self.allocator
        if isinstance(al, PinvAllocator | WeightedPinvAllocator):
            alloc = ALLOC_PINV
        elif isinstance(al, QpAllocator) and al.limits.solver == STRUCTURED:
            alloc = ALLOC_QP
            k = al._kernel
            assert k is not None
            self.qp_thrusts = np.zeros((n, 4))
            self.qp_active = np.zeros((n, 4), dtype=np.int8)
            self.qp_info = np.zeros(4, dtype=np.int64)
            self._qp = (
                k.rows, k.limits, k.drone, k.params, k.ws_f, k.ws_i, k.ws_b, k.scratch,
                self.qp_thrusts, self.qp_active, self.qp_info,
            )  # fmt: skip
        else:
            alloc = ALLOC_PYTHON
        noisy = bool(self.sensors.std.any() or self.sensors.bias.any() or self.faults.noisy)
        self.flags = np.zeros(len(Flag), dtype=np.int64)
        self.flags[:] = 0
        for flag, value in (
            (Flag.N, n), (Flag.M, m), (Flag.ALLOCATION, alloc), (Flag.NOISY, noisy),
            (Flag.DELAY, s.delay_steps > 0), (Flag.INTEGRAL, self.reference.integral),
            (Flag.LINEAR, c.type == "linear"), (Flag.FEEDFORWARD, c.thrust_law == "feedforward"),
            (Flag.DRIFTING, self.faults.drifting), (Flag.TRAJECTORY, self.trajectory is not None),
            (Flag.TILTED, self.tilted), (Flag.KEEP_COLLECTIVE, c.saturation == "keep_collective"),
            (Flag.FL_FEEDBACK, c.fl_inputs == "feedback"),
            (Flag.COUPLE, c.attitude_torque == "couple"),
        ):  # fmt: skip
            self.flags[flag] = int(value)
        # Draw noise only where some sensor can be noisy: a bias alone needs no draw.
        self._draws = bool(
            self.sensors.std.any() or any(f.kind == "sensor_noise" for f in sc.faults)
        )
        self._drone_plugins: list[Any] | None = None
        if not builtin_controller:
            self._drone_plugins = self._make_controllers(c.type)
        # On-line estimation has whole-step kernels of its own (step_pinv_estimate,
        # step_qp_estimate): compiling that stage into step_pinv and step_qp would make
        # every first run pay for it (docs/performance.md, "Cold start").
        whole = self._drone_plugins is None
        estimating = sc.estimation.type != "none"
        if whole and alloc == ALLOC_PINV:
            self._fast = WHOLE_PINV_ESTIMATE if estimating else ALLOC_PINV
        elif whole and alloc == ALLOC_QP:
            self._fast = WHOLE_QP_ESTIMATE if estimating else ALLOC_QP
        else:
            self._fast = -1
        self.views: dict[Seg, FloatArray] = {seg: V(seg) for seg in Seg}
        self.stats = self.views[Seg.STATS]
        # on-line payload estimation (estimation:), and its feedback after a step that solved
        self.estimation = OnlineEstimation(self) if estimating else None
        self._feed_back = (
            self.estimation.feed_back
            if self.estimation is not None and sc.estimation.feed_back
            else None
        )
        self.qp_status = 0
        # Allocation times exist only for an allocator called from Python.
        self.alloc_time_sum = 0.0 if alloc == ALLOC_PYTHON else math.nan
        self.alloc_time_max = self.alloc_time_sum
        self._alloc_time = self.alloc_time_sum
        # --- the initial state, at hover thrust so the first F/T reading is meaningful
        ini = sc.initial_state
        R0 = rotation_zxy(ini.euler_zxy[2], ini.euler_zxy[0], ini.euler_zxy[1])
        q0 = pin.SE3ToXYZQUAT(pin.SE3(R0, np.array(ini.position)))
        v0 = np.concatenate([R0.T @ np.array(ini.velocity), R0.T @ np.array(ini.angular_velocity)])
        self.plant.set_state(q0, v0)
        self.views[Seg.LAST_FT][:] = np.nan
        # interpreted: in this step the compiled parts call apply_thrusts, compiled with them
        self.plant.apply_command(self.hover_thrusts(), compiled=False)
        self.t = self.plant.t
        self._q = self.plant.q
        self._extra_substeps = sc.substeps - 1

    # ------------------------------------------------------------------ construction
    def _make_allocator(self, sc: Scenario, geo: AssemblyGeometry) -> Any:
        limits = allocation_limits(sc, self.controllers, geo)
        if ":" not in sc.allocator.type:
            return make_allocator(sc.allocator.type, geo, limits)
        cls = load_plugin(sc.allocator.type, "allocator.type", sc.source)
        allocator = cls(geo, limits)
        if not callable(getattr(allocator, "allocate", None)):
            raise ConfigError(
                f"{sc.allocator.type} has no allocate(R_world_body, wrench_world_at_cg) method "
                "(see docs/api.md)",
                sc.source,
                "allocator.type",
            )
        fed_back = sc.estimation.type != "none" and sc.estimation.feed_back
        if fed_back and not callable(getattr(allocator, "set_believed_payload", None)):
            raise ConfigError(
                f"needs the plug-in allocator to have a set_believed_payload(geometry) method, "
                f"which {sc.allocator.type} has not: it would keep the payload it was built with "
                "(docs/api.md)",
                sc.source,
                "estimation.feed_back",
            )
        return allocator

    def _make_controllers(self, spec: str) -> list[Any]:
        cls = load_plugin(spec, "controller.type", self.sc.source)
        c, (lo, hi) = self.controllers, self.thrust_bounds
        plugins = []
        for i, drone in enumerate(self.geometry.drones):
            knowledge = DroneKnowledge(
                index=i, n_drones=self.n, geometry=self.geometry, drone=drone,
                mixer=c.mixers[i].copy(), thrust_min=lo[i], thrust_max=hi[i],
                control_dt=self.control_dt, config=self.sc.controller,
            )  # fmt: skip
            plugin = cls(knowledge)
            if not callable(getattr(plugin, "step", None)):
                raise ConfigError(
                    f"{spec} has no step(observation) method (see docs/api.md)",
                    self.sc.source,
                    "controller.type",
                )
            plugins.append(plugin)
        return plugins

    def _write_parameters(self) -> None:
        """Every part's static parameters into the packed state."""
        L, buf, sc = self.layout, self.buf, self.sc
        s, c, ref, ow = self.sensors, self.controllers, self.reference, self.object_wrench
        pinv = getattr(self.allocator, "K_body", None)
        pinv_up = getattr(self.allocator, "K_up_body", 0.0)
        if pinv is None:  # a QP's fallback, and a placeholder for Python allocators
            pinv = self.allocator._model.wpinv if isinstance(self.allocator, QpAllocator) else 0
            if isinstance(self.allocator, QpAllocator):  # tilted mounts: the shifted fallback
                shift = self.allocator._model.shift_wpinv
                pinv, pinv_up = pinv + shift[:, :6], shift[:, 6:]
        self.tilted = bool(np.any(pinv_up))
        for seg, value in (
            (Seg.DRONE_INERTIA, s.inertia), (Seg.DRONE_GRAVITY, s.gravity),
            (Seg.ROTOR_WRENCH, s.rotor), (Seg.P_MOUNT, s.p_mount),
            (Seg.R_BODY_SENSOR, s.R_body_sensor), (Seg.REF_PARAMS, ref.params),
            (Seg.INERTIA_INV_BODY, ref.inertia_inv_body), (Seg.OBJ_INERTIA, ow.spatial_inertia),
            (Seg.OBJ_CG, ow.p_body_cg), (Seg.GRAVITY_VEC, ow.gravity), (Seg.PINV, pinv),
            (Seg.PINV_UP, pinv_up),
            (Seg.D_BODY, c.d_body), (Seg.MIXERS, c.mixers), (Seg.M_I, c.m_i),
            (Seg.M_SHARE, c.m_share), (Seg.GAINS, c.gains), (Seg.COUPLE, c.couple),
            (Seg.SURFACE, c.surface_values),
            (Seg.SURFACE_RANGE, c.surface_range), (Seg.B_JOINT, self.plant.B_joint),
            (Seg.GOAL, self.goal), (Seg.GOAL_YAW, sc.goal.yaw), (Seg.DT, self.control_dt),
            (Seg.FT_ALPHA, c.filter_gain(self.control_dt)),
            (Seg.LIMITS, self._limits()), (Seg.IMPLIED_THRUST_MAP, self._implied_thrust_map()),
            (Seg.ALLOC_BOX, self._alloc_box()),
        ):  # fmt: skip
            L.write(buf, seg, value)
        if self.trajectory is not None:  # its pieces; the desired state at t = 0 until a step
            L.write(buf, Seg.TRAJ, self.trajectory.pieces)
            r_d, v_d, a_d, psi_d = self.trajectory.at(0.0)
            for seg, value in ((Seg.GOAL, r_d), (Seg.GOAL_YAW, psi_d), (Seg.GOAL_VEL, v_d),
                               (Seg.GOAL_ACC, a_d)):  # fmt: skip
                L.write(buf, seg, value)

    def _limits(self) -> FloatArray:
        """``LIMITS``: tilt, ground, tracking envelope, workspace grown by its margin.

        Keeps the envelope's radius as ``envelope_m`` (m; ``summary.json: tracking_envelope_m``).
        """
        lim = self.sc.limits
        self.envelope_m = tracking_envelope(self.sc)
        lo = np.array(lim.workspace_min) - lim.workspace_margin
        hi = np.array(lim.workspace_max) + lim.workspace_margin
        return np.r_[math.radians(lim.max_tilt_deg), lim.ground_z, self.envelope_m, lo, hi]

    def believe_allocator(
        self, payload_mass: float, p_body_cg: FloatArray, kernel_written: bool = False
    ) -> None:
        """Let the allocator plan for the believed payload (estimation's feedback).

        ``payload_mass`` (kg) and ``p_body_cg`` (in B, m, (3,)): the belief. A plug-in allocator
        is given it as a geometry through its ``set_believed_payload(geometry)``.

        The QP's model always follows the belief. Its limits are derived again for it as at
        construction (the margin from the believed payload's hover headroom; the drones'
        feedback allowance of the initial gains) only once the belief has moved by more than
        :data:`LIMITS_MASS_TOL` or :data:`LIMITS_CG_TOL_M` since they last were: the derivation
        solves LPs (some milliseconds), more than the feedback's whole budget at every solve.
        The thrust box the step checks the realised thrusts against follows (``ALLOC_BOX``).
        The pseudo-inverses (``PINV``) the feedback rewrites itself. ``kernel_written``: the
        compiled feedback has already rewritten the compiled QP's payload arrays
        (:func:`ct_pin.sim.estimation.shared_belief`), so only the allocator's record follows.
        """
        al = self.allocator
        if not isinstance(al, QpAllocator):
            if not isinstance(al, Allocator):  # a plug-in: told of the belief (docs/api.md)
                al.set_believed_payload(self.geometry.with_payload(payload_mass, p_body_cg))
            return
        m0, cg0 = self._limits_belief
        moved = (
            abs(payload_mass - m0) > LIMITS_MASS_TOL * m0
            or math.dist(p_body_cg, cg0) > LIMITS_CG_TOL_M
        )
        if moved:
            geo = self.geometry.with_payload(payload_mass, p_body_cg)
            limits = allocation_limits(self.sc, self.controllers, geo)
            al.set_believed_payload(geo, limits, arrays_written=kernel_written)
            self._limits_belief = (geo.payload_mass, geo.p_body_cg.copy())
            self.layout.write(self.buf, Seg.ALLOC_BOX, self._alloc_box())
        elif kernel_written:
            al.payload_arrays_written(payload_mass, p_body_cg)
        else:
            al.set_believed_payload(self.geometry.with_payload(payload_mass, p_body_cg))

    def _implied_thrust_map(self) -> FloatArray:
        """``IMPLIED_THRUST_MAP``: ``[A_i | C_i]`` of the allocation model (docs/allocation.md).

        The allocator's own model where it has one, else (plug-ins) one built from the
        believed geometry and the scenario's limits.
        """
        if isinstance(self.allocator, Allocator):
            return self.allocator.implied_thrust_map()
        limits = getattr(self.allocator, "limits", None)
        if not isinstance(limits, AllocationLimits):
            limits = allocation_limits(self.sc, self.controllers, self.geometry)
        return implied_thrust_map(self.geometry, limits)

    def _alloc_box(self) -> FloatArray:
        """``ALLOC_BOX``: the allocator's thrust box per rotor, lo then hi, and the tolerance.

        The QP keeps its margins from each rotor's own bounds; the tolerance is BOUND_TOL of
        the narrowest thrust range.
        """
        lo, hi = self.plant.motors.bounds  # (n, 4) each
        limits = getattr(self.allocator, "limits", None)
        above = below = 0.0
        if self.sc.allocator.type == "qp" and isinstance(limits, AllocationLimits):
            above, below = limits.margin, limits.lower_margin
        tol = BOUND_TOL * float(np.min(hi - lo))
        return np.concatenate([(lo + below).ravel(), (hi - above).ravel(), [tol]])

    def hover_thrusts(self) -> FloatArray:
        """Per-rotor thrust if every rotor carried an equal share of the total weight (n, 4)."""
        w = self.am.total_mass * self.am.geometry.gravity / (4 * self.n)
        return np.full((self.n, 4), w)

    def describe(self) -> dict[str, str]:
        """Which parts of the step ran compiled and which in Python (for ``summary.json``)."""
        alloc = int(self.flags[Flag.ALLOCATION])
        name = getattr(self.allocator, "name", type(self.allocator).__name__)
        return {
            "allocation": {
                ALLOC_PINV: f"compiled ({name})",
                ALLOC_QP: "compiled (qp, structured solver)",
                ALLOC_PYTHON: f"python ({self.sc.allocator.type}"
                + (f", {self.sc.allocator.solver})" if self.sc.allocator.type == "qp" else ")"),
            }[alloc],
            "controller": (
                f"compiled ({self.sc.controller.type})"
                if self._drone_plugins is None
                else f"python ({self.sc.controller.type})"
            ),
            "integrator": self.sc.integrator,
            "step": (
                f"one kernel ({WHOLE_STEP_KERNELS[self._fast]})"
                if self._fast in WHOLE_STEP_KERNELS
                else "in parts"
            ),
        }

    # ------------------------------------------------------------------ stepping
    def _calls(self) -> dict[str, tuple[Any, ...]]:
        """The arguments the loop passes to each function of :mod:`ct_pin.sim.step`."""
        p = self.plant
        q, v, a = p.q, p.v, np.zeros(6)
        args = (q, v, a, self.buf, self.off, self.flags)
        fext = p.fext_vector
        bof = (self.buf, self.off, self.flags)
        qp = self._qp or ()
        return {
            "sense": args,
            "allocate_pinv": bof,
            "allocate_qp": (*bof, *qp),
            "control_drones": (*bof, fext),
            "prepare_readings": bof,
            "apply_commands": (*bof, fext),
            "step_pinv": (*args, fext),
            "step_pinv_estimate": (*args, fext),
            "step_qp": (*args, fext, *qp),
            "step_qp_estimate": (*args, fext, *qp),
            "state_check": (q, v, self.buf, self.off),
            "estimate_payload": args,
            # the plant's RKMK4 stage (called from Python four times a step), Plant or RailPlant
            "rkmk_stage": (1, float(p.dt), p._ws[0], p._ws[0], p._ws),
            # the estimation's feedback: the shared belief's rebuild (after a step that solved)
            "shared_belief": () if self.estimation is None else self.estimation.belief_call(),
            "own_beliefs": () if self.estimation is None else self.estimation.own_call(),
        }

    def _signature(self, name: str) -> tuple[Any, ...]:
        """The argument types (numba's) this scenario calls kernel ``name`` with."""
        import numba

        return tuple(numba.typeof(x) for x in self._calls()[name])

    def compile_plan(self) -> list[tuple[str, tuple[Any, ...]]]:
        """What this scenario's step calls from Python, by kernel name (``S.kernel``).

        Each with its arguments: the whole-step function of the allocation, or the parts
        around a Python allocator or controller; and the divergence check.
        """
        calls = self._calls()
        alloc = int(self.flags[Flag.ALLOCATION])
        if self._fast in WHOLE_STEP_KERNELS:
            entries = [WHOLE_STEP_KERNELS[self._fast]]
        else:
            allocate = {ALLOC_PINV: ["allocate_pinv"], ALLOC_QP: ["allocate_qp"]}.get(alloc, [])
            drones = (
                ["control_drones"]
                if self._drone_plugins is None
                else ["prepare_readings", "apply_commands"]
            )
            estimate = ["estimate_payload"] if self.estimation is not None else []
            entries = ["sense", *allocate, *estimate, *drones]
        plant = ["rkmk_stage"] if self.plant.integrator == "rk4" else []
        feedback = [name for name in ("shared_belief", "own_beliefs") if calls[name]]
        return [(name, calls[name]) for name in [*entries, "state_check", *plant, *feedback]]

    def compile(self, meanwhile: Callable[[], None] | None = None) -> None:
        """Compile (or load from numba's cache) what this scenario's step calls, without running.

        The first :meth:`step` would otherwise do it, inside the run's clock. Only what the
        scenario uses (:meth:`compile_plan`). On a cold cache a helper process compiles part
        of it meanwhile (:meth:`start_compile_helper`, :mod:`ct_pin.sim.precompile`).

        Args:
            meanwhile: other work of the caller's, done while the helper finishes (or at the
                end when there is none).
        """

        def compile_one(name: str) -> None:
            S.kernel(name).compile(self._signature(name))

        if self.estimation is not None:  # the feedback's own call, not inside the first one
            self.estimation.compile()

        if self._fast != -1 and self._cold_quick_tier():
            # A whole-step kernel compiles the code of every part again inside its own
            # (1.5-2.5 s on this project's machine), and at the quick tier it steps no faster
            # than the parts called one by one: a cold first run flies in parts, and the full
            # tier's background build makes the whole-step kernel for the runs after it
            # (docs/performance.md, "Cold start").
            self._fast = -1
        plan = self.compile_plan()
        helper_part, own_parts = self._compile_split([name for name, _ in plan])
        # A cold cache on two cores: the helper compiles its share meanwhile.
        helper = self.start_compile_helper(helper_part) if helper_part else None
        try:
            for name in own_parts:
                compile_one(name)
            if meanwhile is not None:
                meanwhile()
            if helper is not None:
                waited = time.perf_counter()
                helper.wait()  # whatever it did not do, the plan below compiles here
                jit.count_compile_time(time.perf_counter() - waited)
        finally:
            if helper is not None:
                helper.close()
        for name, _ in plan:
            compile_one(name)

    def _cached(self, name: str) -> bool:
        """Whether kernel ``name``, for this scenario's argument types, needs no compile.

        Either this process has it or numba's on-disk cache does.
        """
        sig = self._signature(name)
        fn = S.kernel(name)
        if sig in fn.overloads:
            return True
        try:  # numba's own lookup (what compile() tries first); private, hence the guard
            return fn._cache.load_overload(sig, fn.targetctx) is not None
        except Exception:  # another numba: assume cold (a helper only costs its start)
            return False

    def _cold_quick_tier(self) -> bool:
        """A first run at the quick tier on a cold cache: its whole-step kernel is not cached."""
        name = WHOLE_STEP_KERNELS[self._fast]  # called only for a whole-step run
        return cold_start_aids() and not self._cached(name)

    def start_compile_helper(self, names: list[str]) -> jit.CompileHelper | None:
        """Start a process compiling kernels ``names`` (``S.kernel``) into numba's cache.

        Only where it can save time (:func:`compile_helper_wanted`: the quick tier, two or
        more cores) and when some of them is neither in this process nor in numba's
        on-disk cache; None otherwise. :mod:`ct_pin.sim.precompile` says how it works.
        """
        if not compile_helper_wanted():
            return None
        if all(map(self._cached, names)):
            return None
        # the argument types only: the helper then builds no simulation of its own
        jobs = [(name, self._signature(name)) for name in names]
        return jit.CompileHelper("ct_pin.sim.precompile", jobs)

    def _compile_split(self, plan: list[str]) -> tuple[list[str], list[str]]:
        """The parts of ``plan`` (:meth:`compile_plan`'s names): a helper's, then this process's.

        ``sense``, the allocation, the estimators, the drones' controllers, the divergence
        check and the plant's stage call none of one another. Those not cached yet are shared
        out so that both processes finish together (:data:`COMPILE_CPU_S`, the largest first
        to the side with less to do; the helper starts :data:`HELPER_START_CPU_S` behind).
        A whole-step kernel (a warm quick tier: it is cached, or compiled after its parts) is
        not split. Empty when nothing is worth it.
        """
        if set(WHOLE_STEP_KERNELS.values()) & set(plan) or not compile_helper_wanted():
            return [], []  # before any cache probe: a probe loads the kernel from disk
        parts = [name for name in plan if not self._cached(name)]
        if len(parts) < 2:
            return [], []
        load = {"helper": HELPER_START_CPU_S, "here": 0.0}
        side: dict[str, list[str]] = {"helper": [], "here": []}
        for name in sorted(parts, key=lambda n: -COMPILE_CPU_S.get(n, 1.0)):
            lighter = min(load, key=lambda k: load[k])
            side[lighter].append(name)
            load[lighter] += COMPILE_CPU_S.get(name, 1.0)
        if not side["helper"]:
            return [], []
        return side["helper"], side["here"]

    def step(self) -> int:
        """One control period; returns the divergence code of the new state (``S.CHECK_*``)."""
        p = self.plant
        q, v = p.q, p.v
        self._q = q
        self.t = t = p.t
        if t >= self.faults.next_time:
            self.faults.update(t)
        if self.rail is None:
            a = pin.aba(p.model, p.data, q, v, p.tau0, p.fext)
        else:  # the payload's acceleration with the mass moving on its rail
            a = p.acceleration()
            self._rail_s = p.rail_q  # type: ignore[attr-defined]
        buf, off, flags, fext = self.buf, self.off, self.flags, p.fext_vector
        if self._draws:
            self.rng.standard_normal(out=self.views[Seg.NOISE])
        fast = self._fast
        solved = 0  # the estimators solved in this step (the feedback is due)
        if fast == ALLOC_PINV:
            S.step_pinv(q, v, a, buf, off, flags, fext)
        elif fast == WHOLE_PINV_ESTIMATE:
            solved = S.step_pinv_estimate(q, v, a, buf, off, flags, fext)
        elif fast == ALLOC_QP:
            assert self._qp is not None
            self.qp_status = S.step_qp(q, v, a, buf, off, flags, fext, *self._qp)
        elif fast == WHOLE_QP_ESTIMATE:
            assert self._qp is not None
            packed = S.step_qp_estimate(q, v, a, buf, off, flags, fext, *self._qp)
            self.qp_status, solved = packed >> 1, packed & 1
        else:
            S.sense(q, v, a, buf, off, flags)
            alloc = flags[Flag.ALLOCATION]
            if alloc == ALLOC_PINV:
                S.allocate_pinv(buf, off, flags)
            elif alloc == ALLOC_QP:
                assert self._qp is not None
                self.qp_status = S.allocate_qp(buf, off, flags, *self._qp)
            else:
                self._allocate()
            if flags[Flag.ESTIMATION]:
                solved = S.estimate_payload(q, v, a, buf, off, flags)
            if self._drone_plugins is None:
                S.control_drones(buf, off, flags, fext)
            else:
                S.prepare_readings(buf, off, flags)
                self._control(t)
                S.apply_commands(buf, off, flags, fext)
        if solved and self._feed_back is not None:
            self._feed_back()
        p.integrate()
        for _ in range(self._extra_substeps):
            p.apply_command(self.views[Seg.THRUST_CMD])
            p.integrate()
        return int(S.state_check(p.q, p.v, buf, off))

    def _allocate(self) -> None:
        """The allocation from Python (OSQP, daqp, plug-ins)."""
        V = self.views
        res = self.allocator.allocate(V[Seg.R].copy(), V[Seg.WRENCH_OBJ_DES].copy())
        V[Seg.F_DES][:] = res.wrenches_world
        V[Seg.UNALLOCATED][:] = getattr(res, "unallocated_world", 0.0)
        dt = float(getattr(res, "solve_time_s", math.nan))
        self._alloc_time = dt
        self.alloc_time_sum += dt
        self.alloc_time_max = max(self.alloc_time_max, dt)

    def _control(self, t: float) -> None:
        """Each plug-in controller, once per drone, with that drone's data only."""
        assert self._drone_plugins is not None
        V = self.views
        state, ref = self.object_state(), self.reference_now()
        cmd = V[Seg.THRUST_CMD]
        F_des, F_used = V[Seg.F_DES], V[Seg.F_USED]
        for i, plugin in enumerate(self._drone_plugins):
            obs = DroneObservation(t, state, ref, F_des[i].copy(), F_used[i].copy())
            out = np.asarray(plugin.step(obs), dtype=np.float64)
            if out.shape != (4,):
                raise ValueError(
                    f"{self.sc.controller.type}.step returned shape {out.shape} for drone "
                    f"{i + 1}; expected 4 rotor thrusts (N)"
                )
            cmd[i] = out

    # ------------------------------------------------------------------ reading the state
    def object_state(self) -> ObjectState:
        """The broadcast object state of the last step (copies)."""
        V = self.views
        return ObjectState(
            t=self.t, r_o=self._q[:3].copy(), eta=V[Seg.ETA].copy(), R_world_body=V[Seg.R].copy(),
            rdot_o=V[Seg.VEL].copy(), omega=V[Seg.OMEGA].copy(),
        )  # fmt: skip

    def reference_now(self) -> Reference:
        """The reference of the last step (copies)."""
        V = self.views
        return Reference(
            V[Seg.REF_ACC].copy(), V[Seg.REF_VEL].copy(), V[Seg.REF_ETA].copy(),
            V[Seg.REF_ALPHA].copy(), np.zeros(3), V[Seg.S_O].copy(), V[Seg.E_O].copy(),
        )  # fmt: skip

    @property
    def steps_taken(self) -> int:
        """Control steps taken so far."""
        return int(self.stats[Stat.STEPS])

    def record(self, copy: bool = False) -> StepRecord:
        """The last step as a :class:`~ct_pin.sim.records.StepRecord`.

        Views of the packed state (valid until the next step) unless ``copy``.
        """
        V = self.views
        w = {seg: x.copy() for seg, x in V.items()} if copy else V
        est = self.estimation
        return StepRecord(
            t=self.t,
            q=self._q,
            v_world=w[Seg.VEL],
            omega_world=w[Seg.OMEGA],
            eta=w[Seg.ETA],
            ref=Reference(
                w[Seg.REF_ACC],
                w[Seg.REF_VEL],
                w[Seg.REF_ETA],
                w[Seg.REF_ALPHA],
                np.zeros(3),
                w[Seg.S_O],
                w[Seg.E_O],
            ),
            wrench_des_obj=w[Seg.WRENCH_OBJ_DES],
            unallocated=w[Seg.UNALLOCATED],
            F_des=w[Seg.F_DES],
            F_meas=w[Seg.F_MEAS],
            F_true=w[Seg.F_TRUE],
            out=DroneOutputs(
                thrust_cmd=w[Seg.THRUST_CMD],
                u=w[Seg.U],
                fl_inputs=w[Seg.FL_INPUTS],
                attitude_des=w[Seg.ATT_DES],
                rddot_z_des=w[Seg.RZ_DES],
                collective=w[Seg.COLLECTIVE],
                saturated=w[Seg.SATURATED] > 0.5,
                ft_held=w[Seg.HELD] > 0.5,
            ),
            thrusts=w[Seg.THRUST_CMD],
            alloc_time=self._alloc_time,
            desired_position=w[Seg.GOAL],
            desired_velocity=w[Seg.GOAL_VEL],
            desired_acceleration=w[Seg.GOAL_ACC],
            desired_yaw=float(w[Seg.GOAL_YAW][0]),
            estimate_theta=None if est is None else w[Seg.EST_THETA][: est.k],
            estimate_condition=None if est is None else w[Seg.EST_EXCITATION][: est.k, 0],
            rail_position=None if self.rail is None else self._rail_s,
            cg_true=None if self.am.rail is None else self.am.rail.payload_cg(self._rail_s),
        )

    def true_geometry(self) -> AssemblyGeometry:
        """The payload as it is now (the URDF's; with a moving mass, its CG where the mass is).

        After a step that left the state non-finite (a run that diverged so) the mass is where
        it was at that step's start, the last finite position.
        """
        rail = self.am.rail
        if rail is None:
            return self.am.geometry
        s = self.plant.rail_q  # type: ignore[attr-defined]
        if not math.isfinite(s):
            s = self._rail_s
        return dataclasses.replace(self.am.geometry, p_body_cg=rail.payload_cg(s), _cache={})
