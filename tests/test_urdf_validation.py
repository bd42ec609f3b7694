"""Loading a hand-written URDF: analytic mass properties, and every refusal of docs/urdf.md.

The URDF here is written out in the test (not by ct_pin.model.shapes), so the numbers the model
reports are checked against hand formulas, not against the generator that wrote them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.errors import UrdfError
from ct_pin.model.urdf import AssemblyModel

# --------------------------------------------------------------------------- the hand-written URDF
PAYLOAD_MASS = 2.0
PAYLOAD_CG = np.array([0.1, -0.05, 0.03])
PAYLOAD_I = np.array([[0.05, 0.004, -0.002], [0.004, 0.06, 0.001], [-0.002, 0.001, 0.09]])

# (mount xyz, mount yaw, drone mass, arm length L, principal inertia)
DRONES = [
    ((0.3, 0.0, 0.0), 0.0, 1.0, 0.12, (0.0078, 0.0078, 0.01476)),
    ((-0.2, 0.25, 0.0), math.pi / 2, 1.0, 0.12, (0.0078, 0.0078, 0.01476)),
    ((-0.2, -0.25, 0.05), 0.0, 1.5, 0.15, (0.012, 0.011, 0.02)),
]

HEADER = """<?xml version="1.0"?>
<robot name="hand_written">
  <link name="payload">
    <inertial>
      <origin xyz="0.1 -0.05 0.03" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.05" ixy="0.004" ixz="-0.002" iyy="0.06" iyz="0.001" izz="0.09"/>
    </inertial>
    <visual>
      <geometry><mesh filename="meshes/plate.obj"/></geometry>
    </visual>
  </link>
"""

DRONE = """  <joint name="drone_{i}_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_{i}"/>
    <origin xyz="{x} {y} {z}" rpy="0 0 {yaw}"/>
  </joint>
  <link name="drone_{i}">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>
    </inertial>
  </link>
  <joint name="drone_{i}_ft_joint" type="fixed">
    <parent link="drone_{i}"/>
    <child link="drone_{i}_ft"/>
  </joint>
  <link name="drone_{i}_ft"/>
  <joint name="drone_{i}_rotor_1_joint" type="fixed">
    <parent link="drone_{i}"/><child link="drone_{i}_rotor_1"/>
    <origin xyz="{L} 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_{i}_rotor_1"/>
  <joint name="drone_{i}_rotor_2_joint" type="fixed">
    <parent link="drone_{i}"/><child link="drone_{i}_rotor_2"/>
    <origin xyz="0 {L} 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_{i}_rotor_2"/>
  <joint name="drone_{i}_rotor_3_joint" type="fixed">
    <parent link="drone_{i}"/><child link="drone_{i}_rotor_3"/>
    <origin xyz="-{L} 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_{i}_rotor_3"/>
  <joint name="drone_{i}_rotor_4_joint" type="fixed">
    <parent link="drone_{i}"/><child link="drone_{i}_rotor_4"/>
    <origin xyz="0 -{L} 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_{i}_rotor_4"/>
