"""Per-drone controller: decentralisation, FL mirroring, thrust laws, mixer, F/T filter.

Every test calls the compiled stages (:func:`ct_pin.control.drone.process_readings`,
:func:`ct_pin.control.drone.drone_step`, :func:`ct_pin.control.fuzzy.surface_lookup`) with
explicit arrays built from a :class:`DroneControllers`' parameters (``tests/stage_calls.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ct_pin.config.scenario import ControllerConfig
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import paper_rule_base, surface_lookup
from ct_pin.control.reference import Reference
from ct_pin.model.mixer import control_wrench_matrix, mixer_matrix
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import ObjectState, object_state
from tests import stage_calls as calls

DT = 1e-3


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


def _at_rest() -> tuple[ObjectState, Reference]:
    st = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    return st, Reference(*(np.zeros(3),) * 5, np.zeros(6), np.zeros(3))


def _control(
    c: DroneControllers,
    mem: calls.DroneState,
    st: ObjectState,
    ref: Reference,
    F_des: np.ndarray,
    F_meas: np.ndarray,
    rows: list[int] | None = None,
) -> dict[str, np.ndarray]:
    """One control step of the drones in ``rows``: own reading processing, then drone_step."""
    used, held, _ = calls.readings(c, mem, F_des, F_meas, DT)
    out = calls.step(c, st, ref, F_des, used, mem.eta_F, DT, rows)
    out["held"] = held
    return out


@pytest.mark.parametrize("attitude_torque", ["own", "couple"])
def test_one_drones_reading_does_not_change_another_drones_command(
    paper_model: AssemblyModel, attitude_torque: str
) -> None:
    """Drone 2's reading differs (finite, then NaN): drones 1 and 3 command the same, bit for
    bit, over several steps (integral state, held readings and the F/T filter included), with
    attitude torques of their own or as a couple across the payload."""
    rng = np.random.default_rng(5)
    st, ref, F_des, F_meas = _inputs(rng, 3)
    c = _bank(paper_model, ft_filter_time_constant=0.02, attitude_torque=attitude_torque)
    a, b = calls.DroneState(3), calls.DroneState(3)
    for k in range(8):
        out_a = _control(c, a, st, ref, F_des, F_meas)
        F_other = F_meas.copy()
        F_other[1] += rng.normal(scale=2.0, size=6)  # only drone 2's sensor differs
        if k in (4, 5):
            F_other[1, 3] = np.nan  # ... or drops out (held)
        out_b = _control(c, b, st, ref, F_des, F_other)
        for i in (0, 2):
            for key, x in out_a.items():
                np.testing.assert_array_equal(x[i], out_b[key][i], err_msg=f"{key}, drone {i}")
            np.testing.assert_array_equal(a.eta_F[i], b.eta_F[i])
        assert not np.array_equal(out_a["u"][1], out_b["u"][1])
        assert out_b["held"][1] == (k in (4, 5)) and not out_a["held"].any()


def test_row_i_matches_a_controller_that_only_has_drone_i(paper_model: AssemblyModel) -> None:
    """Row i of the n-drone step equals a one-drone drone_step given drone i's data only."""
    rng = np.random.default_rng(9)
    st, ref, F_des, F_meas = _inputs(rng, 3)
    for law in ("paper", "feedforward"):
        for typ in ("fuzzy", "linear"):
            c = _bank(paper_model, thrust_law=law, type=typ)
            full_mem = calls.DroneState(3)
            alone_mem = [calls.DroneState(1) for _ in range(3)]
            for _ in range(3):  # several steps: the integral state stays per drone
                full = calls.step(c, st, ref, F_des, F_meas, full_mem.eta_F, DT)
                for i in range(3):
                    alone = calls.step(
                        c, st, ref, F_des[i : i + 1], F_meas[i : i + 1], alone_mem[i].eta_F, DT,
                        rows=[i],
                    )  # fmt: skip
                    for key, x in full.items():
                        np.testing.assert_array_equal(
                            alone[key][0], x[i], err_msg=f"{law} {typ} {key}, drone {i}"
                        )
                    np.testing.assert_array_equal(alone_mem[i].eta_F[0], full_mem.eta_F[i])


