"""Per-drone controller: decentralisation, FL mirroring, thrust laws, mixer."""

from __future__ import annotations

import dataclasses

import numpy as np

from ct_pin.config.scenario import ControllerConfig
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import paper_rule_base
from ct_pin.control.reference import Reference
from ct_pin.model.mixer import control_wrench_matrix, mixer_matrix
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import object_state


def _inputs(rng: np.random.Generator, n: int) -> tuple:
    q = np.array([0.1, 0.2, 0.3, 0.02, -0.01, 0.03, 1.0])
    q[3:] /= np.linalg.norm(q[3:])
    st = object_state(q, rng.normal(scale=0.2, size=6), 1.0)
    ref = Reference(
        rng.normal(size=3),
        rng.normal(size=3),
        np.zeros(3),
        rng.normal(size=3),
        np.zeros(3),
        rng.normal(scale=0.3, size=6),
        rng.normal(size=3),
    )
    F_des = rng.normal(scale=0.3, size=(n, 6))
    F_meas = F_des + rng.normal(scale=0.1, size=(n, 6))
    return st, ref, F_des, F_meas


def _bank(am: AssemblyModel, **kw: object) -> DroneControllers:
    cfg = dataclasses.replace(ControllerConfig(), **kw)
    return DroneControllers(am.geometry, cfg, paper_rule_base(), 0.0, 8.0, 0.016)


def test_one_drones_reading_does_not_change_another_drones_command(
    paper_model: AssemblyModel,
) -> None:
    rng = np.random.default_rng(5)
    st, ref, F_des, F_meas = _inputs(rng, 3)
    a, b = _bank(paper_model), _bank(paper_model)
    for _ in range(5):  # several steps, so the integral state is exercised too
        out_a = a.step(st, ref, F_des, F_meas, 1e-3)
        F_other = F_meas.copy()
        F_other[1] += rng.normal(scale=2.0, size=6)  # only drone 2's sensor differs
        out_b = b.step(st, ref, F_des, F_other, 1e-3)
        for i in (0, 2):
            np.testing.assert_array_equal(out_a.thrust_cmd[i], out_b.thrust_cmd[i])
            np.testing.assert_array_equal(out_a.u[i], out_b.u[i])
        assert not np.array_equal(out_a.u[1], out_b.u[1])


def test_row_i_matches_a_controller_that_only_has_drone_i(paper_model: AssemblyModel) -> None:
    """Run all drones together and each drone with the others' data scrambled: same rows."""
    rng = np.random.default_rng(9)
    st, ref, F_des, F_meas = _inputs(rng, 3)
    full = _bank(paper_model).step(st, ref, F_des, F_meas, 1e-3)
    for i in range(3):
        F_meas_i = rng.normal(size=(3, 6))
        F_meas_i[i] = F_meas[i]
        F_des_i = rng.normal(size=(3, 6))
        F_des_i[i] = F_des[i]
        alone = _bank(paper_model).step(st, ref, F_des_i, F_meas_i, 1e-3)
        np.testing.assert_array_equal(alone.thrust_cmd[i], full.thrust_cmd[i])


def test_roll_mirrors_pitch(paper_model: AssemblyModel) -> None:
    """A +y demand meets the same table quadrant as a +x demand: phi^d = -theta^d."""
    bank = _bank(paper_model)
    st = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    ref = Reference(*(np.zeros(3),) * 5, np.zeros(6), np.zeros(3))
    for fx, ty in [(0.05, 0.1), (-0.08, 0.2), (0.1, -0.3)]:
        F_x = np.zeros((3, 6))
        F_x[:, 0], F_x[:, 4] = fx, ty  # +x force, +y torque -> pitch
        F_y = np.zeros((3, 6))
        F_y[:, 1], F_y[:, 3] = fx, -ty  # the same demand rotated by +90 deg about z
        bank.reset()
        ox = bank.step(st, ref, F_x, F_x, 1e-3)
        bank.reset()
        oy = bank.step(st, ref, F_y, F_y, 1e-3)
        np.testing.assert_allclose(oy.attitude_des[:, 0], -ox.attitude_des[:, 1], atol=1e-12)


def test_fl_along_zero_force_column(paper_model: AssemblyModel) -> None:
    """Column u_f = Z of Table 1 is NL NM Z PM PL: odd, monotone, exact at the MF peaks."""
    fl = _bank(paper_model)
    x = np.linspace(-1, 1, 41)
    y = fl.fl(np.zeros_like(x), x)
    np.testing.assert_allclose(y, -y[::-1], atol=1e-9)
    assert np.all(np.diff(y) >= -1e-12)
    # At +-0.5 only NM/PM fire (fully), and a symmetric triangle's centroid is its peak.
    np.testing.assert_allclose(fl.fl(np.zeros(2), np.array([-0.5, 0.5])), [-0.5, 0.5], atol=1e-9)


def test_feedforward_thrust_law_hover(paper_model: AssemblyModel) -> None:
    """At rest with F^d = F (no error) the feedforward law gives m_i g + F_iz^d per drone."""
    bank = _bank(paper_model, thrust_law="feedforward")
    st = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    ref = Reference(*(np.zeros(3),) * 5, np.zeros(6), np.zeros(3))
    F = np.zeros((3, 6))
    F[:, 2] = [0.5, 0.7, 0.8]
    out = bank.step(st, ref, F, F, 1e-3)
    np.testing.assert_allclose(out.collective, 1.0 * 9.81 + F[:, 2])


def test_mixer_inverts_the_rotor_map(paper_model: AssemblyModel) -> None:
    d = paper_model.geometry.drones[0]
    A, M = control_wrench_matrix(d, 0.016), mixer_matrix(d, 0.016)
    np.testing.assert_allclose(A @ M, np.eye(4), atol=1e-12)
    # paper eq. 12: tau_x = L (f2 - f4), tau_y = L (f3 - f1), tau_z ~ t1 - t2 + t3 - t4
    t = np.array([1.0, 2.0, 3.0, 4.0])
    w = A @ t
    np.testing.assert_allclose(w, [10.0, 0.12 * (2 - 4), 0.12 * (3 - 1), 0.016 * (1 - 2 + 3 - 4)])


def test_ft_filter_is_first_order_and_per_drone(paper_model: AssemblyModel) -> None:
    bank = _bank(paper_model, ft_filter_time_constant=0.05)
    bank.set_control_period(1e-3)
    zeros = np.zeros((3, 6))
    filtered, _ = bank._filter_readings(zeros, zeros)  # first reading initialises the state
    step = np.zeros((3, 6))
    step[1, 2] = 1.0  # only drone 2's sensor steps
    for _ in range(50):  # one time constant
        filtered, _ = bank._filter_readings(zeros, step)
    np.testing.assert_allclose(filtered[1, 2], 1 - np.exp(-1.0), rtol=1e-9)
    assert np.count_nonzero(filtered) == 1
