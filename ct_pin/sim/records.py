"""What a run keeps: one control step's record and the decimated time series (``log.npz``).

:data:`LOG_ARRAYS` describes every array of ``log.npz`` once (dimensions, unit, frame, point);
:data:`LOG_COORDS` names the components along each dimension. The log carries both as JSON in
its ``_meta`` array (:func:`log_meta`), so the file describes itself; ``docs/log-format.md``
prints the same table and :func:`ct_pin.load_run` builds an ``xarray.Dataset`` from it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np

from ct_pin.control.reference import Reference
from ct_pin.spatial import FloatArray


@dataclass
class DroneOutputs:
    """What the drones command at one control step (row i = drone i).

    Attributes:
        thrust_cmd: rotor thrust commands after clipping (N), shape (n, 4).
        u: eq. 24 inputs ``[u_fx u_fy u_fz u_tau_phi u_tau_theta u_tau_psi]``, world axes, (n, 6)
            (zero for plug-in controllers).
        fl_inputs: normalised FL inputs ``[pitch force, roll force, pitch torque, roll torque]``
            after saturation to the universe, shape (n, 4).
        attitude_des: ``[phi^d, theta^d]`` (rad), shape (n, 2).
        rddot_z_des: eq. 26 desired vertical acceleration (m/s^2), shape (n,).
        collective: collective thrust (N), shape (n,).
        saturated: any rotor of the drone at a bound, shape (n,), bool.
        ft_held: the drone's F/T reading was not finite and the last valid one was used,
            shape (n,), bool.
    """

    thrust_cmd: FloatArray
    u: FloatArray
    fl_inputs: FloatArray
    attitude_des: FloatArray
    rddot_z_des: FloatArray
    collective: FloatArray
    saturated: np.ndarray
    ft_held: np.ndarray


@dataclass
class StepRecord:
    """Everything of one control step that the log may keep."""

    t: float
    q: FloatArray
    v_world: FloatArray
    omega_world: FloatArray
    eta: FloatArray
    ref: Reference
    wrench_des_obj: FloatArray
    unallocated: FloatArray
    F_des: FloatArray
    F_meas: FloatArray
    F_true: FloatArray
    out: DroneOutputs
    thrusts: FloatArray
    alloc_time: float
    desired_position: FloatArray
    """r_o^d, world (m), (3,): the goal, or the trajectory now."""
    desired_velocity: FloatArray
    """rdot_o^d, world (m/s), (3,) (zero for a fixed goal)."""
    desired_acceleration: FloatArray
    """rddot_o^d, world (m/s^2), (3,) (zero for a fixed goal)."""
    desired_yaw: float
    """psi_o^d (rad)."""
    estimate_theta: FloatArray | None = None
    """Each payload estimator's last solved ``theta = [m, m r_G, I_o]``, (k, 10) (k = 1 for a
    centralised estimator, n for a decentralised bank); None without ``estimation:``."""
    estimate_condition: FloatArray | None = None
    """Their information matrices' condition numbers, (k,); None without ``estimation:``."""
    rail_position: float | None = None
    """A moving mass's rail position s (m); None for a rigid payload."""
    cg_true: FloatArray | None = None
    """The payload's true CG in B with the mass there (m), (3,); None for a rigid payload."""


@dataclass(frozen=True)
class LogArray:
    """What one array of ``log.npz`` holds.

    Attributes:
        dims: dimension names, one per axis of the array (``time``, ``drone`` and a component
            dimension of :data:`LOG_COORDS`).
        unit: SI unit (``"1"``: dimensionless; ``""``: a boolean flag); for a wrench the force
            and torque units ``"N, N m"`` (per component in :data:`COMPONENT_UNITS`).
        frame: the axes the vector is expressed in (``world``, ``B``, ...) or ``""``.
        point: the point a position, velocity or wrench refers to, or ``""``.
        description: what it is, with the paper's equation where there is one.
    """

    dims: tuple[str, ...]
    unit: str
    frame: str
    point: str
    description: str


_T, _N = "time", "drone"
_MOUNT = "drone i's mount (its F/T sensor origin)"