def test_roll_mirrors_pitch(paper_model: AssemblyModel) -> None:
    """A +y demand meets the same table quadrant as a +x demand: phi^d = -theta^d."""
    c = _bank(paper_model)
    st, ref = _at_rest()
    for fx, ty in [(0.05, 0.1), (-0.08, 0.2), (0.1, -0.3)]:
        F_x = np.zeros((3, 6))
        F_x[:, 0], F_x[:, 4] = fx, ty  # +x force, +y torque -> pitch
        F_y = np.zeros((3, 6))
        F_y[:, 1], F_y[:, 3] = fx, -ty  # the same demand rotated by +90 deg about z
        ox = calls.step(c, st, ref, F_x, F_x, np.zeros((3, 6)), DT)
        oy = calls.step(c, st, ref, F_y, F_y, np.zeros((3, 6)), DT)
        assert np.abs(ox["attitude_des"][:, 1]).max() > 1e-3  # the FL answered
        np.testing.assert_allclose(oy["attitude_des"][:, 0], -ox["attitude_des"][:, 1], atol=1e-12)


def test_fl_along_zero_force_column(paper_model: AssemblyModel) -> None:
    """Column u_f = Z of Table 1 is NL NM Z PM PL: odd, monotone, exact at the MF peaks.

    Evaluated on the surface the drones fly (the controllers' ``surface_values``), through the
    compiled lookup, and through drone_step itself (theta^d = theta_max FL).
    """
    c = _bank(paper_model)
    lo, hi, inv_h = c.surface_range
    fl = np.vectorize(lambda x, y: surface_lookup(c.surface_values, lo, hi, inv_h, x, y))
    x = np.linspace(-1, 1, 41)
    y = fl(np.zeros_like(x), x)
    np.testing.assert_allclose(y, -y[::-1], atol=1e-9)
    assert np.all(np.diff(y) >= -1e-12)
    # At +-0.5 only NM/PM fire (fully), and a symmetric triangle's centroid is its peak.
    np.testing.assert_allclose(fl(np.zeros(2), np.array([-0.5, 0.5])), [-0.5, 0.5], atol=1e-9)
    # The same through drone_step at rest: the pitch torque demand alone.
    st, ref = _at_rest()
    F = np.zeros((3, 6))
    F[:, 4] = np.array([-0.5, 0.25, 0.5]) / c.fl_scale[2]
    out = calls.step(c, st, ref, F, F, np.zeros((3, 6)), DT)
    np.testing.assert_allclose(out["fl_inputs"][:, 2], [-0.5, 0.25, 0.5], atol=1e-12)
    np.testing.assert_allclose(
        out["attitude_des"][:, 1], c.theta_max * fl(np.zeros(3), out["fl_inputs"][:, 2]),
        atol=1e-15,
    )  # fmt: skip
    np.testing.assert_allclose(out["attitude_des"][[0, 2], 1], c.theta_max * np.array([-0.5, 0.5]))


def test_feedforward_thrust_law_hover(paper_model: AssemblyModel) -> None:
    """At rest with F^d = F (no error) the feedforward law gives m_i g + F_iz^d per drone;
    the paper's law gives (m_i + m_o/n) (g + k_pz (F_iz^d - m_o g / n))."""
    st, ref = _at_rest()
    F = np.zeros((3, 6))
    F[:, 2] = [0.5, 0.7, 0.8]
    ff = _bank(paper_model, thrust_law="feedforward")
    out = calls.step(ff, st, ref, F, F, np.zeros((3, 6)), DT)
    np.testing.assert_allclose(out["collective"], ff.m_i * 9.81 + F[:, 2], rtol=1e-14)
    np.testing.assert_allclose(out["collective"], 1.0 * 9.81 + F[:, 2], rtol=1e-14)
    paper = _bank(paper_model)
    out = calls.step(paper, st, ref, F, F, np.zeros((3, 6)), DT)
    m_o = paper_model.geometry.payload_mass
    expected = (1.0 + m_o / 3) * (9.81 + paper.kpz * (F[:, 2] - m_o * 9.81 / 3))
    np.testing.assert_allclose(out["collective"], expected, rtol=1e-14)


def _tilted_state() -> ObjectState:
    q = np.array([0.0, 0.0, 0.0, 0.08, -0.12, 0.03, 1.0])
    q[3:] /= np.linalg.norm(q[3:])
    return object_state(q, np.zeros(6), 0.0)