"""

OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def hand_urdf(drones: list = DRONES) -> str:  # type: ignore[type-arg]
    body = "".join(
        DRONE.format(i=i, x=p[0], y=p[1], z=p[2], yaw=yaw, m=m, L=L, ixx=I[0], iyy=I[1], izz=I[2])
        for i, (p, yaw, m, L, I) in enumerate(drones, start=1)
    )
    return HEADER + body + "</robot>\n"


def write(tmp_path: Path, text: str, name: str = "a.urdf") -> Path:
    (tmp_path / "meshes").mkdir(exist_ok=True)
    (tmp_path / "meshes" / "plate.obj").write_text(OBJ)
    p = tmp_path / name
    p.write_text(text)
    return p


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def point_inertia(m: float, r: np.ndarray) -> np.ndarray:
    return m * (r @ r * np.eye(3) - np.outer(r, r))


# --------------------------------------------------------------------------- analytic values
def test_hand_written_urdf_mass_cg_inertia_are_analytic(tmp_path: Path) -> None:
    am = AssemblyModel(write(tmp_path, hand_urdf()))
    geo = am.geometry
    # payload alone: exactly the numbers written, products of inertia included
    assert geo.payload_mass == PAYLOAD_MASS
    np.testing.assert_allclose(geo.p_body_cg, PAYLOAD_CG, atol=1e-15)
    np.testing.assert_allclose(geo.payload_inertia_cg, PAYLOAD_I, atol=1e-15)
    assert abs(pin.computeTotalMass(am.payload_model) - PAYLOAD_MASS) < 1e-15

    # whole assembly: hand sum of the payload and the drones (parallel-axis theorem)
    masses = [PAYLOAD_MASS] + [d[2] for d in DRONES]
    points = [PAYLOAD_CG] + [np.array(d[0]) for d in DRONES]
    M = sum(masses)
    c = sum(m * p for m, p in zip(masses, points, strict=True)) / M
    I = PAYLOAD_I + point_inertia(PAYLOAD_MASS, PAYLOAD_CG - c)
    for p, yaw, m, _, Id in DRONES:
        R = rot_z(yaw)
        I = I + R @ np.diag(Id) @ R.T + point_inertia(m, np.array(p) - c)
    assert abs(M - 5.5) < 1e-15
    assert abs(am.total_mass - M) < 1e-12
    np.testing.assert_allclose(am.assembly_com_body, c, atol=1e-12)
    np.testing.assert_allclose(am.model.inertias[1].inertia, I, atol=1e-12)

    # drones: where and how they are mounted, their own mass and arm length
    assert am.n == 3
    for dg, (p, yaw, m, L, Id) in zip(geo.drones, DRONES, strict=True):
        np.testing.assert_allclose(dg.p_body_sensor, p, atol=1e-15)
        np.testing.assert_allclose(dg.R_body_sensor, rot_z(yaw), atol=1e-15)
        assert dg.mass == m
        assert abs(dg.arm_length - L) < 1e-15
        np.testing.assert_allclose(dg.inertia_sensor_com, np.diag(Id), atol=1e-15)
        assert dg.rotor_spin.tolist() == [-1, 1, -1, 1]
    # the grasp matrix's lever arms: CG to mount, with the z component of drone 3
    np.testing.assert_allclose(
        geo.d_body_cg_mounts, np.array([d[0] for d in DRONES]) - PAYLOAD_CG, atol=1e-15
    )


def test_payload_inertial_rotation_is_applied(tmp_path: Path) -> None:
    text = hand_urdf().replace(
        '<origin xyz="0.1 -0.05 0.03" rpy="0 0 0"/>',
        f'<origin xyz="0.1 -0.05 0.03" rpy="0 0 {math.pi / 2!r}"/>',
    )
    text = text.replace(
        'ixx="0.05" ixy="0.004" ixz="-0.002" iyy="0.06" iyz="0.001" izz="0.09"',
        'ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.09"',
    )
    am = AssemblyModel(write(tmp_path, text))
    # a quarter turn about z swaps the x and y principal moments
    np.testing.assert_allclose(
        am.geometry.payload_inertia_cg, np.diag([0.06, 0.05, 0.09]), atol=1e-12
    )


# --------------------------------------------------------------------------- refusals
def refused(tmp_path: Path, text: str) -> UrdfError:
    with pytest.raises(UrdfError) as info:
        AssemblyModel(write(tmp_path, text))
    return info.value


def test_refuses_no_drone(tmp_path: Path) -> None:
    err = refused(tmp_path, HEADER + "</robot>\n")
    assert "no drone" in str(err) and "drone_1" in str(err)
    assert err.path is not None and err.path.endswith("a.urdf")


def test_refuses_drone_with_three_rotors(tmp_path: Path) -> None:
    text = hand_urdf()
    start = text.index('  <joint name="drone_2_rotor_4_joint"')
    end = text.index('<link name="drone_2_rotor_4"/>\n') + len('<link name="drone_2_rotor_4"/>\n')
    err = refused(tmp_path, text[:start] + text[end:])
    assert err.element == "link 'drone_2'"
    assert "exactly four rotors" in err.detail and "drone_2_rotor_3" in err.detail


def test_refuses_drone_with_five_rotors(tmp_path: Path) -> None:
    extra = (
        '  <joint name="drone_1_rotor_5_joint" type="fixed"><parent link="drone_1"/>'
        '<child link="drone_1_rotor_5"/><axis xyz="0 0 1"/></joint>\n'
        '  <link name="drone_1_rotor_5"/>\n'
    )
    err = refused(tmp_path, hand_urdf().replace("</robot>", extra + "</robot>"))
    assert err.element == "link 'drone_1'"
    assert "exactly four rotors" in err.detail and "drone_1_rotor_5" in err.detail


def test_refuses_drone_without_sensor(tmp_path: Path) -> None:
    text = hand_urdf()
    start = text.index('  <joint name="drone_3_ft_joint"')
    end = text.index('<link name="drone_3_ft"/>\n') + len('<link name="drone_3_ft"/>\n')
    err = refused(tmp_path, text[:start] + text[end:])
    assert err.element == "link 'drone_3'"
    assert "no F/T sensor" in err.detail and "drone_3_ft" in err.detail


@pytest.mark.parametrize("value", ["0", "-1.5", "0.0"])
@pytest.mark.parametrize("link", ["payload", "drone_2"])
def test_refuses_zero_or_negative_mass(tmp_path: Path, link: str, value: str) -> None:
    text = hand_urdf()
    if link == "payload":
        text = text.replace('<mass value="2.0"/>', f'<mass value="{value}"/>')
    else:
        i = text.index('<link name="drone_2">')
        text = text[:i] + text[i:].replace('<mass value="1.0"/>', f'<mass value="{value}"/>', 1)
    err = refused(tmp_path, text)
    assert err.element == f"link '{link}'"
    assert "must be a positive number (kg)" in err.detail and repr(value) in err.detail


@pytest.mark.parametrize("jtype", ["revolute", "continuous", "prismatic", "floating"])
def test_refuses_non_fixed_mount(tmp_path: Path, jtype: str) -> None:
    text = hand_urdf().replace(
        '<joint name="drone_2_mount" type="fixed">', f'<joint name="drone_2_mount" type="{jtype}">'
    )
    err = refused(tmp_path, text)
    assert err.element == "joint 'drone_2_mount'"
    assert f"mount joint type is '{jtype}', expected 'fixed'" in err.detail


def test_refuses_non_fixed_rotor_joint(tmp_path: Path) -> None:
    text = hand_urdf().replace(
        '<joint name="drone_1_rotor_2_joint" type="fixed">',
        '<joint name="drone_1_rotor_2_joint" type="continuous">',
    )
    err = refused(tmp_path, text)
    assert err.element == "joint 'drone_1_rotor_2_joint'"
    assert "expected 'fixed'" in err.detail and "one rigid body" in err.detail


def test_refuses_mounts_on_one_line(tmp_path: Path) -> None:
    line = [
        ((x, 0.5 * x, 0.0), 0.0, 1.0, 0.12, (0.0078, 0.0078, 0.01476)) for x in (-0.3, 0.0, 0.3)
    ]
    err = refused(tmp_path, hand_urdf(line))
    assert "all drone mounts lie on one line" in err.detail
    assert "expected at least three mounts not on a line" in err.detail
    assert err.element is not None and "'drone_1_mount'" in err.element


def test_refuses_two_drones(tmp_path: Path) -> None:
    err = refused(tmp_path, hand_urdf(DRONES[:2]))
    assert "one line" in err.detail


def test_refuses_missing_mesh(tmp_path: Path) -> None:
    err = refused(tmp_path, hand_urdf().replace("meshes/plate.obj", "meshes/nowhere.stl"))
    assert err.element == "link 'payload'"
    assert "'meshes/nowhere.stl' not found" in err.detail


def test_refuses_missing_package_mesh(tmp_path: Path) -> None:
    text = hand_urdf().replace(
        '<inertia ixx="0.0078" ixy="0" ixz="0" iyy="0.0078" iyz="0" izz="0.01476"/>\n'
        "    </inertial>\n  </link>",
        '<inertia ixx="0.0078" ixy="0" ixz="0" iyy="0.0078" iyz="0" izz="0.01476"/>\n'
        "    </inertial>\n"
        '    <visual><geometry><mesh filename="package://no_such_pkg/m.dae"/></geometry></visual>\n'
        "  </link>",
        1,
    )
    err = refused(tmp_path, text)
    assert err.element == "link 'drone_1'"
    assert "package://no_such_pkg/m.dae" in err.detail and "not found" in err.detail


@pytest.mark.parametrize(
    ("cut", "fragment"),
    [
        (lambda t: t[: t.index("</robot>")], "malformed XML"),  # truncated file
        (lambda t: t.replace("</link>", "</lnk>", 1), "mismatched tag"),
        (lambda t: t.replace('name="payload"', 'name="payload', 1), "malformed XML"),
    ],
)
def test_refuses_malformed_xml(tmp_path: Path, cut, fragment: str) -> None:  # type: ignore[no-untyped-def]
    err = refused(tmp_path, cut(hand_urdf()))
    assert fragment in err.detail and "line" in err.detail


def test_refuses_non_robot_root_and_missing_file(tmp_path: Path) -> None:
    err = refused(tmp_path, '<?xml version="1.0"?><model name="x"/>')
    assert "expected <robot>" in err.detail
    with pytest.raises(UrdfError, match="file not found"):
        AssemblyModel(tmp_path / "absent.urdf")


# ---------------------------------------------------------------------------- issue 15
def _paper(tmp_path: Path, old: str, new: str) -> Path:
    from tests.conftest import PAPER_URDF

    text = PAPER_URDF.read_text()
    assert old in text
    text = text.replace(old, new).replace('"meshes/', f'"{PAPER_URDF.parent}/meshes/')
    p = tmp_path / "x.urdf"
    p.write_text(text)
    return p


def test_pinocchio_parser_messages_are_folded_into_one_error(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    bad = _paper(tmp_path, "</robot>", '<link name="lonely"/></robot>')
    with pytest.raises(UrdfError, match=r"Two root links found: \[lonely\] and \[payload\]"):
        AssemblyModel(bad)
    assert capfd.readouterr().err == ""  # nothing of urdfdom's own "Error:" lines
    import os

    os.write(2, b"still stderr\n")  # fd 2 is ours again
    assert capfd.readouterr().err == "still stderr\n"
    good = _paper(tmp_path, "</robot>", "</robot>")
    assert AssemblyModel(good).n == 3 and capfd.readouterr().err == ""


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ('ixx="0.000786303155006858"', 'ixx="nan"', "finite"),
        ('ixx="0.000786303155006858"', 'ixx="inf"', "finite"),
        ('izz="0.00323444444444444"', 'izz="0"', "positive definite"),
        ('filename="meshes/paper_triangle_payload.obj"', 'filename=""', 'filename=""'),
        ('filename="meshes/paper_triangle_payload.obj"', 'filename="/"', "not found"),  # a dir
    ],
)
def test_payload_inertia_and_meshes_are_checked_at_load(
    tmp_path: Path, old: str, new: str, words: str
) -> None:
    with pytest.raises(UrdfError) as info:
        AssemblyModel(_paper(tmp_path, old, new))
    assert info.value.element == "link 'payload'" and words in str(info.value)
