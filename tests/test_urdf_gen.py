"""The URDF generator: closed-form mass properties, round trips, presets, mounts, files, CLI."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial import Delaunay

from ct_pin.cli import make_urdf
from ct_pin.errors import ConfigError, CtPinError
from ct_pin.model.shapes import (
    AssemblySpec,
    DroneSpec,
    PlateSpec,
    PointMass,
    ShapeError,
    ShapeSpec,
    boundary_points,
    build_assembly,
    drone_of_type,
    l_shape_vertices,
    load_shape,
    paper_triangle_spec,
    payload_mass_properties,
    plate_inertia_about_centroid,
    polygon_area_centroid,
    regular_polygon_vertices,
    shape_from_dict,
    write_assembly,
    write_shape,
)
from ct_pin.model.urdf import AssemblyModel
from tests.conftest import ROOT

SHIPPED = ["rectangle_4", "pentagon_5", "l_shape_4", "box_below_4"]


def box_inertia(m: float, a: float, b: float, c: float) -> np.ndarray:
    """Uniform a x b x c box about its centre."""
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def point_inertia(m: float, r: np.ndarray) -> np.ndarray:
    return m * (r @ r * np.eye(3) - np.outer(r, r))


def check_round_trip(spec: AssemblySpec, path: Path) -> AssemblyModel:
    """Generate -> load -> the same numbers as the spec."""
    write_assembly(spec, path)
    am = AssemblyModel(path)
    mp = payload_mass_properties(spec.plate)
    geo = am.geometry
    assert abs(geo.payload_mass - mp.mass) < 1e-12
    np.testing.assert_allclose(geo.p_body_cg, mp.com, atol=1e-12)
    np.testing.assert_allclose(geo.payload_inertia_cg, mp.inertia, atol=1e-12)
    n = len(spec.mounts)
    drones = spec.drones if len(spec.drones) == n else spec.drones * n
    assert am.n == n
    for dg, mount, d in zip(geo.drones, spec.mounts, drones, strict=True):
        np.testing.assert_allclose(dg.p_body_sensor, mount, atol=1e-12)
        assert abs(dg.mass - d.mass) < 1e-12
        assert abs(dg.arm_length - d.arm_length) < 1e-12
    assert abs(am.total_mass - (mp.mass + sum(d.mass for d in drones))) < 1e-12
    return am


# --------------------------------------------------------------------------- the paper's URDF
def test_paper_urdf_regenerates_byte_identical(tmp_path: Path) -> None:
    out = write_assembly(paper_triangle_spec(), tmp_path / "paper_triangle.urdf")
    assert out.read_bytes() == (ROOT / "urdf" / "paper_triangle.urdf").read_bytes()
    mesh = "meshes/paper_triangle_payload.obj"
    assert (tmp_path / mesh).read_bytes() == (ROOT / "urdf" / mesh).read_bytes()


def test_paper_triangle_from_a_shape_description_has_the_same_numbers(tmp_path: Path) -> None:
    shape = shape_from_dict(
        {"preset": "triangle", "sides": [0.54, 0.41, 0.35], "mass": 0.2, "cg": [0.08, 0.07, 0]},
        default_name="paper_triangle",
    )
    write_shape(shape, tmp_path / "paper_triangle.urdf")
    a = (tmp_path / "paper_triangle.urdf").read_text()
    assert a == (ROOT / "urdf" / "paper_triangle.urdf").read_text()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_shapes_regenerate_byte_identical(tmp_path: Path, name: str) -> None:
    shape = load_shape(ROOT / "urdf" / "shapes" / f"{name}.yaml")
    write_shape(shape, tmp_path / f"{name}.urdf")
    assert (tmp_path / f"{name}.urdf").read_bytes() == (ROOT / "urdf" / f"{name}.urdf").read_bytes()
    mesh = f"meshes/{name}_payload.obj"
    assert (tmp_path / mesh).read_bytes() == (ROOT / "urdf" / mesh).read_bytes()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_configs_repeat_no_geometry(name: str) -> None:
    cfg = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
    assert cfg["urdf"] == f"../urdf/{name}.urdf"
    # controller.reference_mass is a tuning parameter (the payload the gains were tuned for,
    # docs/controller.md), not the geometry: it stays when the URDF changes
    cfg.get("controller", {}).pop("reference_mass", None)
    flat = yaml.safe_dump(cfg)
    for key in ("mass", "cg", "inertia", "mount", "vertices", "size", "radius", "drones"):
        assert key not in flat


# --------------------------------------------------------------------------- closed forms
def test_rectangle_plate_inertia_is_the_box_formula() -> None:
    v = np.array([[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]])
    np.testing.assert_allclose(
        plate_inertia_about_centroid(v, 0.01, 0.5), box_inertia(0.5, 0.6, 0.4, 0.01), atol=1e-15
    )


def test_l_shape_inertia_equals_two_rectangles() -> None:
    X, Y, w, t, rho = 0.6, 0.5, 0.2, 0.01, 1000.0
    v = l_shape_vertices(X, Y, w, w)
    area, c = polygon_area_centroid(v)
    # horizontal leg [0, X] x [0, w], vertical leg [0, w] x [w, Y]
    parts = [
        (X * w, np.array([X / 2, w / 2]), X, w),
        ((Y - w) * w, np.array([w / 2, (w + Y) / 2]), w, Y - w),
    ]
    assert abs(area - sum(p[0] for p in parts)) < 1e-15
    M = rho * area * t
    I = np.zeros((3, 3))
    for a, cc, sx, sy in parts:
        m = rho * a * t
        I += box_inertia(m, sx, sy, t) + point_inertia(m, np.append(cc - c, 0.0))
    np.testing.assert_allclose(plate_inertia_about_centroid(v - c, t, M), I, atol=1e-14)
    assert abs(I[0, 1]) > 1e-4  # the L has a product of inertia; it must be kept


def test_point_mass_combines_exactly_with_products_of_inertia() -> None:
    plate = PlateSpec(
        vertices=((-0.3, -0.2), (0.3, -0.2), (0.3, 0.2), (-0.3, 0.2)),
        thickness=0.02,
        mass=0.6,
        point_masses=(PointMass(0.4, (0.25, 0.15, -0.05)),),
    )
    mp = payload_mass_properties(plate)
    c = 0.4 * np.array([0.25, 0.15, -0.05]) / 1.0
    assert mp.mass == 1.0
    np.testing.assert_allclose(mp.com, c, atol=1e-15)
    # about c: the box moved by -c plus the point at p - c
    I = box_inertia(0.6, 0.6, 0.4, 0.02) + point_inertia(0.6, -c)
    I += point_inertia(0.4, np.array([0.25, 0.15, -0.05]) - c)
    np.testing.assert_allclose(mp.inertia, I, atol=1e-15)
    # spelled out: ixy = -(0.6 * cx cy + 0.4 (px - cx)(py - cy)), all three products non-zero
    ixy = -(0.6 * c[0] * c[1] + 0.4 * (0.25 - c[0]) * (0.15 - c[1]))
    assert abs(mp.inertia[0, 1] - ixy) < 1e-15
    assert np.all(np.abs(mp.inertia[[0, 0, 1], [1, 2, 2]]) > 1e-4)


def test_point_mass_round_trips_through_the_urdf(tmp_path: Path) -> None:
    spec = AssemblySpec(
        name="pm",
        plate=PlateSpec(
            vertices=tuple(map(tuple, regular_polygon_vertices(6, 0.3))),
            mass=0.3,
            cg_offset=(0.01, -0.02, 0.0),
            point_masses=(PointMass(0.2, (0.2, 0.1, 0.03)), PointMass(0.1, (-0.1, 0.2, -0.02))),
        ),
        mounts=tuple((float(x), float(y), 0.0) for x, y in regular_polygon_vertices(6, 0.3)),
    )
    am = check_round_trip(spec, tmp_path / "pm.urdf")
    I = am.geometry.payload_inertia_cg
    assert abs(I[0, 2]) > 1e-6 and abs(I[1, 2]) > 1e-6  # ixz, iyz written and read back
    assert "<sphere" in (tmp_path / "pm.urdf").read_text()  # the point masses are drawn


# --------------------------------------------------------------------------- presets and mounts
PRESET_SHAPES = [
    {"preset": "triangle", "sides": [0.5, 0.4, 0.3], "mass": 0.2, "cg": [0.02, 0.01, 0]},
    {"preset": "rectangle", "size": [0.6, 0.4], "mass": 0.5, "cg": [0.05, 0.02, 0.01]},
    {"preset": "polygon", "sides": 7, "radius": 0.35, "density": 1200.0, "thickness": 0.004},
    {
        "preset": "L",
        "size": [0.6, 0.5],
        "leg_width": [0.2, 0.15],
        "mass": 0.3,
        "point_masses": [{"mass": 0.1, "position": [0.5, 0.05, 0.0]}],
        "mounts": "boundary",
        "drones": 5,
    },
    {"preset": "box", "size": [0.4, 0.3], "height": 0.2, "mass": 0.6, "cg": [0, 0, -0.05]},
    {
        "preset": "vertices",
        "vertices": [[0, 0], [0.5, 0], [0.6, 0.3], [0.2, 0.5], [-0.1, 0.3]],
        "mass": 0.4,
        "mounts": [[0, 0], [0.5, 0, 0.01], [0.2, 0.5]],
        "mount_yaw_deg": [0, 45, 90],
    },
]


@pytest.mark.parametrize("data", PRESET_SHAPES, ids=lambda d: d["preset"])
def test_every_preset_round_trips(tmp_path: Path, data: dict) -> None:  # type: ignore[type-arg]
    shape = shape_from_dict(data, default_name="s")
    spec = build_assembly(shape)
    am = check_round_trip(spec, tmp_path / "s.urdf")
    # the payload frame is at the outline's centroid: the mesh is centred there
    v = np.array(
        [
            [float(x) for x in ln.split()[1:3]]
            for ln in (tmp_path / "meshes" / "s_payload.obj").read_text().splitlines()
            if ln.startswith("v ")
        ]
    )
    _, c = polygon_area_centroid(v[: len(v) // 2])
    np.testing.assert_allclose(c, 0.0, atol=1e-12)
    assert am.n == len(spec.mounts)


def test_density_gives_mass() -> None:
    shape = shape_from_dict(
        {"preset": "rectangle", "size": [0.5, 0.4], "density": 2700.0, "thickness": 0.003}
    )
    assert abs(build_assembly(shape).plate.mass - 2700.0 * 0.2 * 0.003) < 1e-12


def test_regular_polygon_and_boundary_points() -> None:
    v = regular_polygon_vertices(5, 0.3, math.pi / 2)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.3)
    sides = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
    np.testing.assert_allclose(sides, 2 * 0.3 * math.sin(math.pi / 5))
    np.testing.assert_allclose(v[0], [0.0, 0.3], atol=1e-15)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(boundary_points(square, 4), square, atol=1e-15)
    np.testing.assert_allclose(
        boundary_points(square, 8, start=0.0625),
        [[0.25, 0], [0.75, 0], [1, 0.25], [1, 0.75], [0.75, 1], [0.25, 1], [0, 0.75], [0, 0.25]],
        atol=1e-15,
    )


def test_box_mounts_on_top_face_and_cg_below(tmp_path: Path) -> None:
    am = AssemblyModel(ROOT / "urdf" / "box_below_4.urdf")
    geo = am.geometry
    for d in geo.drones:
        assert abs(d.p_body_sensor[2] - 0.1) < 1e-15  # z = +height/2
    assert geo.p_body_cg[2] < 0
    assert np.all(geo.d_body_cg_mounts[:, 2] > 0.1)  # d_i has a z component


def test_l_shape_cg_outside_the_mounts_convex_hull() -> None:
    geo = AssemblyModel(ROOT / "urdf" / "l_shape_4.urdf").geometry
    mounts = np.array([d.p_body_sensor[:2] for d in geo.drones])
    assert Delaunay(mounts).find_simplex(geo.p_body_cg[:2]) < 0  # outside
    assert geo.p_body_cg[0] - mounts[:, 0].max() > 0.1  # by more than 10 cm


def test_radial_and_full_rpy_mounts(tmp_path: Path) -> None:
    import pinocchio as pin

    base = {"preset": "polygon", "sides": 5, "radius": 0.3, "mass": 0.3}
    am = AssemblyModel(write_shape({**base, "mount_yaw_deg": "radial"}, tmp_path / "r.urdf"))
    for d in am.geometry.drones:
        x_axis = d.R_body_sensor[:, 0]
        np.testing.assert_allclose(x_axis[:2], d.p_body_sensor[:2] / 0.3, atol=1e-12)
    rpy = [[10, -5, 30], [0, 0, 72], [0, 20, 0], [-15, 0, 0], [5, 5, 5]]
    am = AssemblyModel(write_shape({**base, "mount_rpy_deg": rpy}, tmp_path / "f.urdf"))
    for d, r in zip(am.geometry.drones, rpy, strict=True):
        R = pin.rpy.rpyToMatrix(np.radians(r))
        np.testing.assert_allclose(d.R_body_sensor, R, atol=1e-12)


def test_drones_may_differ_in_mass_and_arm_length(tmp_path: Path) -> None:
    drones = [
        {"type": "hector"},
        {"mass": 1.5, "arm_length": 0.15},
        {"mass": 0.8},
        {"inertia": [0.01, 0.01, 0.02]},
    ]
    data = {"preset": "rectangle", "size": [0.6, 0.4], "mass": 0.5, "drone": drones}
    spec = build_assembly(shape_from_dict(data))
    am = check_round_trip(spec, tmp_path / "mixed.urdf")
    assert [d.mass for d in am.geometry.drones] == [1.0, 1.5, 0.8, 1.0]
    # without an explicit inertia a drone type scales as a similar airframe: m L^2
    np.testing.assert_allclose(
        am.geometry.drones[1].inertia_sensor_com,
        np.diag(np.array([0.0078, 0.0078, 0.01476]) * 1.5 * (0.15 / 0.12) ** 2),
        atol=1e-15,
    )
    np.testing.assert_allclose(
        np.diag(am.geometry.drones[3].inertia_sensor_com), [0.01, 0.01, 0.02]
    )
    assert drone_of_type() == DroneSpec()


# --------------------------------------------------------------------------- shape-file errors
@pytest.mark.parametrize(
    ("data", "key", "fragment"),
    [
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "colour": "red"},
            "colour",
            "unknown key",
        ),
        ({"preset": "hexagon", "mass": 1}, "preset", "must be one of"),
        ({"preset": "rectangle", "mass": 1}, "size", "needs size"),
        ({"preset": "rectangle", "size": [0.6], "mass": 1}, "size", "list of 2 numbers"),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "radius": 1, "mass": 1},
            "radius",
            "does not apply",
        ),
        ({"preset": "rectangle", "size": [0.6, 0.4]}, "mass", "exactly one of mass"),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "density": 2},
            "mass",
            "exactly one",
        ),
        ({"preset": "rectangle", "size": [0.6, 0.4], "mass": -1}, "mass", "positive"),
        ({"preset": "polygon", "sides": 2, "radius": 0.3, "mass": 1}, "sides", "integer >= 3"),
        ({"preset": "triangle", "sides": [1, 1, 3], "mass": 1}, "sides", "triangle inequality"),
        (
            {"preset": "box", "size": [0.4, 0.4], "height": 0.2, "thickness": 0.1, "mass": 1},
            "thickness",
            "height, not thickness",
        ),
        (
            {"preset": "vertices", "vertices": [[0, 0], [0, 1], [1, 0]], "mass": 1},
            "vertices",
            "counter-clockwise",
        ),
        (
            {"preset": "vertices", "vertices": [[0, 0], [1, 0], [0, 1], [1, 1]], "mass": 1},
            "vertices[3]",
            "touches or crosses edge 1-2",
        ),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "drones": 3},
            "drones",
            "one per vertex",
        ),
        (
            {
                "preset": "rectangle",
                "size": [0.6, 0.4],
                "mass": 1,
                "mounts": [[0, 0], [0.1, 0.1], [0.2, 0.2]],
            },
            "mounts",
            "one line",
        ),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "mounts": "boundary"},
            "drones",
            "number of drones",
        ),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "mount_yaw_deg": [1, 2]},
            "mount_yaw_deg",
            "one per drone",
        ),
        (
            {
                "preset": "rectangle",
                "size": [0.6, 0.4],
                "mass": 1,
                "point_masses": [{"mass": 0, "position": [0, 0, 0]}],
            },
            "point_masses[0].mass",
            "positive",
        ),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "drone": {"type": "blimp"}},
            "drone.type",
            "unknown drone type",
        ),
        (
            {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1, "drone": [{}, {}]},
            "drone",
            "one per drone",
        ),
    ],
)
def test_shape_errors_name_the_key(data: dict, key: str, fragment: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ShapeError) as info:
        shape_from_dict(data, "shape.yaml", default_name="s")
    err = info.value
    assert isinstance(err, ConfigError) and isinstance(err, ValueError)
    assert err.field == key and err.path == "shape.yaml"
    assert fragment in err.detail
    assert "\n" not in str(err)


def test_shape_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ShapeError, match="file not found"):
        load_shape(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("preset: rectangle\nsize: [0.6, 0.4\n")
    with pytest.raises(ShapeError, match=r"line \d+: YAML syntax error"):
        load_shape(bad)
    ok = tmp_path / "plate.yaml"
    ok.write_text("preset: rectangle\nsize: [0.6, 0.4]\nmass: 0.5\n")
    assert load_shape(ok).name == "plate"  # the name defaults to the file's stem


def test_shape_spec_is_validated_in_python_too() -> None:
    with pytest.raises(ShapeError, match="needs"):
        ShapeSpec(name="x", preset="polygon", radius=0.3, mass=1.0)
    good = ShapeSpec(name="x", preset="polygon", n_sides=4, radius=0.3, mass=1.0)
    with pytest.raises(ShapeError):
        dataclasses.replace(good, boundary_start=1.5)


# --------------------------------------------------------------------------- the command line
def test_make_urdf_cli_writes_and_checks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rect.urdf"
    argv = [
        "--preset",
        "rectangle",
        "--size",
        "0.6",
        "0.4",
        "--mass",
        "0.5",
        "--cg",
        "0.05",
        "0.02",
        "0",
        "--drones",
        "4",
        "--out",
        str(out),
    ]
    assert make_urdf.main(argv) == 0
    assert "4 drones, payload 0.5 kg" in capsys.readouterr().out
    geo = AssemblyModel(out).geometry
    np.testing.assert_allclose(geo.p_body_cg, [0.05, 0.02, 0.0])
    assert (
        make_urdf.main(
            [
                "--preset",
                "polygon",
                "--sides",
                "5",
                "--radius",
                "0.3",
                "--mass",
                "0.4",
                "--mount-yaw-deg",
                "radial",
                "--out",
                str(tmp_path / "p.urdf"),
            ]
        )
        == 0
    )
    assert AssemblyModel(tmp_path / "p.urdf").n == 5
    argv = [
        "--preset",
        "L",
        "--size",
        "0.6",
        "0.6",
        "--leg-width",
        "0.2",
        "--mass",
        "0.2",
        "--point-mass",
        "0.1",
        "0.55",
        "0.1",
        "0",
        "--mount",
        "0,0",
        "--mount",
        "0.2,0",
        "--mount",
        "0.2,0.6",
        "--mount",
        "0,0.6",
        "--name",
        "l_shape_4",
        "--out",
        str(tmp_path / "l_shape_4.urdf"),
    ]
    assert make_urdf.main(argv) == 0
    assert (tmp_path / "l_shape_4.urdf").read_bytes() == (
        ROOT / "urdf" / "l_shape_4.urdf"
    ).read_bytes()
    argv = [
        "--vertices",
        "0,0",
        "0.5,0",
        "0.4,0.3",
        "0,0.4",
        "--density",
        "2700",
        "--thickness",
        "0.003",
        "--mounts",
        "boundary",
        "--drones",
        "4",
        "--out",
        str(tmp_path / "q.urdf"),
    ]
    assert make_urdf.main(argv) == 0
    argv = [
        "--preset",
        "box",
        "--size",
        "0.4",
        "0.4",
        "--height",
        "0.2",
        "--mass",
        "0.3",
        "--point-mass",
        "0.5",
        "0.05",
        "0.03",
        "-0.08",
        "--name",
        "box_below_4",
        "--out",
        str(tmp_path / "box_below_4.urdf"),
    ]
    assert make_urdf.main(argv) == 0
    assert (tmp_path / "box_below_4.urdf").read_bytes() == (
        ROOT / "urdf" / "box_below_4.urdf"
    ).read_bytes()


def test_make_urdf_from_yaml_matches_the_python_function(tmp_path: Path) -> None:
    src = ROOT / "urdf" / "shapes" / "pentagon_5.yaml"
    assert (
        make_urdf.main(
            ["--from-yaml", str(src), "--out", str(tmp_path / "pentagon_5.urdf"), "--no-check"]
        )
        == 0
    )
    assert (tmp_path / "pentagon_5.urdf").read_bytes() == (
        ROOT / "urdf" / "pentagon_5.urdf"
    ).read_bytes()


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (
            ["--preset", "polygon", "--sides", "5", "--mass", "1"],
            "--radius: preset 'polygon' needs",
        ),
        (["--preset", "rectangle", "--size", "0.6", "0.4"], "--mass: give exactly one of mass"),
        (["--mass", "1"], "give an outline"),
        (
            ["--vertices", "0,0", "1;0", "0,1", "--mass", "1"],
            "--vertices: expected 2 comma-separated",
        ),
        (
            [
                "--preset",
                "rectangle",
                "--size",
                "0.6",
                "0.4",
                "--mass",
                "1",
                "--mount",
                "0,0",
                "--mount",
                "0.1,0.1",
                "--mount",
                "0.2,0.2",
            ],
            "--mounts/--mount: the 3 mount point(s) lie on one line",
        ),
        (["--from-yaml", "x.yaml", "--mass", "3"], "drop --mass"),
        (["--from-yaml", "/nonexistent/x.yaml"], "file not found"),
    ],
)
def test_make_urdf_cli_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str
) -> None:
    assert make_urdf.main([*argv, "--out", str(tmp_path / "x.urdf")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ct-pin make-urdf: error: ") and fragment in err
    assert err.count("\n") == 1
    assert not (tmp_path / "x.urdf").exists()


def test_register_adds_the_subcommand(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser(prog="ct-pin")
    sub = parser.add_subparsers(dest="command", required=True)
    make_urdf.register(sub)
    args = parser.parse_args(
        [
            "make-urdf",
            "--preset",
            "rectangle",
            "--size",
            "0.5",
            "0.5",
            "--mass",
            "0.2",
            "--out",
            str(tmp_path / "r.urdf"),
        ]
    )
    assert args.func(args) == 0
    assert AssemblyModel(tmp_path / "r.urdf").n == 4
    bad = parser.parse_args(
        [
            "make-urdf",
            "--preset",
            "box",
            "--size",
            "1",
            "1",
            "--mass",
            "1",
            "--out",
            str(tmp_path / "b.urdf"),
        ]
    )
    with pytest.raises(CtPinError, match="--height"):
        bad.func(bad)  # ct-pin's main turns this into a one-line message and exit status 2


# ---------------------------------------------------------------------------- issue 15
NOT_SIMPLE = [
    ("duplicate vertex", [[0, 0], [1, 0], [1, 0], [0, 1]], "vertices[2]", "coincide"),
    ("duplicate, far apart", [[1, 1], [3, 1], [3, 3], [1, 1], [0, 2]], "vertices[3]", "coincide"),
    ("zero-width spike", [[0, 0], [1, 0], [1, 1], [0.5, 1], [0.5, 2], [0.5, 1.0 + 1e-7], [0, 1]],
     "vertices[4]", "folds back"),
    ("spike along an edge", [[0, 0], [2, 0], [1, 0], [3, 0], [3, 1], [0, 1]], "vertices[1]",
     "folds back"),
    ("vertex touching an edge", [[0, 0], [2, 0], [2, 2], [1, 0], [0, 2]], "vertices[2]",
     "touches or crosses"),
    ("bow tie", [[0, 0], [1, 1], [1, 0], [0, 1]], "vertices[2]", "touches or crosses"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("vertices", "field", "words"), [c[1:] for c in NOT_SIMPLE], ids=[c[0] for c in NOT_SIMPLE]
)
def test_outlines_that_are_not_simple_polygons_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], vertices: list, field: str, words: str
) -> None:
    with pytest.raises(ShapeError) as info:
        shape_from_dict({"preset": "vertices", "vertices": vertices, "mass": 1}, "s.yaml", "s")
    assert info.value.field is not None and info.value.field.startswith(field)
    assert words in info.value.detail
    args = ["--vertices", *(f"{x},{y}" for x, y in vertices), "--mass", "1"]
    assert make_urdf.main([*args, "--out", str(tmp_path / "x.urdf")]) == 2
    err = capsys.readouterr().err
    assert "--vertices" in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_simple_outlines_stay_accepted() -> None:
    from ct_pin.model.shapes import simple_polygon_problem

    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert simple_polygon_problem(square) is None
    collinear = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]], float)  # a straight vertex
    assert simple_polygon_problem(collinear) is None
    l_shape = np.array([[0, 0], [0.6, 0], [0.6, 0.2], [0.2, 0.2], [0.2, 0.6], [0, 0.6]], float)
    assert simple_polygon_problem(l_shape) is None
    tiny = square * 1e-4  # tolerances scale with the outline
    assert simple_polygon_problem(tiny) is None


def test_two_explicit_mounts_on_one_point_are_refused() -> None:
    data = {"preset": "rectangle", "size": [0.6, 0.4], "mass": 1,
            "mounts": [[0, 0], [0.6, 0], [0.6, 0], [0, 0.4]]}  # fmt: skip
    with pytest.raises(ShapeError, match="mounts 1 and 2 coincide") as info:
        write_shape(data, Path("/nonexistent/never-written.urdf"))
    assert info.value.field == "mounts[2]"
