"""Mounts at any orientation (issue 16 item 2): the allocation asks of each tilted drone only
what its rotors can make, each drone's controller works in its own mount tilt frame, and level
mounts fly as before.

Checks: the tilt frame against Pinocchio's exponential map; the tilted-mount shift keeps
``W F = F_o`` and puts a canted drone's static rotor force on its own thrust axis at hover;
the compiled loop with canted mounts equals the numpy oracle (tests/oracles) in every log
array; level and yawed mounts get no shift; and the must-show sweep of canted rectangles.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.control.allocation import (
    AllocationLimits,
    make_allocator,
    tilt_frames,
)
from ct_pin.model.grasp import grasp_matrix
from ct_pin.model.shapes import write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim.layout import Seg, Stat
from ct_pin.sim.loop import Simulation
from tests.conftest import CONFIGS
from tests.oracles.loop import run_oracle
from tests.test_loop import _assert_same_logs

CANTED = CONFIGS / "rectangle_canted_20.yaml"
CORNERS = ((-0.3, -0.2), (0.3, -0.2), (0.3, 0.2), (-0.3, 0.2))  # the rectangle's vertices


def mount_rpys(axis: str, deg: float) -> list[list[float]]:
    """Mount [roll, pitch, yaw] (deg) per corner: thrust axes leaning inward (roll about x for
    the +-y sides, pitch about y for the +-x sides) so that they balance at level hover, or
    the same yaw for every drone."""
    if axis == "roll":
        return [[-deg if y < 0 else deg, 0.0, 0.0] for _, y in CORNERS]
    if axis == "pitch":
        return [[0.0, deg if x < 0 else -deg, 0.0] for x, _ in CORNERS]
    return [[0.0, 0.0, deg] for _ in CORNERS]


def canted_urdf(tmp: Path, axis: str, deg: float) -> Path:
    """The rectangle_4 plate (urdf/shapes/rectangle_4.yaml) with the mounts of mount_rpys."""
    shape = {"preset": "rectangle", "size": [0.6, 0.4], "mass": 0.5, "cg": [0.05, 0.02, 0.0],
             "mounts": "vertices", "drones": 4, "drone": {"type": "hector"},
             "mount_rpy_deg": mount_rpys(axis, deg)}  # fmt: skip
    return write_shape(shape, tmp / f"rect_{axis}_{deg:g}.urdf")


def test_tilt_frame_is_the_smallest_rotation_to_the_thrust_axis() -> None:
    """M = exp(theta k) with k = e_z x a / |e_z x a| and theta the angle between e_z and a;
    identity for a yawed mount."""
    geo = AssemblyModel(CANTED.parent / "../urdf/rectangle_canted_20.urdf").geometry
    Rm = tilt_frames(geo)
    for i, d in enumerate(geo.drones):
        a = d.R_body_sensor[:, 2]
        k = np.cross([0.0, 0.0, 1.0], a)
        ref = pin.exp3(k / np.linalg.norm(k) * np.arctan2(np.linalg.norm(k), a[2]))
        np.testing.assert_allclose(Rm[i], ref, atol=1e-14)
        np.testing.assert_allclose(Rm[i][:, 2], a, atol=1e-15)
        assert np.degrees(np.arccos(a[2])) == pytest.approx(20.0, abs=1e-9)


@pytest.mark.parametrize("name", ["pinv", "weighted_pinv"])
def test_shift_keeps_the_wrench_and_puts_hover_force_on_the_thrust_axis(name: str) -> None:
    """W F = F_o for any demand; at level hover every canted drone's static rotor force
    f_i + m_i g e_z lies along its own thrust axis (nothing asked across it)."""
    geo = AssemblyModel(CANTED.parent / "../urdf/rectangle_canted_20.urdf").geometry
    limits = AllocationLimits(thrust_min=0.0, thrust_max=8.0, torque_weight=100.0)
    alloc = make_allocator(name, geo, limits)
    W = grasp_matrix(geo.d_body_cg_mounts)
    rng = np.random.default_rng(3)
    for _ in range(5):  # any attitude and demand: the object wrench is exact
        R = pin.exp3(rng.normal(size=3) * 0.2)
        F_o = rng.normal(size=6)
        F = alloc.allocate(R, F_o).wrenches_world
        F_body = (F.reshape(-1, 3) @ R).reshape(-1)
        np.testing.assert_allclose(W @ F_body, np.r_[R.T @ F_o[:3], R.T @ F_o[3:]], atol=1e-12)
    # level hover: the payload's weight held about its CG (no moment)
    hover = np.array([0.0, 0.0, geo.payload_mass * geo.gravity, 0.0, 0.0, 0.0])
    F = alloc.allocate(np.eye(3), hover).wrenches_world
    for i, d in enumerate(geo.drones):
        r = F[i, :3] + d.mass * geo.gravity * np.array([0.0, 0.0, 1.0])
        a = d.R_body_sensor[:, 2]
        np.testing.assert_allclose(np.cross(a, r), 0.0, atol=1e-10)
        assert r @ a > 0


def test_level_and_yawed_mounts_get_no_shift() -> None:
    """Every shipped configuration (level mounts; the pentagon yawed) allocates as before:
    no shift, the up-vector part zero, the loop's TILTED flag off."""
    for cfg in ("paper_triangle_tuned.yaml", "rectangle_4.yaml", "pentagon_5.yaml",
                "l_shape_4.yaml", "box_below_4.yaml"):  # fmt: skip
        sim = Simulation(load_scenario(CONFIGS / cfg))
        assert not sim.tilted, cfg
        assert not np.any(sim.views[Seg.PINV_UP]), cfg
        np.testing.assert_array_equal(tilt_frames(sim.geometry), np.tile(np.eye(3), (sim.n, 1, 1)))


