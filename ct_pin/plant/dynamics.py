"""The Pinocchio plant: rotor thrusts -> external forces -> ``aba`` -> SE(3) integration.

State: Pinocchio free-flyer configuration ``q = [x y z qx qy qz qw]`` (payload frame B in the
world) and velocity ``v = [v_B; omega_B]`` in B's local axes. Rotor thrusts are held constant
over a step (zero-order hold); an optional first-order motor lag sits between the commanded and
the actual thrust, and faults scale (rotor effectiveness) or fix (stuck rotors) what a rotor
produces (:func:`apply_thrusts`). Integration is RKMK4 on SE(3) (``rk4``, the stage arithmetic
in :func:`rkmk_stage` between Pinocchio's ``aba`` and ``integrate``) or semi-implicit Euler
(``euler``); ``docs/design.md`` section 6.1 records why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ct_pin.jit import njit
from ct_pin.model.mixer import rotor_thrust_bounds
from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import FloatArray


@dataclass(frozen=True)
class RotorParams:
    """Rotor limits and dynamics: the limits shared or per drone, the dynamics shared.

    Attributes:
        thrust_min: N (>= 0 for fixed-pitch rotors).
        thrust_max: N.
        drag_coefficient: rotor drag torque per unit thrust (m).
        time_constant: first-order motor lag (s); 0 means the thrust follows the command at once.
        drone_thrust_min: each drone's own thrust_min (N), drone 1 first; None: thrust_min.
        drone_thrust_max: each drone's own thrust_max (N), drone 1 first; None: thrust_max.
    """

    thrust_min: float = 0.0
    thrust_max: float = 8.0
    drag_coefficient: float = 0.016
    time_constant: float = 0.0
    drone_thrust_min: tuple[float, ...] | None = None
    drone_thrust_max: tuple[float, ...] | None = None

    def rotor_bounds(self, n: int) -> FloatArray:
        """Each rotor's ``[thrust_min; thrust_max]`` (N), shape (2, n, 4), drone-major."""
        lo = self.thrust_min if self.drone_thrust_min is None else self.drone_thrust_min
        hi = self.thrust_max if self.drone_thrust_max is None else self.drone_thrust_max
        return rotor_thrust_bounds(lo, hi, n)


def rotor_joint_wrench_matrix(am: AssemblyModel, drag_coefficient: float) -> FloatArray:
    """Matrix (6, 4n) mapping all rotor thrusts (drone-major) to the wrench on the root joint.

    The wrench is at the root joint's origin in its local axes (payload frame B), the frame in
    which ``pin.aba`` takes external forces.
    """
    cols = []
    for drone, frames in zip(am.geometry.drones, am.drone_frames, strict=True):
        for k, fid in enumerate(frames.rotor_frame_ids):
            jMr = am.model.frames[fid].placement
            spin = float(drone.rotor_spin[k])
            f_rotor = pin.Force(
                np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -spin * drag_coefficient])
            )
            cols.append(jMr.act(f_rotor).vector)
    return np.ascontiguousarray(np.array(cols).T)


@dataclass
class Motors:
    """The rotors' state and fault inputs, each (n, 4) unless noted (arrays written in place).

    Attributes:
        params: ``[lag gain per step]`` (1,) (0: no lag).
        thrust: motor state after the lag, before faults (N).
        actual: thrusts the rotors produce (N).
        effectiveness: rotor effectiveness in [0, 1] (faults).
        stuck: thrust of a stuck rotor (N); NaN where the rotor is not stuck.
        bounds: each rotor's ``[thrust_min; thrust_max]`` (N), (2, n, 4): what a command is
            clipped to.
    """

    params: FloatArray
    thrust: FloatArray
    actual: FloatArray
    effectiveness: FloatArray
    stuck: FloatArray
    bounds: FloatArray

    @classmethod
    def zeros(cls, n: int) -> Motors:
        """Healthy rotors at zero thrust, arrays of their own."""
        return cls(
            np.zeros(1), np.zeros((n, 4)), np.zeros((n, 4)), np.ones((n, 4)),
            np.full((n, 4), np.nan), np.zeros((2, n, 4)),
        )  # fmt: skip


