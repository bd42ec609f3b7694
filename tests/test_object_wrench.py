"""Eq. 20 with Pinocchio's RNEA against a hand-written Newton-Euler; the reference model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ct_pin.control.object_wrench import ObjectWrench
from ct_pin.control.reference import Reference, ReferenceModel
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import object_state


def test_object_wrench_equals_hand_newton_euler(paper_model: AssemblyModel) -> None:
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
        F = ow.desired(q, st, ref)
        # With omega_or = 0 the CG's reference acceleration is rddot_or + alpha x R r_G.
        rG_w = R @ rG
        f = m * (acc + np.cross(alpha, rG_w) + np.array([0, 0, 9.81]))
        tau = (R @ I @ R.T) @ alpha
        np.testing.assert_allclose(F, np.concatenate([f, tau]), atol=1e-12)


def test_hover_wrench_is_weight() -> None:
    rm = ReferenceModel(np.ones(3), np.ones(3), np.ones(3), np.ones(3), np.eye(3))
    q = np.array([1.0, 1.0, 1.0, 0, 0, 0, 1.0])
    st = object_state(q, np.zeros(6), 0.0)
    ref = rm.update(st, np.array([1.0, 1.0, 1.0]), 0.0, 1e-3)
    np.testing.assert_allclose(ref.rddot_or, 0.0)
    np.testing.assert_allclose(ref.s_o, 0.0)


def test_reference_velocity_integral_and_lambda() -> None:
    kp, kd = np.array([0.5, 0.5, 0.5]), np.array([1.0, 1.0, 1.0])
    st = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    goal = np.array([1.0, 2.0, 3.0])
    integ = ReferenceModel(kp, kd, np.ones(3), np.ones(3), np.eye(3), "integral")
    for _ in range(10):
        ref = integ.update(st, goal, 0.0, 0.01)
    np.testing.assert_allclose(ref.rdot_or, kp * goal * 0.1)  # integral of a constant
    lam = ReferenceModel(kp, kd, np.ones(3), np.ones(3), np.eye(3), "lambda", np.full(3, 0.3))
    np.testing.assert_allclose(lam.update(st, goal, 0.0, 0.01).rdot_or, 0.3 * goal)
    # eq. 15-16 at zero yaw: phi_or = -a_y / g, theta_or = a_x / g
    np.testing.assert_allclose(ref.eta_or[:2], [-ref.rddot_or[1] / 9.81, ref.rddot_or[0] / 9.81])


def test_compiled_reference_matches_numpy_path() -> None:
    rng = np.random.default_rng(3)
    for mode in ("integral", "lambda"):
        args = (
            rng.uniform(0.1, 1, 3),
            rng.uniform(0.1, 2, 3),
            rng.uniform(0, 1, 3),
            rng.uniform(0, 1, 3),
        )
        I = np.diag(rng.uniform(0.01, 0.1, 3))
        a = ReferenceModel(*args, I, mode, rng.uniform(0, 1, 3))
        b = ReferenceModel(*args, I, mode, a.lam.copy())
        for _ in range(30):
            R = pin.rpy.rpyToMatrix(*rng.normal(scale=0.3, size=3))
            q = pin.SE3ToXYZQUAT(pin.SE3(R, rng.normal(size=3)))
            st = object_state(q, rng.normal(size=6), 0.0)
            goal, psi = rng.normal(size=3), float(rng.normal())
            ra = a.update(st, goal, psi, 1e-3)
            rb = b.update_reference(st, goal, psi, 1e-3)
            for f in ("rddot_or", "rdot_or", "eta_or", "alpha_or", "omega_or", "s_o", "e_o"):
                np.testing.assert_allclose(getattr(ra, f), getattr(rb, f), rtol=1e-12, atol=1e-12)
