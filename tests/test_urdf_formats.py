"""xacro and MJCF models of an assembly (issue 16): the same model and flight as the URDF twin.

``urdf/examples/plate_ballast.urdf``, its xacro twin ``plate_ballast.urdf.xacro`` (macros, the
ballast as arguments) and its MJCF twin ``plate_ballast.xml`` are written by hand, each in its
own idiom, so that agreement to 1e-9 checks three independent readings of one assembly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ct_pin
from ct_pin.cli.main import main as cli_main
from ct_pin.errors import ConfigError, UrdfError
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim.run import run as sim_run
from tests.conftest import CONFIGS, ROOT

EXAMPLES = ROOT / "urdf" / "examples"
URDF = EXAMPLES / "plate_ballast.urdf"
XACRO = EXAMPLES / "plate_ballast.urdf.xacro"
MJCF = EXAMPLES / "plate_ballast.xml"
TUNED = CONFIGS / "paper_triangle_tuned.yaml"
#: The xacro arguments that make its twin plate_ballast.urdf (the defaults differ).
TWIN_ARGS = {"ballast_mass": 0.15, "ballast_x": 0.12, "ballast_y": 0.06}


def _same_model(a: AssemblyModel, b: AssemblyModel, tol: float = 1e-9) -> None:
    ga, gb = a.geometry, b.geometry
    assert ga.n == gb.n
    assert abs(ga.payload_mass - gb.payload_mass) < tol
    np.testing.assert_allclose(gb.p_body_cg, ga.p_body_cg, rtol=0, atol=tol)
    np.testing.assert_allclose(gb.payload_inertia_cg, ga.payload_inertia_cg, rtol=0, atol=tol)
    np.testing.assert_allclose(
        b.model.inertias[1].matrix(), a.model.inertias[1].matrix(), rtol=0, atol=tol
    )
    for da, db, fa, fb in zip(ga.drones, gb.drones, a.drone_frames, b.drone_frames, strict=True):
        assert da.name == db.name and abs(da.mass - db.mass) < tol
        for field in ("p_body_sensor", "R_body_sensor", "p_sensor_com", "inertia_sensor_com",
                      "p_sensor_rotors", "axis_sensor_rotors"):  # fmt: skip
            np.testing.assert_allclose(
                getattr(db, field), getattr(da, field), rtol=0, atol=tol, err_msg=field
            )
        np.testing.assert_array_equal(db.rotor_spin, da.rotor_spin)
        np.testing.assert_allclose(fb.jMs.homogeneous, fa.jMs.homogeneous, rtol=0, atol=tol)
        for ra, rb in zip(fa.rotor_frame_ids, fb.rotor_frame_ids, strict=True):
            np.testing.assert_allclose(
                b.model.frames[rb].placement.homogeneous,
                a.model.frames[ra].placement.homogeneous,
                rtol=0,
                atol=tol,
            )


# --------------------------------------------------------------------------- xacro
def test_xacro_twin_loads_to_the_urdf_model() -> None:
    am = AssemblyModel(XACRO, urdf_args=TWIN_ARGS)
    assert am.source_format == "xacro" and am.payload_links == ("payload", "ballast")
    _same_model(AssemblyModel(URDF), am)


def test_xacro_arguments_are_applied() -> None:
    """Without the arguments, the file's defaults (0.1 kg at the centre) make another payload."""
    am = AssemblyModel(XACRO)
    geo = am.geometry
    assert abs(geo.payload_mass - 0.4) < 1e-12
    # CG: the 0.1 kg ballast 0.02 m below the plate's centre
    np.testing.assert_allclose(geo.p_body_cg, [0, 0, -0.02 * 0.1 / 0.4], rtol=0, atol=1e-12)
    assert abs(AssemblyModel(XACRO, urdf_args={"ballast_mass": 0.5}).geometry.payload_mass
               - 0.8) < 1e-12  # fmt: skip


def test_xacro_errors_are_one_line_naming_the_argument(tmp_path: Path) -> None:
    with pytest.raises(UrdfError) as info:
        AssemblyModel(XACRO, urdf_args={"balast_mass": 0.2})
    assert info.value.element == "xacro argument 'balast_mass'"
    assert "ballast_mass" in info.value.detail  # the arguments it has
    with pytest.raises(UrdfError, match=r"xacro arguments: they apply to a \*\.xacro file only"):
        AssemblyModel(URDF, urdf_args={"ballast_mass": 0.2})
    bad = tmp_path / "bad.urdf.xacro"
    bad.write_text(XACRO.read_text().replace("$(arg ballast_y)", "$(arg nowhere)"))
    with pytest.raises(UrdfError) as info:
        AssemblyModel(bad)
    assert "xacro could not expand it" in info.value.detail and "nowhere" in info.value.detail
    assert "\n" not in str(info.value)


def test_xacro_elements_in_a_plain_urdf_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "plate.urdf"  # xacro content under a .urdf name: never expanded
    p.write_text(XACRO.read_text())
    with pytest.raises(UrdfError) as info:
        AssemblyModel(p)
    assert info.value.element == "element <xacro:arg> 'ballast_mass'"
    assert "name the file *.xacro" in info.value.detail


