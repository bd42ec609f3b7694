"""Closed forms on the Pinocchio plant."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Plant, RotorParams
from tests.conftest import PAPER_URDF
from tests.oracles.stages import OraclePlant

G = 9.81


def test_free_fall_matches_closed_form() -> None:
    am = AssemblyModel(PAPER_URDF)
    p = Plant(am, RotorParams(), 1e-3)
    v0 = np.array([0.3, -0.1, 0.5, 0.0, 0.0, 0.0])
    p.set_state(pin.neutral(am.model), v0)
    for _ in range(2000):
        p.step(np.zeros((3, 4)))
    t = p.t
    expected = v0[:3] * t + np.array([0, 0, -0.5 * G * t * t])
    np.testing.assert_allclose(p.q[:3], expected, atol=1e-9)
    np.testing.assert_allclose(p.v[:3], v0[:3] + np.array([0, 0, -G * t]), atol=1e-9)
    np.testing.assert_allclose(p.q[3:], [0, 0, 0, 1], atol=1e-12)


def test_hover_thrusts_solved_by_hand_give_zero_acceleration() -> None:
    """Static thrusts that balance weight and the CG moment, solved by hand (no allocator)."""
    am = AssemblyModel(PAPER_URDF)
    p = Plant(am, RotorParams(thrust_max=20.0), 1e-3)
    q = pin.neutral(am.model)
    com = am.assembly_com_body  # assembly CG in B
    M = am.total_mass
    # Unknowns: one collective thrust per drone, equal on its four rotors (the rotor drag
    # torques then cancel within a drone).
    # Conditions: sum T = M g; sum T (x_i, y_i) = M g (x_c, y_c).
    mounts = np.array([d.p_body_sensor for d in am.geometry.drones])
    A = np.vstack([np.ones(3), mounts[:, 0], mounts[:, 1]])
    b = M * G * np.array([1.0, com[0], com[1]])
    T = np.linalg.solve(A, b)
    thrusts = np.repeat(T[:, None] / 4.0, 4, axis=1)
    p.set_state(q, np.zeros(6))
    p.apply_command(thrusts)  # the compiled motors and joint wrench, then pin.aba
    np.testing.assert_array_equal(p.actual_thrusts, thrusts)
    np.testing.assert_allclose(p.acceleration(), np.zeros(6), atol=1e-12)
    # And a naive equal split does not balance the CG moment (the test would catch a lost offset).
    p.apply_command(np.full((3, 4), M * G / 12))
    a_eq = p.acceleration()
    assert np.linalg.norm(a_eq[3:]) > 1e-2


def _invariants(am: AssemblyModel, q: np.ndarray, v: np.ndarray) -> tuple[float, np.ndarray]:
    Y = am.model.inertias[1]
    E = 0.5 * v @ (Y.matrix() @ v)
    oMb = pin.XYZQUATToSE3(q)
    h_world = oMb.act(pin.Force(Y.matrix() @ v))  # momentum about the world origin
    com_world = oMb.act(Y.lever)
    L_com = h_world.angular - np.cross(com_world, h_world.linear)
    return float(E), L_com


@pytest.mark.parametrize("v0", [[0.3, -0.2, 0.1, 1.5, -2.0, 3.0], [1.3, -0.2, 0.7, -4.5, 2.0, 6.0]])
def test_torque_free_tumbling_conserves_energy_and_momentum(v0: list[float]) -> None:
    am = AssemblyModel(PAPER_URDF, gravity=0.0)
    p = Plant(am, RotorParams(), 1e-3, "rk4")
    p.set_state(pin.neutral(am.model), np.array(v0))
    E0, L0 = _invariants(am, p.q, p.v)
    for _ in range(10_000):  # 10 s at 1 kHz
        p.step(np.zeros((3, 4)))
    E1, L1 = _invariants(am, p.q, p.v)
    assert abs(E1 - E0) / E0 < 1e-6
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) < 1e-6


def test_rk4_more_accurate_than_euler() -> None:
    am = AssemblyModel(PAPER_URDF, gravity=0.0)
    errs = {}
    for integ in ("rk4", "euler"):
        p = Plant(am, RotorParams(), 1e-3, integ)
        p.set_state(pin.neutral(am.model), np.array([0, 0, 0, 1.0, -2.0, 3.0]))
        E0, _ = _invariants(am, p.q, p.v)
        for _ in range(2000):
            p.step(np.zeros((3, 4)))
        errs[integ] = abs(_invariants(am, p.q, p.v)[0] - E0) / E0
    assert errs["rk4"] < 1e-3 * errs["euler"]


def test_motor_lag_is_first_order() -> None:
    am = AssemblyModel(PAPER_URDF)
    tau = 0.05
    p = Plant(am, RotorParams(thrust_max=10.0, time_constant=tau), 1e-3)
    cmd = np.full((3, 4), 4.0)
    for _ in range(50):  # one time constant
        p.apply_command(cmd)
    np.testing.assert_allclose(p.motors.thrust, 4.0 * (1 - np.exp(-1.0)), rtol=1e-9)
    np.testing.assert_array_equal(p.actual_thrusts, p.motors.thrust)  # healthy rotors


def test_thrust_is_clipped_to_limits() -> None:
    am = AssemblyModel(PAPER_URDF)
    p = Plant(am, RotorParams(thrust_min=0.5, thrust_max=6.0), 1e-3)
    p.apply_command(np.array([[-1.0, 3.0, 9.0, 6.0]] * 3))
    np.testing.assert_array_equal(p.actual_thrusts[0], [0.5, 3.0, 6.0, 6.0])


def test_rotor_drag_torque_sign_follows_spin() -> None:
    """One rotor spinning about -z (rotor 1) pushes the airframe to yaw +z."""
    am = AssemblyModel(PAPER_URDF)
    p = Plant(am, RotorParams(drag_coefficient=0.02), 1e-3)
    t = np.zeros((3, 4))
    t[0, 0] = 1.0
    p.apply_command(t)
    w = p.fext_vector  # the root-joint wrench aba sees (B origin, B axes)
    drone = am.geometry.drones[0]
    assert drone.rotor_spin[0] == -1
    r = drone.p_body_sensor + drone.p_sensor_rotors[0]
    np.testing.assert_allclose(w[:3], [0, 0, 1.0])
    np.testing.assert_allclose(w[3:], np.cross(r, [0, 0, 1.0]) + np.array([0, 0, 0.02]), atol=1e-12)


def test_faults_scale_or_fix_what_a_rotor_produces() -> None:
    """Effectiveness scales the motor thrust, a stuck rotor gives its fixed thrust whatever the
    command (NaN: not stuck), the lag acts before the faults; the joint wrench follows."""
    am = AssemblyModel(PAPER_URDF)
    p = Plant(am, RotorParams(thrust_max=8.0, time_constant=0.02), 1e-3)
    m = p.motors
    m.effectiveness[0, 1] = 0.25
    m.effectiveness[2, :] = 0.0  # drone 3 lost
    m.stuck[1, 3] = 1.5
    cmd = np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 9.0], [2.0, 2.0, 2.0, 2.0]])
    lag = 1.0 - np.exp(-1e-3 / 0.02)
    motor = np.zeros((3, 4))
    for _ in range(20):
        p.apply_command(cmd)
        motor = motor + lag * (np.clip(cmd, 0.0, 8.0) - motor)
    np.testing.assert_allclose(m.thrust, motor, rtol=1e-12)
    expected = motor.copy()
    expected[0, 1] *= 0.25
    expected[2] = 0.0
    expected[1, 3] = 1.5
    np.testing.assert_allclose(p.actual_thrusts, expected, rtol=1e-12)
    np.testing.assert_allclose(p.fext_vector, p.B_joint @ expected.reshape(-1), atol=1e-12)
    m.stuck[1, 3] = np.nan  # the rotor frees itself: its motor state was kept
    p.apply_command(cmd)
    assert p.actual_thrusts[1, 3] == pytest.approx(m.thrust[1, 3]) and m.thrust[1, 3] > 1.5


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_plant_equals_the_oracle_under_faults(integrator: str) -> None:
    """Motors, faults and integration against tests.oracles.stages.OraclePlant, 200 steps of
    random commands while tumbling (the whole runs are tests/test_loop.py)."""
    am = AssemblyModel(PAPER_URDF)
    p = Plant(am, RotorParams(thrust_max=8.0, time_constant=0.03), 1e-3, integrator)
    q0 = pin.SE3ToXYZQUAT(pin.SE3(pin.rpy.rpyToMatrix(0.2, -0.1, 0.3), np.array([0.1, 0, 1])))
    v0 = np.array([0.3, -0.2, 0.1, 1.5, -2.0, 3.0])
    p.set_state(q0, v0)
    oracle = OraclePlant(p, q0, v0)
    rng = np.random.default_rng(1)
    for k in range(200):
        if k == 50:  # faults written in place, as the fault injector does
            p.motors.effectiveness[0, 2] = oracle.effectiveness[0, 2] = 0.4
            p.motors.stuck[2, 0] = oracle.stuck[2, 0] = 3.0
        cmd = rng.uniform(-1.0, 9.0, (3, 4))  # beyond the limits too
        p.apply_command(cmd)
        oracle.apply_command(cmd)
        np.testing.assert_allclose(
            p.acceleration(), oracle.acceleration(oracle.q, oracle.v), rtol=0, atol=1e-9
        )
        p.integrate()
        oracle.step()
        np.testing.assert_allclose(p.actual_thrusts, oracle.actual, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.q, oracle.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(p.v, oracle.v, rtol=0, atol=1e-10)
    assert p.t == pytest.approx(oracle.t)