class Plant:
    """Rigid-assembly dynamics integrated with RKMK4 (default) or semi-implicit Euler on SE(3).

    Args:
        am: the loaded assembly.
        rotors: rotor limits and dynamics.
        dt: integration step (s).
        integrator: ``"rk4"`` or ``"euler"`` (semi-implicit).
        motors: the arrays holding the rotors' state (the run loop passes views of its packed
            state); None: arrays of the plant's own.
    """

    def __init__(
        self,
        am: AssemblyModel,
        rotors: RotorParams,
        dt: float,
        integrator: str = "rk4",
        motors: Motors | None = None,
    ) -> None:
        if integrator not in ("rk4", "euler"):
            raise ValueError(f"integrator must be 'rk4' or 'euler', got {integrator!r}")
        self.am = am
        self.model = am.model
        self.data = am.data
        self.rotors = rotors
        self.dt = float(dt)
        self.integrator = integrator
        self.n = am.n
        self.B_joint = rotor_joint_wrench_matrix(am, rotors.drag_coefficient)
        self.q = pin.neutral(self.model)
        self.v = np.zeros(6)
        self.t = 0.0
        self.motors = motors if motors is not None else Motors.zeros(self.n)
        lag = 0.0 if rotors.time_constant <= 0 else 1.0 - math.exp(-self.dt / rotors.time_constant)
        self.motors.bounds[:] = rotors.rotor_bounds(self.n)
        self.motors.params[:] = lag
        self.tau0 = np.zeros(6)
        self.fext = pin.StdVec_Force()
        self.fext.append(pin.Force.Zero())
        self.fext.append(pin.Force.Zero())
        #: A view of the root joint's external force inside Pinocchio's vector: writing it
        #: changes what aba sees without building a pin.Force per step.
        self.fext_vector: FloatArray = self.fext[1].vector
        self._ws = np.zeros((9, 6))  # RKMK4 stage workspace (rkmk_stage)
        self.integrate: Callable[[], None] = (
            self._integrate_rk4 if integrator == "rk4" else self._integrate_euler
        )

    # ------------------------------------------------------------------ state
    def set_state(self, q: FloatArray, v: FloatArray, t: float = 0.0) -> None:
        """Set configuration (7,), local velocity (6,) and time (s)."""
        self.q = np.array(q, dtype=np.float64)
        self.v = np.array(v, dtype=np.float64)
        self.t = float(t)

    @property
    def R_world_body(self) -> FloatArray:
        """Payload attitude, shape (3, 3)."""
        return pin.Quaternion(self.q[6], self.q[3], self.q[4], self.q[5]).toRotationMatrix()

    @property
    def actual_thrusts(self) -> FloatArray:
        """Thrusts the rotors produce this step (after faults), shape (n, 4)."""
        return self.motors.actual

    # ------------------------------------------------------------------ dynamics
    def acceleration(self) -> FloatArray:
        """Spatial acceleration of the root joint (local axes) under the force now acting, (6,)."""
        return np.asarray(
            pin.aba(self.model, self.data, self.q, self.v, self.tau0, self.fext), dtype=np.float64
        )

    def apply_command(self, thrust_cmd: FloatArray, compiled: bool = True) -> None:
        """Update the motors from a command (n, 4) (lag, clipping, faults) and the joint force.

        ``compiled=False``: numba's interpreted :func:`apply_thrusts`, for a one-off call (a
        simulation's initial command), which then costs no compile on a cold start.
        """
        m = self.motors
        (apply_thrusts if compiled else apply_thrusts.py_func)(
            thrust_cmd, m.params, m.bounds, m.thrust, m.effectiveness, m.stuck, m.actual,
            self.B_joint, self.fext_vector,
        )  # fmt: skip

    def step(self, thrust_cmd: FloatArray | None = None) -> None:
        """Advance one step ``dt`` with the given thrust command (or the force acting now)."""
        if thrust_cmd is not None:
            self.apply_command(thrust_cmd)
        self.integrate()

    def _integrate_rk4(self) -> None:
        """One RKMK4 step of ``dt`` under the force in :attr:`fext_vector`.

        Four ``pin.aba`` and four ``pin.integrate`` calls, the stage arithmetic in
        :func:`rkmk_stage`: stages live in the tangent space at q, and a stage's body velocity
        is mapped there by ``dexp^-1``, truncated after the bracket term (without it angular
        momentum drifts ~1e-6 over 10 s at 1 kHz).
        """
        model, data, q, v, h = self.model, self.data, self.q, self.v, self.dt
        fext, tau0, ws = self.fext, self.tau0, self._ws
        th, vs = ws[0], ws[1]
        aba, integrate, stage = pin.aba, pin.integrate, rkmk_stage
        stage(1, h, v, aba(model, data, q, v, tau0, fext), ws)
        stage(2, h, v, aba(model, data, integrate(model, q, th), vs, tau0, fext), ws)
        stage(3, h, v, aba(model, data, integrate(model, q, th), vs, tau0, fext), ws)
        stage(4, h, v, aba(model, data, integrate(model, q, th), vs, tau0, fext), ws)
        self.q = integrate(model, q, ws[7])
        self.v = ws[8].copy()
        self.t += h

    def _integrate_euler(self) -> None:
        """One semi-implicit Euler step: ``v += h a(q, v)``, then ``q = q (+) h v``."""
        a = pin.aba(self.model, self.data, self.q, self.v, self.tau0, self.fext)
        self.v = self.v + self.dt * a
        self.q = pin.integrate(self.model, self.q, self.v * self.dt)
        self.t += self.dt


