"""F/T sensors (eq. 11-13, compiled) against the payload's own Newton-Euler wrench (eq. 8) and
the numpy oracle; what the sensors report (noise, bias, dropout, delay); the object state."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.model.grasp import grasp_matrix
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Plant, RotorParams
from ct_pin.plant.sensors import FtNoise, FtSensors, measure_readings, sensor_wrenches
from ct_pin.signals import object_state, object_state_arrays
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation
from tests.conftest import CONFIGS
from tests.oracles import stages as oracle


def _true(
    s: FtSensors, R: np.ndarray, v: np.ndarray, a: np.ndarray, thrusts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sensor_wrenches`: (B axes, world axes), each (n, 6)."""
    body, world = np.empty((s.n, 6)), np.empty((s.n, 6))
    sensor_wrenches(
        s.inertia, s.gravity, s.rotor, s.p_mount, np.ascontiguousarray(R), v, a,
        np.ascontiguousarray(thrusts, dtype=float), body, world,
    )  # fmt: skip
    return body, world


class _Reader:
    """:func:`measure_readings` with its state (the previous readings, the started flag)."""

    def __init__(self, n: int, R_body_sensor: np.ndarray, std: np.ndarray, bias: np.ndarray):
        self.R_body_sensor = np.ascontiguousarray(R_body_sensor)
        self.std = np.ascontiguousarray(np.broadcast_to(std, (n, 6)), dtype=float)
        self.bias = np.ascontiguousarray(np.broadcast_to(bias, (n, 6)), dtype=float)
        self.previous = np.zeros((n, 6))
        self.started = np.zeros(1)
        self.n = n

    def __call__(
        self,
        R: np.ndarray,
        F_body: np.ndarray,
        noise: np.ndarray | None = None,
        dropout: np.ndarray | None = None,
        delay: bool = False,
    ) -> np.ndarray:
        n = self.n
        F_world = oracle.to_world(R, F_body)
        out = np.empty((n, 6))
        measure_readings(
            np.ascontiguousarray(F_body, dtype=float), F_world, R, self.R_body_sensor,
            noise is not None, np.zeros((n, 6)) if noise is None else noise, self.std, self.bias,
            np.zeros(n) if dropout is None else dropout, delay, self.previous, self.started, out,
        )  # fmt: skip
        return out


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


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.stack([pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)) for _ in range(n)])


def test_sum_of_contact_wrenches_is_payload_newton_euler(paper_model: AssemblyModel) -> None:
    """The grasp matrix sums the compiled contact wrenches into eq. 8 at every step of an
    arbitrary tumbling manoeuvre with random thrusts (the acceleration from pin.aba)."""
    am = paper_model
    p = Plant(am, RotorParams(thrust_max=20.0), 1e-3)
    p.set_state(pin.neutral(am.model), np.array([0.3, -0.2, 0.1, 1.5, -2.0, 3.0]))
    sensors = FtSensors(am, 0.016)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(1500):
        p.apply_command(rng.uniform(0.0, 8.0, (3, 4)))
        a = p.acceleration()
        R = p.R_world_body
        _, F = _true(sensors, R, p.v, a, p.actual_thrusts)
        d = np.array([R @ (dr.p_body_sensor - am.geometry.p_body_cg) for dr in am.geometry.drones])
        Fo = grasp_matrix(d) @ F.reshape(-1)
        worst = max(worst, float(np.abs(Fo - _payload_newton_euler(am, p.q, p.v, a)).max()))
        p.integrate()
    assert worst < 1e-9


def test_hover_reading_is_share_of_payload_weight(paper_model: AssemblyModel) -> None:
    """At rest, each vertical contact force is the drone's rotor thrust minus its weight."""
    sensors = FtSensors(paper_model, 0.016)
    thrusts = np.full((3, 4), 2.0)
    a = np.zeros(6)  # held at rest by a hypothetical fixture: F_i = rotors - weight
    body, F = _true(sensors, np.eye(3), np.zeros(6), a, thrusts)
    np.testing.assert_allclose(F[:, 2], 8.0 - 1.0 * 9.81, atol=1e-12)
    np.testing.assert_allclose(F[:, :2], 0.0, atol=1e-12)
    np.testing.assert_array_equal(body, F)  # R = I


def test_compiled_sensor_wrenches_match_the_oracle(paper_model: AssemblyModel) -> None:
    s = FtSensors(paper_model, 0.016)
    rng = np.random.default_rng(12)
    for _ in range(50):
        R = pin.rpy.rpyToMatrix(*rng.normal(size=3))
        v, a, t = rng.normal(size=6), rng.normal(size=6), rng.uniform(0, 6, (3, 4))
        body, world = _true(s, R, v, a, t)
        ref_body = oracle.true_wrenches(s, R, v, a, t)
        np.testing.assert_allclose(body, ref_body, rtol=0, atol=1e-12)
        np.testing.assert_allclose(world, oracle.to_world(R, ref_body), rtol=0, atol=1e-12)


