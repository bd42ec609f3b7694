"""Scenario configuration: frozen dataclasses, loaded from YAML and validated at load.

Every error is a :class:`~ct_pin.errors.ConfigError` naming the file, the dotted field and what
would be valid. Unknown keys are errors. Units are SI; a field whose name ends in ``_deg`` is in
degrees. ``docs/config.md`` documents every field.
"""

from __future__ import annotations

import dataclasses
import inspect
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from ct_pin.errors import ConfigError

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class _InvalidError(ValueError):
    """Raised inside ``__post_init__``: (field name, message)."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(message)
        self.field_name = field_name
        self.message = message


def _positive(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        vals = v if isinstance(v, tuple) else (v,)
        if any(not (x > 0) for x in vals):
            raise _InvalidError(n, f"must be > 0, got {v}")


def _non_negative(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        vals = v if isinstance(v, tuple) else (v,)
        if any(not (x >= 0) for x in vals):
            raise _InvalidError(n, f"must be >= 0, got {v}")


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
class Rates:
    """Simulation, control and logging rates; each must divide the previous one.

    Attributes:
        sim_hz: integration rate (Hz).
        control_hz: controller rate (Hz); sim_hz / control_hz plant steps per control step.
        log_hz: rate of the samples kept in ``log.npz`` (Hz); bounds memory on long runs.
    """

    sim_hz: float = 1000.0
    control_hz: float = 1000.0
    log_hz: float = 100.0

    def __post_init__(self) -> None:
        _positive(self, "sim_hz", "control_hz", "log_hz")
        for a, b in (("sim_hz", "control_hz"), ("control_hz", "log_hz")):
            ratio = getattr(self, a) / getattr(self, b)
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
                raise _InvalidError(
                    b,
                    f"must divide {a} ({getattr(self, a)} Hz) a whole number of times, "
                    f"got {getattr(self, b)} Hz",
                )


@dataclass(frozen=True)
class RotorConfig:
    """Rotor limits and dynamics, shared by every rotor.

    Attributes:
        thrust_min: lowest thrust a rotor produces (N).
        thrust_max: highest thrust (N); must exceed thrust_min.
        drag_coefficient: rotor drag torque per unit thrust (m).
        time_constant: first-order motor lag (s); 0 means none.
    """

    thrust_min: float = 0.0
    thrust_max: float = 8.0
    drag_coefficient: float = 0.016
    time_constant: float = 0.0

    def __post_init__(self) -> None:
        _non_negative(self, "thrust_min", "drag_coefficient", "time_constant")
        if not self.thrust_min < self.thrust_max:
            raise _InvalidError(
                "thrust_max",
                f"must be greater than thrust_min ({self.thrust_min}), got {self.thrust_max}",
            )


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

    force_noise_std: float = 0.0
    torque_noise_std: float = 0.0
    force_bias: Vec3 = (0.0, 0.0, 0.0)
    torque_bias: Vec3 = (0.0, 0.0, 0.0)
    delay_steps: int = 0

    def __post_init__(self) -> None:
        _non_negative(self, "force_noise_std", "torque_noise_std")
        if self.delay_steps not in (0, 1):
            raise _InvalidError("delay_steps", f"must be 0 or 1, got {self.delay_steps}")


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

    kp: Vec3 = (0.05, 0.1, 0.1)
    kd: Vec3 = (6.0, 6.0, 0.9)
    kp_eta: Vec3 = (0.1, 0.1, 0.01)
    kd_eta: Vec3 = (0.001, 0.001, 0.001)
    kpz: float = 4.0
    K: Vec6 = (0.1, 0.1, 0.1, 0.004, 0.008, 0.001)
    Omega: Vec6 = (0.1, 0.1, 0.1, 0.01, 0.01, 0.01)
    Psi: Vec6 = (0.01, 0.01, 0.01, 0.01, 0.01, 0.01)
    lam: Vec3 = (0.1, 0.1, 0.1)

    def __post_init__(self) -> None:
        _positive(self, "kp", "kd", "kpz")
        _non_negative(self, "kp_eta", "kd_eta", "K", "Omega", "Psi", "lam")


@dataclass(frozen=True)
class AttitudeConfig:
    """Per-drone attitude PD (inner loop) on the shared attitude.

    Attributes:
        kp: N m/rad per axis (roll, pitch, yaw).
        kd: N m s/rad per axis.
    """

    kp: Vec3 = (2.0, 2.0, 0.5)
    kd: Vec3 = (0.5, 0.5, 0.3)

    def __post_init__(self) -> None:
        _positive(self, "kp", "kd")


@dataclass(frozen=True)
class FuzzyConfig:
    """FL FT-FC scaling (DESIGN.md section 4) and evaluation.

    Attributes:
        rules: rule-base YAML (relative to the scenario file, or ``paper`` for Table 1).
        theta_max_deg: output universe: the FL output +-1 maps to +-theta_max (deg).
        force_scale: force input scale (N); 0 means auto, ``(m_o/n) g theta_max``.
        torque_scale: torque input scale (N m); 0 means auto, ``kp_att theta_max``.
        evaluation: ``surface`` (precomputed, interpolated) or ``exact`` (Mamdani each step).
        grid: surface grid points per input.
    """

    rules: str = "paper"
    theta_max_deg: float = 15.0
    force_scale: float = 0.0
    torque_scale: float = 0.0
    evaluation: Literal["surface", "exact"] = "surface"
    grid: int = 401

    def __post_init__(self) -> None:
        _positive(self, "theta_max_deg", "grid")
        _non_negative(self, "force_scale", "torque_scale")
        if self.theta_max_deg >= 60:
            raise _InvalidError(
                "theta_max_deg", f"must be below 60 degrees, got {self.theta_max_deg}"
            )


@dataclass(frozen=True)
class ControllerConfig:
    """The decentralised controller (paper section 5).

    Attributes:
        type: ``fuzzy`` (FL FT-FC) or ``linear`` (a bilinear map in the FL's place).
        reference_velocity: ``integral`` of the reference acceleration or ``lambda`` e_o.
        thrust_law: ``paper`` (eq. 26 as written) or ``feedforward`` (F_iz^d passed 1:1).
        gains: the paper's gains.
        attitude: inner-loop attitude PD.
        fuzzy: FL scaling and evaluation.
        implementation: ``compiled`` (the numba kernel, when available) or ``numpy`` (the
            reference path); both give the same result to round-off.
        ft_filter_time_constant: each drone low-pass filters its own F/T reading (first
            order, s); 0 means no filter (the paper's controller).
    """

    type: Literal["fuzzy", "linear"] = "fuzzy"
    reference_velocity: Literal["integral", "lambda"] = "integral"
    thrust_law: Literal["paper", "feedforward"] = "paper"
    gains: Gains = field(default_factory=Gains)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    fuzzy: FuzzyConfig = field(default_factory=FuzzyConfig)
    implementation: Literal["compiled", "numpy"] = "compiled"
    ft_filter_time_constant: float = 0.0

    def __post_init__(self) -> None:
        _non_negative(self, "ft_filter_time_constant")


@dataclass(frozen=True)
class AllocatorConfig:
    """Allocation of the object wrench to drones (see ``docs/allocation.md``).

    Attributes:
        type: ``pinv`` (eq. 21-22), ``weighted_pinv`` or ``qp``.
        force_weight: weight of contact forces in the weighted norm.
        torque_weight: weight of contact torques in the weighted norm (``pinv`` ignores both
            weights; the default 100 makes ``weighted_pinv`` and ``qp`` prefer thrust
            differences across the payload to contact torques).
        margin: thrust margin kept free for attitude control by the QP's bounds (N).
        torque_max: bound on each contact-torque component (N m); 0 means auto (the FL
            torque universe).
        lateral_force_max: bound on body-x/y contact forces (N); 0 means none.
        solver: QP solver for ``qp``: ``structured`` (default: ct-pin's compiled solver for
            this QP, ``ct_pin/control/qp_structured.py``; same solutions as daqp, compiled
            into the fused loop's step) or an installed qpsolvers backend (``osqp``,
            ``daqp``, ...).
        slack_weight: weight of the unallocated wrench in the QP.
    """

    type: Literal["pinv", "weighted_pinv", "qp"] = "pinv"
    force_weight: float = 1.0
    torque_weight: float = 100.0
    margin: float = 0.5
    torque_max: float = 0.0
    lateral_force_max: float = 0.0
    solver: str = "structured"
    slack_weight: float = 1e6

    def __post_init__(self) -> None:
        _positive(self, "force_weight", "torque_weight", "slack_weight")
        _non_negative(self, "margin", "torque_max", "lateral_force_max")
        if self.type == "qp" and self.solver != "structured":
            import qpsolvers

            installed = list(qpsolvers.available_solvers)
            if self.solver not in installed:
                raise _InvalidError(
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
    at: float = 0.0
    drone: int = 1
    rotor: int = 1
    effectiveness: float = 0.0
    thrust: float = 0.0
    force: Vec3 = (0.0, 0.0, 0.0)
    torque: Vec3 = (0.0, 0.0, 0.0)
    force_std: float = 0.0
    torque_std: float = 0.0
    duration: float = 0.0

    def __post_init__(self) -> None:
        _non_negative(self, "at", "thrust", "force_std", "torque_std", "duration")
        if self.drone < 1:
            raise _InvalidError("drone", f"must be a drone number >= 1, got {self.drone}")
        if not 1 <= self.rotor <= 4:
            raise _InvalidError("rotor", f"must be 1, 2, 3 or 4, got {self.rotor}")
        if not 0.0 <= self.effectiveness <= 1.0:
            raise _InvalidError("effectiveness", f"must be in [0, 1], got {self.effectiveness}")


@dataclass(frozen=True)
class FaultDetection:
    """Whether, and how late, the allocator learns of rotor and drone faults.

    Attributes:
        inform_allocator: tell the allocator the remaining rotor effectiveness after the
            detection delay (the ``qp`` then re-allocates around a failed rotor or drone).
        delay: detection delay (s).
    """

    inform_allocator: bool = False
    delay: float = 0.1

    def __post_init__(self) -> None:
        _non_negative(self, "delay")


@dataclass(frozen=True)
class BeliefConfig:
    """What the controllers believe of the payload, when it differs from the URDF (mismatch).

    Attributes:
        payload_mass: believed payload mass (kg); 0 means the URDF's.
        cg_error: believed CG minus true CG, payload axes (m).
    """

    payload_mass: float = 0.0
    cg_error: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _non_negative(self, "payload_mass")


@dataclass(frozen=True)
class LimitsConfig:
    """When a run is stopped as diverged, and the workspace goals must lie in.

    Attributes:
        max_tilt_deg: stop when the tilt exceeds this (deg).
        ground_z: stop when the payload's origin falls below this height (m).
        workspace_min: lower corner of the allowed goal box (m).
        workspace_max: upper corner (m).
    """

    max_tilt_deg: float = 60.0
    ground_z: float = -5.0
    workspace_min: Vec3 = (-50.0, -50.0, -10.0)
    workspace_max: Vec3 = (50.0, 50.0, 50.0)

    def __post_init__(self) -> None:
        if not 0 < self.max_tilt_deg <= 180:
            raise _InvalidError("max_tilt_deg", f"must be in (0, 180], got {self.max_tilt_deg}")
        if any(a >= b for a, b in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise _InvalidError("workspace_max", "must exceed workspace_min on every axis")


@dataclass(frozen=True)
class Scenario:
    """A complete scenario.

    Attributes:
        name: scenario name (used for run directories).
        urdf: the assembly URDF (relative paths are resolved against the scenario file).
        duration: simulated time (s).
        integrator: ``rk4`` or ``euler`` (semi-implicit).
        loop: ``fused`` (default): each control step runs as one compiled call around the
            Pinocchio calls when it applies (no faults, compiled controllers; see
            docs/performance.md), else the staged loop; ``staged``: one Python call per
            pipeline stage (the reference path; measures allocation times). Same results to
            round-off.
        seed: seed of every random number in the run.
        initial_state: initial payload state.
        goal: goal position and yaw.
        rates: simulation, control and log rates.
        rotors: rotor limits.
        sensors: F/T sensor imperfections.
        controller: the decentralised controller.
        allocator: wrench allocation.
        limits: divergence limits and workspace.
        faults: injected faults (a list; see ``FaultConfig``).
        fault_detection: whether the allocator learns of rotor faults, and how late.
        belief: the controllers' belief of the payload (model mismatch).
    """

    name: str = "scenario"
    urdf: str = "../urdf/paper_triangle.urdf"
    duration: float = 30.0
    integrator: Literal["rk4", "euler"] = "rk4"
    loop: Literal["fused", "staged"] = "fused"
    seed: int = 0
    initial_state: InitialState = field(default_factory=InitialState)
    goal: Goal = field(default_factory=Goal)
    rates: Rates = field(default_factory=Rates)
    rotors: RotorConfig = field(default_factory=RotorConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    allocator: AllocatorConfig = field(default_factory=AllocatorConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    faults: tuple[FaultConfig, ...] = ()
    fault_detection: FaultDetection = field(default_factory=FaultDetection)
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    source: str = field(default="", compare=False)
    """The file it was loaded from (not a YAML key)."""

    def __post_init__(self) -> None:
        _positive(self, "duration")
        for axis, (g, lo, hi) in enumerate(
            zip(
                self.goal.position,
                self.limits.workspace_min,
                self.limits.workspace_max,
                strict=True,
            )
        ):
            if not lo <= g <= hi:
                raise _InvalidError(
                    "goal",
                    f"goal.position[{axis}] = {g} lies outside the workspace "
                    f"[{lo}, {hi}] (limits.workspace_min/max)",
                )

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


# ---------------------------------------------------------------------------- loading
def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        return f"a list of {len(get_args(tp))} numbers"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, fieldpath: str, path: str) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(
                f"must be a mapping of fields, got {type(value).__name__}", path, fieldpath
            )
        return _build(tp, value, fieldpath, path)  # type: ignore[arg-type]
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(
                f"must be one of {', '.join(map(repr, choices))}; got {value!r}", path, fieldpath
            )
        return value
    if origin is tuple and len(get_args(tp)) == 2 and get_args(tp)[1] is Ellipsis:
        item = get_args(tp)[0]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"must be a list, got {value!r}", path, fieldpath)
        return tuple(_convert(v, item, f"{fieldpath}[{i}]", path) for i, v in enumerate(value))
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple) or len(value) != len(args):
            raise ConfigError(
                f"must be a list of {len(args)} numbers, got {value!r}", path, fieldpath
            )
        return tuple(
            _convert(v, a, f"{fieldpath}[{i}]", path)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin in (typing.Union, types.UnionType):
        for a in get_args(tp):
            try:
                return _convert(value, a, fieldpath, path)
            except ConfigError:
                continue
        raise ConfigError(
            f"must be {' or '.join(_type_name(a) for a in get_args(tp))}, got {value!r}",
            path,
            fieldpath,
        )
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"must be a number, got {value!r}", path, fieldpath)
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"must be finite, got {value!r}", path, fieldpath)
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"must be an integer, got {value!r}", path, fieldpath)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"must be a string, got {value!r}", path, fieldpath)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false, got {value!r}", path, fieldpath)
        return value
    raise ConfigError(f"unsupported field type {tp}", path, fieldpath)  # pragma: no cover


def _build(cls: type, data: dict[str, Any], prefix: str, path: str) -> Any:
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ConfigError(f"unknown key; valid keys here: {', '.join(fields)}", path, where)
    kwargs = {}
    for name, value in data.items():
        fp = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _convert(value, hints[name], fp, path)
    try:
        return cls(**kwargs)
    except _InvalidError as exc:
        fp = f"{prefix}.{exc.field_name}" if prefix else exc.field_name
        raise ConfigError(exc.message, path, fp) from None


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Build and validate a :class:`Scenario` from a plain mapping.

    Raises:
        ConfigError: naming ``source``, the field and what would be valid.
    """
    if not isinstance(data, dict):
        raise ConfigError("the top level must be a mapping of fields", source)
    sc = _build(Scenario, data, "", source)
    return dataclasses.replace(sc, source=source)


def _read_yaml(p: Path) -> dict[str, Any]:
    from ct_pin.io import read_yaml

    data = read_yaml(p)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError("the top level must be a mapping of fields", str(p))
    return data


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge mappings; lists and scalars in ``over`` replace those in ``base``."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _resolve_base(p: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read a scenario file, following ``base:`` (relative to the file) recursively."""
    data = _read_yaml(p)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"must be a path to a scenario file, got {base!r}", str(p), "base")
    bp = (p.parent / base).resolve()
    if bp in seen or bp == p.resolve():
        raise ConfigError(f"circular base: {bp}", str(p), "base")
    base_data = _resolve_base(bp, (*seen, p.resolve()))
    # the base's relative URDF path is relative to the base file
    if "urdf" in base_data and "urdf" not in data and not Path(base_data["urdf"]).is_absolute():
        base_data["urdf"] = str((bp.parent / base_data["urdf"]).resolve())
    return _merge(base_data, data)


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario YAML file (optionally built on another with ``base: FILE``).

    A file with ``base: other.yaml`` starts from that scenario and overrides the fields it
    gives (mappings merge, lists and values replace).

    Raises:
        ConfigError: missing/unreadable file, YAML syntax (with its line), or invalid content.
    """
    p = Path(path)
    return scenario_from_dict(_resolve_base(p), str(p))


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """The scenario as plain data (enough to rerun); the URDF path is made absolute."""

    def conv(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            return {
                f.name: conv(getattr(obj, f.name))
                for f in dataclasses.fields(obj)
                if f.name != "source"
            }
        if isinstance(obj, tuple):
            return [conv(x) for x in obj]
        return obj

    d: dict[str, Any] = conv(sc)
    d["urdf"] = str(sc.urdf_path.resolve())
    return d


def replace_field(sc: Scenario, dotted: str, value: Any) -> Scenario:
    """Return a copy of ``sc`` with one dotted field replaced and re-validated."""
    d = scenario_to_dict(sc)
    node = d
    keys = dotted.split(".")
    for k in keys[:-1]:
        if not isinstance(node.get(k), dict):
            raise ConfigError(f"no such field group {k!r}", sc.source, dotted)
        node = node[k]
    if keys[-1] not in node:
        raise ConfigError("no such field", sc.source, dotted)
    node[keys[-1]] = value
    return scenario_from_dict(d, sc.source)


def _attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` entries of a dataclass's Google-style docstring."""
    doc = inspect.cleandoc(cls.__doc__ or "").splitlines()
    out: dict[str, str] = {}
    in_attrs, current = False, None
    for line in doc:
        stripped = line.strip()
        if stripped == "Attributes:":
            in_attrs = True
            continue
        if not in_attrs or not stripped:
            continue
        indent = len(line) - len(line.lstrip())
        if indent <= 4 and ":" in stripped and not stripped.startswith("``"):
            name, _, text = stripped.partition(":")
            current = name.strip()
            out[current] = text.strip()
        elif current is not None:
            out[current] += " " + stripped
    return out


def config_reference_markdown() -> str:
    """``docs/config.md``: every scenario field with its default and meaning."""
    lines = [
        "# Scenario configuration reference",
        "",
        "Generated from `ct_pin/config/scenario.py` by `python -m ct_pin.config.scenario`",
        "(a test keeps it in sync).",
        "Units are SI; fields ending in `_deg` are degrees. Unknown keys are errors.",
        "",
    ]

    def section(cls: type, prefix: str) -> None:
        docs = _attribute_docs(cls)
        summary = (cls.__doc__ or "").strip().splitlines()[0]
        lines.extend(
            [
                f"## `{prefix or 'top level'}`",
                "",
                summary,
                "",
                "| field | default | meaning |",
                "|---|---|---|",
            ]
        )
        nested: list[tuple[type, str]] = []
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name == "source":
                continue
            tp = hints[f.name]
            if dataclasses.is_dataclass(tp):
                nested.append((typing.cast(type, tp), f"{prefix}.{f.name}" if prefix else f.name))
                lines.append(f"| `{f.name}` | see below | {docs.get(f.name, '')} |")
                continue
            default = f.default if f.default is not dataclasses.MISSING else "-"
            if isinstance(default, tuple):
                default = list(default)
            lines.append(f"| `{f.name}` | `{default}` | {docs.get(f.name, '')} |")
        lines.append("")
        for tp, p in nested:
            section(tp, p)

    section(Scenario, "")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(config_reference_markdown(), end="")