FF_QP: dict[str, Any] = {"allocator.type": "qp", "allocator.solver": "structured"}


@pytest.mark.parametrize(
    "fields",
    [
        {},
        {"allocator.type": "weighted_pinv", "allocator.torque_weight": 100.0},
        FF_QP,
        {"allocator.type": "qp", "allocator.solver": "daqp"},
    ],
    ids=["pinv", "weighted_pinv", "qp structured", "qp daqp"],
)
def test_canted_loop_equals_the_oracle(fields: dict[str, Any]) -> None:
    """1 s of the canted rectangle: every log array of the compiled loop equals the numpy
    oracle's (its own tilt frames by pin.exp3, its own controller arithmetic) to 1e-9."""
    from ct_pin.sim.run import run

    sc = replace_field(load_scenario(CANTED), "duration", 1.0)
    for key, value in fields.items():
        sc = replace_field(sc, key, value)
    res, oracle = run(sc), run_oracle(sc)
    atol = 1e-8 if fields.get("allocator.solver") == "structured" else 1e-9  # two QP solvers
    _assert_same_logs(res.log, oracle.log, atol)
    assert res.summary["exit_status"] == oracle.exit


def _fly(urdf: Path) -> tuple[float, float, float]:
    """The canted preset on this URDF: (final distance to the goal m, max tilt deg, saturated
    steps)."""
    sc = replace_field(load_scenario(CANTED), "urdf", str(urdf))
    sim = Simulation(sc)
    for _ in range(round(sc.duration * sc.rates.control_hz)):
        assert sim.step() == 0
    st = sim.stats
    err = float(np.linalg.norm(sim.plant.q[:3] - sim.goal))
    return err, float(np.degrees(st[Stat.MAX_TILT])), float(st[Stat.SATURATED_STEPS])


@pytest.mark.parametrize(
    ("axis", "deg"),
    [
        ("roll", 0.0),
        ("roll", 20.0),
        ("pitch", 20.0),
        ("roll", 45.0),
        ("pitch", 45.0),
        ("yaw", 20.0),
        ("yaw", 45.0),
    ],
)
def test_canted_mounts_fly(tmp_path: Path, axis: str, deg: float) -> None:
    """Rolled, pitched (inward, balanced) and yawed mounts: 30 s to (1, 1, 1) m end within
    2 cm, the payload tilts less than 10 deg, no rotor saturates (docs/shapes.md, "Canted
    mounts")."""
    err, tilt, saturated = _fly(canted_urdf(tmp_path, axis, deg))
    assert err < 0.02
    assert tilt < 10.0
    assert saturated == 0
