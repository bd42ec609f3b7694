"""Eq. 20 (compiled) against a hand-written Newton-Euler and Pinocchio's RNEA; the reference
model (eq. 14-19, compiled) against closed forms and the numpy oracle."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ct_pin.control.object_wrench import ObjectWrench, object_wrench
from ct_pin.control.reference import Reference, ReferenceModel, reference_step
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import ObjectState, object_state
from tests.oracles.stages import OracleReference, object_wrench_rnea


def _wrench(ow: ObjectWrench, st: ObjectState, ref: Reference) -> np.ndarray:
    out = np.empty(6)
    object_wrench(
        st.R_world_body, ref.rdot_or, ref.rddot_or, ref.alpha_or, ow.spatial_inertia,
        ow.p_body_cg, ow.gravity, out,
    )  # fmt: skip
    return out


def _reference(
    rm: ReferenceModel,
    st: ObjectState,
    goal: np.ndarray,
    psi: float,
    dt: float,
    rdot_or: np.ndarray,
    rdot_goal: np.ndarray | None = None,
    rddot_goal: np.ndarray | None = None,
) -> Reference:
    """One :func:`reference_step`; ``rdot_or`` is the integrator state (updated).

    ``rdot_goal``, ``rddot_goal``: the desired velocity and acceleration (default 0).
    """
    acc, vel, eta_or, alpha, s_o, e_o = (np.empty(k) for k in (3, 3, 3, 3, 6, 3))
    v_d = np.zeros(3) if rdot_goal is None else rdot_goal
    a_d = np.zeros(3) if rddot_goal is None else rddot_goal
    reference_step(
        st.eta, st.R_world_body, st.r_o, st.rdot_o, st.omega, goal, psi, v_d, a_d, dt,
        rm.params, rm.inertia_inv_body, rm.integral, rdot_or, acc, vel, eta_or, alpha, s_o,
        e_o,
    )  # fmt: skip
    return Reference(acc, vel, eta_or, alpha, np.zeros(3), s_o, e_o)


def test_object_wrench_equals_hand_newton_euler_and_rnea(paper_model: AssemblyModel) -> None:
    am = paper_model
    ow = ObjectWrench(am)
    rng = np.random.default_rng(11)
    m, rG, I = am.geometry.payload_mass, am.geometry.p_body_cg, am.geometry.payload_inertia_cg
    for _ in range(50):
        R = pin.rpy.rpyToMatrix(*rng.uniform(-0.5, 0.5, 3))
        q = pin.SE3ToXYZQUAT(pin.SE3(R, rng.normal(size=3)))
        st = object_state(q, np.concatenate([rng.normal(size=3), rng.normal(size=3)]), 0.0)
        acc, vel, alpha = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        ref = Reference(acc, vel, np.zeros(3), alpha, np.zeros(3), np.zeros(6), np.zeros(3))
        F = _wrench(ow, st, ref)
        # With omega_or = 0 the CG's reference acceleration is rddot_or + alpha x R r_G.
        rG_w = R @ rG
        f = m * (acc + np.cross(alpha, rG_w) + np.array([0, 0, 9.81]))
        tau = (R @ I @ R.T) @ alpha
        np.testing.assert_allclose(F, np.concatenate([f, tau]), atol=1e-12)
        rnea = object_wrench_rnea(ow.inertia, am.model.gravity, q, st.R_world_body, ref)
        np.testing.assert_allclose(F, rnea, rtol=0, atol=1e-12)


def test_believed_payload_inertia_is_used(paper_model: AssemblyModel) -> None:
    """A believed inertia (model mismatch) changes F_o^d as RNEA on that inertia says."""
    am = paper_model
    belief = pin.Inertia(0.5, np.array([0.03, -0.02, 0.01]), np.diag([0.01, 0.02, 0.03]))
    ow = ObjectWrench(am, belief)
    rng = np.random.default_rng(2)
    R = pin.rpy.rpyToMatrix(0.2, -0.1, 0.4)
    q = pin.SE3ToXYZQUAT(pin.SE3(R, np.zeros(3)))
    st = object_state(q, np.zeros(6), 0.0)
    ref = Reference(
        rng.normal(size=3), rng.normal(size=3), np.zeros(3), rng.normal(size=3), np.zeros(3),
        np.zeros(6), np.zeros(3),
    )  # fmt: skip
    F = _wrench(ow, st, ref)
    np.testing.assert_allclose(
        F, object_wrench_rnea(belief, am.model.gravity, q, R, ref), atol=1e-12
    )
    assert np.abs(F - _wrench(ObjectWrench(am), st, ref)).max() > 1e-2


def test_hover_wrench_is_weight(paper_model: AssemblyModel) -> None:
    """At the goal at rest: no reference acceleration, no velocity error, F_o^d = weight."""
    rm = ReferenceModel(np.ones(3), np.ones(3), np.ones(3), np.ones(3), np.eye(3))
    q = np.array([1.0, 1.0, 1.0, 0, 0, 0, 1.0])
    st = object_state(q, np.zeros(6), 0.0)
    ref = _reference(rm, st, np.array([1.0, 1.0, 1.0]), 0.0, 1e-3, np.zeros(3))
    np.testing.assert_allclose(ref.rddot_or, 0.0)
    np.testing.assert_allclose(ref.s_o, 0.0)
    np.testing.assert_allclose(ref.alpha_or, 0.0)
    F = _wrench(ObjectWrench(paper_model), st, ref)
    m = paper_model.geometry.payload_mass
    np.testing.assert_allclose(F, [0, 0, m * 9.81, 0, 0, 0], atol=1e-12)


def test_reference_velocity_integral_and_lambda() -> None:
    kp, kd = np.array([0.5, 0.5, 0.5]), np.array([1.0, 1.0, 1.0])
    st = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    goal = np.array([1.0, 2.0, 3.0])
    integ = ReferenceModel(kp, kd, np.ones(3), np.ones(3), np.eye(3), "integral")
    rdot_or = np.zeros(3)
    for _ in range(10):
        ref = _reference(integ, st, goal, 0.0, 0.01, rdot_or)
    np.testing.assert_allclose(ref.rdot_or, kp * goal * 0.1)  # integral of a constant
    np.testing.assert_allclose(rdot_or, ref.rdot_or)  # the integrator state
    lam = ReferenceModel(kp, kd, np.ones(3), np.ones(3), np.eye(3), "lambda", np.full(3, 0.3))
    untouched = np.zeros(3)
    np.testing.assert_allclose(_reference(lam, st, goal, 0.0, 0.01, untouched).rdot_or, 0.3 * goal)
    np.testing.assert_array_equal(untouched, 0.0)  # lambda: no integrator
    # eq. 15-16 at zero yaw: phi_or = -a_y / g, theta_or = a_x / g
    np.testing.assert_allclose(ref.eta_or[:2], [-ref.rddot_or[1] / 9.81, ref.rddot_or[0] / 9.81])


def test_compiled_reference_matches_the_oracle() -> None:
    rng = np.random.default_rng(3)
    for mode in ("integral", "lambda"):
        args = (
            rng.uniform(0.1, 1, 3),
            rng.uniform(0.1, 2, 3),
            rng.uniform(0, 1, 3),
            rng.uniform(0, 1, 3),
        )
        I = np.diag(rng.uniform(0.01, 0.1, 3))
        rm = ReferenceModel(*args, I, mode, rng.uniform(0, 1, 3))
        oracle = OracleReference(rm)
        rdot_or = np.zeros(3)
        for _ in range(30):
            R = pin.rpy.rpyToMatrix(*rng.normal(scale=0.3, size=3))
            q = pin.SE3ToXYZQUAT(pin.SE3(R, rng.normal(size=3)))
            st = object_state(q, rng.normal(size=6), 0.0)
            goal, psi = rng.normal(size=3), float(rng.normal(scale=3.0))  # yaw wraps too
            v_d, a_d = rng.normal(size=3), rng.normal(size=3)  # a moving goal (trajectory)
            ra = _reference(rm, st, goal, psi, 1e-3, rdot_or, v_d, a_d)
            rb = oracle.update(st, goal, psi, 1e-3, v_d, a_d)
            for f in ("rddot_or", "rdot_or", "eta_or", "alpha_or", "omega_or", "s_o", "e_o"):
                np.testing.assert_allclose(getattr(ra, f), getattr(rb, f), rtol=1e-12, atol=1e-12)


def test_the_spatial_inertia_kernel_is_pinocchios() -> None:
    """``spatial_inertia_into`` (the believed payload's, written by estimation's compiled
    feedback) equals ``pin.Inertia(m, c, I_c).matrix()`` to round-off, as plain Python and
    compiled, on random payloads (a CG up to 0.6 m off the origin)."""
    from numba import njit

    from ct_pin.control.object_wrench import spatial_inertia_into

    compiled = njit(lambda m, c, I, out: spatial_inertia_into(m, c, I, out))
    rng = np.random.default_rng(7)
    for _ in range(50):
        A = rng.normal(size=(3, 3))
        inertia = A @ A.T + 0.05 * np.eye(3)
        mass, cg = float(rng.uniform(0.05, 5.0)), rng.normal(scale=0.3, size=3)
        expected = pin.Inertia(mass, cg, inertia).matrix()
        for f in (spatial_inertia_into, compiled):
            out = np.full((6, 6), np.nan)
            f(mass, cg, inertia, out)
            np.testing.assert_allclose(out, expected, rtol=0, atol=1e-14 * np.abs(expected).max())
