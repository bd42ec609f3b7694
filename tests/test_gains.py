"""Gains that scale with the payload (``ct_pin/control/gains.py``, ``docs/controller.md``).

- ``gain_scaling: none`` and ``configs/paper_triangle.yaml`` keep the written gains.
- The rule scales each gain exactly as stated, with the assembly inertia checked against
  Pinocchio's composite rigid-body inertia of URDFs written at both masses.
- The property the rule is built for, checked with the numpy oracle of the drone controllers
  (``tests/oracles/stages.py``, exact Mamdani inference): when every wrench scales with the
  payload mass, every FL input and tilt command and the eq. 26 acceleration stay the same.
- A short flight: a 2 kg payload on the paper's triangle flies with the tuned preset's gains
  scaled, and tips over with them as written.
- The FL's output range (issue 14 item 5): the centroid bounds it at 5/6 of its universe.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.cli.main import main
from ct_pin.config.scenario import ControllerConfig, Gains, load_scenario, replace_field
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import FuzzySurface, mamdani_exact, paper_rule_base
from ct_pin.control.gains import (
    ControllerGains,
    assembly_inertia_cg,
    assembly_inertia_into,
    controller_gains,
    drone_bodies,
    payload_scales,
)
from ct_pin.control.reference import Reference
from ct_pin.errors import ConfigError
from ct_pin.io import read_yaml
from ct_pin.jit import njit
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.shapes import write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import object_state
from ct_pin.sim.loop import Simulation
from ct_pin.sim.run import run
from ct_pin.spatial import skew
from tests.conftest import CONFIGS, ROOT
from tests.oracles.stages import OracleDrones

TRIANGLE = {"preset": "triangle", "sides": [0.54, 0.41, 0.35]}  # the paper's outline


def _cfg(**kw: object) -> ControllerConfig:
    return dataclasses.replace(ControllerConfig(), **kw)


def _controllers(geo: AssemblyGeometry, cfg: ControllerConfig) -> DroneControllers:
    return DroneControllers(geo, cfg, paper_rule_base(), 0.0, 8.0, 0.016)


def _believed(geo: AssemblyGeometry, mass: float) -> AssemblyGeometry:
    return dataclasses.replace(geo, payload_mass=mass, _cache={})


# ------------------------------------------------------------------ none: the written gains
def test_none_leaves_every_gain_as_written(paper_model: AssemblyModel) -> None:
    """The default (none) ignores the believed mass: gains and scales are the config's."""
    cfg = _cfg(gains=dataclasses.replace(Gains(), K=(0.3, 0.2, 0.1, 0.01, 0.02, 0.03)))
    assert cfg.gain_scaling == "none"
    for mass in (0.2, 2.5):
        c = _controllers(_believed(paper_model.geometry, mass), cfg)
        for name in ("K", "Omega", "Psi"):
            assert np.array_equal(getattr(c, name), getattr(cfg.gains, name))
        assert c.kpz == cfg.gains.kpz
        assert np.array_equal(c.kp_att, cfg.attitude.kp)
        assert np.array_equal(c.kd_att, cfg.attitude.kd)
        # the automatic FL scales, from their definitions (docs/design.md section 4.4)
        theta_max = np.deg2rad(cfg.fuzzy.theta_max_deg)
        assert c.force_scale == (mass / 3) * 9.81 * theta_max
        assert np.array_equal(c.torque_scale, np.array(cfg.attitude.kp[:2]) * theta_max)
    written, own = controller_gains(cfg, paper_model.geometry), ControllerGains.from_config(cfg)
    for f in dataclasses.fields(ControllerGains):
        assert np.array_equal(getattr(written, f.name), getattr(own, f.name)), f.name


