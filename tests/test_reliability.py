"""Bad input, runtime faults, interruption, crashes, model mismatch (issue 7)."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ct_pin.cli.main import main
from ct_pin.config.scenario import ControllerConfig, load_scenario, replace_field
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import paper_rule_base
from ct_pin.control.reference import Reference
from ct_pin.errors import SimulationError
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import ObjectState, object_state
from ct_pin.sim.layout import Seg
from ct_pin.sim.run import Simulation, run
from ct_pin.spatial import rotation_zxy
from tests import stage_calls
from tests.conftest import CONFIGS, PAPER_URDF, WAIT_BUDGET_S

TUNED = CONFIGS / "paper_triangle_tuned.yaml"


def _cli_error(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _scenario_text(extra: str, urdf: Path = PAPER_URDF) -> str:
    return f"urdf: {urdf}\nduration: 0.05\n{extra}\n"


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ("duration: [1, 2\n", "YAML syntax error"),
        ("controler: {type: fuzzy}", "controler: unknown key"),
        ("duration: fast", "duration: must be a number"),
        ("rotors: {thrust_min: 5.0, thrust_max: 4.0}", "rotors.thrust_max: must be greater"),
        ("rates: {sim_hz: 1000, control_hz: 300}", "rates.control_hz: must divide"),
        ("goal: {position: [80, 0, 1]}", "lies outside the workspace"),
        ("allocator: {type: magic}", "allocator.type: must be one of 'pinv'"),
        ("allocator: {type: qp, solver: gurobi}", "installed: "),
        (
            "faults: [{kind: rotor_effectiveness, drone: 7}]",
            "faults[0].drone: drone 7 does not exist",
        ),
        ("faults: [{kind: rotor_effectiveness, effectiveness: 1.5}]", "faults[0].effectiveness"),
    ],
)
def test_bad_scenario_values(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], body: str, words: str
) -> None:
    p = _write(tmp_path, "bad.yaml", _scenario_text(body))
    line = _cli_error(
        ["run", str(p), "--quiet", "--no-plots", "--out", str(tmp_path / "o")], capsys
    )
    assert "bad.yaml" in line and words in line
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_missing_and_unreadable_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "file not found" in _cli_error(["run", str(tmp_path / "nope.yaml")], capsys)
    d = tmp_path / "adir.yaml"
    d.mkdir()
    assert "cannot read" in _cli_error(["run", str(d)], capsys)


def test_bad_urdfs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = _write(tmp_path, "m.yaml", _scenario_text("", tmp_path / "none.urdf"))
    assert "none.urdf: file not found" in _cli_error(["run", str(missing)], capsys)
    bad_xml = _write(tmp_path, "x.urdf", "<robot name='x'><link name='payload'>")
    p = _write(tmp_path, "x.yaml", _scenario_text("", bad_xml))
    assert "malformed XML" in _cli_error(["run", str(p)], capsys)
    text = PAPER_URDF.read_text().replace('<mass value="0.2"/>', '<mass value="-0.2"/>')
    neg = _write(
        tmp_path, "neg.urdf", text.replace("meshes/", str(PAPER_URDF.parent / "meshes") + "/")
    )
    p = _write(tmp_path, "n.yaml", _scenario_text("", neg))
    line = _cli_error(["run", str(p)], capsys)
    assert "link 'payload'" in line and "positive" in line


def test_rule_table_of_wrong_shape(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    rules = yaml.safe_load((CONFIGS / "fuzzy" / "paper_table1.yaml").read_text())
    rules["rules"] = rules["rules"][:4]
    rp = tmp_path / "rules.yaml"
    rp.write_text(yaml.safe_dump(rules))
    p = _write(tmp_path, "r.yaml", _scenario_text(f"controller: {{fuzzy: {{rules: {rp}}}}}"))
    line = _cli_error(["run", str(p)], capsys)
    assert "rules.yaml" in line and "5x5" in line


def _check_run_dir(out: Path) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "log.npz") as z:
        assert z["t"].size >= 1 and np.all(np.isfinite(z["q"]))
    assert (out / "config.yaml").exists()
    load_scenario(out / "config.yaml")  # enough to rerun
    return summary


FAULTS = [
    {"kind": "rotor_effectiveness", "at": 0.2, "drone": 1, "rotor": 2, "effectiveness": 0.3},
    {"kind": "rotor_stuck", "at": 0.2, "drone": 2, "rotor": 1, "thrust": 4.0},
    {"kind": "drone_lost", "at": 0.2, "drone": 3},
    {"kind": "sensor_bias", "at": 0.2, "drone": 1, "force": [0.5, 0, 0]},
    {"kind": "sensor_drift", "at": 0.2, "drone": 1, "torque": [0, 0.05, 0]},
    {"kind": "sensor_noise", "at": 0.2, "drone": 2, "force_std": 0.3},
    {"kind": "sensor_dropout", "at": 0.2, "drone": 2, "duration": 0.3},
]


@pytest.mark.parametrize("fault", FAULTS, ids=[f["kind"] for f in FAULTS])
def test_each_fault_leaves_a_complete_run_directory(tmp_path: Path, fault: dict) -> None:
    sc = replace_field(load_scenario(TUNED), "duration", 1.0)
    sc = replace_field(sc, "faults", [fault])
    sc = replace_field(sc, "fault_detection", {"inform_allocator": True, "delay": 0.05})
    sc = replace_field(
        replace_field(sc, "allocator.type", "qp"), "controller.thrust_law", "feedforward"
    )
    summary = _check_run_dir(run(sc, tmp_path).out_dir or tmp_path)
    assert any(fault["kind"] in e["event"] for e in summary["fault_events"])
    if fault["kind"] == "sensor_dropout":
        assert summary["ft_readings_held"] == 300  # 0.3 s at 1 kHz, one drone
    informed = any("allocator informed" in e["event"] for e in summary["fault_events"])
    # a stuck rotor keeps a fixed thrust, which rotor effectiveness cannot describe
    assert informed == (fault["kind"] in ("rotor_effectiveness", "drone_lost"))


def test_faults_act_on_the_plant_and_the_allocator() -> None:
    """Drone 3 lost at 0.01 s, the allocator told 0.02 s later: the fault injector writes the
    EFFECTIVENESS segment the plant's motors read, and the compiled QP in the step (and the
    allocator called from Python) then gives drone 3 no thrust."""
    sc = replace_field(load_scenario(TUNED), "allocator.type", "qp")
    sc = replace_field(sc, "controller.thrust_law", "feedforward")
    sc = replace_field(sc, "faults", [{"kind": "drone_lost", "at": 0.01, "drone": 3}])
    sc = replace_field(sc, "fault_detection", {"inform_allocator": True, "delay": 0.02})
    sim = Simulation(sc)
    eff = sim.views[Seg.EFFECTIVENESS]
    assert np.shares_memory(sim.plant.motors.effectiveness, eff)
    assert sim.faults.next_time == pytest.approx(0.01)
    for _ in range(20):  # to t = 0.019 s: drone 3 lost, the allocator not yet told
        sim.step()
    np.testing.assert_array_equal(eff[2], 0.0)
    np.testing.assert_array_equal(eff[:2], 1.0)
    assert np.all(sim.plant.actual_thrusts[2] == 0.0)  # drone 3 gives no thrust
    assert sim.plant.motors.thrust[2].min() > 0.1  # though its motors are commanded
    assert sim.qp_thrusts[2].min() > 0.1  # the QP still counts on it
    for _ in range(20):
        sim.step()
    np.testing.assert_array_equal(sim.allocator.effectiveness, eff)
    assert np.allclose(sim.qp_thrusts[2], 0.0, atol=1e-6)  # the compiled QP knows it
    rec = sim.record(copy=True)
    res = sim.allocator.allocate(sim.views[Seg.R].copy(), rec.wrench_des_obj)
    assert np.allclose(res.rotor_thrusts[2], 0.0, atol=1e-6)  # and so does allocate()
    assert any("allocator informed" in e.description for e in sim.faults.events)


def test_fault_injector_writes_the_segments_in_place() -> None:
    """faults.update(t) switches faults on and off in the packed state at their times."""
    sc = replace_field(load_scenario(TUNED), "faults", [
        {"kind": "rotor_effectiveness", "at": 0.1, "duration": 0.1, "drone": 1, "rotor": 2,
         "effectiveness": 0.3},
        {"kind": "rotor_stuck", "at": 0.15, "drone": 2, "rotor": 4, "thrust": 1.5},
        {"kind": "sensor_dropout", "at": 0.12, "duration": 0.01, "drone": 3},
    ])  # fmt: skip
    sim = Simulation(sc)
    V, f = sim.views, sim.faults
    assert np.isnan(V[Seg.STUCK]).all() and (V[Seg.EFFECTIVENESS] == 1.0).all()
    times = []
    for t in np.arange(0.0, 0.3, 0.001):
        if t >= f.next_time:
            times.append(round(t, 3))
            f.update(t)
        eff, stuck, drop = V[Seg.EFFECTIVENESS], V[Seg.STUCK], V[Seg.DROPOUT]
        assert eff[0, 1] == (0.3 if 0.1 <= t < 0.2 else 1.0), t
        assert (eff.sum() == 12.0 - 0.7) == (0.1 <= t < 0.2), t
        assert (stuck[1, 3] == 1.5) if t >= 0.15 else np.isnan(stuck[1, 3]), t
        assert np.isnan(stuck).sum() == (11 if t >= 0.15 else 12), t
        assert drop[2] == (1.0 if 0.12 <= t < 0.13 else 0.0), t
    assert times == [0.1, 0.12, 0.13, 0.15, 0.2]
    assert f.next_time == np.inf
    # the plant produces what the segments say
    sim.plant.apply_command(np.full((3, 4), 3.0))
    assert sim.plant.actual_thrusts[1, 3] == 1.5 and sim.plant.actual_thrusts[0, 1] == 3.0


def test_diverging_run_keeps_log_summary_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "div"
    args = [
        "run",
        str(TUNED),
        "--out",
        str(out),
        "--quiet",
        "--set",
        "limits.ground_z=0.5",
        "--set",
        "duration=2",
    ]
    assert main(args) == 1  # diverged: exit status 1, with every file written
    summary = _check_run_dir(out)
    assert summary["exit_status"] == "diverged: payload below the ground plane"
    assert (out / "plots" / "overview.png").exists()
    capsys.readouterr()


def test_crash_keeps_the_run_and_says_why(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ct_pin.control import allocation

    calls = {"n": 0}
    original = allocation.QpAllocator.allocate

    def flaky(
        self: allocation.QpAllocator, R: np.ndarray, w: np.ndarray
    ) -> allocation.AllocationResult:
        calls["n"] += 1
        if calls["n"] > 200:
            raise RuntimeError("solver exploded")
        return original(self, R, w)

    monkeypatch.setattr(allocation.QpAllocator, "allocate", flaky)
    # a QP with daqp: an allocator the loop calls from Python between the compiled stages
    sc = replace_field(load_scenario(TUNED), "duration", 1.0)
    sc = replace_field(sc, "allocator", {"type": "qp", "solver": "daqp"})
    sc = replace_field(sc, "controller.thrust_law", "feedforward")
    with pytest.raises(SimulationError, match="solver exploded"):
        run(sc, tmp_path)
    assert calls["n"] == 201
    summary = _check_run_dir(tmp_path)
    assert summary["exit_status"].startswith("error: RuntimeError: solver exploded")
    assert summary["loop"]["allocation"] == "python (qp, daqp)"
    with np.load(tmp_path / "log.npz") as z:
        # the 200 steps before the crash are flown; the log (every 20th step) keeps every
        # whole one up to the last logged (the crashed step's signals are partly written)
        assert z["t"][-1] == pytest.approx(0.18)
    assert summary["duration_s"] == pytest.approx(0.2)


def test_ctrl_c_on_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "int"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "ct_pin.cli.main", "run", str(TUNED), "--out", str(out), "--set",
         "duration=600"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True,
    )  # fmt: skip
    # Wait until the progress bar on stderr shows flown steps (not merely a started process).
    assert proc.stderr is not None
    seen: list[str] = []
    reader = threading.Thread(target=lambda: seen.extend(iter(lambda: proc.stderr.read(64), "")))
    reader.start()
    deadline = time.monotonic() + WAIT_BUDGET_S  # generous: a busy machine starts slowly
    while not re.search(r"[1-9]\d*000/600000", "".join(seen)):
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.fail(f"the run showed no flown steps (exit {proc.wait()}):\n{''.join(seen)}")
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=WAIT_BUDGET_S)
    reader.join(timeout=WAIT_BUDGET_S)
    stderr = "".join(seen)
    assert proc.returncode == 130, stderr
    summary = _check_run_dir(out)
    assert summary["exit_status"] == "interrupted"
    assert 0 < summary["duration_s"] < 600
    assert (out / "plots" / "overview.png").exists()
    assert "Traceback" not in stderr


def test_model_mismatch_changes_only_the_belief() -> None:
    sc = replace_field(
        load_scenario(TUNED), "belief", {"cg_error": [0.05, 0.0, 0.0], "payload_mass": 0.3}
    )
    sim = Simulation(sc)
    true = sim.am.geometry
    assert sim.controllers.m_o == 0.3
    shift = np.array([0.05, 0.0, 0.0])
    np.testing.assert_allclose(sim.object_wrench.p_body_cg, true.p_body_cg + shift)
    assert true.payload_mass == 0.2  # the plant keeps the URDF
    np.testing.assert_allclose(sim.allocator.geometry.p_body_cg, true.p_body_cg + shift)


# ---------------------------------------------------------------- property-based
_model = AssemblyModel(PAPER_URDF)
finite = st.floats(-50, 50, allow_nan=False)


def _drone_step(
    c: DroneControllers, state: ObjectState, ref: Reference, F_des: np.ndarray, F_meas: np.ndarray
) -> dict[str, np.ndarray]:
    return stage_calls.step(c, state, ref, F_des, F_meas, np.zeros((c.n, 6)), 1e-3)


def _controllers(typ: str) -> DroneControllers:
    cfg = dataclasses.replace(ControllerConfig(), type=typ)
    return DroneControllers(_model.geometry, cfg, paper_rule_base(), 0.0, 8.0, 0.016)


_BANKS = {typ: _controllers(typ) for typ in ("fuzzy", "linear")}


@settings(max_examples=60, deadline=None)
@given(
    st.lists(finite, min_size=36, max_size=36),
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.5),
    st.sampled_from(["fuzzy", "linear"]),
)
def test_drone_controller_outputs_finite_and_within_rotor_limits(
    values: list[float], roll: float, pitch: float, typ: str
) -> None:
    c = _BANKS[typ]
    v = np.array(values)
    q = pin.SE3ToXYZQUAT(pin.SE3(rotation_zxy(0.0, roll, pitch), v[:3] / 10))
    state = object_state(q, v[3:9] / 10, 0.0)
    ref = Reference(
        v[9:12], v[12:15], np.zeros(3), np.zeros(3), np.zeros(3), np.r_[v[15:18], v[:3] / 50], v[:3]
    )
    F_des = v[18:36].reshape(3, 6)
    out = _drone_step(c, state, ref, F_des, np.ascontiguousarray(F_des[::-1]))
    assert np.all(np.isfinite(out["thrust"]))
    assert np.all((out["thrust"] >= 0.0) & (out["thrust"] <= 8.0))
    assert np.all(np.abs(out["attitude_des"]) <= np.deg2rad(15) + 1e-12)


def _fl(c: DroneControllers, x: float, y: float) -> float:
    """The FL (or linear map) as drone_step flies it, pitch channel: at rest, no error, so
    ``u = F^d``, and ``theta^d = theta_max FL(x, y)`` for the normalised inputs (x, y)."""
    state = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    ref = Reference(*(np.zeros(3),) * 5, np.zeros(6), np.zeros(3))
    F = np.zeros((3, 6))
    F[:, 0], F[:, 4] = x / c.fl_scale[0], y / c.fl_scale[2]
    out = _drone_step(c, state, ref, F, F)
    assert np.all(out["attitude_des"][:, 1] == out["attitude_des"][0, 1])
    return float(out["attitude_des"][0, 1] / c.theta_max)


@settings(max_examples=60, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3))
def test_linear_baseline_is_odd_and_fl_follows_table_signs(x: float, y: float) -> None:
    lin = _BANKS["linear"]
    a, b = _fl(lin, x, y), _fl(lin, -x, -y)
    np.testing.assert_allclose(a, -b, atol=1e-15)
    expected = np.clip(np.clip(x, -1, 1) + np.clip(y, -1, 1), -1, 1)
    np.testing.assert_allclose(a, expected, atol=1e-12)
    out = _fl(_BANKS["fuzzy"], x, y)
    # Table 1: both inputs >= PM gives >= PM; both <= NM gives <= Z (row NM, col NM is NM).
    if x >= 0.5 and y >= 0.5:
        assert out >= 0.5 - 1e-9
    if x <= -0.5 and y <= -0.5:
        assert out <= 1e-9
