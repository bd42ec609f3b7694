"""Scenario configuration: frozen dataclasses, loaded from YAML and validated at load.

Every error is a :class:`~ct_pin.errors.ConfigError` naming the file, the dotted field and what
would be valid. Unknown keys are errors. Units are SI; a field whose name ends in ``_deg`` is in
degrees. ``docs/config.md`` documents every field.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from ct_pin.config import schema
from ct_pin.config.schema import InvalidError, Range
from ct_pin.errors import ConfigError

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
Pos = Annotated[float, Range(gt=0)]
"""A number > 0."""
NonNeg = Annotated[float, Range(ge=0)]
"""A number >= 0."""
PosVec3 = tuple[Pos, Pos, Pos]
NonNegVec3 = tuple[NonNeg, NonNeg, NonNeg]
NonNegVec6 = tuple[NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg]


@dataclass(frozen=True)
class InitialState:
    """Initial state of the payload frame.

    Attributes:
        position: geometric centre in the world (m).
        euler_zxy: ``[phi, theta, psi]`` roll, pitch, yaw (rad).
        velocity: linear velocity of the geometric centre, world (m/s).
        angular_velocity: world axes (rad/s).
    """

    position: Vec3 = (0.0, 0.0, 0.0)
    euler_zxy: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)
    angular_velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Goal:
    """Goal of the geometric centre; desired velocity and acceleration there are zero.

    Attributes:
        position: goal r_o^d of the geometric centre, world (m).
        yaw: desired yaw psi_o^d (rad); the paper uses 0.
    """

    position: Vec3 = (1.0, 1.0, 1.0)
    yaw: float = 0.0


@dataclass(frozen=True)
class WaypointConfig:
    """One waypoint of the reference trajectory (docs/trajectories.md).

    Attributes:
        position: where the geometric centre passes or stops, world (m).
        yaw: desired yaw psi_o^d there (rad).
        dwell: how long the reference holds still at the waypoint (s); 0 means it passes
            through without stopping (the last waypoint always stops and holds to the end).
        duration: time of the move from the previous point to this one (s); 0 means the
            shortest rest-to-rest time within trajectory.max_speed, max_acceleration and
            max_yaw_rate (docs/trajectories.md).
    """

    position: Vec3
    yaw: float = 0.0
    dwell: NonNeg = 0.0
    duration: NonNeg = 0.0


@dataclass(frozen=True)
class TrajectoryConfig:
    """A reference trajectory from the initial state through waypoints (none: a fixed goal).

    Attributes:
        kind: ``min_jerk`` (piecewise quintic) or ``min_snap`` (piecewise 7th order)
            between stops, docs/trajectories.md.
        waypoints: the waypoints in order (a list; see ``WaypointConfig``); empty means a
            fixed goal (``goal``). The last waypoint must equal ``goal``: it is the goal of
            the settle time and the final error.
        max_speed: speed limit of derived move durations (m/s).
        max_acceleration: acceleration limit of derived move durations (m/s^2).
        max_yaw_rate: yaw-rate limit of derived move durations (rad/s).
    """

    kind: Literal["min_jerk", "min_snap"] = "min_jerk"
    waypoints: tuple[WaypointConfig, ...] = ()
    max_speed: Pos = 0.5
    max_acceleration: Pos = 0.5
    max_yaw_rate: Pos = 0.5


@dataclass(frozen=True)
class Rates:
    """Simulation, control and logging rates; each must divide the previous one.

    Attributes:
        sim_hz: integration rate (Hz).
        control_hz: controller rate (Hz); sim_hz / control_hz plant steps per control step.
        log_hz: rate of the samples kept in ``log.npz`` (Hz); bounds memory on long runs.
    """

    sim_hz: Pos = 1000.0
    control_hz: Pos = 1000.0
    log_hz: Pos = 100.0

    def __post_init__(self) -> None:
        for a, b in (("sim_hz", "control_hz"), ("control_hz", "log_hz")):
            ratio = getattr(self, a) / getattr(self, b)
            if not (1 - 1e-9 <= ratio < 1e15) or abs(ratio - round(ratio)) > 1e-9:
                raise InvalidError(
                    b,
                    f"must divide {a} ({getattr(self, a)} Hz) a whole number of times, "
                    f"got {getattr(self, b)} Hz",
                )


#: A drone's name as the URDF spells it (``docs/urdf.md``): ``drone_<i>``, i = 1..n.
DroneName = Annotated[
    str,
    schema.Pattern(r"drone_[1-9][0-9]*", "naming a drone of the URDF: drone_1 .. drone_n"),
]


@dataclass(frozen=True)
class DroneRotorLimits:
    """One drone's rotor limits where they differ from the shared ones (``rotors.per_drone``).

    Attributes:
        thrust_min: lowest thrust of this drone's rotors (N); null: ``rotors.thrust_min``.
        thrust_max: highest thrust of this drone's rotors (N); null: ``rotors.thrust_max``.
    """

    thrust_min: NonNeg | None = None
    thrust_max: NonNeg | None = None


@dataclass(frozen=True)
class RotorConfig:
    """Rotor limits and dynamics; the limits may differ per drone (``per_drone``).

    Attributes:
        thrust_min: lowest thrust a rotor produces (N).
        thrust_max: highest thrust (N); must exceed thrust_min.
        drag_coefficient: rotor drag torque per unit thrust (m).
        time_constant: first-order motor lag (s); 0 means none.
        per_drone: rotor limits of single drones, by the URDF's drone name (``drone_2:
            {thrust_max: 6.0}``); a field left out keeps the shared value above. Every
            allocator, controller, the plant's motors and the statistics use each drone's own
            limits (docs/allocation.md, "Drones that differ").
    """

    thrust_min: NonNeg = 0.0
    thrust_max: float = 8.0
    drag_coefficient: NonNeg = 0.016
    time_constant: NonNeg = 0.0
    per_drone: dict[DroneName, DroneRotorLimits] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.thrust_min < self.thrust_max:
            raise InvalidError(
                "thrust_max",
                f"must be greater than thrust_min ({self.thrust_min}), got {self.thrust_max}",
            )
        for name in self.per_drone:
            lo, hi = self.drone_limits(name)
            if not lo < hi:
                given = self.per_drone[name]
                which = "thrust_max" if given.thrust_max is not None else "thrust_min"
                raise InvalidError(
                    f"per_drone.{name}.{which}",
                    f"{name}'s thrust_max ({hi:g} N) must be greater than its thrust_min "
                    f"({lo:g} N; a field left out is rotors.thrust_min / thrust_max)",
                )

    def drone_limits(self, name: str) -> tuple[float, float]:
        """``(thrust_min, thrust_max)`` of one drone's rotors (N): its own or the shared ones."""
        own = self.per_drone.get(name, DroneRotorLimits())
        lo = self.thrust_min if own.thrust_min is None else own.thrust_min
        hi = self.thrust_max if own.thrust_max is None else own.thrust_max
        return lo, hi

    def drone_bounds(self, n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Every drone's ``(thrust_min, thrust_max)`` (N), each a tuple of n, drone 1 first.

        Raises:
            InvalidError: a ``per_drone`` name the assembly of ``n`` drones does not have.
        """
        names = [f"drone_{i}" for i in range(1, n + 1)]
        for name in self.per_drone:
            if name not in names:
                raise InvalidError(
                    f"per_drone.{name}",
                    f"the URDF has no drone {name}; its drones: {', '.join(names)}",
                )
        pairs = [self.drone_limits(name) for name in names]
        return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)

    @property
    def differ(self) -> bool:
        """Whether any drone's limits differ from the shared ones."""
        shared = (self.thrust_min, self.thrust_max)
        return any(self.drone_limits(name) != shared for name in self.per_drone)


@dataclass(frozen=True)
class SensorConfig:
    """F/T sensor imperfections, in each sensor's own axes.

    Attributes:
        force_noise_std: Gaussian noise on each force component (N).
        torque_noise_std: Gaussian noise on each torque component (N m).
        force_bias: constant force bias (N).
        torque_bias: constant torque bias (N m).
        delay_steps: readings one control step late (1) or not (0).
    """

    force_noise_std: NonNeg = 0.0
    torque_noise_std: NonNeg = 0.0
    force_bias: Vec3 = (0.0, 0.0, 0.0)
    torque_bias: Vec3 = (0.0, 0.0, 0.0)
    delay_steps: Literal[0, 1] = 0


@dataclass(frozen=True)
class Gains:
    """The paper's gains (section 6); vectors are per axis ``x y z`` or ``[f; tau]``.

    Attributes:
        kp: reference-model position gain, eq. 14 (1/s^2).
        kd: reference-model velocity gain, eq. 14 (1/s).
        kp_eta: orientation gain, eq. 18 (N m/rad).
        kd_eta: angular-rate gain, eq. 18 (N m s/rad).
        kpz: vertical proportional gain, eq. 26 (1/kg).
        K: per-drone feedback gain K_i, eq. 24 (diagonal).
        Omega: contact-wrench error gain, eq. 23 (diagonal).
        Psi: contact-wrench error integral gain, eq. 23 (diagonal).
        lam: reference-velocity gain Lambda when ``reference_velocity: lambda`` (1/s).
    """

    kp: PosVec3 = (0.05, 0.1, 0.1)
    kd: PosVec3 = (6.0, 6.0, 0.9)
    kp_eta: NonNegVec3 = (0.1, 0.1, 0.01)
    kd_eta: NonNegVec3 = (0.001, 0.001, 0.001)
    kpz: Pos = 4.0
    K: NonNegVec6 = (0.1, 0.1, 0.1, 0.004, 0.008, 0.001)
    Omega: NonNegVec6 = (0.1, 0.1, 0.1, 0.01, 0.01, 0.01)
    Psi: NonNegVec6 = (0.01, 0.01, 0.01, 0.01, 0.01, 0.01)
    lam: NonNegVec3 = (0.1, 0.1, 0.1)


@dataclass(frozen=True)
class AttitudeConfig:
    """Per-drone attitude PD (inner loop) on the shared attitude.

    Attributes:
        kp: N m/rad per axis (roll, pitch, yaw).
        kd: N m s/rad per axis.
    """

    kp: PosVec3 = (2.0, 2.0, 0.5)
    kd: PosVec3 = (0.5, 0.5, 0.3)


def _check_plugin_name(field_name: str, value: str, builtins: tuple[str, ...]) -> None:
    """A built-in name, or a plug-in ``module:Name`` (resolved when the run is built)."""
    if value in builtins:
        return
    module, sep, attr = value.rpartition(":")
    if not (sep and module and attr.isidentifier()):
        names = "one of " + ", ".join(repr(b) for b in builtins[:-1]) + f" or {builtins[-1]!r}"
        raise InvalidError(
            field_name,
            f"must be {names}, or a plug-in 'package.module:Class' or 'file.py:Class' "
            f"(docs/api.md), got {value!r}",
        )


@dataclass(frozen=True)
class FuzzyConfig:
    """FL FT-FC scaling (docs/design.md section 4.4) and its precomputed surface.

    Attributes:
        rules: rule-base YAML (relative to the scenario file, or ``paper`` for Table 1).
        theta_max_deg: edge of the output universe: the FL output +-1 maps to +-theta_max
            (deg); centroid defuzzification reaches at most 5/6 of it with the paper's
            rule base, +-12.5 deg at 15 deg (docs/fuzzy.md).
        force_scale: force input scale (N); 0 means auto, ``(m_o/n) g theta_max``.
        torque_scale: torque input scale (N m); 0 means auto, ``kp_att theta_max``.
        grid: surface grid points per input (the loop interpolates the exact Mamdani
            inference between them; docs/fuzzy.md gives the error).
    """

    rules: str = schema.path_field("paper", special=("paper",))
    theta_max_deg: Annotated[float, Range(gt=0, lt=60)] = 15.0
    force_scale: NonNeg = 0.0
    torque_scale: NonNeg = 0.0
    grid: Annotated[int, Range(ge=2)] = 401


@dataclass(frozen=True)
class ControllerConfig:
    """The decentralised controller (paper section 5).

    Attributes:
        type: ``fuzzy`` (FL FT-FC), ``linear`` (a bilinear map in the FL's place), or a
            plug-in per-drone controller ``package.module:Class`` / ``file.py:Class``
            (docs/api.md).
        reference_velocity: ``integral`` of the reference acceleration or ``lambda`` e_o.
        thrust_law: ``paper`` (eq. 26 as written) or ``feedforward`` (F_iz^d passed 1:1).
        gains: the paper's gains.
        attitude: inner-loop attitude PD.
        fuzzy: FL scaling and surface.
        ft_filter_time_constant: each drone low-pass filters its own F/T reading (first
            order, s); 0 means no filter (the paper's controller).
        gain_scaling: ``none`` (the gains as written, the paper's) or ``payload`` (the gains
            as written hold for a payload of ``reference_mass``, same CG and mass
            distribution, and are rescaled to the believed payload: docs/controller.md,
            "Gain scaling").
        reference_mass: the payload mass the written gains are tuned for (kg); required
            (> 0) with ``gain_scaling: payload``.
        saturation: what a drone gives up when its rotor commands leave their bounds:
            ``clip`` (each rotor clipped on its own, the paper's plant) or ``keep_collective``
            (its torque demand shrunk until the commands fit, so its collective thrust is
            kept; docs/controller.md, "Saturation").
        fl_inputs: what each drone's FL and attitude PD read of its demand u_i: ``demand``
            (u_i as it is, in world axes, the paper's) or ``feedback`` (the planned roll and
            pitch contact torques go to the attitude torques 1:1 and the FL reads the torque
            feedback ``u_tau - F_tau^d``; the lateral force inputs take the demand's part along
            the thrust axis at the nominal share ``m_o g / n``; for assemblies whose drones
            carry far from equal shares, such as one drone lost: docs/controller.md, "FL
            inputs").
        attitude_torque: how each drone realises its attitude PD's roll and pitch torques:
            ``own`` (its own rotors' thrust differences, the paper's) or ``couple`` (a change
            of its collective, its part of a couple across the payload that every drone makes
            with the same demand; the yaw torque stays its own; docs/controller.md, "Attitude
            torque as a couple").
    """

    type: str = "fuzzy"
    reference_velocity: Literal["integral", "lambda"] = "integral"
    thrust_law: Literal["paper", "feedforward"] = "paper"
    gains: Gains = field(default_factory=Gains)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    fuzzy: FuzzyConfig = field(default_factory=FuzzyConfig)
    ft_filter_time_constant: NonNeg = 0.0
    gain_scaling: Literal["none", "payload"] = "none"
    reference_mass: NonNeg = 0.0
    saturation: Literal["clip", "keep_collective"] = "clip"
    fl_inputs: Literal["demand", "feedback"] = "demand"
    attitude_torque: Literal["own", "couple"] = "own"

    def __post_init__(self) -> None:
        _check_plugin_name("type", self.type, ("fuzzy", "linear"))
        if self.gain_scaling == "payload" and not self.reference_mass > 0:
            raise InvalidError(
                "reference_mass",
                "must be the payload mass (kg, > 0) the gains are tuned for when "
                f"gain_scaling is 'payload', got {self.reference_mass:g}",
            )


@dataclass(frozen=True)
class AllocatorConfig:
    """Allocation of the object wrench to drones (see ``docs/allocation.md``).

    Attributes:
        type: ``pinv`` (eq. 21-22), ``weighted_pinv``, ``qp``, or a plug-in allocator
            ``package.module:Class`` / ``file.py:Class`` (docs/api.md).
        force_weight: weight of contact forces in the weighted norm.
        torque_weight: weight of contact torques in the weighted norm (``pinv`` ignores both
            weights; the default 100 makes ``weighted_pinv`` and ``qp`` prefer thrust
            differences across the payload to contact torques).
        margin: thrust margin the QP's bounds keep free for the drones' own feedback, below
            thrust_max and above thrust_min (N); null (the default) derives one for each
            side: what the drones' attitude loops can add per rotor, capped at 1/3 of the
            static hover headroom above and 0.95 of it below (docs/allocation.md,
            "Margin"). Where every rotor can idle (thrust_min 0) the qp lowers the margin
            below, derived or given, so that its box holds the level hover with room above
            (docs/allocation.md, "A box that holds the hover").
        torque_max: bound on each contact-torque component (N m); 0 means auto (the FL
            torque universe).
        lateral_force_max: bound on body-x/y contact forces (N); 0 means none.
        solver: QP solver for ``qp``: ``structured`` (default: ct-pin's compiled solver for
            this QP, ``ct_pin/control/qp_structured.py``; same solutions as daqp, compiled
            into the loop's step) or an installed qpsolvers backend (``osqp``,
            ``daqp``, ...).
        slack_weight: weight of the unallocated wrench in the QP.
    """

    type: str = "pinv"
    force_weight: Pos = 1.0
    torque_weight: Pos = 100.0
    margin: NonNeg | None = None
    torque_max: NonNeg = 0.0
    lateral_force_max: NonNeg = 0.0
    solver: str = "structured"
    slack_weight: Pos = 1e6

    def __post_init__(self) -> None:
        _check_plugin_name("type", self.type, ("pinv", "weighted_pinv", "qp"))
        if self.type == "qp" and self.solver != "structured":
            import qpsolvers

            installed = list(qpsolvers.available_solvers)
            if self.solver not in installed:
                raise InvalidError(
                    "solver",
                    f"QP solver {self.solver!r} is not installed; installed: "
                    f"{', '.join(installed)}; also valid: structured (ct-pin's compiled "
                    f"solver) (more: pip install 'qpsolvers[{self.solver}]')",
                )


@dataclass(frozen=True)
class FaultConfig:
    """One injected fault, from time ``at`` on (for ``duration`` seconds, 0 = for good).

    Attributes:
        kind: ``rotor_effectiveness`` (rotor thrust scaled by ``effectiveness``),
            ``rotor_stuck`` (rotor held at ``thrust``), ``drone_lost`` (all four rotors of the
            drone give no thrust; its mass stays attached), ``sensor_bias`` (``force`` /
            ``torque`` added), ``sensor_drift`` (``force`` / ``torque`` added per second),
            ``sensor_noise`` (extra Gaussian noise ``force_std`` / ``torque_std``),
            ``sensor_dropout`` (the F/T sensor reports NaN).
        at: start time (s).
        drone: drone number, 1..n.
        rotor: rotor number 1..4 (rotor faults).
        effectiveness: remaining effectiveness in [0, 1] (``rotor_effectiveness``).
        thrust: stuck thrust (N) (``rotor_stuck``).
        force: force bias (N) or drift (N/s), sensor axes.
        torque: torque bias (N m) or drift (N m/s), sensor axes.
        force_std: extra force noise (N).
        torque_std: extra torque noise (N m).
        duration: how long the fault lasts (s); 0 means until the end.
    """

    kind: Literal[
        "rotor_effectiveness",
        "rotor_stuck",
        "drone_lost",
        "sensor_bias",
        "sensor_drift",
        "sensor_noise",
        "sensor_dropout",
    ] = "rotor_effectiveness"
    at: NonNeg = 0.0
    drone: Annotated[int, Range(ge=1)] = 1
    rotor: Literal[1, 2, 3, 4] = 1
    effectiveness: Annotated[float, Range(ge=0, le=1)] = 0.0
    thrust: NonNeg = 0.0
    force: Vec3 = (0.0, 0.0, 0.0)
    torque: Vec3 = (0.0, 0.0, 0.0)
    force_std: NonNeg = 0.0
    torque_std: NonNeg = 0.0
    duration: NonNeg = 0.0


@dataclass(frozen=True)
class FaultDetection:
    """Whether, and how late, the allocator learns of rotor and drone faults.

    Attributes:
        inform_allocator: tell the allocator the remaining rotor effectiveness after the
            detection delay (the ``qp`` then re-allocates around a failed rotor or drone).
        delay: detection delay (s).
    """

    inform_allocator: bool = False
    delay: NonNeg = 0.1


@dataclass(frozen=True)
class BeliefConfig:
    """What the controllers believe of the payload, when it differs from the URDF (mismatch).

    Attributes:
        payload_mass: believed payload mass (kg); 0 means the URDF's.
        cg_error: believed CG minus true CG, payload axes (m).
    """

    payload_mass: NonNeg = 0.0
    cg_error: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class EstimationConfig:
    """On-line estimation of the payload's mass and CG in the run loop (docs/estimation.md).

    Attributes:
        type: ``none`` (no estimator), ``centralised`` (one reference estimator on every
            drone's reading) or ``decentralised`` (one per drone, its own reading only).
        law: what a decentralised estimator assumes of the readings it cannot see:
            ``like_me`` (the others miss their allocated wrench as it does) or ``share``
            (the wrenches follow the allocation).
        parameters: what is fitted: ``mass_cg_xy`` (m and the horizontal CG), ``mass_cg``
            (m and the CG) or ``all`` (m, CG and the inertia); the rest keeps the belief.
        rate_hz: how often the estimates are solved, logged as new and fed back (Hz); a
            divisor of ``rates.control_hz``.
        sample_hz: how often a sample is accumulated (Hz); a divisor of
            ``rates.control_hz`` and a multiple of ``rate_hz``; null: every control step.
        forgetting: forgetting factor per sample, in (0, 1] (1: none).
        forgetting_residual: with ``forgetting`` below 1, scale each sample's forgetting by
            how badly the last solved estimate predicts it: a sample off by this much (N;
            torques over the mounts' largest lever) or more forgets ``forgetting``, a
            predicted one nothing (``ct_pin.estimation.estimators.sample_forgetting``); 0: every
            sample forgets ``forgetting`` (docs/estimation.md, "Moving CG").
        feed_back: the controllers use the estimates as their belief of the payload (object
            wrench, allocation, drones' CG levers, gain scaling); needs a ``pinv``,
            ``weighted_pinv`` or ``qp`` allocator (the QP's model is rebuilt for the belief), or
            a plug-in with ``set_believed_payload(geometry)`` (docs/api.md).
        per_drone_belief: with ``feed_back`` and a decentralised bank, each drone flies on
            its own estimate (its own object wrench, rows of its own allocation, CG lever,
            share and gains; needs ``pinv`` or ``weighted_pinv``: a QP allocates for every
            drone in one solve); false: every drone flies on the mean of the drones' estimates
            (which needs them communicated: not decentralised feedback; docs/estimation.md
            section 6).
        agreement_pull: with ``per_drone_belief``: the fraction by which every drone pulls
            each solved estimate toward the common prior during the first ``agreement_s``
            seconds of estimation, so that the drones' estimates come to agree with no
            communication (docs/estimation.md section 6, "Agreement"); 0: no pull.
        agreement_s: how long the pull lasts, from ``start_time`` (s).
        start_time: first sample (s).
    """

    type: Literal["none", "centralised", "decentralised"] = "none"
    law: Literal["like_me", "share"] = "like_me"
    parameters: Literal["mass_cg_xy", "mass_cg", "all"] = "mass_cg_xy"
    rate_hz: Pos = 10.0
    sample_hz: Pos | None = None
    forgetting: Annotated[float, Range(gt=0, le=1)] = 1.0
    forgetting_residual: NonNeg = 0.0
    feed_back: bool = False
    per_drone_belief: bool = False
    agreement_pull: Annotated[float, Range(ge=0, lt=1)] = 0.8
    agreement_s: NonNeg = 4.0
    start_time: NonNeg = 0.0


@dataclass(frozen=True)
class RailConfig:
    """The prescribed motion of a payload's moving mass (docs/estimation.md, "Moving CG").

    Needs a URDF with a rail (a prismatic joint ``payload_rail``, docs/urdf.md); a rail
    without ``motion`` stays locked where the file places it. Positions are the mass's along
    the rail axis from there (the rail coordinate s), not the payload CG's.

    Attributes:
        motion: ``none`` (locked at s = 0), ``ramp`` (from 0 to ``distance`` at ``speed``,
            accelerating and braking at ``acceleration``) or ``sine`` (a slosh-like
            oscillation between 0 and ``distance``, ``s = distance (1 - cos(2 pi t' /
            period)) / 2``, t' the time since ``start``).
        distance: the ramp's travel, the sine's peak-to-peak (m, signed along the axis).
        speed: the ramp's cruise speed (m/s).
        acceleration: the ramp's acceleration and braking (m/s^2).
        period: the sine's period (s).
        start: when the motion starts (s).
    """

    motion: Literal["none", "ramp", "sine"] = "none"
    distance: float = 0.0
    speed: Pos = 0.02
    acceleration: Pos = 0.2
    period: Pos = 2.0
    start: NonNeg = 0.0

    def __post_init__(self) -> None:
        if self.motion != "none" and self.distance == 0.0:
            raise InvalidError(
                "distance",
                f"a {self.motion} motion needs a non-zero distance (m along the rail axis)",
            )


@dataclass(frozen=True)
class PayloadConfig:
    """What the payload does inside itself (its mass properties are the URDF's).

    Attributes:
        rail: the prescribed motion of its moving mass, if the URDF has one.
    """

    rail: RailConfig = field(default_factory=RailConfig)


@dataclass(frozen=True)
class LimitsConfig:
    """When a run is stopped as diverged, and the workspace goals must lie in.

    Attributes:
        max_tilt_deg: stop when the tilt exceeds this (deg).
        ground_z: stop when the payload's origin falls below this height (m).
        max_position_error: the tracking envelope: stop when the payload's origin is farther
            than this from the current goal (m); 0 means auto, the larger of 1 m and twice
            the initial distance to ``goal.position`` (a converging flight overshoots less
            than its initial distance; docs/reliability.md, "Verdicts").
        max_final_error: the final bound: a run that flew ``arrival_time`` or more past the
            reference's arrival at its goal (t = 0 for a fixed goal, the trajectory's end
            time) and ends farther than this from its goal ends diverged (m); 0: no final
            bound (docs/reliability.md, "Verdicts").
        arrival_time: how long a flight is given to arrive before the final bound applies
            (s).
        workspace_min: lower corner of the allowed goal box (m).
        workspace_max: upper corner (m).
        workspace_margin: stop when the payload's origin leaves the workspace box grown by
            this on every side (m).
    """

    max_tilt_deg: Annotated[float, Range(gt=0, le=180)] = 60.0
    ground_z: float = -5.0
    max_position_error: NonNeg = 0.0
    max_final_error: NonNeg = 0.5
    arrival_time: NonNeg = 20.0
    workspace_min: Vec3 = (-50.0, -50.0, -10.0)
    workspace_max: Vec3 = (50.0, 50.0, 50.0)
    workspace_margin: NonNeg = 10.0

    def __post_init__(self) -> None:
        if any(a >= b for a, b in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise InvalidError("workspace_max", "must exceed workspace_min on every axis")


@dataclass(frozen=True)
class Scenario:
    """A complete scenario.

    Attributes:
        name: scenario name (used for run directories).
        urdf: the assembly URDF (relative paths are resolved against the scenario file).
        urdf_args: arguments of a ``*.xacro`` urdf (``<xacro:arg>`` name: value).
        duration: simulated time (s).
        integrator: ``rk4`` or ``euler`` (semi-implicit).
        seed: seed of every random number in the run.
        initial_state: initial payload state.
        goal: goal position and yaw.
        trajectory: a reference trajectory through waypoints to the goal (none: fixed goal).
        rates: simulation, control and log rates.
        rotors: rotor limits.
        sensors: F/T sensor imperfections.
        controller: the decentralised controller.
        allocator: wrench allocation.
        limits: divergence limits and workspace.
        faults: injected faults (a list; see ``FaultConfig``).
        fault_detection: whether the allocator learns of rotor faults, and how late.
        belief: the controllers' belief of the payload (model mismatch).
        estimation: on-line estimation of the payload's mass and CG (and its feedback).
        payload: a moving mass's prescribed motion (a URDF with a rail).
    """

    name: str = "scenario"
    urdf: str = schema.path_field("../urdf/paper_triangle.urdf")
    urdf_args: dict[str, str | int | float | bool] = field(default_factory=dict)
    duration: Pos = 30.0
    integrator: Literal["rk4", "euler"] = "rk4"
    seed: Annotated[int, Range(ge=0)] = 0
    initial_state: InitialState = field(default_factory=InitialState)
    goal: Goal = field(default_factory=Goal)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    rates: Rates = field(default_factory=Rates)
    rotors: RotorConfig = field(default_factory=RotorConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    allocator: AllocatorConfig = field(default_factory=AllocatorConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    faults: tuple[FaultConfig, ...] = ()
    fault_detection: FaultDetection = field(default_factory=FaultDetection)
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    payload: PayloadConfig = field(default_factory=PayloadConfig)
    source: str = schema.internal_field("")
    """The file it was loaded from (not a YAML key)."""

    def __post_init__(self) -> None:
        for axis, (g, lo, hi) in enumerate(
            zip(
                self.goal.position,
                self.limits.workspace_min,
                self.limits.workspace_max,
                strict=True,
            )
        ):
            if not lo <= g <= hi:
                raise InvalidError(
                    "goal",
                    f"goal.position[{axis}] = {g} lies outside the workspace "
                    f"[{lo}, {hi}] (limits.workspace_min/max)",
                )
        _check_name(self.name)
        _check_rotor_limits(self)
        _check_trajectory(self)
        _check_estimation(self)

    @property
    def urdf_path(self) -> Path:
        """The URDF path, resolved against the scenario file's folder."""
        p = Path(self.urdf)
        if not p.is_absolute() and self.source:
            p = Path(self.source).parent / p
        return p

    @property
    def sim_dt(self) -> float:
        """Integration step (s)."""
        return 1.0 / self.rates.sim_hz

    @property
    def substeps(self) -> int:
        """Plant steps per control step."""
        return round(self.rates.sim_hz / self.rates.control_hz)


#: ``allocator.torque_weight / allocator.force_weight`` must lie within these bounds: beyond,
#: the weighted grasp matrix is numerically singular (the allocation cannot be computed).
WEIGHT_RATIO_RANGE = (1e-8, 1e8)


def _check_name(name: str) -> None:
    """``name`` names the default run directory: one plain file name, never a path."""
    if (
        not name
        or name in (".", "..")
        or name.startswith(".")
        or any(c in name for c in "/\\\0")
        or not name.isprintable()
    ):
        raise InvalidError(
            "name",
            "must be a plain name (it names the run directory runs/<name>-<time>/): no '/', "
            f"'\\', leading '.' or control characters, got {name!r}",
        )


def _check_trajectory(sc: Scenario) -> None:
    """The waypoints lie in the workspace, and the last one is the goal."""
    wps = sc.trajectory.waypoints
    lim = sc.limits
    for i, w in enumerate(wps):
        for axis, (x, lo, hi) in enumerate(
            zip(w.position, lim.workspace_min, lim.workspace_max, strict=True)
        ):
            if not lo <= x <= hi:
                raise InvalidError(
                    f"trajectory.waypoints[{i}].position",
                    f"position[{axis}] = {x:g} lies outside the workspace [{lo:g}, {hi:g}] "
                    "(limits.workspace_min/max)",
                )
    if wps and (tuple(wps[-1].position) != tuple(sc.goal.position) or wps[-1].yaw != sc.goal.yaw):
        last = wps[-1]
        raise InvalidError(
            "goal",
            f"must equal the last waypoint (trajectory.waypoints[{len(wps) - 1}]: position "
            f"{list(last.position)}, yaw {last.yaw:g}): with a trajectory the last waypoint is "
            f"the goal of the settle time and the final error; got position "
            f"{list(sc.goal.position)}, yaw {sc.goal.yaw:g}",
        )


#: The allocators that ``feed_back`` rebuilds for the estimated payload (a QP's model too).
FEEDBACK_ALLOCATORS = ("pinv", "weighted_pinv", "qp")
#: The allocators with which each drone can fly its own belief: its own rows of its own
#: pseudo-inverse. A QP couples every drone's rows through one solve.
PER_DRONE_ALLOCATORS = ("pinv", "weighted_pinv")


def _check_estimation(sc: Scenario) -> None:
    """``rate_hz`` and ``sample_hz`` divide the control rate; ``feed_back`` has a pinv allocator.

    ``estimation.rate_hz`` also divides ``sample_hz`` (every solve follows a sample).
    """
    e = sc.estimation
    every = sc.rates.control_hz / e.rate_hz
    if not (every >= 1.0 and abs(every - round(every)) < 1e-9):
        raise InvalidError(
            "estimation.rate_hz",
            f"must divide rates.control_hz = {sc.rates.control_hz:g} Hz (the estimates are "
            f"solved every k-th control step), got {e.rate_hz:g}",
        )
    if e.sample_hz is not None:
        per_sample = sc.rates.control_hz / e.sample_hz
        samples = e.sample_hz / e.rate_hz
        if not all(x >= 1.0 and abs(x - round(x)) < 1e-9 for x in (per_sample, samples)):
            raise InvalidError(
                "estimation.sample_hz",
                f"must divide rates.control_hz = {sc.rates.control_hz:g} Hz and be a multiple "
                f"of estimation.rate_hz = {e.rate_hz:g} Hz (a sample every k-th control step, "
                f"the same samples in every solve), got {e.sample_hz:g}",
            )
    plugin = ":" in sc.allocator.type  # told of the belief if it can be (checked when built)
    if (
        e.feed_back
        and e.type != "none"
        and not plugin
        and sc.allocator.type not in FEEDBACK_ALLOCATORS
    ):
        raise InvalidError(
            "estimation.feed_back",
            f"needs allocator.type {', '.join(FEEDBACK_ALLOCATORS)} (rebuilt for the "
            f"estimated payload) or a plug-in with set_believed_payload(geometry); allocator "
            f"{sc.allocator.type!r} keeps the payload it was built with (docs/estimation.md, "
            "section 6)",
        )
    per_drone = e.feed_back and e.per_drone_belief and e.type == "decentralised"
    if per_drone and sc.allocator.type not in PER_DRONE_ALLOCATORS:
        raise InvalidError(
            "estimation.per_drone_belief",
            f"needs allocator.type {' or '.join(PER_DRONE_ALLOCATORS)} (each drone flies its "
            f"own rows of its own pseudo-inverse); allocator {sc.allocator.type!r} solves one "
            "allocation for every drone, so drones cannot fly different beliefs through it",
        )


def _check_rotor_limits(sc: Scenario) -> None:
    """The rotor limits against what other sections ask of them."""
    r, a = sc.rotors, sc.allocator
    # the narrowest thrust range decides (one margin for every rotor): the shared one or a
    # drone's own (rotors.per_drone)
    where, (lo, hi) = "rotors.thrust_min..thrust_max", (r.thrust_min, r.thrust_max)
    for name in r.per_drone:
        d_lo, d_hi = r.drone_limits(name)
        if d_hi - d_lo < hi - lo:
            where, (lo, hi) = f"{name}'s (rotors.per_drone.{name})", (d_lo, d_hi)
    half = 0.5 * (hi - lo)
    if a.margin is not None and not a.margin < half:
        raise InvalidError(
            "allocator.margin",
            f"must be less than half the rotor thrust range {where} = "
            f"[{lo:g}, {hi:g}] N, i.e. < {half:g} N, got {a.margin:g} "
            "(lower the margin or raise rotors.thrust_max)",
        )
    ratio = a.torque_weight / a.force_weight
    lo, hi = WEIGHT_RATIO_RANGE
    if not lo <= ratio <= hi:
        raise InvalidError(
            "allocator.torque_weight",
            f"torque_weight / force_weight = {a.torque_weight:g} / {a.force_weight:g} = "
            f"{ratio:.3g} must lie in [{lo:g}, {hi:g}]: beyond, the weighted grasp matrix is "
            "numerically singular",
        )
    for i, f in enumerate(sc.faults):
        name = f"drone_{f.drone}"
        own_max = r.drone_limits(name)[1]
        if f.kind == "rotor_stuck" and f.thrust > own_max:
            what = (
                f"{name}'s thrust_max (rotors.per_drone.{name})"
                if own_max != r.thrust_max
                else "rotors.thrust_max"
            )
            raise InvalidError(
                f"faults[{i}].thrust",
                f"a stuck rotor's thrust must be at most {what} = {own_max:g} N "
                f"(a rotor cannot give more), got {f.thrust:g}",
            )


#: Allocators that plan unequal vertical shares (the CG moment as force differences across the
#: payload): the ``paper`` thrust law, which gives every drone ``m_o / n`` of the payload's
#: weight whatever the allocation, fights them (docs/allocation.md, "Thrust law").
UNEQUAL_SHARE_ALLOCATORS = ("weighted_pinv", "qp")


def thrust_law_conflict(sc: Scenario) -> str | None:
    """Why the scenario's thrust law cannot fly its allocator, or None when it can.

    The ``paper`` law (eq. 26 as written) sets each drone's collective from ``m_o / n`` and
    applies ``k_pz (m_i + m_o/n)`` to the difference between the allocated vertical force and
    that equal share: an allocation that puts the CG moment into force differences is
    amplified ``k_pz (m_i + m_o/n)`` times (about 5x) and the drones' vertical channels fight
    their torque channels (a pentagon with ``qp`` ran 72 m away in 20 s). ``feedforward``
    passes the allocated ``F_iz^d`` 1:1 and flies every allocator.
    """
    if sc.controller.thrust_law == "paper" and sc.allocator.type in UNEQUAL_SHARE_ALLOCATORS:
        return (
            f"'paper' gives every drone m_o/n of the payload's weight, "
            f"but allocator '{sc.allocator.type}' plans unequal vertical shares and the two "
            "fight (docs/allocation.md, 'Thrust law'); use controller.thrust_law: feedforward "
            "(--set controller.thrust_law=feedforward) or allocator pinv"
        )
    return None


def check_thrust_law(sc: Scenario) -> None:
    """Raise ConfigError (naming the scenario file) when the thrust law cannot fly the allocator.

    Checked once every override is applied (``load_scenario``, ``load_with_overrides`` and
    when a run is built), so ``--allocator qp --set controller.thrust_law=feedforward`` works.
    """
    reason = thrust_law_conflict(sc)
    if reason is not None:
        raise ConfigError(reason, sc.source or "<scenario>", "controller.thrust_law")


# ---------------------------------------------------------------------------- loading
def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Build and validate a :class:`Scenario` from a plain mapping.

    Raises:
        ConfigError: naming ``source``, the field and what would be valid.
    """
    sc = schema.build(Scenario, data, source)
    return dataclasses.replace(sc, source=source)


def _read_mapping(p: Path) -> dict[str, Any]:
    from ct_pin.io import read_yaml

    data = read_yaml(p)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"the top level must be a mapping with keys {', '.join(schema.keys(Scenario))}",
            str(p),
        )
    return data


def _resolve_base(p: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read a scenario file, following ``base:`` (relative to the file) recursively.

    The base's relative paths (``urdf``, ``controller.fuzzy.rules``) are made absolute against
    the base's folder, then the file merges into it (:func:`~ct_pin.config.schema.merge`).
    """
    data = _read_mapping(p)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str) or not base:
        raise ConfigError(f"must be a path to a scenario file, got {base!r}", str(p), "base")
    bp = (p.parent / base).resolve()
    if bp in seen or bp == p.resolve():
        raise ConfigError(f"circular base: {bp}", str(p), "base")
    base_data = schema.resolve_paths(Scenario, _resolve_base(bp, (*seen, p.resolve())), bp.parent)
    merged: dict[str, Any] = schema.merge(base_data, data)
    return merged


def load_scenario(path: str | Path, check: bool = True) -> Scenario:
    """Load a scenario YAML file (optionally built on another with ``base: FILE``).

    A file with ``base: other.yaml`` starts from that scenario and overrides the fields it
    gives: a mapping merges field by field (deep merge), a value or a list replaces. Relative
    paths keep meaning the file that wrote them.

    ``check=False`` skips the checks across sections that an override may still fix
    (:func:`check_thrust_law`); whoever applies the overrides runs them after.

    Raises:
        ConfigError: missing/unreadable file, YAML syntax (with its line), or invalid content.
    """
    p = Path(path)
    sc = scenario_from_dict(_resolve_base(p), str(p))
    if check:
        check_thrust_law(sc)
    return sc


def _repository_root(path: Path) -> Path | None:
    """The checkout a file lies in: its nearest ancestor folder holding ``.git``, or None."""
    for folder in path.parents:
        if (folder / ".git").exists():
            return folder
    return None


def saved_path(value: str, folder: Path, relative_to: str | Path | None = None) -> str:
    """How a path field is written out (``config.yaml``) so that it names the same file.

    The one rule for every path field (``urdf``, ``controller.fuzzy.rules``): a relative value
    is first resolved against ``folder`` (the scenario file's); the result is written relative
    to ``relative_to`` (the folder the data is saved in, a run directory) when the file and that
    folder lie in the same repository checkout (an ancestor with ``.git``), else absolute.

    Args:
        value: the field's value.
        folder: the folder relative values are relative to.
        relative_to: where the data will be saved; None: always absolute.
    """
    p = Path(value)
    target = (p if p.is_absolute() else folder / p).resolve()
    if relative_to is not None:
        base = Path(relative_to).resolve()
        root = _repository_root(target)
        if root is not None and base.is_relative_to(root):
            return os.path.relpath(target, base)
    return str(target)


def _save_paths(obj: Any, data: Any, folder: Path, relative_to: str | Path | None) -> None:
    """Rewrite, in the plain ``data`` of format instance ``obj``, every path field's value."""
    if isinstance(obj, tuple) and isinstance(data, list):
        for item, sub in zip(obj, data, strict=True):
            _save_paths(item, sub, folder, relative_to)
        return
    if isinstance(obj, type) or not (dataclasses.is_dataclass(obj) and isinstance(data, dict)):
        return
    cls: type = type(obj)
    for name, f in schema.yaml_fields(cls).items():
        value = getattr(obj, name)
        special = schema.path_special(f)
        if special is not None:
            if isinstance(value, str) and value and value not in special:
                data[name] = saved_path(value, folder, relative_to)
        elif name in data:
            _save_paths(value, data[name], folder, relative_to)


def scenario_to_dict(sc: Scenario, relative_to: str | Path | None = None) -> dict[str, Any]:
    """The scenario as plain data, enough to rerun from any working directory.

    Every path field (``urdf``, ``controller.fuzzy.rules``; not the name ``paper``) follows
    :func:`saved_path`: absolute, or, given ``relative_to`` (the directory the data is saved in,
    such as a run directory), relative to it when the file lies in the same repository checkout.
    ``load_scenario`` resolves a relative path against the file's folder, so a saved
    ``config.yaml`` means the same files wherever it is loaded from.

    Args:
        sc: the scenario.
        relative_to: the directory the dict will be written to (None: paths absolute).
    """
    d: dict[str, Any] = schema.to_plain(sc)
    folder = Path(sc.source).parent if sc.source else Path(".")
    _save_paths(sc, d, folder, relative_to)
    return d


def replace_field(sc: Scenario, dotted: str, value: Any) -> Scenario:
    """Return a copy of ``sc`` with one field replaced and re-validated (``--set FIELD=VALUE``).

    ``dotted`` is a field path as errors spell it: ``duration``, ``controller.gains.kp``,
    ``controller.gains.kp[2]``, ``faults[0].at``. A mapping value merges into the field's
    current mapping (``controller={type: linear}`` keeps the other controller fields), the
    same rule as ``base:`` files; a value or a list replaces it.

    Raises:
        ConfigError: no such field, or the new value is not valid.
    """
    return replace_fields(sc, [(dotted, value)])


def replace_fields(sc: Scenario, items: Sequence[tuple[str, Any]]) -> Scenario:
    """:func:`replace_field` for several ``(dotted, value)`` items, in order, validated once.

    The scenario is checked only with every item set, so fields that are valid only together
    (``allocator.type=qp`` with ``estimation.per_drone_belief=false``) can be set in any order.

    Raises:
        ConfigError: no such field, or the scenario with every item set is not valid.
    """
    d = scenario_to_dict(sc)
    for dotted, value in items:
        d = schema.assign(Scenario, d, dotted, value, sc.source)
    return scenario_from_dict(d, sc.source)


def _default_text(f: dataclasses.Field[Any]) -> str:
    if f.default is dataclasses.MISSING:
        return "-"
    d = f.default
    return f"`{list(d) if isinstance(d, tuple) else d}`"


def config_reference_markdown() -> str:
    """``docs/config.md``: every scenario field with its default, valid values and meaning."""
    lines = [
        "# Scenario configuration reference",
        "",
        "Generated from `ct_pin/config/scenario.py` by `python -m ct_pin.config`",
        "(a test keeps it in sync).",
        "Units are SI; fields ending in `_deg` are degrees. Unknown keys are errors.",
        "Numbers must be finite; `1e3` and other numbers YAML reads as text are accepted.",
        "",
        "A scenario may start from another with `base: other.yaml` (relative to the file); "
        "`ct-pin run --set FIELD=VALUE` changes one field (`controller.gains.kp[2]=0.2`). "
        "Both follow one rule: a mapping merges field by field into the current one, a value "
        "or a list replaces it. Relative paths (`urdf`, `controller.fuzzy.rules`) are relative "
        "to the file that writes them. `--allocator` and every `--set` are applied in order "
        "and the scenario is validated once, with all of them set, so settings that are "
        "valid only together may come in any order.",
        "",
    ]

    def section(cls: type, prefix: str) -> None:
        docs = schema.attribute_docs(cls)
        summary = (cls.__doc__ or "").strip().splitlines()[0]
        lines.extend(
            [
                f"## `{prefix or 'top level'}`",
                "",
                summary,
                "",
                "| field | default | valid | meaning |",
                "|---|---|---|---|",
            ]
        )
        nested: list[tuple[type, str]] = []
        hints = typing.get_type_hints(cls, include_extras=True)
        for name, f in schema.yaml_fields(cls).items():
            tp = hints[name]
            sub = f"{prefix}.{name}" if prefix else name
            if dataclasses.is_dataclass(tp):
                nested.append((typing.cast(type, tp), sub))
                lines.append(f"| `{name}` | see below | mapping | {docs.get(name, '')} |")
                continue
            args = typing.get_args(tp)
            if typing.get_origin(tp) is dict and dataclasses.is_dataclass(args[1]):
                nested.append((typing.cast(type, args[1]), f"{sub}.<name>"))
                valid = f"mapping of names to mappings (`{sub}.<name>` below)"
            elif typing.get_origin(tp) is tuple and args[-1] is Ellipsis:
                if dataclasses.is_dataclass(args[0]):
                    nested.append((typing.cast(type, args[0]), f"{sub}[i]"))
                    valid = f"list of mappings (`{sub}[i]` below)"
                else:
                    valid = schema.describe(tp).removeprefix("a ")
            else:
                valid = schema.describe(tp).removeprefix("a ").removeprefix("an ")
            special = schema.path_special(f)
            if special is not None:
                valid = " or ".join(["file path", *(f"'{s}'" for s in special)])
            lines.append(f"| `{name}` | {_default_text(f)} | {valid} | {docs.get(name, '')} |")
        lines.append("")
        for tp, p in nested:
            section(tp, p)

    section(Scenario, "")
    return "\n".join(lines) + "\n"