#: Every array of ``log.npz`` (n drones, T samples at ``rates.log_hz``), in the file's order.
LOG_ARRAYS: dict[str, LogArray] = {
    "t": LogArray((_T,), "s", "", "", "simulated time of the sample"),
    "q": LogArray(
        (_T, "pose"),
        "m, 1",
        "world",
        "B's origin (the payload's geometric centre)",
        "Pinocchio free-flyer configuration [x y z qx qy qz qw] (quaternion xyzw, B -> world)",
    ),
    "position": LogArray(
        (_T, "axis"), "m", "world", "B's origin", "payload position r_o (= q[:, :3])"
    ),
    "euler_zxy": LogArray(
        (_T, "euler"),
        "rad",
        "B relative to world",
        "",
        "payload attitude: Z-X-Y Euler angles of eq. 4, R = Rz(psi) Rx(phi) Ry(theta)",
    ),
    "velocity": LogArray((_T, "axis"), "m/s", "world", "B's origin", "payload linear velocity"),
    "omega": LogArray((_T, "axis"), "rad/s", "world", "", "payload angular velocity"),
    "ref_acc": LogArray(
        (_T, "axis"), "m/s^2", "world", "B's origin", "reference acceleration rddot_or (eq. 14)"
    ),
    "ref_vel": LogArray(
        (_T, "axis"), "m/s", "world", "B's origin", "reference velocity rdot_or (eq. 14-19)"
    ),
    "ref_euler": LogArray(
        (_T, "euler"), "rad", "B relative to world", "", "reference orientation eta_or (eq. 15-17)"
    ),
    "wrench_obj_des": LogArray(
        (_T, "component"),
        "N, N m",
        "world",
        "the payload CG",
        "desired object wrench F_o^d (eq. 20)",
    ),
    "unallocated": LogArray(
        (_T, "component"),
        "N, N m",
        "world",
        "the payload CG",
        "what the allocation left out: F_o^d - W F^d (0 for an exact allocation)",
    ),
    "ft_des": LogArray(
        (_T, _N, "component"),
        "N, N m",
        "world",
        _MOUNT,
        "allocated contact wrench F_i^d drone i should apply to the payload (eq. 21-22)",
    ),
    "ft_meas": LogArray(
        (_T, _N, "component"),
        "N, N m",
        "world",
        _MOUNT,
        "what drone i's F/T sensor reports (noise, bias, faults; NaN while it drops out)",
    ),
    "ft_true": LogArray(
        (_T, _N, "component"),
        "N, N m",
        "world",
        _MOUNT,
        "true contact wrench drone i applies to the payload (eq. 11-13)",
    ),
    "u": LogArray(
        (_T, _N, "component"),
        "N, N m",
        "world",
        _MOUNT,
        "eq. 24 inputs [u_fx u_fy u_fz u_tau_phi u_tau_theta u_tau_psi] (0 for plug-ins)",
    ),
    "fl_inputs": LogArray(
        (_T, _N, "fl_input"),
        "1",
        "",
        "",
        "normalised FL inputs after saturation to the universe [-1, 1]",
    ),
    "attitude_des": LogArray(
        (_T, _N, "tilt"), "rad", "B relative to world", "", "desired roll and pitch [phi^d theta^d]"
    ),
    "rddot_z_des": LogArray(
        (_T, _N), "m/s^2", "world", "", "desired vertical acceleration (eq. 26)"
    ),
    "thrust": LogArray(
        (_T, _N, "rotor"),
        "N",
        "rotor k's frame, along +z",
        "rotor k",
        "rotor thrust commands after clipping to the rotor bounds",
    ),
    "alloc_time": LogArray(
        (_T,),
        "s",
        "",
        "",
        "wall time of a Python allocator's call (NaN when the allocation is compiled)",
    ),
    "saturated": LogArray((_T, _N), "", "", "", "a rotor of drone i at a thrust bound"),
    "ft_held": LogArray(
        (_T, _N),
        "",
        "",
        "",
        "drone i's F/T reading was not finite and its last valid one was used",
    ),
    "desired_position": LogArray(
        (_T, "axis"),
        "m",
        "world",
        "B's origin",
        "desired position r_o^d(t) of eq. 14: the goal, or the reference trajectory",
    ),
    "desired_velocity": LogArray(
        (_T, "axis"),
        "m/s",
        "world",
        "B's origin",
        "desired velocity rdot_o^d(t) of eq. 14 (0 for a fixed goal)",
    ),
    "desired_acceleration": LogArray(
        (_T, "axis"),
        "m/s^2",
        "world",
        "B's origin",
        "desired acceleration rddot_o^d(t), fed forward in eq. 14 (0 for a fixed goal)",
    ),
    "desired_yaw": LogArray((_T,), "rad", "", "", "desired yaw psi_o^d(t) of eq. 15-17"),
    "goal": LogArray(
        ("axis",), "m", "world", "B's origin", "goal position (a trajectory's last waypoint)"
    ),
}

