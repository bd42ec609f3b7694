"""The CLI as a user runs it: exit status, messages, outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ct_pin.cli.main import main
from tests.conftest import CONFIGS


def test_run_writes_results_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    code = main(
        [
            "run",
            str(CONFIGS / "paper_triangle_tuned.yaml"),
            "--out",
            str(out),
            "--quiet",
            "--set",
            "duration=1.0",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "final position error" in text and str(out) in text
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(1.0)
    for name in (
        "overview",
        "fig3_fl_surface",
        "fig4_pose_drone1",
        "fig5_fl_drone1",
        "fig6_contact_drone1",
    ):
        assert (out / "plots" / f"{name}.png").stat().st_size > 10_000
    assert main(["plot", str(out)]) == 0


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["run", "does_not_exist.yaml"], "file not found"),
        (
            ["run", str(CONFIGS / "paper_triangle_tuned.yaml"), "--set", "rates.log_hz=7"],
            "rates.log_hz",
        ),
        (["run", str(CONFIGS / "paper_triangle_tuned.yaml"), "--set", "nope"], "FIELD=VALUE"),
        (["plot", "/nonexistent_dir"], "not a run directory"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert words in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------- issue 15
TUNED = CONFIGS / "paper_triangle_tuned.yaml"
PAYLOAD_INERTIA = (
    '<inertia ixx="0.000786303155006858" ixy="0.000124667738885556" ixz="0" '
    'iyy="0.00245147462277092" iyz="0" izz="0.00323444444444444"/>'
)


def _urdf(tmp: Path, old: str, new: str) -> Path:
    from tests.conftest import PAPER_URDF

    text = PAPER_URDF.read_text()
    assert old in text
    text = text.replace(old, new).replace(
        'filename="meshes/', f'filename="{PAPER_URDF.parent}/meshes/'
    )
    p = tmp / "bad.urdf"
    p.write_text(text)
    return p


def _scenario(tmp: Path, body: str) -> Path:
    p = tmp / "bad.yaml"
    p.write_text(f"base: {TUNED}\nduration: 0.05\n{body}\n")
    return p


def _deep(n: int) -> str:
    return "[" * n + "]" * n


# (name, a function of tmp_path giving the command's arguments, words the one line must hold)
HOSTILE = [
    ("deep YAML file", lambda t: ["run", str(_write(t, "d.yaml", f"duration: {_deep(5000)}"))],
     ["d.yaml", "nested too deeply"]),
    ("deep --set", lambda t: ["run", str(TUNED), "--set", f"goal={_deep(5000)}"],
     ["--set goal", "nested too deeply"]),
    ("seed -1", lambda t: ["run", str(TUNED), "--set", "seed=-1"], ["seed", ">= 0"]),
    ("a base whose urdf is a number",
     lambda t: ["run", str(_write(t, "child.yaml", f"base: {_write(t, 'b.yaml', 'urdf: 5')}"))],
     ["urdf", "must be a string"]),
    ("zero payload inertia",
     lambda t: ["run", str(_scenario(t, f"urdf: {_urdf(t, PAYLOAD_INERTIA, '<inertia/>')}"))],
     ["bad.urdf", "link 'payload'", "positive definite"]),
    ("NaN payload inertia",
     lambda t: ["run", str(_scenario(t, "urdf: " + str(_urdf(t, 'ixx="0.000786303155006858"',
                                                                 'ixx="nan"'))))],
     ["bad.urdf", "link 'payload'", "finite"]),
    ('<mesh filename="">',
     lambda t: ["run", str(_scenario(t, "urdf: " + str(_urdf(
         t, 'filename="meshes/paper_triangle_payload.obj"', 'filename=""'))))],
     ["bad.urdf", "link 'payload'", 'filename=""']),
    ("a URDF Pinocchio refuses",
     lambda t: ["run", str(_scenario(t, "urdf: " + str(_urdf(
         t, "</robot>", '<joint name="j" type="fixed"><parent link="payload"/>'
         '<child link="ghost"/></joint></robot>'))))],
     ["bad.urdf", "Pinocchio could not load it", "ghost"]),
    ("duration 1e9", lambda t: ["run", str(_scenario(t, "duration: 1e9"))],
     ["bad.yaml", "duration:", "GiB", "memory"]),
    ("FL grid of 1e5", lambda t: ["run", str(TUNED), "--set", "controller.fuzzy.grid=100000"],
     ["paper_triangle_tuned.yaml", "controller.fuzzy.grid", "memory"]),
    ("thrust_max too small for the margin",
     lambda t: ["run", str(_scenario(
         t, "rotors: {thrust_max: 0.6}\nallocator: {type: qp, margin: 0.5}"))],
     ["bad.yaml", "allocator.margin", "rotors.thrust_max"]),
    ("the paper thrust law with the qp",
     lambda t: ["run", str(_scenario(t, "allocator: {type: qp}"))],
     ["bad.yaml", "controller.thrust_law", "feedforward"]),
    ("the paper thrust law with --allocator weighted_pinv",
     lambda t: ["run", str(TUNED), "--allocator", "weighted_pinv"],
     ["paper_triangle_tuned.yaml", "controller.thrust_law", "feedforward"]),
    ("a tiny torque_weight",
     lambda t: ["run", str(TUNED), "--set",
                "allocator={type: weighted_pinv, torque_weight: 1e-30}"],
     ["paper_triangle_tuned.yaml", "allocator.torque_weight", "numerically singular"]),
    ("a stuck rotor above thrust_max",
     lambda t: ["run", str(_scenario(t, "faults: [{kind: rotor_stuck, drone: 1, thrust: 100}]"))],
     ["bad.yaml", "faults[0].thrust", "thrust_max"]),
    ("name ../../x", lambda t: ["run", str(TUNED), "--set", "name=../../x"],
     ["name:", "plain name"]),
]  # fmt: skip


@pytest.mark.parametrize(("make", "words"), [h[1:] for h in HOSTILE], ids=[h[0] for h in HOSTILE])
def test_hostile_input_is_one_line_naming_file_and_field_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str],
    make: object, words: list[str],
) -> None:  # fmt: skip
    """capfd: what C++ code (Pinocchio's URDF parser) writes to fd 2 counts too."""
    monkeypatch.chdir(tmp_path)  # a default run directory would go to tmp_path/runs
    args = make(tmp_path)  # type: ignore[operator]
    before = set(tmp_path.iterdir())
    code = main([*args, "--quiet", "--no-plots"])
    err = capfd.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], lines[0]
    assert set(tmp_path.iterdir()) == before, "something was written"
    assert not (tmp_path.parent.parent / "x").exists()


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text + "\n")
    return p