def test_paper_triangle_keeps_the_papers_numbers() -> None:
    """configs/paper_triangle.yaml: the paper's gains (section 6) reach the kernels unchanged."""
    path = CONFIGS / "paper_triangle.yaml"
    raw = read_yaml(path)["controller"]["gains"]
    sc = load_scenario(path)
    assert sc.controller.gain_scaling == "none"
    sim = Simulation(sc)
    c, p = sim.controllers, sim.reference.params
    for name in ("K", "Omega", "Psi"):
        assert np.array_equal(getattr(c, name), raw[name])
        assert np.array_equal(getattr(c, name), getattr(Gains(), name))  # the paper's defaults
    assert c.kpz == raw["kpz"] == Gains().kpz
    for k, name in enumerate(("kp", "kd", "kp_eta", "kd_eta")):
        assert np.array_equal(p[3 * k : 3 * k + 3], raw[name])
    # the kernel's gain vector is built from exactly those numbers
    K, O, P = (np.array(raw[k]) for k in ("K", "Omega", "Psi"))
    assert np.array_equal(c.gains[:18], np.concatenate([K, K * O, K * P]))


# ------------------------------------------------------------------ the rule, factor by factor
def _shape_urdf(folder: Path, mass: float, cg: tuple[float, float, float]) -> AssemblyModel:
    urdf = folder / f"tri_{mass:g}.urdf"
    write_shape({**TRIANGLE, "mass": mass, "cg": list(cg)}, urdf)
    return AssemblyModel(urdf)


def _inertia_about_cg(am: AssemblyModel) -> np.ndarray:
    """The whole assembly's rotational inertia about its CG, by Pinocchio (B axes)."""
    data = am.model.createData()
    pin.ccrba(am.model, data, pin.neutral(am.model), np.zeros(am.model.nv))
    return np.array(data.Ig.inertia)


def test_rule_scales_each_gain_exactly_as_stated(tmp_path: Path) -> None:
    """At 2.5 kg from a 0.5 kg reference (same CG, same shape): every factor as documented."""
    cg = (0.08, 0.07, 0.0)
    ref_am, am = _shape_urdf(tmp_path, 0.5, cg), _shape_urdf(tmp_path, 2.5, cg)
    rho_m = 2.5 / 0.5
    rho_J = np.diag(_inertia_about_cg(am)) / np.diag(_inertia_about_cg(ref_am))
    assert np.all(np.abs(rho_J - 1) > 1e-3)  # the inertia does change
    s = payload_scales(am.geometry, 0.5)
    assert s.mass == pytest.approx(rho_m, rel=1e-15)
    np.testing.assert_allclose(s.inertia, rho_J, rtol=1e-12)
    cfg = _cfg(gain_scaling="payload", reference_mass=0.5)
    r = ControllerGains.from_config(cfg)
    g = controller_gains(cfg, am.geometry)
    for name in ("kp", "kd", "lam"):
        assert np.array_equal(getattr(g, name), getattr(r, name))
    for name in ("K", "kp_eta", "kd_eta", "kp_att"):
        np.testing.assert_allclose(getattr(g, name), getattr(r, name) * rho_m, rtol=1e-15)
    for name in ("Omega", "Psi"):
        np.testing.assert_allclose(getattr(g, name), getattr(r, name) / rho_m, rtol=1e-15)
    assert g.kpz == pytest.approx(r.kpz / rho_m, rel=1e-15)
    np.testing.assert_allclose(g.kd_att, r.kd_att * np.sqrt(rho_m * rho_J), rtol=1e-12)
    # at the reference payload every factor is exactly 1: the written gains, bit for bit
    same = controller_gains(cfg, ref_am.geometry)
    for f in dataclasses.fields(ControllerGains):
        assert np.array_equal(getattr(same, f.name), getattr(r, f.name)), f.name


def test_attitude_damping_ratio_is_kept(tmp_path: Path) -> None:
    """The inner loop ``J x'' + n kd x' + n kp x = 0`` keeps its damping ratio, J by Pinocchio."""
    cfg = _cfg(gain_scaling="payload", reference_mass=0.3)

    def zeta(am: AssemblyModel, c: ControllerConfig) -> np.ndarray:
        d = _controllers(am.geometry, c)
        J = np.diag(_inertia_about_cg(am))
        return d.n * d.kd_att / (2 * np.sqrt(d.n * d.kp_att * J))

    centred = (0.0, 0.0, 0.0)
    light, heavy = _shape_urdf(tmp_path, 0.3, centred), _shape_urdf(tmp_path, 3.0, centred)
    np.testing.assert_allclose(zeta(heavy, cfg), zeta(light, cfg), rtol=1e-12)
    unscaled = dataclasses.replace(cfg, gain_scaling="none")
    assert np.all(np.abs(zeta(heavy, unscaled) / zeta(light, unscaled) - 1) > 1e-2)


