"""F/T sensors (eq. 11-13) against the payload's own Newton-Euler wrench (eq. 8)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ct_pin.model.grasp import grasp_matrix
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Plant, RotorParams
from ct_pin.plant.sensors import FtNoise, FtSensors
from ct_pin.signals import object_state


def _payload_newton_euler(
    am: AssemblyModel, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """Eq. 8 by hand: m_o (a_cg + g e_z) and I_o alpha + omega x I_o omega, about the CG, world."""
    oMb = pin.XYZQUATToSE3(q)
    R = oMb.rotation
    rG = am.geometry.p_body_cg
    w, vlin = v[3:], v[:3]
    alpha, alin = a[3:], a[:3]
    # classical acceleration of the CG in body axes from the spatial (local) acceleration
    a_o = alin + np.cross(w, vlin)
    a_cg = a_o + np.cross(alpha, rG) + np.cross(w, np.cross(w, rG))
    f = am.geometry.payload_mass * (R @ a_cg + np.array([0, 0, 9.81]))
    I = am.geometry.payload_inertia_cg
    tau = R @ (I @ alpha + np.cross(w, I @ w))
    return np.concatenate([f, tau])


def test_sum_of_contact_wrenches_is_payload_newton_euler(paper_model: AssemblyModel) -> None:
    am = paper_model
    p = Plant(am, RotorParams(thrust_max=20.0), 1e-3)
    p.set_state(pin.neutral(am.model), np.array([0.3, -0.2, 0.1, 1.5, -2.0, 3.0]))
    sensors = FtSensors(am, 0.016)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(1500):  # an arbitrary tumbling manoeuvre with random thrusts
        p.apply_command(rng.uniform(0.0, 8.0, (3, 4)))
        a = p.acceleration(p.q, p.v, p.body_wrench(p.actual_thrusts))
        R = p.R_world_body
        F = sensors.to_world(R, sensors.true_wrenches(R, p.v, a, p.actual_thrusts))
        oMb = pin.XYZQUATToSE3(p.q)
        d = np.array([R @ (dr.p_body_sensor - am.geometry.p_body_cg) for dr in am.geometry.drones])
        Fo = grasp_matrix(d) @ F.reshape(-1)
        worst = max(worst, float(np.abs(Fo - _payload_newton_euler(am, p.q, p.v, a)).max()))
        p.step()
        assert oMb is not None
    assert worst < 1e-9


def test_hover_reading_is_share_of_payload_weight(paper_model: AssemblyModel) -> None:
    """At rest, the vertical contact forces carry exactly the payload's weight."""
    am = paper_model
    sensors = FtSensors(am, 0.016)
    thrusts = np.full((3, 4), 2.0)
    p = Plant(am, RotorParams(), 1e-3)
    a = np.zeros(6)  # held at rest by a hypothetical fixture: F_i = rotors - weight
    F = sensors.to_world(np.eye(3), sensors.true_wrenches(np.eye(3), np.zeros(6), a, thrusts))
    np.testing.assert_allclose(F[:, 2], 8.0 - 9.81, atol=1e-12)
    assert p is not None


def test_noise_is_seeded_and_has_the_configured_spread(paper_model: AssemblyModel) -> None:
    am = paper_model
    noise = FtNoise(force_std=0.1, torque_std=0.01, force_bias=(0.5, 0, 0))
    s1 = FtSensors(am, 0.016, noise, np.random.default_rng(3))
    s2 = FtSensors(am, 0.016, noise, np.random.default_rng(3))
    true = np.zeros((3, 6))
    r1 = np.array([s1.measure_from_true(np.eye(3), true) for _ in range(4000)])
    r2 = np.array([s2.measure_from_true(np.eye(3), true) for _ in range(4000)])
    np.testing.assert_array_equal(r1, r2)
    assert abs(r1[..., 0].mean() - 0.5) < 0.01
    assert abs(r1[..., 1].std() - 0.1) < 0.005
    assert abs(r1[..., 4].std() - 0.01) < 0.0005


def test_one_sample_delay(paper_model: AssemblyModel) -> None:
    s = FtSensors(paper_model, 0.016, FtNoise(delay_steps=1))
    a, b = np.ones((3, 6)), 2 * np.ones((3, 6))
    first = s.measure_from_true(np.eye(3), a)
    np.testing.assert_array_equal(first, a)  # nothing older yet
    np.testing.assert_array_equal(s.measure_from_true(np.eye(3), b), a)


def test_object_state_from_pinocchio_state() -> None:
    R = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    q = pin.SE3ToXYZQUAT(pin.SE3(R, np.array([1.0, 2.0, 3.0])))
    v = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    st = object_state(q, v, 1.5)
    np.testing.assert_allclose(st.R_world_body, R, atol=1e-12)
    np.testing.assert_allclose(st.rdot_o, R @ v[:3])
    np.testing.assert_allclose(st.omega, R @ v[3:])


def test_compiled_sensor_kernel_matches_numpy_path(paper_model: AssemblyModel) -> None:
    s = FtSensors(paper_model, 0.016)
    rng = np.random.default_rng(12)
    for _ in range(50):
        R = pin.rpy.rpyToMatrix(*rng.normal(size=3))
        v, a, t = rng.normal(size=6), rng.normal(size=6), rng.uniform(0, 6, (3, 4))
        body, world = s.true_wrenches_both(R, v, a, t)
        ref_body = s.true_wrenches(R, v, a, t)
        np.testing.assert_allclose(body, ref_body, rtol=0, atol=1e-12)
        np.testing.assert_allclose(world, s.to_world(R, ref_body), rtol=0, atol=1e-12)


def test_compiled_object_state_matches_pinocchio() -> None:
    from ct_pin.spatial import euler_zxy

    rng = np.random.default_rng(8)
    for _ in range(50):
        R = pin.rpy.rpyToMatrix(*rng.uniform(-1.2, 1.2, 3))
        q = pin.SE3ToXYZQUAT(pin.SE3(R, rng.normal(size=3)))
        v = rng.normal(size=6)
        st = object_state(q, v, 0.0)
        np.testing.assert_allclose(st.R_world_body, R, atol=1e-12)
        np.testing.assert_allclose(st.eta, euler_zxy(R), atol=1e-12)
        np.testing.assert_allclose(st.rdot_o, R @ v[:3], atol=1e-12)
        np.testing.assert_allclose(st.omega, R @ v[3:], atol=1e-12)