@njit(cache=True, fastmath=False)
def _ad_half(th: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out = x + 0.5 ad_th x`` for motions ``th = [rho; w]``, ``x = [x_l; x_a]`` (6,)."""
    r0, r1, r2, w0, w1, w2 = th[0], th[1], th[2], th[3], th[4], th[5]
    l0, l1, l2, a0, a1, a2 = x[0], x[1], x[2], x[3], x[4], x[5]
    # ad_th x = [w x x_l + rho x x_a; w x x_a]
    out[0] = l0 + 0.5 * ((w1 * l2 - w2 * l1) + (r1 * a2 - r2 * a1))
    out[1] = l1 + 0.5 * ((w2 * l0 - w0 * l2) + (r2 * a0 - r0 * a2))
    out[2] = l2 + 0.5 * ((w0 * l1 - w1 * l0) + (r0 * a1 - r1 * a0))
    out[3] = a0 + 0.5 * (w1 * a2 - w2 * a1)
    out[4] = a1 + 0.5 * (w2 * a0 - w0 * a2)
    out[5] = a2 + 0.5 * (w0 * a1 - w1 * a0)


@njit(cache=True, fastmath=False)
def rkmk_stage(stage: int, h: float, v: np.ndarray, k: np.ndarray, ws: np.ndarray) -> None:
    """The arithmetic of one Runge-Kutta-Munthe-Kaas stage (see ``Plant._integrate_rk4``).

    ``ws`` (9, nv) rows: 0 theta (tangent vector at q of the next stage), 1 the next stage's
    velocity, 2 d2, 3 d3, 4 k1, 5 k2, 6 k3, 7 the final tangent increment, 8 the new velocity.
    ``k`` is the acceleration (``pin.aba``) of the stage just evaluated (1-4). The first six
    components are the free flyer's (SE(3), with the bracket term); any further ones (a
    moving mass's rail, ``ct_pin.plant.rail``) are Euclidean: their bracket is zero.
    """
    nv = v.shape[0]
    if stage == 1:
        c = 0.5 * h
        for j in range(nv):
            ws[4, j] = k[j]
            ws[0, j] = c * v[j]
            ws[1, j] = v[j] + c * k[j]
    elif stage == 2 or stage == 3:
        _ad_half(ws[0], ws[1], ws[stage])  # d2 or d3
        for j in range(6, nv):
            ws[stage, j] = ws[1, j]
        c = 0.5 * h if stage == 2 else h
        for j in range(nv):
            ws[3 + stage, j] = k[j]
            ws[0, j] = c * ws[stage, j]
            ws[1, j] = v[j] + c * k[j]
    else:
        d4 = np.empty(nv)
        _ad_half(ws[0], ws[1], d4)
        for j in range(6, nv):
            d4[j] = ws[1, j]
        c = h / 6.0
        for j in range(nv):
            ws[7, j] = c * (v[j] + 2.0 * (ws[2, j] + ws[3, j]) + d4[j])
            ws[8, j] = v[j] + c * (ws[4, j] + 2.0 * (ws[5, j] + ws[6, j]) + k[j])


@njit(cache=True, fastmath=False)
def apply_thrusts(
    cmd: np.ndarray,  # (n, 4) commanded thrusts (N)
    params: np.ndarray,  # (1,) lag gain per step (0: no lag)
    bounds: np.ndarray,  # (2, n, 4) each rotor's [thrust_min; thrust_max] (N)
    thrusts: np.ndarray,  # (n, 4) motor state (after lag, before faults), updated in place
    effectiveness: np.ndarray,  # (n, 4) rotor effectiveness in [0, 1]
    stuck: np.ndarray,  # (n, 4) thrust of a stuck rotor (N), NaN where not stuck
    actual: np.ndarray,  # (n, 4) out: thrusts produced (after faults)
    B_joint: np.ndarray,  # (6, 4n) rotor thrusts -> root-joint wrench
    fext: np.ndarray,  # (6,) out: root-joint wrench (Pinocchio's external force)
) -> None:
    """Motors (clipped to each rotor's own bounds, lag), faults and the root-joint wrench."""
    n = cmd.shape[0]
    lag = params[0]
    for i in range(n):
        for k in range(4):
            c = min(max(cmd[i, k], bounds[0, i, k]), bounds[1, i, k])
            if lag != 0.0:
                thrusts[i, k] = thrusts[i, k] + lag * (c - thrusts[i, k])
            else:
                thrusts[i, k] = c
            s = stuck[i, k]
            actual[i, k] = thrusts[i, k] * effectiveness[i, k] if math.isnan(s) else s
    for r in range(6):
        acc = 0.0
        for i in range(n):
            for k in range(4):
                acc += B_joint[r, 4 * i + k] * actual[i, k]
        fext[r] = acc
