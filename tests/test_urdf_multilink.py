"""Payloads made of several links (issue 16): the payload is the rigid subtree under 'payload'.

The three URDFs of ``urdf/examples/`` are written by hand (not by ct_pin.model.shapes). Their
expected mass properties are computed here from the files' input numbers (box sizes, masses,
joint origins) with the box formula and the parallel-axis theorem, in plain numpy: nothing of
Pinocchio or of the loader is used to build them.
"""

from __future__ import annotations

import base64
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ct_pin
from ct_pin.cli.main import main as cli_main
from ct_pin.errors import UrdfError
from ct_pin.model.urdf import AssemblyModel
from tests.conftest import CONFIGS, ROOT

EXAMPLES = ROOT / "urdf" / "examples"
TUNED = CONFIGS / "paper_triangle_tuned.yaml"
DRONE_MASS = 1.0
DRONE_I = np.diag([0.0078, 0.0078, 0.01476])


# --------------------------------------------------------------------------- independent maths
def rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))  # fmt: skip
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def box(m: float, a: float, b: float, c: float) -> np.ndarray:
    """A uniform box's inertia about its centre (kg m^2)."""
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


@dataclass(frozen=True)
class Part:
    """A rigid part: mass, CoM in B, rotational inertia about the CoM in B axes."""

    m: float
    c: np.ndarray
    I: np.ndarray


def placed(T: tuple[np.ndarray, np.ndarray], m: float, c_local: list[float], I_local: np.ndarray,
           R_inertial: np.ndarray | None = None) -> Part:  # fmt: skip
    """A link's part in B, from its frame's placement ``T = (R, p)`` in B."""
    R, p = T
    Ri = R if R_inertial is None else R @ R_inertial
    return Part(m, R @ np.asarray(c_local, float) + p, Ri @ I_local @ Ri.T)


