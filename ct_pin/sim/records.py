"""What a run keeps: one control step's record and the decimated time series (``log.npz``)."""

from __future__ import annotations

from dataclasses import dataclass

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
