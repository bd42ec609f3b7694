"""The Pinocchio plant: rotor thrusts -> external forces -> ``aba`` -> SE(3) integration.

State: Pinocchio free-flyer configuration ``q = [x y z qx qy qz qw]`` (payload frame B in the
world) and velocity ``v = [v_B; omega_B]`` in B's local axes. Rotor thrusts are held constant
over a step (zero-order hold); an optional first-order motor lag sits between the commanded and
the actual thrust.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ct_pin.jit import njit
from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import FloatArray


@dataclass(frozen=True)
class RotorParams:
    """Rotor limits and dynamics shared by every rotor.

    Attributes:
        thrust_min: N (>= 0 for fixed-pitch rotors).
        thrust_max: N.
        drag_coefficient: rotor drag torque per unit thrust (m).
        time_constant: first-order motor lag (s); 0 means the thrust follows the command at once.
    """

    thrust_min: float = 0.0
    thrust_max: float = 8.0
    drag_coefficient: float = 0.016
    time_constant: float = 0.0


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
    return np.array(cols).T


class Plant:
    """Rigid-assembly dynamics integrated with RK4 (default) or semi-implicit Euler on SE(3).

    Args:
        am: the loaded assembly.
        rotors: rotor limits and dynamics.
        dt: integration step (s).
        integrator: ``"rk4"`` or ``"euler"`` (semi-implicit).
        implementation: ``"compiled"``: the RK4 stage arithmetic runs in a numba kernel
            between the Pinocchio calls (when numba is available); ``"numpy"``: the reference
            path :meth:`step_reference`. Both give the same result to round-off.
    """

    def __init__(
        self,
        am: AssemblyModel,
        rotors: RotorParams,
        dt: float,
        integrator: str = "rk4",
        implementation: str = "compiled",
    ) -> None:
        if integrator not in ("rk4", "euler"):
            raise ValueError(f"integrator must be 'rk4' or 'euler', got {integrator!r}")
        if implementation not in ("compiled", "numpy"):
            raise ValueError(
                f"implementation must be 'compiled' or 'numpy', got {implementation!r}"
            )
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
        self.thrusts = np.zeros((self.n, 4))
        """Actual rotor thrusts (N), shape (n, 4), after lag, clipping and faults."""
        self.effectiveness = np.ones((self.n, 4))
        """Rotor effectiveness in [0, 1] (fault injection), shape (n, 4)."""
        self.stuck: dict[tuple[int, int], float] = {}
        self._tau0 = np.zeros(6)
        self._fext = pin.StdVec_Force()
        self._fext.append(pin.Force.Zero())
        self._fext.append(pin.Force.Zero())
        # A view of the root joint's external force inside Pinocchio's vector: writing it
        # changes what aba sees without building a pin.Force per step.
        self.fext_vector: FloatArray = self._fext[1].vector
        self._compiled = True and implementation == "compiled" and integrator == "rk4"
        self._ws = np.zeros((9, 6))  # RKMK4 stage workspace (rkmk_stage)
        self._th, self._vs = self._ws[0], self._ws[1]
        self._actual = np.zeros((self.n, 4))
        self._limits = np.array([rotors.thrust_min, rotors.thrust_max, 0.0])
        self._lag = (
            0.0 if rotors.time_constant <= 0 else 1.0 - np.exp(-self.dt / rotors.time_constant)
        )
        self._limits[2] = self._lag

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

    # ------------------------------------------------------------------ dynamics
    def body_wrench(self, thrusts: FloatArray) -> FloatArray:
        """Rotor wrench on the root joint (B origin, B axes) for thrusts (n, 4); shape (6,)."""
        return self.B_joint @ thrusts.reshape(-1)

    def acceleration(self, q: FloatArray, v: FloatArray, wrench_body: FloatArray) -> FloatArray:
        """Spatial acceleration of the root joint (local axes) under a body wrench; shape (6,)."""
        self._fext[1] = pin.Force(wrench_body)
        return np.asarray(pin.aba(self.model, self.data, q, v, self._tau0, self._fext))

    def apply_command(self, thrust_cmd: FloatArray) -> None:
        """Update the actual thrusts from a command (n, 4): lag, faults, clipping."""
        if self._compiled:
            apply_thrusts(
                thrust_cmd, self._limits, self.thrusts, self.effectiveness, self._actual,
                self.B_joint, self.fext_vector,
            )  # fmt: skip
            if self.stuck:
                for (i, k), value in self.stuck.items():
                    self._actual[i, k] = value
                self.fext_vector[:] = self.B_joint @ self._actual.reshape(-1)
            return
        cmd = np.minimum(np.maximum(thrust_cmd, self.rotors.thrust_min), self.rotors.thrust_max)
        if self._lag:
            self.thrusts = self.thrusts + self._lag * (cmd - self.thrusts)
        else:
            self.thrusts = cmd
        actual = self.thrusts * self.effectiveness
        for (i, k), value in self.stuck.items():
            actual[i, k] = value
        self._actual = actual

    @property
    def actual_thrusts(self) -> FloatArray:
        """Thrusts the rotors produce this step (after faults), shape (n, 4)."""
        return self._actual

    def step(self, thrust_cmd: FloatArray | None = None) -> None:
        """Advance one step ``dt`` with the given thrust command (or the last one)."""
        if not self._compiled:
            self.step_reference(thrust_cmd)
            return
        if thrust_cmd is not None:
            self.apply_command(thrust_cmd)  # also writes fext_vector
        else:
            self.fext_vector[:] = self.B_joint @ self._actual.reshape(-1)
        self.integrate_held()

    def integrate_held(self) -> None:
        """One RKMK4 step of ``dt`` under the force already in :attr:`fext_vector`.

        The compiled path of :meth:`step`; the fused loop (``ct_pin.sim.loop``) writes the rotor
        wrench itself and calls this. Four ``pin.aba`` and four ``pin.integrate`` calls, the
        stage arithmetic in :func:`ct_pin.rkmk_stage`.
        """
        model, data, q, v, h = self.model, self.data, self.q, self.v, self.dt
        fext, tau0, ws, th, vs = self._fext, self._tau0, self._ws, self._th, self._vs
        aba, integrate, stage = pin.aba, pin.integrate, rkmk_stage
        stage(1, h, v, aba(model, data, q, v, tau0, fext), ws)
        stage(2, h, v, aba(model, data, integrate(model, q, th), vs, tau0, fext), ws)
        stage(3, h, v, aba(model, data, integrate(model, q, th), vs, tau0, fext), ws)
        stage(4, h, v, aba(model, data, integrate(model, q, th), vs, tau0, fext), ws)
        self.q = integrate(model, q, ws[7])
        self.v = ws[8].copy()
        self.t += h

    def step_reference(self, thrust_cmd: FloatArray | None = None) -> None:
        """:meth:`step` in numpy (the reference path; also the semi-implicit Euler path)."""
        if thrust_cmd is not None:
            self.apply_command(thrust_cmd)
        wrench = self.body_wrench(self.actual_thrusts)
        model, q, v, h = self.model, self.q, self.v, self.dt
        if self.integrator == "euler":
            a = self.acceleration(q, v, wrench)
            self.v = v + h * a
            self.q = pin.integrate(model, q, self.v * h)
        else:
            # Runge-Kutta-Munthe-Kaas: stages live in the tangent space at q, and a stage's
            # body velocity v_j is mapped there by dexp^-1(theta_j) v_j, truncated after the
            # bracket term. Without it angular momentum drifts ~1e-6 over 10 s at 1 kHz.
            self._fext[1] = pin.Force(wrench)
            fext, tau0, data, Motion = self._fext, self._tau0, self.data, pin.Motion
            k1 = pin.aba(model, data, q, v, tau0, fext)
            th = (0.5 * h) * v
            v2 = v + (0.5 * h) * k1
            k2 = pin.aba(model, data, pin.integrate(model, q, th), v2, tau0, fext)
            d2 = v2 + 0.5 * (Motion(th).action @ v2)
            th = (0.5 * h) * d2
            v3 = v + (0.5 * h) * k2
            k3 = pin.aba(model, data, pin.integrate(model, q, th), v3, tau0, fext)
            d3 = v3 + 0.5 * (Motion(th).action @ v3)
            th = h * d3
            v4 = v + h * k3
            k4 = pin.aba(model, data, pin.integrate(model, q, th), v4, tau0, fext)
            d4 = v4 + 0.5 * (Motion(th).action @ v4)
            self.q = pin.integrate(model, q, (h / 6.0) * (v + 2.0 * (d2 + d3) + d4))
            self.v = v + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        self.t += h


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
    """The arithmetic of one Runge-Kutta-Munthe-Kaas stage (see ``Plant.step_reference``).

    ``ws`` (9, 6) rows: 0 theta (tangent vector at q of the next stage), 1 the next stage's
    velocity, 2 d2, 3 d3, 4 k1, 5 k2, 6 k3, 7 the final tangent increment, 8 the new velocity.
    ``k`` is the acceleration (``pin.aba``) of the stage just evaluated (1-4).
    """
    if stage == 1:
        c = 0.5 * h
        for j in range(6):
            ws[4, j] = k[j]
            ws[0, j] = c * v[j]
            ws[1, j] = v[j] + c * k[j]
    elif stage == 2 or stage == 3:
        _ad_half(ws[0], ws[1], ws[stage])  # d2 or d3
        c = 0.5 * h if stage == 2 else h
        for j in range(6):
            ws[3 + stage, j] = k[j]
            ws[0, j] = c * ws[stage, j]
            ws[1, j] = v[j] + c * k[j]
    else:
        d4 = np.empty(6)
        _ad_half(ws[0], ws[1], d4)
        c = h / 6.0
        for j in range(6):
            ws[7, j] = c * (v[j] + 2.0 * (ws[2, j] + ws[3, j]) + d4[j])
            ws[8, j] = v[j] + c * (ws[4, j] + 2.0 * (ws[5, j] + ws[6, j]) + k[j])


@njit(cache=True, fastmath=False)
def apply_thrusts(
    cmd: np.ndarray,  # (n, 4) commanded thrusts (N)
    limits: np.ndarray,  # (3,) thrust_min, thrust_max, lag gain (0: no lag)
    thrusts: np.ndarray,  # (n, 4) motor state (after lag, before faults), updated in place
    effectiveness: np.ndarray,  # (n, 4)
    actual: np.ndarray,  # (n, 4) out: thrusts produced (after faults)
    B_joint: np.ndarray,  # (6, 4n) rotor thrusts -> root-joint wrench
    fext: np.ndarray,  # (6,) out: root-joint wrench (Pinocchio's external force)
) -> None:
    """``Plant.apply_command`` (without stuck rotors) and the root-joint wrench, in one call."""
    n = cmd.shape[0]
    tmin, tmax, lag = limits[0], limits[1], limits[2]
    for i in range(n):
        for k in range(4):
            c = min(max(cmd[i, k], tmin), tmax)
            if lag != 0.0:
                thrusts[i, k] = thrusts[i, k] + lag * (c - thrusts[i, k])
            else:
                thrusts[i, k] = c
            actual[i, k] = thrusts[i, k] * effectiveness[i, k]
    for r in range(6):
        s = 0.0
        for i in range(n):
            for k in range(4):
                s += B_joint[r, 4 * i + k] * actual[i, k]
        fext[r] = s
