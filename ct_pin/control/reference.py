"""Object reference model, eq. 14-19.

Every drone can run this itself: it uses only the broadcast object state, the desired
trajectory and static knowledge, and it is deterministic, so all drones hold the same reference.
The run loop computes it once per control step (:func:`reference_step`) and hands the same
result to each drone.

Eq. 14 with the desired trajectory ``r_o^d(t), rdot_o^d(t), rddot_o^d(t)`` and its acceleration
fed forward, ``rddot_or = rddot_o^d + kp e_o + kd (rdot_o^d - rdot_o)`` (a fixed goal: the two
desired terms are zero, the paper's eq. 14; a trajectory: ``ct_pin.control.trajectory``,
``docs/trajectories.md``); the reference velocity is its integral (``integral``, from 0) or
``rdot_o^d + Lambda e_o`` (``lambda``), see ``docs/design.md`` section 4.2;
eq. 15-17 the reference orientation from the horizontal reference acceleration at the goal yaw;
eq. 18 the reference angular acceleration ``alpha = I_o^-1 (kp_eta d_eta - kd_eta omega)`` with
``I_o`` in world axes; eq. 19 ``s_o = [rdot_o - rdot_or; omega - omega_or]``, ``omega_or = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ct_pin.jit import njit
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


def reference_params(
    kp: FloatArray,
    kd: FloatArray,
    kp_eta: FloatArray,
    kd_eta: FloatArray,
    lam: FloatArray | None,
    gravity: float,
) -> FloatArray:
    """:func:`reference_step`'s parameter vector ``[kp kd kp_eta kd_eta lam g]`` (16,).

    The gains as in :class:`ReferenceModel` (``lam`` None: zeros); ``gravity`` in m/s^2.
    """
    lam_ = np.zeros(3) if lam is None else np.asarray(lam, float)
    return np.concatenate(
        [np.asarray(x, float) for x in (kp, kd, kp_eta, kd_eta, lam_)] + [[gravity]]
    )


class ReferenceModel:
    """The parameters of eq. 14-19 (the arithmetic is :func:`reference_step`).

    Args:
        kp, kd: eq. 14 gains per axis, shape (3,).
        kp_eta, kd_eta: eq. 18 gains per axis, shape (3,).
        inertia_cg_body: payload inertia about its CG in B axes (kg m^2), (3, 3).
        reference_velocity: ``integral`` (rdot_or = integral of rddot_or, from 0) or ``lambda``
            (rdot_or = rdot_o^d + Lambda e_o).
        lam: Lambda per axis (1/s), shape (3,).
        gravity: g (m/s^2).

    Attributes:
        params: ``[kp kd kp_eta kd_eta lam g]`` (16,), the kernel's parameter vector.
        inertia_inv_body: inverse of ``inertia_cg_body`` (3, 3).
        integral: True for the ``integral`` reference velocity.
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
        if reference_velocity not in ("integral", "lambda"):
            raise ValueError(
                f"reference_velocity must be 'integral' or 'lambda', got {reference_velocity!r}"
            )
        self.mode = reference_velocity
        self.integral = reference_velocity == "integral"
        self.g = gravity
        self.params = reference_params(kp, kd, kp_eta, kd_eta, lam, gravity)
        self.inertia_inv_body = np.ascontiguousarray(
            np.linalg.inv(np.asarray(inertia_cg_body, float))
        )


@njit(cache=True, fastmath=False)
def reference_step(
    eta: np.ndarray,  # (3,) broadcast [phi, theta, psi] (rad)
    R: np.ndarray,  # (3, 3) broadcast R_world_body
    r_o: np.ndarray,  # (3,) broadcast position, world (m)
    rdot_o: np.ndarray,  # (3,) broadcast velocity, world (m/s)
    omega: np.ndarray,  # (3,) broadcast angular velocity, world (rad/s)
    r_goal: np.ndarray,  # (3,) desired position r_o^d, world (m)
    psi_goal: float,  # desired yaw (rad)
    rdot_goal: np.ndarray,  # (3,) desired velocity rdot_o^d, world (m/s); 0: a fixed goal
    rddot_goal: np.ndarray,  # (3,) desired acceleration rddot_o^d, world (m/s^2), fed forward
    dt: float,  # control period (s)
    params: np.ndarray,  # (16,) kp(3) kd(3) kp_eta(3) kd_eta(3) lam(3) g
    inertia_inv_body: np.ndarray,  # (3, 3) payload inertia about the CG, B axes, inverted
    integral: bool,  # rdot_or integrates rddot_or (else Lambda e_o)
    rdot_or_state: np.ndarray,  # (3,) the integrator, updated in place when integral
    acc: np.ndarray,  # (3,) out: rddot_or
    vel: np.ndarray,  # (3,) out: rdot_or
    eta_or: np.ndarray,  # (3,) out
    alpha: np.ndarray,  # (3,) out: alpha_or
    s_o: np.ndarray,  # (6,) out
    e_o: np.ndarray,  # (3,) out
) -> None:
    """Eq. 14-19 for one control step.

    With zero desired velocity and acceleration (a fixed goal) every result is bit-identical
    to the paper's eq. 14 ``kp e_o - kd rdot_o`` (``kd (0 - v) = -(kd v)`` and ``x + 0 = x``).
    """
    g = params[15]
    for k in range(3):
        e = r_goal[k] - r_o[k]
        a = params[k] * e + params[3 + k] * (rdot_goal[k] - rdot_o[k]) + rddot_goal[k]
        acc[k] = a
        e_o[k] = e
        if integral:  # from rest at t = 0: the sum of rddot_goal dt follows rdot_goal
            rdot_or_state[k] += a * dt
            vel[k] = rdot_or_state[k]
        else:
            vel[k] = params[12 + k] * e + rdot_goal[k]
    s, c = math.sin(psi_goal), math.cos(psi_goal)
    eta_or[0] = (acc[0] * s - acc[1] * c) / g
    eta_or[1] = (acc[0] * c + acc[1] * s) / g
    eta_or[2] = psi_goal
    d_eta = np.empty(3)
    for k in range(3):
        d_eta[k] = eta_or[k] - eta[k]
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
        alpha[k] = R[k, 0] * ab[0] + R[k, 1] * ab[1] + R[k, 2] * ab[2]
        s_o[k] = rdot_o[k] - vel[k]
        s_o[3 + k] = omega[k]