def chain(*steps: tuple[list[float], list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Compose joint origins ``(xyz, rpy)`` from B outwards: the last link's (R, p) in B."""
    R, p = np.eye(3), np.zeros(3)
    for xyz, angles in steps:
        p = p + R @ np.asarray(xyz, float)
        R = R @ rpy(*angles)
    return R, p


def combine(parts: list[Part]) -> Part:
    """Mass, CoM and inertia about the CoM of rigidly joined parts (parallel-axis theorem)."""
    M = sum(q.m for q in parts)
    c = sum(q.m * q.c for q in parts) / M
    I = np.zeros((3, 3))
    for q in parts:
        r = q.c - c
        I += q.I + q.m * (r @ r * np.eye(3) - np.outer(r, r))
    return Part(M, c, I)


@dataclass(frozen=True)
class Example:
    """A hand-written URDF and what the test expects of it (computed from its inputs)."""

    file: str
    payload: Part
    payload_links: tuple[str, ...]
    mounts: list[np.ndarray]  # mount points in B
    mount_R: list[np.ndarray]  # drone axes in B
    visuals: dict[str, tuple[np.ndarray, np.ndarray]]  # geometry object -> (R, p) in B


def plate_ballast() -> Example:
    I = np.eye(3)
    plate = Part(0.3, np.zeros(3), box(0.3, 0.6, 0.4, 0.01))
    ballast = placed((I, np.array([0.12, 0.06, -0.02])), 0.15, [0, 0, 0],
                     2 * 0.15 * 0.02**2 / 5 * np.eye(3))  # fmt: skip
    mounts = [np.array(v, float) for v in ([0.3, -0.2, 0], [0.3, 0.2, 0], [-0.3, 0.2, 0],
                                          [-0.3, -0.2, 0])]  # fmt: skip
    return Example(
        "plate_ballast.urdf",
        combine([plate, ballast]),
        ("payload", "ballast"),
        mounts,
        [I, rpy(0, 0, math.pi / 2), I, I],
        {"payload_0": (I, np.zeros(3)), "ballast_0": (I, np.array([0.12, 0.06, -0.02]))},
    )


def l_two_boxes() -> Example:
    I = np.eye(3)
    bar = Part(0.2, np.zeros(3), box(0.2, 0.6, 0.2, 0.02))
    T_leg = chain(([-0.2, 0.1, 0], [0, 0, math.pi / 2]))
    leg = placed(T_leg, 0.15, [0.2, 0, 0], box(0.15, 0.4, 0.2, 0.02))
    T_d3 = chain(([-0.2, 0.1, 0], [0, 0, math.pi / 2]), ([0.35, 0, 0], [0, 0, -math.pi / 2]))
    leg_visual = (T_leg[0], T_leg[0] @ np.array([0.2, 0, 0]) + T_leg[1])
    return Example(
        "l_two_boxes.urdf",
        combine([bar, leg]),
        ("payload", "leg"),
        [np.array([0.25, 0, 0]), np.array([-0.25, -0.05, 0]), T_d3[1]],
        [I, I, T_d3[0]],
        {"payload_0": (I, np.zeros(3)), "leg_0": leg_visual},
    )


def chain_3() -> Example:
    I = np.eye(3)
    plate = Part(0.15, np.zeros(3), box(0.15, 0.5, 0.5, 0.01))
    a = ([0.1, 0, -0.05], [0, 0, 0.5])
    b = ([0, 0.05, -0.03], [0.3, 0, 0])
    c = ([0.02, 0, -0.04], [0, 0.4, 0])
    I_b = np.array([[4e-5, 1e-6, 0], [1e-6, 5e-5, 2e-6], [0, 2e-6, 6e-5]])
    parts = [
        plate,
        placed(chain(a), 0.05, [0.01, 0, 0], np.diag([1e-5, 2e-5, 3e-5])),
        placed(chain(a, b), 0.04, [0, 0.01, 0], I_b, rpy(0, 0.2, 0)),
        placed(chain(a, b, c), 0.06, [0, 0, -0.01], np.zeros((3, 3))),
    ]
    R_c, p_c = chain(a, b, c)
    return Example(
        "chain_3.urdf",
        combine(parts),
        ("payload", "link_a", "link_b", "link_c"),
        [np.array([0.25, -0.25, 0]), np.array([0.25, 0.25, 0]), np.array([-0.25, 0, 0])],
        [I, I, I],
        {
            "link_a_0": chain(a),
            "link_b_0": chain(a, b),
            "link_c_0": (R_c, R_c @ np.array([0, 0, -0.01]) + p_c),
        },
    )


EXAMPLES_OF = {e.file: e for e in (plate_ballast(), l_two_boxes(), chain_3())}


# --------------------------------------------------------------------------- mass properties
@pytest.mark.parametrize("name", sorted(EXAMPLES_OF))
def test_payload_is_the_merged_subtree(name: str) -> None:
    ex = EXAMPLES_OF[name]
    am = AssemblyModel(EXAMPLES / name)
    geo = am.geometry
    assert am.payload_links == ex.payload_links
    assert abs(geo.payload_mass - ex.payload.m) < 1e-12
    np.testing.assert_allclose(geo.p_body_cg, ex.payload.c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(geo.payload_inertia_cg, ex.payload.I, rtol=0, atol=1e-12)
    # the payload-only model (eq. 20) carries the merged payload
    Y = am.payload_model.inertias[1]
    assert abs(Y.mass - ex.payload.m) < 1e-12
    np.testing.assert_allclose(Y.lever, ex.payload.c, rtol=0, atol=1e-12)
    # mounts, drone axes and the whole assembly (payload + drones) against the same sums
    for d, p, R in zip(geo.drones, ex.mounts, ex.mount_R, strict=True):
        np.testing.assert_allclose(d.p_body_sensor, p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.R_body_sensor, R, rtol=0, atol=1e-12)
        assert d.mass == DRONE_MASS
        np.testing.assert_allclose(d.inertia_sensor_com, DRONE_I, rtol=0, atol=1e-15)
    drones = [
        Part(DRONE_MASS, p, R @ DRONE_I @ R.T) for p, R in zip(ex.mounts, ex.mount_R, strict=True)
    ]
    whole = combine([ex.payload, *drones])
    merged = am.model.inertias[1]
    assert abs(merged.mass - whole.m) < 1e-12
    np.testing.assert_allclose(merged.lever, whole.c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(merged.inertia, whole.I, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(EXAMPLES_OF))
def test_every_payload_link_is_drawn_at_its_placement(name: str) -> None:
    ex = EXAMPLES_OF[name]
    am = AssemblyModel(EXAMPLES / name)
    geoms = {g.name: g for g in am.visual_model().geometryObjects}
    for gname, (R, p) in ex.visuals.items():
        g = geoms[gname]
        frame = am.model.frames[g.parentFrame]
        assert frame.parentJoint == 1  # fixed in B (the root joint)
        np.testing.assert_allclose(g.placement.rotation, R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.placement.translation, p, rtol=0, atol=1e-12)
    assert {f"drone_{i}_0" for i in range(1, am.n + 1)} <= set(geoms)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXAMPLES_OF))
def test_multilink_payload_flies_the_tuned_preset(name: str) -> None:
    sc = ct_pin.load_scenario(TUNED, {"urdf": str(EXAMPLES / name)})
    assert sc.duration == 30.0
    summary = ct_pin.run(sc).summary
    assert summary["exit_status"] == "completed"
    assert summary["final_position_error_m"] < 0.02


def test_replay_draws_every_payload_link(tmp_path: Path) -> None:
    """The replay page holds the leg's visual, placed in B by the leg's joint and origin."""
    umsgpack = pytest.importorskip("umsgpack")
    from ct_pin.viz.replay import replay

    ex = EXAMPLES_OF["l_two_boxes.urdf"]
    sc = ct_pin.load_scenario(TUNED, {"urdf": str(EXAMPLES / ex.file), "duration": 0.1})
    ct_pin.run(sc, out_dir=tmp_path / "run")
    out = tmp_path / "replay.html"
    replay([tmp_path / "run"], html=out, wait=False)
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", out.read_text())
    cmds: list[dict[str, Any]] = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    base = "/meshcat/ct_pin/run_1/assembly/urdf/visuals"
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert {f"{base}/payload_0", f"{base}/leg_0"} <= objects
    (T,) = [
        np.array(c["matrix"], dtype=float).reshape(4, 4).T  # column-major
        for c in cmds
        if c["type"] == "set_transform" and c["path"] == f"{base}/leg_0"
    ][-1:]
    R, p = ex.visuals["leg_0"]
    np.testing.assert_allclose(T[:3, :3], R, rtol=0, atol=1e-6)
    np.testing.assert_allclose(T[:3, 3], p, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- refusals
def _edit(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = (EXAMPLES / name).read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    ("old", "new", "element", "words"),
    [
        # a rotor hung on the payload instead of its drone
        ('<parent link="drone_1"/><child link="drone_1_rotor_2"/>',
         '<parent link="payload"/><child link="drone_1_rotor_2"/>',
         "link 'drone_1_rotor_2'", "fixed to its drone"),
        # a drone mounted on another drone
        ('<parent link="payload"/>\n    <child link="drone_2"/>',
         '<parent link="drone_1"/>\n    <child link="drone_2"/>',
         "link 'drone_2'", "not to another drone"),
        # a movable joint inside the payload
        ('<joint name="ballast_joint" type="fixed">',
         '<joint name="ballast_joint" type="floating">',
         "joint 'ballast_joint'", "one rigid body"),
        ('<geometry><sphere radius="0.02"/></geometry>',
         '<geometry><mesh filename=""/></geometry>', "link 'ballast'", 'filename=""'),
        ('<geometry><sphere radius="0.02"/></geometry>',
         '<geometry><mesh filename="meshes/none.stl"/></geometry>', "link 'ballast'",
         "not found"),
    ],
)  # fmt: skip
def test_refusals_name_the_element_and_the_rule(
    tmp_path: Path, old: str, new: str, element: str, words: str
) -> None:
    with pytest.raises(UrdfError) as info:
        AssemblyModel(_edit(tmp_path, "plate_ballast.urdf", old, new))
    assert info.value.element == element and words in info.value.detail


def test_cli_refuses_with_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _edit(tmp_path, "l_two_boxes.urdf", '<mesh filename="package://', '<mesh filename="')
    status = cli_main(["run", str(TUNED), "--set", f"urdf={bad}", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1
    assert "link 'drone_1'" in err and "not found" in err and str(bad) in err
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- make-urdf --ballast
def test_make_urdf_ballast_links_merge_like_point_masses(tmp_path: Path) -> None:
    """``--ballast`` writes links of their own; the loader's merge equals the generator's."""
    from ct_pin.cli.make_urdf import main as make_urdf

    common = ["--preset", "rectangle", "--size", "0.6", "0.4", "--mass", "0.3"]
    pts = [("0.15", "0.12", "0.06", "-0.02"), ("0.05", "-0.2", "0.1", "0.01")]
    ballast = [a for p in pts for a in ("--ballast", *p)]
    point = [a for p in pts for a in ("--point-mass", *p)]
    assert make_urdf([*common, *ballast, "--out", str(tmp_path / "b.urdf")]) == 0
    assert make_urdf([*common, *point, "--out", str(tmp_path / "p.urdf")]) == 0
    b = AssemblyModel(tmp_path / "b.urdf")
    p = AssemblyModel(tmp_path / "p.urdf")
    assert b.payload_links == ("payload", "ballast_1", "ballast_2")
    assert p.payload_links == ("payload",)
    # against the parallel-axis theorem from the options' numbers
    parts = [Part(0.3, np.zeros(3), box(0.3, 0.6, 0.4, 0.01))] + [
        Part(float(m), np.array([float(x), float(y), float(z)]), np.zeros((3, 3)))
        for m, x, y, z in pts
    ]
    want = combine(parts)
    for am in (b, p):
        g = am.geometry
        assert abs(g.payload_mass - want.m) < 1e-12
        np.testing.assert_allclose(g.p_body_cg, want.c, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.payload_inertia_cg, want.I, rtol=0, atol=1e-12)
    geoms = {g.name: g for g in b.visual_model().geometryObjects}
    np.testing.assert_allclose(geoms["ballast_2_0"].placement.translation, [-0.2, 0.1, 0.01])