def _run_dir(tmp: Path) -> Path:
    from ct_pin.config.scenario import load_scenario, replace_field
    from ct_pin.sim.run import run

    out = tmp / "r"
    run(replace_field(load_scenario(TUNED), "duration", 0.05), out)
    return out


@pytest.mark.parametrize("command", ["plot", "replay"])
@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("summary.json", '{"exit_status": "compl', "not valid JSON"),
        ("summary.json", "\xff\xfe", "not valid JSON"),
        ("summary.json", "[1, 2]", "not a JSON object"),
        ("config.yaml", "urdf: [unclosed\n", "YAML syntax error"),
        ("config.yaml", "- just\n- a list\n", "not a mapping"),
        ("log.npz", "PK not a zip", "unreadable"),
    ],
)
def test_plot_and_replay_of_a_corrupt_run_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, name: str, text: str,
    words: str,
) -> None:  # fmt: skip
    out = _run_dir(tmp_path)
    (out / name).write_text(text)
    args = [command, str(out)] + (
        ["--html", str(tmp_path / "x.html")] if command == "replay" else []
    )
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert str(out / name) in err and words in err, err
    assert not (tmp_path / "x.html").exists()


def test_a_run_with_a_custom_rule_file_plots_and_reruns_from_anywhere(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    from ct_pin.config.scenario import load_scenario

    folder = tmp_path / "study"
    folder.mkdir()
    shutil.copy(CONFIGS / "fuzzy" / "paper_table1.yaml", folder / "my_rules.yaml")
    sc = _write(folder, "sc.yaml", f"base: {TUNED}\nduration: 0.05\n"
                "controller: {fuzzy: {rules: my_rules.yaml}}")  # fmt: skip
    monkeypatch.chdir(folder)
    assert main(["run", "sc.yaml", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert (tmp_path / "r" / "plots" / "fig3_fl_surface.png").stat().st_size > 10_000
    monkeypatch.chdir(tmp_path.parent)  # elsewhere: the saved config still names the rules
    saved = load_scenario(tmp_path / "r" / "config.yaml")
    assert Path(saved.controller.fuzzy.rules).name == "my_rules.yaml"
    args = ["run", str(tmp_path / "r" / "config.yaml"), "--out", str(tmp_path / "again")]
    assert main([*args, "--quiet", "--no-plots"]) == 0
    assert (
        json.loads((tmp_path / "again" / "summary.json").read_text())["final_position_error_m"]
        == (json.loads((tmp_path / "r" / "summary.json").read_text())["final_position_error_m"])
    )
    assert sc.is_file()
    capsys.readouterr()


def test_help_states_the_exit_statuses(capsys: pytest.CaptureFixture[str]) -> None:
    from ct_pin.errors import EXIT_STATUS_TEXT

    for args in (["--help"], ["run", "--help"], ["compare", "--help"], ["sweep", "--help"]):
        with pytest.raises(SystemExit):
            main(args)
        text = capsys.readouterr().out
        for code in ("0 ", "1 ", "2 ", "130", "143"):
            assert f"  {code}" in text, (args, text)
        assert "--force" in text or args != ["run", "--help"]
    assert "INCOMPLETE" in EXIT_STATUS_TEXT
