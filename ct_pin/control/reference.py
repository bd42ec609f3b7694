"""Object reference model, eq. 14-19.

Every drone can run this itself: it uses only the broadcast object state, the goal and static
knowledge, and it is deterministic, so all drones hold the same reference. The simulation
computes it once per control step and hands the same result to each drone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ct_pin.jit import njit
from ct_pin.signals import ObjectState
from ct_pin.spatial import FloatArray


@dataclass(frozen=True)
class Reference:
    """Output of the reference model at one control step (world axes).

    Attributes:
        rddot_or: reference acceleration, eq. 14 (m/s^2), shape (3,).
        rdot_or: reference velocity (m/s), shape (3,).
        eta_or: reference orientation ``[phi, theta, psi]``, eq. 15-17 (rad), shape (3,).
        alpha_or: reference angular acceleration, eq. 18 (rad/s^2), shape (3,).
        omega_or: reference angular velocity (zero, as in the paper), shape (3,).
        s_o: velocity error, eq. 19, ``[rdot_o - rdot_or; omega - omega_or]``, shape (6,).
        e_o: position error ``r_o^d - r_o`` (m), shape (3,).
    """

    rddot_or: FloatArray
    rdot_or: FloatArray
    eta_or: FloatArray
    alpha_or: FloatArray
    omega_or: FloatArray
    s_o: FloatArray
    e_o: FloatArray


class ReferenceModel:
    """Eq. 14-19 with a configurable reference velocity.

    Args:
        kp, kd: eq. 14 gains per axis, shape (3,).
        kp_eta, kd_eta: eq. 18 gains per axis, shape (3,).
        inertia_cg_body: payload inertia about its CG in B axes (kg m^2), (3, 3).
        reference_velocity: ``integral`` (rdot_or = integral of rddot_or, from 0) or ``lambda``
            (rdot_or = Lambda e_o).
        lam: Lambda per axis (1/s), shape (3,).
        gravity: g (m/s^2).
    """

    def __init__(
        self,
        kp: FloatArray,
        kd: FloatArray,
        kp_eta: FloatArray,
        kd_eta: FloatArray,
        inertia_cg_body: FloatArray,
        reference_velocity: str = "integral",
        lam: FloatArray | None = None,
        gravity: float = 9.81,
    ) -> None:
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        self.kp_eta, self.kd_eta = np.asarray(kp_eta, float), np.asarray(kd_eta, float)
        self.inertia_cg_body = np.asarray(inertia_cg_body, float)
        if reference_velocity not in ("integral", "lambda"):
            raise ValueError(
                f"reference_velocity must be 'integral' or 'lambda', got {reference_velocity!r}"
            )
        self.mode = reference_velocity
        self.lam = np.zeros(3) if lam is None else np.asarray(lam, float)
        self.g = gravity
        self._inertia_inv_body = np.ascontiguousarray(np.linalg.inv(self.inertia_cg_body))
        self.rdot_or = np.zeros(3)
        self._zero3 = np.zeros(3)
        self._params = np.concatenate(
            [self.kp, self.kd, self.kp_eta, self.kd_eta, self.lam, [gravity]]
        )

    def reset(self) -> None:
        """Restart the reference-velocity integrator at zero."""
        self.rdot_or[:] = 0.0

    def update(
        self,
        state: ObjectState,
        r_goal: FloatArray,
        psi_goal: float,
        dt: float,
        rdot_goal: FloatArray | None = None,
    ) -> Reference:
        """Advance the reference model one control step of ``dt`` seconds.

        Runs the compiled kernel when available, else :meth:`update_reference` (same result to
        round-off; ``tests/test_object_wrench.py`` compares them).
        """
        if not True:
            return self.update_reference(state, r_goal, psi_goal, dt, rdot_goal)
        out = np.empty(24)
        reference_step(
            state.eta, state.R_world_body, state.r_o, state.rdot_o, state.omega,
            np.asarray(r_goal, dtype=np.float64), self._zero3 if rdot_goal is None else rdot_goal,
            float(psi_goal), float(dt), self._params, self._inertia_inv_body,
            self.mode == "integral", self.rdot_or, out,
        )  # fmt: skip
        return Reference(
            out[0:3], out[3:6], out[6:9], out[9:12], self._zero3.copy(), out[12:18], out[21:24]
        )

    def update_reference(
        self,
        state: ObjectState,
        r_goal: FloatArray,
        psi_goal: float,
        dt: float,
        rdot_goal: FloatArray | None = None,
    ) -> Reference:
        """The numpy implementation of :meth:`update` (the reference path)."""
        rdot_d = np.zeros(3) if rdot_goal is None else rdot_goal
        e_o = r_goal - state.r_o
        rddot = self.kp * e_o + self.kd * (rdot_d - state.rdot_o)  # eq. 14
        if self.mode == "integral":
            self.rdot_or += rddot * dt
            rdot_or = self.rdot_or
        else:
            rdot_or = self.lam * e_o
        s, c = math.sin(psi_goal), math.cos(psi_goal)
        ax, ay = float(rddot[0]), float(rddot[1])
        eta_or = np.array([(ax * s - ay * c) / self.g, (ax * c + ay * s) / self.g, psi_goal])
        # eq. 15-17
        omega_or = np.zeros(3)
        R = state.R_world_body
        d_eta = eta_or - state.eta
        d_eta[2] = (d_eta[2] + math.pi) % (2 * math.pi) - math.pi
        # eq. 18, with I_o in world axes: I_world^-1 = R I_body^-1 R^T
        torque = self.kp_eta * d_eta + self.kd_eta * (omega_or - state.omega)
        alpha = R @ (self._inertia_inv_body @ (torque @ R))
        s_o = np.concatenate([state.rdot_o - rdot_or, state.omega - omega_or])  # eq. 19
        return Reference(rddot, rdot_or.copy(), eta_or, alpha, omega_or, s_o, e_o)


@njit(cache=True, fastmath=False)
def reference_step(
    state_eta: np.ndarray,  # (3,) [phi, theta, psi]
    R: np.ndarray,  # (3, 3)
    r_o: np.ndarray,  # (3,)
    rdot_o: np.ndarray,  # (3,)
    omega: np.ndarray,  # (3,)
    r_goal: np.ndarray,  # (3,)
    rdot_goal: np.ndarray,  # (3,)
    psi_goal: float,
    dt: float,
    params: np.ndarray,  # (16,) kp(3) kd(3) kp_eta(3) kd_eta(3) lam(3) g
    inertia_inv_body: np.ndarray,  # (3, 3)
    integral: bool,
    rdot_or: np.ndarray,  # (3,) the integrator state, updated in place when integral
    out: np.ndarray,  # (24,) rddot(3) rdot_or(3) eta_or(3) alpha(3) s_o(6) e_o(3) pad(3)
) -> None:
    """Eq. 14-19 in one call (see ``ReferenceModel.update_reference``)."""
    g = params[15]
    for k in range(3):
        e = r_goal[k] - r_o[k]
        acc = params[k] * e + params[3 + k] * (rdot_goal[k] - rdot_o[k])
        out[k] = acc
        out[21 + k] = e
        if integral:
            rdot_or[k] += acc * dt
            out[3 + k] = rdot_or[k]
        else:
            out[3 + k] = params[12 + k] * e
    s, c = math.sin(psi_goal), math.cos(psi_goal)
    out[6] = (out[0] * s - out[1] * c) / g
    out[7] = (out[0] * c + out[1] * s) / g
    out[8] = psi_goal
    d_eta = np.empty(3)
    for k in range(3):
        d_eta[k] = out[6 + k] - state_eta[k]
    d_eta[2] = (d_eta[2] + math.pi) % (2.0 * math.pi) - math.pi
    torque = np.empty(3)
    for k in range(3):
        torque[k] = params[6 + k] * d_eta[k] - params[9 + k] * omega[k]
    # alpha = R I_body^-1 R^T torque
    tb = np.empty(3)
    for k in range(3):
        tb[k] = R[0, k] * torque[0] + R[1, k] * torque[1] + R[2, k] * torque[2]
    ab = np.empty(3)
    for k in range(3):
        ab[k] = (
            inertia_inv_body[k, 0] * tb[0]
            + inertia_inv_body[k, 1] * tb[1]
            + inertia_inv_body[k, 2] * tb[2]
        )
    for k in range(3):
        out[9 + k] = R[k, 0] * ab[0] + R[k, 1] * ab[1] + R[k, 2] * ab[2]
        out[12 + k] = rdot_o[k] - out[3 + k]
        out[15 + k] = omega[k]
