"""A payload with a moving mass (issue 18 item 4): the 7-DoF plant, its laws, its loader, its log.

The assembly is ``urdf/moving_mass_triangle.urdf`` (a 0.1 kg mass on the prismatic joint
``payload_rail``). Expected values come from the URDF's own numbers (read here with ElementTree)
and closed forms, never from a previous run.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.errors import ConfigError, UrdfError
from ct_pin.model.urdf import RAIL_JOINT, AssemblyModel
from ct_pin.plant.dynamics import RotorParams
from ct_pin.plant.rail import RailMotion, RailPlant
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation
from ct_pin.sim.run import run

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "urdf" / "moving_mass_triangle.urdf"
G = 9.81


def _text_with_absolute_meshes() -> str:
    """The URDF's text with its relative mesh paths made absolute (to write it elsewhere)."""
    return URDF.read_text().replace('filename="meshes/', f'filename="{URDF.parent}/meshes/')


def _write(tmp_path: Path, text: str, name: str = "a.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _rigid_twin(tmp_path: Path) -> Path:
    """The same assembly with the rail joint fixed (a rigid payload link, nv == 6)."""
    text = _text_with_absolute_meshes().replace('type="prismatic"', 'type="fixed"')
    return _write(tmp_path, text, "rigid.urdf")


def _scenario(urdf: Path, **rail: object) -> Scenario:
    sc = load_scenario(ROOT / "configs" / "paper_triangle_tuned.yaml")
    sc = replace_field(sc, "urdf", str(urdf))
    sc = replace_field(sc, "duration", 1.0)
    sc = replace_field(sc, "rates.log_hz", 1000.0)
    for key, value in sorted(rail.items(), key=lambda kv: kv[0] == "motion"):  # motion last
        sc = replace_field(sc, f"payload.rail.{key}", value)
    return sc


# ---------------------------------------------------------------------------- the loader
def test_loader_builds_the_rigid_model_and_the_seven_dof_one() -> None:
    am = AssemblyModel(URDF)
    assert am.model.nv == 6
    assert am.rail is not None and am.rail.model.nv == 7
    # the controllers' belief: the payload with the mass where the file places it (s = 0)
    np.testing.assert_allclose(am.geometry.p_body_cg, am.rail.payload_cg(0.0), atol=1e-12)
    assert am.geometry.payload_mass == pytest.approx(am.rail.payload_inertia(0.3).mass)
    assert AssemblyModel(ROOT / "urdf" / "paper_triangle.urdf").rail is None


@pytest.mark.parametrize(
    ("edit", "joint"),
    [
        (lambda s: s.replace('type="prismatic"', 'type="revolute"'), RAIL_JOINT),
        (
            lambda s: s.replace(
                '  <joint name="drone_1_mount"',
                '  <joint name="slider" type="prismatic"><parent link="payload"/>'
                '<child link="slider_mass"/><axis xyz="0 1 0"/>'
                '<limit lower="0" upper="0.1" effort="1" velocity="1"/></joint>\n'
                '  <link name="slider_mass"><inertial><mass value="0.05"/>'
                '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5"/></inertial></link>\n'
                '  <joint name="drone_1_mount"',
            ),
            "slider",
        ),
    ],
    ids=["revolute rail", "two prismatic joints"],
)
def test_loader_refuses_other_movable_joints(tmp_path: Path, edit: object, joint: str) -> None:
    assert callable(edit)
    path = _write(tmp_path, edit(_text_with_absolute_meshes()))
    with pytest.raises(UrdfError) as err:
        AssemblyModel(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert f"joint '{joint}'" in msg and "prismatic" in msg and RAIL_JOINT in msg


def test_a_rail_motion_needs_a_rail_and_stays_within_its_limits(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"payload\.rail\.motion"):
        Simulation(_scenario(_rigid_twin(tmp_path), motion="ramp", distance=0.1))
    am = AssemblyModel(URDF)
    assert am.rail is not None
    beyond = am.rail.upper + 0.01
    with pytest.raises(ConfigError, match=r"payload\.rail\.distance"):
        Simulation(_scenario(URDF, motion="ramp", distance=beyond), am)


# ---------------------------------------------------------------------------- the plant
def test_a_locked_rail_flies_as_the_rigid_assembly(tmp_path: Path) -> None:
    """Rail locked (no motion): the 7-DoF plant follows the rigid 6-DoF plant's trajectory."""
    rigid = Simulation(_scenario(_rigid_twin(tmp_path)))
    moving = Simulation(_scenario(URDF))
    assert isinstance(moving.plant, RailPlant) and not isinstance(rigid.plant, RailPlant)
    start = rigid.plant.q.copy()
    for _ in range(1500):
        assert rigid.step() == 0 and moving.step() == 0
    assert np.linalg.norm(rigid.plant.q[:3] - start[:3]) > 1e-3  # it flew
    np.testing.assert_allclose(moving.plant.q, rigid.plant.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(moving.plant.v, rigid.plant.v, rtol=0, atol=1e-9)
    assert abs(moving.plant.rail_q) < 1e-12


@pytest.mark.parametrize(
    "motion",
    [RailMotion("ramp", -0.2, 0.04, 0.2, start=0.1), RailMotion("sine", 0.05, period=0.4)],
    ids=["ramp", "sine"],
)
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_internal_forces_do_not_move_the_composite_cg(motion: RailMotion, integrator: str) -> None:
    """Rotors off, gravity only, the mass moving: the assembly's CG falls at g (a parabola) and
    its angular momentum about the CG stays what it was."""
    am = AssemblyModel(URDF)
    dt = 1e-3
    plant = RailPlant(am, RotorParams(), dt, integrator, motion=motion)
    R0 = pin.rpy.rpyToMatrix(0.2, -0.1, 0.4)
    plant.set_state(pin.SE3ToXYZQUAT(pin.SE3(R0, np.array([0.3, -0.2, 1.0]))),
                    np.array([0.1, -0.2, 0.3, 0.4, -0.3, 0.6]))  # fmt: skip
    plant.apply_command(np.zeros((am.n, 4)))
    model = plant.full
    data = model.createData()
    total = sum(Y.mass for Y in model.inertias)

    def centroidal() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = pin.computeCentroidalMomentum(model, data, plant.q_full, plant.v_full)
        return data.com[0].copy(), h.linear.copy() / total, h.angular.copy()

    c0, vc0, L0 = centroidal()
    s_min = s_max = 0.0
    for _ in range(1000):
        plant.integrate()
        s_min, s_max = min(s_min, plant.rail_q), max(s_max, plant.rail_q)
    t = plant.t
    c, vc, L = centroidal()
    g = np.array([0.0, 0.0, -G])
    if integrator == "rk4":
        np.testing.assert_allclose(c, c0 + vc0 * t + 0.5 * g * t * t, rtol=0, atol=1e-8)
        np.testing.assert_allclose(vc, vc0 + g * t, rtol=0, atol=1e-8)
        np.testing.assert_allclose(L, L0, rtol=0, atol=1e-8)
    else:  # first order, in the body's local axes: errors of order g h t (5e-3 here), not 0
        np.testing.assert_allclose(c, c0 + vc0 * t + 0.5 * g * t * t, rtol=0, atol=G * dt * t)
        np.testing.assert_allclose(vc, vc0 + g * t, rtol=0, atol=G * dt * t)
    # the mass moved as prescribed, and far enough for the check to mean something
    assert s_max - s_min > 0.02
    s_d, sd_d, _ = motion.at(t)
    tol = 1e-6 if integrator == "rk4" else 1e-3  # m; the ramp's acceleration steps cost RK4's
    assert plant.rail_q == pytest.approx(s_d, abs=tol)
    assert plant.rail_v == pytest.approx(sd_d, abs=10 * tol)


def test_ramp_profile_is_its_closed_form() -> None:
    m = RailMotion("ramp", -0.2, 0.04, 0.2, start=1.0)
    ta = 0.04 / 0.2
    assert m.end == pytest.approx(1.0 + 0.2 / 0.04 + ta)
    assert m.at(1.0 + ta / 2) == pytest.approx((-0.5 * 0.2 * (ta / 2) ** 2, -0.2 * ta / 2, -0.2))
    assert m.at(3.0)[:2] == pytest.approx((-(0.5 * 0.2 * ta**2 + 0.04 * (2.0 - ta)), -0.04))
    assert m.at(m.end + 1.0) == (-0.2, -0.0, -0.0)
    sine = RailMotion("sine", 0.06, period=2.0)
    assert sine.at(1.0)[0] == pytest.approx(0.06) and sine.span == (0.0, 0.06)


# ---------------------------------------------------------------------------- the log
def test_the_logged_true_cg_is_the_closed_form() -> None:
    """``cg_true`` = (m_r c_r + m_m p_m(s)) / (m_r + m_m), from the URDF's numbers and the
    logged rail position; the rail position is the prescription's; the F/T logs are filled."""
    res = run(_scenario(URDF, motion="ramp", distance=-0.2, speed=0.4, acceleration=2.0))
    log = res.log
    assert res.summary["exit_status"] == "completed"
    root = ET.parse(URDF).getroot()

    def inertial(link: str) -> tuple[float, np.ndarray]:
        el = root.find(f"link[@name='{link}']/inertial")
        assert el is not None
        mass = float(el.find("mass").get("value"))  # type: ignore[union-attr]
        o = el.find("origin")
        xyz = np.array([float(x) for x in (o.get("xyz") if o is not None else "0 0 0").split()])
        return mass, xyz

    joint = root.find(f"joint[@name='{RAIL_JOINT}']")
    assert joint is not None
    origin = np.array([float(x) for x in joint.find("origin").get("xyz").split()])  # type: ignore[union-attr]
    axis = np.array([float(x) for x in joint.find("axis").get("xyz").split()])  # type: ignore[union-attr]
    m_r, c_r = inertial("payload")
    m_m, c_m = inertial(joint.find("child").get("link"))  # type: ignore[union-attr]
    s = log["rail_position"]
    p_m = origin + c_m + s[:, None] * axis / np.linalg.norm(axis)
    expected = (m_r * c_r + m_m * p_m) / (m_r + m_m)
    np.testing.assert_allclose(log["cg_true"], expected, rtol=0, atol=1e-12)
    motion = RailMotion("ramp", -0.2, 0.4, 2.0)
    # RKMK4 meets the ramp's acceleration steps (at 0, 0.2, 0.5 and 0.7 s) to ~1e-6 m
    np.testing.assert_allclose(s, [motion.at(t)[0] for t in log["t"]], rtol=0, atol=1e-5)
    assert s.min() == pytest.approx(-0.2, abs=1e-5)  # the mass went all the way
    assert np.all(np.isfinite(log["ft_true"])) and np.all(np.isfinite(log["ft_meas"]))
    meta = log["_meta"].tobytes().decode()
    assert '"rail_position"' in meta and '"cg_true"' in meta
    assert math.isfinite(res.summary["final_position_error_m"])


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_a_freely_sliding_mass_keeps_momentum_and_energy(integrator: str) -> None:
    """Gravity off, rotors off, the mass free on its rail (no force in the joint) while the
    assembly tumbles: the centroidal linear and angular momentum and the kinetic energy stay
    what they were (RKMK4 to round-off; semi-implicit Euler, first order, to 5e-3)."""
    am = AssemblyModel(URDF)
    dt = 1e-3
    plant = RailPlant(am, RotorParams(), dt, integrator, motion=RailMotion("free"))
    plant.full.gravity = pin.Motion.Zero()
    R0 = pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    plant.set_state(pin.SE3ToXYZQUAT(pin.SE3(R0, np.array([0.1, 0.2, 1.0]))),
                    np.array([0.2, -0.1, 0.3, 0.8, -0.6, 1.5]))  # fmt: skip
    lo, hi = am.rail.lower, am.rail.upper
    plant.rail_q, plant.rail_v = lo + 0.5 * (hi - lo), 0.05
    plant.apply_command(np.zeros((am.n, 4)))
    model = plant.full
    data = model.createData()

    def invariants() -> tuple[np.ndarray, np.ndarray, float]:
        h = pin.computeCentroidalMomentum(model, data, plant.q_full, plant.v_full)
        energy = pin.computeKineticEnergy(model, data, plant.q_full, plant.v_full)
        return h.linear.copy(), h.angular.copy(), float(energy)

    p0, L0, E0 = invariants()
    s = [plant.rail_q]
    for _ in range(1000):
        plant.integrate()
        s.append(plant.rail_q)
    p, L, E = invariants()
    assert lo < min(s) and max(s) < hi  # stayed on the rail: no end stop was needed
    assert max(s) - min(s) > 0.01  # and slid, driven by the tumbling alone
    tol = 1e-9 if integrator == "rk4" else 5e-3  # RK4: errors of 1e-11 measured; Euler: 1e-3
    np.testing.assert_allclose(p, p0, rtol=0, atol=tol * max(1.0, np.linalg.norm(p0)))
    np.testing.assert_allclose(L, L0, rtol=0, atol=tol * max(1.0, np.linalg.norm(L0)))
    assert E == pytest.approx(E0, rel=tol)


# ---------------------------------------------------------------------------- a moving belief
#: Table 1's dead zone in the normalised force input: row Z maps force NM (peak -0.5) to Z, so
#: force inputs in [-0.5, 0] give no tilt (configs/fuzzy/odd_symmetric.yaml, docs/fuzzy.md).
DEAD_ZONE_INPUT = 0.5


def _hover_with_a_moving_belief(rules: str | None) -> tuple[float, float, float]:
    """``moving_mass.yaml`` as a hover at its start while the mass moves and the drones'
    estimates are fed back (the belief's CG moves 10 cm in -x from t = 0.5 s to 5.7 s).

    ``rules``: the rule base (None: the scenario's). Returns, after 14 s: the integrated
    reference velocity's x (m/s), the distance from the goal (m), and the width of Table 1's
    dead zone as a velocity error, ``0.5 f_s / K_f`` (m/s, eq. 24 and the FL's force scale).
    """
    sc = load_scenario(ROOT / "configs" / "estimation" / "moving_mass.yaml")
    sc = replace_field(sc, "trajectory.waypoints", ())
    sc = replace_field(sc, "goal.position", sc.initial_state.position)
    sc = replace_field(sc, "goal.yaw", 0.0)
    sc = replace_field(sc, "payload.rail.start", 0.5)
    if rules is not None:
        sc = replace_field(sc, "controller.fuzzy.rules", rules)
    sim = Simulation(sc)
    for _ in range(14_000):
        assert sim.step() == 0
    assert sim.estimation is not None and sim.estimation.feedbacks > 0  # the belief moved
    _, cg, _ = sim.estimation.estimates()
    assert np.all(np.abs(cg[:, 0] - sim.views[Seg.OBJ_CG][0]) < 2e-3)  # and is fed back
    assert sim.am.rail is not None
    moved = sim.am.rail.payload_cg(sim.plant.rail_q)[0] - sim.am.rail.payload_cg(0.0)[0]
    assert moved == pytest.approx(-0.1, abs=1e-6)  # the true CG moved 10 cm in -x
    c = sim.controllers
    width = DEAD_ZONE_INPUT * c.force_scale / c.K[0]
    distance = float(np.linalg.norm(sim.plant.q[:3] - np.array(sc.goal.position)))
    return float(sim.views[Seg.REF_VEL][0]), distance, width


def test_a_belief_moving_in_a_hover_does_not_wind_up_the_reference_velocity() -> None:
    """The wind-up of docs/estimation.md, "Moving CG": the believed CG moving 10 cm flips the
    sign of each drone's pitch-torque demand, and under Table 1 the FL's operating point then
    has to cross the dead zone: the integral reference velocity winds across its whole width
    (0.86 m/s), an excursion of 0.28 m, and stays there at rest. The scenario's odd-symmetric
    rule base has no dead zone: at rest the reference velocity stays a small fraction of it.
    """
    vx, distance, width = _hover_with_a_moving_belief(None)
    assert abs(vx) < 0.1 * width
    assert distance < 0.01
    vx_table1, _, _ = _hover_with_a_moving_belief("paper")
    assert vx_table1 < -0.9 * width  # the check catches the wind-up it is about


def test_a_run_whose_state_turns_non_finite_still_reports_the_mass_where_it_was() -> None:
    """A moving-mass run with estimation whose state turns non-finite mid-flight (its velocity
    poisoned from a step callback) ends ``diverged`` with its summary, not an exception: the
    estimation report's true CG is the mass's last finite position."""
    sc = load_scenario(ROOT / "configs" / "estimation" / "moving_mass.yaml")
    sc = replace_field(replace_field(sc, "duration", 1.0), "payload.rail.start", 0.0)
    seen: list[float] = []

    def poison(sim: Simulation, _record: object) -> None:
        seen.append(sim.plant.rail_q)  # type: ignore[attr-defined]
        if len(seen) == 500:
            sim.plant.v[:] = np.nan

    res = run(sc, on_step=poison)
    assert res.summary["exit_status"].startswith("diverged")
    est = res.summary["estimation"]
    rail = AssemblyModel(URDF).rail
    assert rail is not None
    last = [s for s in seen if math.isfinite(s)][-1]
    assert last < -0.005  # the mass was moving
    np.testing.assert_allclose(est["true_cg_m"], rail.payload_cg(last), rtol=0, atol=1e-12)


def test_each_drone_on_its_own_estimate_follows_the_moved_cg_with_the_residual_forgetting() -> None:
    """``moving_mass_own_belief.yaml`` (each drone on its own estimate, nothing communicated)
    flown 40 s, the CG moved 10 cm from 12 to 17.2 s: with the forgetting scaled by the
    residual every drone's CG estimate ends within 1 cm of the moved CG and the drones within
    6 mm of each other; with the same forgetting at a constant rate (``forgetting_residual:
    0``) the drones' estimates part (docs/estimation.md, "Moving CG": 0.26 m at 40 s)."""
    sc = load_scenario(ROOT / "configs" / "estimation" / "moving_mass_own_belief.yaml")
    assert sc.estimation.per_drone_belief and sc.estimation.forgetting_residual > 0.0
    spreads = []
    for residual in (sc.estimation.forgetting_residual, 0.0):
        flown = replace_field(replace_field(sc, "duration", 40.0), "rates.log_hz", 10.0)
        res = run(replace_field(flown, "estimation.forgetting_residual", residual))
        assert res.summary["exit_status"] == "completed"
        cg, truth = res.log["estimate_cg"][-1, :, :2], res.log["cg_true"][-1, :2]
        if residual:
            assert float(np.max(np.linalg.norm(cg - truth, axis=1))) < 0.01
        spreads.append(float(np.max(np.ptp(cg, axis=0))))
    assert spreads[0] < 0.006 and spreads[1] > 0.05
