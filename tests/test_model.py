"""The paper's URDF read back with plain Pinocchio, and the model's self-checks."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin

from ct_pin.model.urdf import AssemblyModel, package_dirs
from tests.conftest import PAPER_URDF


def test_paper_urdf_with_plain_pinocchio() -> None:
    model = pin.buildModelFromUrdf(str(PAPER_URDF), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    mounts = [data.oMf[model.getFrameId(f"drone_{i}_ft")].translation for i in (1, 2, 3)]
    dists = sorted(np.linalg.norm(a - b) for a, b in itertools.combinations(mounts, 2))
    np.testing.assert_allclose(dists, [0.35, 0.41, 0.54], atol=1e-9)
    centroid = np.mean(mounts, axis=0)
    np.testing.assert_allclose(centroid, 0.0, atol=1e-12)  # payload origin at the centroid
    assert abs(pin.computeTotalMass(model) - 3.2) < 1e-12
    assert model.nv == 6
    # CG offset of the payload alone: total CG = (m_o r_G + sum m_i p_i) / M, mounts sum to 0.
    com = pin.centerOfMass(model, data, pin.neutral(model))
    np.testing.assert_allclose(com * 3.2 / 0.2, [0.08, 0.07, 0.0], atol=1e-9)


def test_model_discovers_drones_rotors_sensors(paper_model: AssemblyModel) -> None:
    am = paper_model
    assert am.n == 3
    geo = am.geometry
    np.testing.assert_allclose(geo.p_body_cg, [0.08, 0.07, 0.0])
    assert geo.payload_mass == 0.2
    for d in geo.drones:
        assert d.mass == 1.0
        assert abs(d.arm_length - 0.12) < 1e-12
        assert sorted(d.rotor_spin.tolist()) == [-1, -1, 1, 1]
    # total mass two ways: Pinocchio's merged body and the sum of links read from the XML
    assert abs(am.total_mass - (geo.payload_mass + geo.drone_masses.sum())) < 1e-12
    np.testing.assert_allclose(
        am.assembly_com_body * am.total_mass,
        geo.payload_mass * geo.p_body_cg + sum(d.mass * d.p_body_sensor for d in geo.drones),
        atol=1e-12,
    )


def test_drone_mesh_comes_from_installed_example_robot_data(paper_model: AssemblyModel) -> None:
    text = PAPER_URDF.read_text()
    assert "package://example-robot-data/" in text
    assert "/home/" not in text and "/work/" not in text and "site-packages" not in text
    assert package_dirs(), "example-robot-data's share folder was not found"


def test_payload_only_model_has_payload_mass(paper_model: AssemblyModel) -> None:
    assert abs(pin.computeTotalMass(paper_model.payload_model) - 0.2) < 1e-12