#: The arrays an ``estimation:`` section adds to ``log.npz`` (absent without one). A centralised
#: estimator's one estimate fills every drone column.
ESTIMATE_LOG_ARRAYS: dict[str, LogArray] = {
    "estimate_mass": LogArray(
        (_T, _N),
        "kg",
        "",
        "",
        "drone i's estimate of the payload mass (the last solve; docs/estimation.md)",
    ),
    "estimate_cg": LogArray(
        (_T, _N, "axis"),
        "m",
        "B",
        "B's origin",
        "drone i's estimate of the payload CG r_G",
    ),
    "estimate_condition": LogArray(
        (_T, _N),
        "1",
        "",
        "",
        "condition number of drone i's information matrix (inf: a direction unexcited)",
    ),
}

#: The arrays a payload with a moving mass adds to ``log.npz`` (a URDF with a rail; absent
#: for a rigid payload), to compare the estimates with.
RAIL_LOG_ARRAYS: dict[str, LogArray] = {
    "rail_position": LogArray(
        (_T,),
        "m",
        "rail axis",
        "the moving mass",
        "rail position s of the moving mass (payload.rail; 0: where the URDF places it)",
    ),
    "cg_true": LogArray(
        (_T, "axis"),
        "m",
        "B",
        "B's origin",
        "the payload's true CG r_G with the mass at s: (m_r c_r + m_m p_m(s)) / (m_r + m_m)",
    ),
}

#: Component names along each dimension (``drone`` is numbered 1..n, ``time`` is ``t``).
LOG_COORDS: dict[str, tuple[str, ...] | tuple[int, ...]] = {
    "axis": ("x", "y", "z"),
    "pose": ("x", "y", "z", "qx", "qy", "qz", "qw"),
    "euler": ("phi", "theta", "psi"),
    "tilt": ("phi", "theta"),
    "component": ("fx", "fy", "fz", "tx", "ty", "tz"),
    "fl_input": ("pitch_force", "roll_force", "pitch_torque", "roll_torque"),
    "rotor": (1, 2, 3, 4),
}

#: Units per component where they differ along a dimension.
COMPONENT_UNITS: dict[str, tuple[str, ...]] = {
    "component": ("N", "N", "N", "N m", "N m", "N m"),
    "pose": ("m", "m", "m", "1", "1", "1", "1"),
}

#: Version of the ``_meta`` description (bumped when an array changes meaning).
LOG_FORMAT_VERSION = 1


def log_meta(n: int, estimates: bool = False, rail: bool = False) -> dict[str, object]:
    """The description :data:`LOG_ARRAYS` / :data:`LOG_COORDS` as plain data, for ``n`` drones.

    ``estimates``: the log holds :data:`ESTIMATE_LOG_ARRAYS` too; ``rail``:
    :data:`RAIL_LOG_ARRAYS`.
    """
    arrays = {
        **LOG_ARRAYS,
        **(ESTIMATE_LOG_ARRAYS if estimates else {}),
        **(RAIL_LOG_ARRAYS if rail else {}),
    }
    return {
        "format": "ct-pin log",
        "version": LOG_FORMAT_VERSION,
        "n_drones": n,
        "coords": {"drone": list(range(1, n + 1)), **{k: list(v) for k, v in LOG_COORDS.items()}},
        "component_units": {k: list(v) for k, v in COMPONENT_UNITS.items()},
        "arrays": {k: {**asdict(v), "dims": list(v.dims)} for k, v in arrays.items()},
    }


def encode_meta(meta: dict[str, object]) -> np.ndarray:
    """JSON as a ``uint8`` array (``log.npz``'s ``_meta``: no pickle needed to read it)."""
    return np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8).copy()


def decode_meta(raw: np.ndarray) -> dict[str, object]:
    """The inverse of :func:`encode_meta`: ``json.loads(z["_meta"].tobytes())``."""
    meta: dict[str, object] = json.loads(np.asarray(raw, dtype=np.uint8).tobytes().decode())
    return meta