def test_a_level_drones_fl_inputs_ignore_its_demand_along_the_thrust_axis(
    paper_model: AssemblyModel,
) -> None:
    """With ``fl_inputs: feedback``, tilted, a demand along the thrust axis R e_z (the
    collective's) leaves the FL inputs as they are: a drone carrying far more than its share (a
    lost drone's neighbour) reads no tilt demand from it. The collective does change. With
    ``demand`` (the paper's world-axes reading) it reads sin(tilt) of it as lateral demand."""
    st = _tilted_state()
    _, ref = _at_rest()
    axis = st.R_world_body[:, 2]
    for law in ("paper", "feedforward"):
        c = _bank(paper_model, thrust_law=law, fl_inputs="feedback")
        rng = np.random.default_rng(1)
        F = rng.normal(scale=0.3, size=(3, 6))
        heavy = F.copy()
        heavy[:, :3] += np.outer([10.0, -7.0, 3.0], axis)
        base = calls.step(c, st, ref, F, F, np.zeros((3, 6)), DT)
        more = calls.step(c, st, ref, heavy, heavy, np.zeros((3, 6)), DT)
        np.testing.assert_allclose(more["fl_inputs"], base["fl_inputs"], atol=1e-12)
        assert np.all(np.abs(more["collective"] - base["collective"]) > 1.0)
        paper = _bank(paper_model, thrust_law=law)
        small = 0.05 * F  # small demands: the FL inputs stay inside +-1 (unclipped)
        extra = small.copy()
        extra[:, :3] += np.outer([0.5, -0.4, 0.3], axis)
        base = calls.step(paper, st, ref, small, small, np.zeros((3, 6)), DT)
        more = calls.step(paper, st, ref, extra, extra, np.zeros((3, 6)), DT)
        leak = (extra - small)[:, :2] * paper.fl_scale[:2]
        assert np.abs(more["fl_inputs"]).max() < 1.0
        np.testing.assert_allclose(
            more["fl_inputs"][:, :2] - base["fl_inputs"][:, :2], leak, atol=1e-12
        )


def test_feedforward_passes_the_planned_roll_and_pitch_torques_one_to_one(
    paper_model: AssemblyModel,
) -> None:
    """With ``fl_inputs: feedback`` a planned contact torque (world axes) adds its body-axes
    roll and pitch components to each drone's torque at any attitude, and leaves the FL inputs
    alone; with ``demand`` it goes through the FL (the tilt commands change)."""
    st = _tilted_state()
    _, ref = _at_rest()
    R = st.R_world_body
    rng = np.random.default_rng(2)
    F = rng.normal(scale=0.3, size=(3, 6))
    F[:, 2] += 30.0  # the collective keeps every rotor inside the bounds below
    planned = F.copy()
    planned[:, 3:5] += rng.normal(scale=0.2, size=(3, 2))  # roll and pitch (yaw: u_tau_psi)
    for mode in ("feedback", "demand"):
        cfg = dataclasses.replace(ControllerConfig(), thrust_law="feedforward", fl_inputs=mode)
        c = DroneControllers(paper_model.geometry, cfg, paper_rule_base(), 0.0, 1e3, 0.016)
        base = calls.step(c, st, ref, F, F, np.zeros((3, 6)), DT)
        more = calls.step(c, st, ref, planned, planned, np.zeros((3, 6)), DT)
        if mode == "demand":
            assert np.abs(more["attitude_des"] - base["attitude_des"]).max() > 1e-3
            continue
        np.testing.assert_allclose(more["fl_inputs"], base["fl_inputs"], atol=1e-12)
        A = np.stack([control_wrench_matrix(d, 0.016) for d in paper_model.geometry.drones])
        # the torque each drone's rotors make, sensor axes, back into body axes
        torque_s = np.einsum("nij,nj->ni", A, more["thrust"] - base["thrust"])[:, 1:]
        torque_b = np.einsum("nij,nj->ni", c.R_body_sensor, torque_s)
        expected = (planned[:, 3:] - F[:, 3:]) @ R  # body axes
        np.testing.assert_allclose(torque_b[:, :2], expected[:, :2], atol=1e-9)
        np.testing.assert_allclose(torque_b[:, 2], 0.0, atol=1e-9)