def test_noisy_readings_match_the_oracle() -> None:
    """Reading = F + R_BS (std noise + bias), to world, with rotated sensors (the paper's
    sensors are aligned with B, so random sensor axes exercise the rotation)."""
    rng = np.random.default_rng(5)
    n = 4
    R_bs = _random_rotations(rng, n)
    std, bias = rng.uniform(0.01, 0.2, (n, 6)), rng.normal(size=(n, 6))
    read = _Reader(n, R_bs, std, bias)
    for _ in range(20):
        R = pin.rpy.rpyToMatrix(*rng.normal(size=3))
        F_body, noise = rng.normal(size=(n, 6)), rng.standard_normal((n, 6))
        expected = oracle.to_world(
            R,
            F_body + oracle.sensor_to_body(SimpleNamespace(R_body_sensor=R_bs), noise * std + bias),
        )
        np.testing.assert_allclose(read(R, F_body, noise), expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(read(R, F_body), oracle.to_world(R, F_body))  # noiseless


def test_noise_has_the_configured_spread_in_sensor_axes(paper_model: AssemblyModel) -> None:
    noise = FtNoise(force_std=0.1, torque_std=0.01, force_bias=(0.5, 0, 0))
    s = FtSensors(paper_model, 0.016, noise)
    np.testing.assert_array_equal(s.std, [0.1, 0.1, 0.1, 0.01, 0.01, 0.01])
    np.testing.assert_array_equal(s.bias, [0.5, 0, 0, 0, 0, 0])
    rng = np.random.default_rng(3)
    R_bs = _random_rotations(rng, 3)
    read = _Reader(3, R_bs, s.std, s.bias)
    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)
    r = np.array([read(R, np.zeros((3, 6)), rng.standard_normal((3, 6))) for _ in range(4000)])
    # back into each sensor's own axes: R_BS^T R^T reading
    f = np.einsum("nji,kj,tnk->tni", R_bs, R, r[..., :3])
    t = np.einsum("nji,kj,tnk->tni", R_bs, R, r[..., 3:])
    assert np.abs(f[..., 0].mean(axis=0) - 0.5).max() < 0.01
    assert np.abs(f[..., 1:].mean(axis=0)).max() < 0.01
    assert np.abs(f.std(axis=0) - 0.1).max() < 0.005
    assert np.abs(t.std(axis=0) - 0.01).max() < 0.0005


def test_noise_is_seeded_by_the_scenario() -> None:
    """The loop draws the sensor noise from the scenario's seed: same seed, same readings."""
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 0.05)
    sc = replace_field(sc, "sensors", {"force_noise_std": 0.1, "torque_noise_std": 0.01})

    def readings(seed: int) -> np.ndarray:
        sim = Simulation(replace_field(sc, "seed", seed))
        out = []
        for _ in range(20):
            sim.step()
            out.append(sim.views[Seg.F_MEAS] - sim.views[Seg.F_TRUE])
        return np.array(out)

    a, b, c = readings(3), readings(3), readings(4)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
    assert 0.05 < a[..., :3].std() < 0.2  # the readings are noisy


def test_dropout_reports_nan() -> None:
    read = _Reader(3, np.stack([np.eye(3)] * 3), np.zeros(6), np.zeros(6))
    F = np.ones((3, 6))
    out = read(np.eye(3), F, dropout=np.array([0.0, 1.0, 0.0]))
    assert np.isnan(out[1]).all()
    np.testing.assert_array_equal(out[[0, 2]], F[[0, 2]])


def test_one_sample_delay(paper_model: AssemblyModel) -> None:
    s = FtSensors(paper_model, 0.016, FtNoise(delay_steps=1))
    read = _Reader(3, s.R_body_sensor, s.std, s.bias)
    a, b, c = np.ones((3, 6)), 2 * np.ones((3, 6)), 3 * np.ones((3, 6))
    first = read(np.eye(3), a, delay=True)
    np.testing.assert_array_equal(first, a)  # nothing older yet
    np.testing.assert_array_equal(read(np.eye(3), b, delay=True), a)
    np.testing.assert_array_equal(read(np.eye(3), c, delay=True), b)


def test_object_state_from_pinocchio_state() -> None:
    R = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    q = pin.SE3ToXYZQUAT(pin.SE3(R, np.array([1.0, 2.0, 3.0])))
    v = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    st = object_state(q, v, 1.5)
    np.testing.assert_allclose(st.R_world_body, R, atol=1e-12)
    np.testing.assert_allclose(st.rdot_o, R @ v[:3])
    np.testing.assert_allclose(st.omega, R @ v[3:])
    np.testing.assert_array_equal(st.r_o, [1.0, 2.0, 3.0])
    assert st.t == 1.5


def test_compiled_object_state_matches_the_oracle() -> None:
    """object_state_arrays against Pinocchio's quaternion and ct_pin.spatial.euler_zxy."""
    rng = np.random.default_rng(8)
    R_, eta, rdot, omega = np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)
    for _ in range(50):
        R = pin.rpy.rpyToMatrix(*rng.uniform(-1.2, 1.2, 3))
        q = pin.SE3ToXYZQUAT(pin.SE3(R, rng.normal(size=3)))
        v = rng.normal(size=6)
        object_state_arrays(q, v, R_, eta, rdot, omega)
        o = oracle.object_state(q, v, 0.0)
        np.testing.assert_allclose(R_, R, atol=1e-12)
        np.testing.assert_allclose(R_, o.R_world_body, atol=1e-12)
        np.testing.assert_allclose(eta, o.eta, atol=1e-12)
        np.testing.assert_allclose(rdot, o.rdot_o, atol=1e-12)
        np.testing.assert_allclose(omega, o.omega, atol=1e-12)