def log_format_table() -> str:
    """:data:`LOG_ARRAYS` as the Markdown table of ``docs/log-format.md`` (a test keeps them equal).

    Shapes are written with T (samples) and n (drones); units, frames and points as described.
    The last rows, :data:`ESTIMATE_LOG_ARRAYS`, exist only in a run with ``estimation:``, and
    :data:`RAIL_LOG_ARRAYS` only for a payload with a moving mass.
    """
    size = {"time": "T", "drone": "n"} | {k: str(len(v)) for k, v in LOG_COORDS.items()}
    rows = [
        "| array | shape | dimensions | unit | frame | point | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, a in {**LOG_ARRAYS, **ESTIMATE_LOG_ARRAYS, **RAIL_LOG_ARRAYS}.items():
        shape = "(" + ", ".join(size[d] for d in a.dims) + ("," if len(a.dims) == 1 else "") + ")"
        unit = a.unit or "bool"
        cells = [f"`{name}`", shape, ", ".join(a.dims), unit, a.frame or "-", a.point or "-"]
        rows.append("| " + " | ".join([*cells, a.description]) + " |")
    return "\n".join(rows)


class RunLog:
    """Preallocated, decimated time series of a run (``log.npz``).

    Arrays (n drones, T samples): ``t`` (T,) s; ``q`` (T, 7) free-flyer pose; ``position`` (T, 3)
    m; ``euler_zxy`` (T, 3) rad [phi theta psi]; ``velocity`` (T, 3) m/s and ``omega`` (T, 3)
    rad/s, world; ``goal`` (3,); ``ref_acc`` (T, 3), ``ref_vel`` (T, 3), ``ref_euler`` (T, 3);
    ``wrench_obj_des`` (T, 6) F_o^d about the CG, world; ``unallocated`` (T, 6);
    ``ft_des`` / ``ft_meas`` / ``ft_true`` (T, n, 6) contact wrenches at mounts, world;
    ``u`` (T, n, 6) eq. 24 inputs; ``fl_inputs`` (T, n, 4); ``attitude_des`` (T, n, 2)
    [phi^d theta^d]; ``rddot_z_des`` (T, n); ``thrust`` (T, n, 4) N commanded; ``alloc_time``
    (T,) s; ``saturated`` (T, n) bool; ``ft_held`` (T, n) bool; ``desired_position``,
    ``desired_velocity``, ``desired_acceleration`` (T, 3) and ``desired_yaw`` (T,), the desired
    trajectory of eq. 14 (the goal and zeros without one). :data:`LOG_ARRAYS` gives each one's
    dimensions, unit, frame and point; :meth:`arrays` adds ``_meta``, that description as JSON.
    """

    def __init__(self, n: int, capacity: int, estimates: bool = False, rail: bool = False) -> None:
        c = capacity
        self.n = n
        self.i = 0
        self.estimates = estimates
        self.rail = rail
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
            "desired_position": np.zeros((c, 3)),
            "desired_velocity": np.zeros((c, 3)),
            "desired_acceleration": np.zeros((c, 3)),
            "desired_yaw": np.zeros(c),
        }
        if estimates:  # ESTIMATE_LOG_ARRAYS
            self.a["estimate_mass"] = np.zeros((c, n))
            self.a["estimate_cg"] = np.zeros((c, n, 3))
            self.a["estimate_condition"] = np.zeros((c, n))
        if rail:  # RAIL_LOG_ARRAYS
            self.a["rail_position"] = np.zeros(c)
            self.a["cg_true"] = np.zeros((c, 3))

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
        a["desired_position"][i] = r.desired_position
        a["desired_velocity"][i] = r.desired_velocity
        a["desired_acceleration"][i] = r.desired_acceleration
        a["desired_yaw"][i] = r.desired_yaw
        if self.estimates and r.estimate_theta is not None:
            theta = r.estimate_theta  # (k, 10), broadcast over the drones when k = 1
            a["estimate_mass"][i] = theta[:, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                a["estimate_cg"][i] = theta[:, 1:4] / theta[:, :1]
            a["estimate_condition"][i] = r.estimate_condition
        if self.rail and r.rail_position is not None and r.cg_true is not None:
            a["rail_position"][i] = r.rail_position
            a["cg_true"][i] = r.cg_true
        self.i += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled part of every array, and ``_meta`` (:func:`log_meta` as JSON bytes)."""
        out = {k: v[: self.i] for k, v in self.a.items()}
        out["_meta"] = encode_meta(log_meta(self.n, self.estimates, self.rail))
        return out