def test_mixer_inverts_the_rotor_map(paper_model: AssemblyModel) -> None:
    d = paper_model.geometry.drones[0]
    A, M = control_wrench_matrix(d, 0.016), mixer_matrix(d, 0.016)
    np.testing.assert_allclose(A @ M, np.eye(4), atol=1e-12)
    # paper eq. 12: tau_x = L (f2 - f4), tau_y = L (f3 - f1), tau_z ~ t1 - t2 + t3 - t4
    t = np.array([1.0, 2.0, 3.0, 4.0])
    w = A @ t
    np.testing.assert_allclose(w, [10.0, 0.12 * (2 - 4), 0.12 * (3 - 1), 0.016 * (1 - 2 + 3 - 4)])


def test_ft_filter_is_first_order_and_per_drone(paper_model: AssemblyModel) -> None:
    c = _bank(paper_model, ft_filter_time_constant=0.05)
    mem = calls.DroneState(3)
    zeros = np.zeros((3, 6))
    calls.readings(c, mem, zeros, zeros, DT)  # the first reading initialises the state
    step = np.zeros((3, 6))
    step[1, 2] = 1.0  # only drone 2's sensor steps
    for _ in range(50):  # one time constant
        filtered, held, n_held = calls.readings(c, mem, zeros, step, DT)
    np.testing.assert_allclose(filtered[1, 2], 1 - np.exp(-1.0), rtol=1e-9)
    assert np.count_nonzero(filtered) == 1
    assert n_held == 0 and not held.any()


def test_keep_collective_first_keeps_the_collective_and_shrinks_the_torques_just_enough(
    paper_model: AssemblyModel,
) -> None:
    """``controller.saturation: keep_collective``: checked through the rotor map A (A M = I).

    Inside the box the commands are untouched; outside it, A t gives back the demanded
    collective and the demanded torques times one scale s in [0, 1), and s is the largest that
    fits (a rotor lands on its bound); rotors the collective alone puts outside are left as
    they are for the clip.
    """
    from ct_pin.control.drone import keep_collective_first

    d = paper_model.geometry.drones[0]
    A, M = control_wrench_matrix(d, 0.016), mixer_matrix(d, 0.016)
    rng = np.random.default_rng(7)
    lo, hi = np.array([0.0, 0.3, 0.0, 0.2]), np.array([5.0, 4.5, 5.0, 4.8])
    kinds = {"inside": 0, "shrunk": 0, "collective outside": 0}
    for _ in range(400):
        wc = np.r_[rng.uniform(0.0, 22.0), rng.normal(scale=[0.5, 0.5, 0.05])]
        t0 = M @ wc
        t = t0.copy()
        s = keep_collective_first(M, wc[0], lo, hi, t)
        c = M[:, 0] * wc[0]
        if np.all((t0 >= lo) & (t0 <= hi)):
            kinds["inside"] += 1
            assert s == 1.0 and np.array_equal(t, t0)
            continue
        assert 0.0 <= s <= 1.0
        w = A @ t
        np.testing.assert_allclose(w[0], wc[0], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(w[1:], s * wc[1:], rtol=1e-9, atol=1e-12)
        fits = (c >= lo) & (c <= hi)
        outside = (t0 < lo) | (t0 > hi)
        assert s < 1.0 or not (outside & fits).any()  # s = 1 only if the collective is to blame
        if fits.all():
            kinds["shrunk"] += 1
            assert np.all(t >= lo - 1e-9) and np.all(t <= hi + 1e-9)
            if s > 0.0:  # the largest scale: some rotor sits on its bound
                assert np.min(np.minimum(t - lo, hi - t)) < 1e-9
        else:
            kinds["collective outside"] += 1
            assert np.all(t[fits] >= lo[fits] - 1e-9) and np.all(t[fits] <= hi[fits] + 1e-9)
    assert min(kinds.values()) > 20, kinds  # every branch was exercised


def test_keep_collective_changes_nothing_inside_the_bounds(paper_model: AssemblyModel) -> None:
    """Near hover (no rotor at a bound) both saturation modes agree bit for bit."""
    rng = np.random.default_rng(3)
    st, ref = _at_rest()
    F_des = rng.normal(scale=0.05, size=(3, 6))
    F_meas = F_des + rng.normal(scale=0.01, size=(3, 6))
    outs = []
    for mode in ("clip", "keep_collective"):
        c = _bank(paper_model, saturation=mode)
        mem = calls.DroneState(c.n)
        outs.append(_control(c, mem, st, ref, F_des, F_meas))
    assert not outs[0]["saturated"].any()
    assert np.array_equal(outs[0]["thrust"], outs[1]["thrust"])