# ------------------------------------------------------------------ what the rule is for
def _oracle_outputs(
    c: DroneControllers, F_des: np.ndarray, F_meas: np.ndarray, steps: int
) -> list[dict[str, np.ndarray]]:
    """A few steps of the numpy oracle of the drones (exact Mamdani inference)."""
    rng = np.random.default_rng(3)
    q = np.array([0.1, 0.2, 0.3, 0.02, -0.01, 0.03, 1.0])
    q[3:] /= np.linalg.norm(q[3:])
    st = object_state(q, rng.normal(scale=0.2, size=6), 1.0)
    ref = Reference(*(rng.normal(size=3) for _ in range(5)), rng.normal(scale=0.3, size=6),
                    rng.normal(size=3))  # fmt: skip
    oracle = OracleDrones(c, 1e-3)
    out = []
    for k in range(steps):
        used, _ = oracle.readings(F_des, F_meas * (1 + 0.1 * k))
        out.append(oracle.step(st, ref, F_des, used, 1e-3))
    return out


def test_fl_inputs_and_commands_invariant_when_wrenches_scale_with_the_mass() -> None:
    """Every demand x rho_m (eq. 20 and the CG moment are proportional to m_o): the FL inputs,
    the tilt commands and eq. 26's acceleration are those of the reference payload."""
    am = AssemblyModel(ROOT / "urdf" / "rectangle_4.urdf")
    m_ref = am.geometry.payload_mass
    cfg = _cfg(gain_scaling="payload", reference_mass=m_ref)
    rng = np.random.default_rng(7)
    n = am.n
    # a demand near hover: each drone's weight share plus a CG moment and some acceleration
    F_des = np.zeros((n, 6))
    F_des[:, 2] = m_ref * 9.81 / n
    F_des += rng.normal(scale=0.05, size=(n, 6))
    F_meas = F_des + rng.normal(scale=0.02, size=(n, 6))
    base = _oracle_outputs(_controllers(am.geometry, cfg), F_des, F_meas, 3)
    for rho in (0.6, 5.0):
        heavy = _believed(am.geometry, m_ref * rho)
        scaled = _oracle_outputs(_controllers(heavy, cfg), rho * F_des, rho * F_meas, 3)
        for b, s in zip(base, scaled, strict=True):
            np.testing.assert_allclose(s["u"], rho * b["u"], rtol=1e-12, atol=1e-12)
            for key in ("fl_inputs", "attitude_des", "rddot_z_des"):
                np.testing.assert_allclose(s[key], b[key], rtol=0, atol=1e-12)
        unscaled = _controllers(heavy, dataclasses.replace(cfg, gain_scaling="none"))
        other = _oracle_outputs(unscaled, rho * F_des, rho * F_meas, 1)[0]
        assert np.max(np.abs(other["fl_inputs"] - base[0]["fl_inputs"])) > 1e-3


def test_heavy_payload_flies_with_scaling_and_tips_over_without(tmp_path: Path) -> None:
    """2 kg (ten times the paper's) on the paper's triangle, its CG at the paper's offset, with
    the tuned preset's gains (written for 0.2 kg), pinv, 16 s."""
    am = _shape_urdf(tmp_path, 2.0, (0.08, 0.07, 0.0))
    sc = load_scenario(CONFIGS / "paper_triangle_tuned.yaml")
    assert sc.controller.gain_scaling == "payload" and sc.controller.reference_mass == 0.2
    sc = replace_field(replace_field(sc, "urdf", str(tmp_path / "tri_2.urdf")), "duration", 16.0)
    assert am.geometry.payload_mass == 2.0
    scaled = run(sc).summary
    assert scaled["exit_status"] == "completed"
    assert scaled["final_position_error_m"] < 0.05
    assert scaled["saturated_fraction"] == 0.0
    written = run(replace_field(sc, "controller.gain_scaling", "none")).summary
    assert written["exit_status"].startswith("diverged")