def test_scenario_urdf_args_are_validated() -> None:
    sc = ct_pin.load_scenario(TUNED, {"urdf": str(XACRO), "urdf_args": TWIN_ARGS})
    assert sc.urdf_args == TWIN_ARGS
    _same_model(AssemblyModel(URDF), AssemblyModel.from_scenario(sc))
    with pytest.raises(ConfigError, match=r"urdf_args\.ballast_mass"):
        ct_pin.load_scenario(TUNED, {"urdf_args": {"ballast_mass": [1, 2]}})


# --------------------------------------------------------------------------- MJCF
def test_mjcf_twin_loads_to_the_urdf_model() -> None:
    am = AssemblyModel(MJCF)
    assert am.source_format == "mjcf" and am.payload_links == ("payload", "ballast")
    assert am.name == "plate_ballast"
    _same_model(AssemblyModel(URDF), am)
    # the payload's pose in <worldbody> (z = 0.5 m) does not move frame B
    assert am.model.jointPlacements[1].isIdentity()
    names = {g.name for g in am.visual_model().geometryObjects}
    assert {"payloadGeom_0", "ballastGeom_0", "drone_1Geom_0"} <= names


@pytest.mark.parametrize(
    ("old", "new", "element", "words"),
    [
        ('<freejoint name="payload_free"/>', "", "body 'payload'", "<freejoint/>"),
        ('<inertial pos="0 0 0" mass="0.15" diaginertia="2.4e-05 2.4e-05 2.4e-05"/>',
         '<joint name="wobble" type="hinge"/><inertial pos="0 0 0" mass="0.15" '
         'diaginertia="2.4e-05 2.4e-05 2.4e-05"/>',
         "<joint> 'wobble' in body 'ballast'", "one rigid body"),
        ('<motor site="drone_2_rotor_3" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>', "",
         "site 'drone_2_rotor_3'", "<motor site=...>"),
        ('<motor site="drone_2_rotor_3" gear="0 0 1 0 0 0.016"',
         '<motor site="drone_2_rotor_3" gear="0 0 1 0 0 0"',
         "<motor> of site 'drone_2_rotor_3'", "must not be 0"),
        ('<motor site="drone_2_rotor_3" gear="0 0 1 0 0 0.016"',
         '<motor site="drone_2_rotor_3" gear="1 0 0 0 0 0.016"',
         "<motor> of site 'drone_2_rotor_3'", "'0 0 1 0 0 G'"),
        ('<site name="drone_3_ft"/>', "", "body 'drone_3'", "no F/T sensor"),
        ("  </worldbody>", '    <body name="loose"/>\n  </worldbody>', "worldbody",
         "exactly one body"),
        ('<geom type="sphere" size="0.02" rgba="0.3 0.3 0.35 1"/>',
         '<geom type="mesh" mesh="blob"/>', "body 'ballast'", 'file=""'),
    ],
)  # fmt: skip
def test_mjcf_refusals_name_the_element_and_the_rule(
    tmp_path: Path, old: str, new: str, element: str, words: str
) -> None:
    text = MJCF.read_text()
    assert old in text
    text = text.replace(old, new, 1)
    if 'mesh="blob"' in text:
        text = text.replace(
            "<worldbody>", '<asset><mesh name="blob" file=""/></asset>\n  <worldbody>'
        )
    p = tmp_path / "x.xml"
    p.write_text(text)
    with pytest.raises(UrdfError) as info:
        AssemblyModel(p)
    assert info.value.element == element and words in info.value.detail, str(info.value)


def test_cli_refuses_a_bad_mjcf_with_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "x.xml"
    p.write_text(MJCF.read_text().replace('<site name="drone_3_ft"/>', "", 1))
    status = cli_main(["run", str(TUNED), "--set", f"urdf={p}", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1
    assert "body 'drone_3'" in err and "no F/T sensor" in err


# --------------------------------------------------------------------------- flights
def test_twins_fly_the_same_trajectory() -> None:
    """A 1 s run of the tuned preset: the xacro and MJCF twins reproduce the URDF's log."""
    ref = ct_pin.load_scenario(TUNED, {"urdf": str(URDF), "duration": 1.0})
    log = sim_run(ref).log
    for overrides in ({"urdf": str(XACRO), "urdf_args": TWIN_ARGS}, {"urdf": str(MJCF)}):
        sc = ct_pin.load_scenario(TUNED, {**overrides, "duration": 1.0})
        twin = sim_run(sc).log  # the run loads the model with the scenario's urdf_args
        assert twin["q"].shape == log["q"].shape
        assert np.ptp(log["q"][:, 2]) > 1e-3  # it moved
        for key in ("q", "velocity", "omega", "thrust", "ft_meas"):
            np.testing.assert_allclose(twin[key], log[key], rtol=0, atol=1e-9, err_msg=key)
