"""Attitude torques as a couple across the payload (``controller.attitude_torque: couple``).

A drone rigidly mounted on a payload turns the whole assembly; with ``couple`` each drone makes
its attitude PD's roll and pitch torques beyond the planned contact torques as its part of a
couple of collective changes across the payload (``ct_pin.model.mixer.couple_distribution``),
instead of thrust differences across its own arms (docs/controller.md, "Attitude torque as a
couple"). The checks: the distribution is a pure couple, computed against the plant's own
rotor wrenches (built from Pinocchio's frames, not the function's arithmetic); when every drone
asks the same torque, the payload receives the same wrench either way; and on a heavy, offset
plate whose rotors bind, the preset for any payload (``configs/any_payload/rectangle_4.yaml``)
flies with ``couple`` and leaves the tracking envelope with ``own``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from ct_pin.config.scenario import ControllerConfig, load_scenario, replace_field
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import paper_rule_base
from ct_pin.control.reference import Reference
from ct_pin.model.mixer import couple_distribution, mixer_matrix
from ct_pin.model.shapes import write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.sensors import FtNoise, FtSensors
from ct_pin.signals import object_state
from ct_pin.sim.run import run
from tests import stage_calls as calls
from tests.conftest import CONFIGS

ROOT = CONFIGS.parent
DRAG = 0.016


def _collective_wrenches(am: AssemblyModel) -> np.ndarray:
    """Each drone's wrench at B's origin (B axes) per unit collective, (n, 6): the plant's
    rotor wrench map (``FtSensors.rotor``) times the mixer's collective column."""
    rotor = FtSensors(am, DRAG, FtNoise()).rotor  # (n, 6, 4)
    mixers = [mixer_matrix(d, DRAG) for d in am.geometry.drones]
    return np.stack([rotor[i] @ mixers[i][:, 0] for i in range(am.geometry.n)])


@pytest.mark.parametrize("urdf", ["paper_triangle.urdf", "rectangle_4.urdf", "l_shape_4.urdf"])
def test_the_distribution_is_a_pure_couple(urdf: str) -> None:
    """Every roll and pitch torque, shared out by the rows over n, gives the payload exactly that
    torque and no force (level mounts: the five rows can all be met)."""
    am = AssemblyModel(ROOT / "urdf" / urdf)
    n = am.geometry.n
    W = _collective_wrenches(am)
    E = couple_distribution(list(am.geometry.drones), DRAG)
    assert E.shape == (n, 2)
    for tau in ([1.0, 0.0], [0.0, 1.0], [0.3, -0.7]):
        collectives = E @ np.array(tau) / n
        wrench = collectives @ W
        np.testing.assert_allclose(wrench[:5], [0.0, 0.0, 0.0, *tau], atol=1e-12)
        np.testing.assert_allclose(wrench[5], 0.0, atol=1e-12)  # a quad's rotors' drag cancels


def test_a_common_torque_gives_the_payload_the_same_wrench_either_way(
    paper_model: AssemblyModel,
) -> None:
    """Tilted, at rest, every drone with the same demand (planned torques included): the sum
    of the rotor wrenches at B's origin is the same with ``own`` and ``couple``; with
    ``couple`` each drone's rotors make only the planned torques (and yaw) themselves."""
    q = np.array([0.0, 0.0, 0.0, 0.08, -0.12, 0.03, 1.0])
    q[3:] /= np.linalg.norm(q[3:])
    st = object_state(q, np.zeros(6), 0.0)
    ref = Reference(*(np.zeros(3),) * 5, np.zeros(6), np.zeros(3))
    F = np.tile([0.1, -0.2, 30.0, 0.02, -0.03, 0.01], (3, 1))  # rotors well inside
    rotor = FtSensors(paper_model, DRAG, FtNoise()).rotor
    total, own_rotors = {}, {}
    for mode in ("own", "couple"):
        cfg = dataclasses.replace(
            ControllerConfig(), thrust_law="feedforward", attitude_torque=mode
        )
        c = DroneControllers(paper_model.geometry, cfg, paper_rule_base(), 0.0, 1e3, DRAG)
        out = calls.step(c, st, ref, F, F, np.zeros((3, 6)), 1e-3)
        assert not out["saturated"].any()
        total[mode] = np.einsum("nij,nj->i", rotor, out["thrust"])
        own_rotors[mode] = out["thrust"] - out["collective"][:, None] * c.mixers[:, :, 0]
    np.testing.assert_allclose(total["couple"], total["own"], atol=1e-9)
    # own: the PD's torques are far from the planned ones; couple: the rotors' differences
    # are the planned torques' and yaw's only, so much smaller
    assert np.abs(own_rotors["couple"]).max() < 0.5 * np.abs(own_rotors["own"]).max()


def _heavy_plate(tmp_path: Path) -> Path:
    """rectangle_4's plate at 2.1 kg, its CG 0.232 m toward drone 3 (a point of the
    allocation envelope, docs/allocation.md section 7)."""
    shape = yaml.safe_load((ROOT / "urdf" / "shapes" / "rectangle_4.yaml").read_text())
    r = 0.2318 / np.hypot(0.3, 0.2)
    shape.update(mass=2.1, cg=[0.3 * r, 0.2 * r, 0.0])
    urdf = tmp_path / "plate.urdf"
    write_shape(shape, urdf)
    return urdf


def test_the_any_payload_preset_flies_a_heavy_offset_plate_where_own_torques_fall(
    tmp_path: Path,
) -> None:
    """``configs/any_payload/rectangle_4.yaml`` on that plate, rotors [0, 5] N, 3 s: as shipped
    (``couple``) it completes, tilted under 10 deg, rotors at a bound in under half the steps;
    with ``own`` and nothing else changed the drones' attitude torques pin their rotors in
    every step and the payload leaves the tracking envelope."""
    urdf = _heavy_plate(tmp_path)
    summaries = {}
    for mode in ("couple", "own"):
        sc = load_scenario(CONFIGS / "any_payload" / "rectangle_4.yaml")
        for field, value in (
            ("urdf", str(urdf)), ("rotors.thrust_max", 5.0), ("duration", 3.0),
            ("controller.attitude_torque", mode),
        ):  # fmt: skip
            sc = replace_field(sc, field, value)
        summaries[mode] = run(sc).summary
    assert summaries["couple"]["exit_status"] == "completed"
    assert summaries["couple"]["max_tilt_rad"] < np.radians(10.0)
    assert summaries["couple"]["saturated_fraction"] < 0.5
    assert summaries["own"]["exit_status"].startswith("diverged")
    assert summaries["own"]["saturated_fraction"] > 0.9


@pytest.mark.parametrize(
    "path", sorted((CONFIGS / "any_payload").glob("*.yaml")), ids=lambda p: p.stem
)
def test_the_any_payload_presets_carry_the_settings_they_document(path: Path) -> None:
    """Each preset of configs/any_payload/ sets what docs/controller.md ("The presets for any
    payload") says of all of them, its attitude kp 8 N m/rad per kg of its reference payload."""
    sc = load_scenario(path)
    c = sc.controller
    assert (c.attitude_torque, c.fl_inputs, c.thrust_law) == ("couple", "feedback", "feedforward")
    assert c.gain_scaling == "payload" and sc.allocator.type == "qp"
    assert Path(c.fuzzy.rules).name == "odd_symmetric.yaml"
    assert c.attitude.kp[:2] == pytest.approx((8.0 * c.reference_mass,) * 2)