# ------------------------------------------------------------------ configuration
def test_payload_scaling_needs_a_reference_mass(capsys: pytest.CaptureFixture[str]) -> None:
    sc = load_scenario(CONFIGS / "paper_triangle.yaml")
    with pytest.raises(ConfigError, match=r"controller\.reference_mass.*payload mass"):
        replace_field(sc, "controller.gain_scaling", "payload")
    path = str(CONFIGS / "paper_triangle.yaml")
    assert main(["run", path, "--set", "controller.gain_scaling=payload", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.reference_mass" in err[0]


# ------------------------------------------------------------------ FL output range (item 5)
def test_fl_output_tops_out_at_five_sixths_of_its_universe() -> None:
    """Table 1's shoulders cut at the universe edge: the largest output is the centroid of the
    PL set's part inside [-1, 1], a right triangle on [0.5, 1], (0.5 + 1 + 1) / 3 = 5/6; so
    theta_max = 15 deg gives at most 12.5 deg (docs/fuzzy.md)."""
    rb = paper_rule_base()
    x = np.linspace(-1.0, 1.0, 81)
    out = mamdani_exact(rb, x[None, :], x[:, None])
    assert out.max() == pytest.approx(5 / 6, abs=1e-12)
    assert out.min() == pytest.approx(-5 / 6, abs=1e-12)
    assert float(mamdani_exact(rb, 1.0, 0.0)) == pytest.approx(5 / 6, abs=1e-12)
    surface = FuzzySurface(rb, n_grid=41)
    assert np.max(np.abs(surface.values)) == pytest.approx(5 / 6, abs=1e-12)
    assert np.degrees(np.radians(15.0) * out.max()) == pytest.approx(12.5, abs=1e-9)


def test_assembly_inertia_equals_the_per_body_sum_and_pinocchio(tmp_path: Path) -> None:
    """``assembly_inertia_cg`` (the bodies stacked) equals the per-body parallel-axis sum it
    replaced to 1e-12 and Pinocchio's inertia about the CG (ccrba) to 1e-12."""
    am = _shape_urdf(tmp_path, 0.7, (0.08, 0.07, 0.01))
    geo = am.geometry
    m_o, c, I_o = geo.payload_mass, geo.p_body_cg, geo.payload_inertia_cg
    bodies = [(m_o, c, I_o)] + [
        (d.mass, d.p_body_sensor + d.R_body_sensor @ d.p_sensor_com,
         d.R_body_sensor @ d.inertia_sensor_com @ d.R_body_sensor.T)
        for d in geo.drones
    ]  # fmt: skip
    total = sum(m for m, _, _ in bodies)
    cg = sum(m * p for m, p, _ in bodies) / total
    J_loop = np.zeros((3, 3))
    for m, p, Ic in bodies:
        r_hat = skew(p - cg)
        J_loop += Ic - m * r_hat @ r_hat
    J = assembly_inertia_cg(m_o, c, I_o, geo)
    scale = np.abs(J_loop).max()
    np.testing.assert_allclose(J, J_loop, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(J, _inertia_about_cg(am), rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(assembly_inertia_cg(m_o, c, I_o, geo, drone_bodies(geo)), J)
    # plain Python (the constructors') and compiled (estimation's feedback) agree to the bit
    compiled = njit(
        lambda m, c, I, md, cd, Id, out: assembly_inertia_into(m, c, I, md, cd, Id, out)
    )
    J_compiled = np.empty((3, 3))
    compiled(m_o, np.array(c), np.array(I_o), *drone_bodies(geo), J_compiled)
    np.testing.assert_array_equal(J_compiled, J)
