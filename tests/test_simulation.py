"""Short closed-loop runs: the run directory, the summary keys, fault tolerance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation
from ct_pin.sim.records import StepRecord
from ct_pin.sim.run import ExitStatus, run
from tests.conftest import CONFIGS

REQUIRED_KEYS = {
    "scenario",
    "allocator",
    "n_drones",
    "duration_s",
    "exit_status",
    "final_position_error_m",
    "settle_time_s",
    "max_abs_yaw_rad",
    "max_tilt_rad",
    "peak_rotor_thrust_N",
    "rotor_thrust_max_N",
    "saturated_fraction",
    "contact_wrench_rms_error_last_5s",
    "wall_time_s",
    "real_time_factor",
}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 3.0)
    out = tmp_path_factory.mktemp("run")
    res = run(sc, out)
    return out, res.summary


def test_run_directory_is_complete(short_run: tuple[Path, dict]) -> None:
    out, _summary = short_run
    assert {p.name for p in out.iterdir()} >= {"config.yaml", "log.npz", "summary.json"}
    on_disk = json.loads((out / "summary.json").read_text())
    assert REQUIRED_KEYS <= set(on_disk)
    assert on_disk["exit_status"] == "completed"
    assert set(on_disk["contact_wrench_rms_error_last_5s"]) == {"force_N", "torque_Nm"}
    with np.load(out / "log.npz") as z:
        assert z["t"].shape[0] == z["ft_des"].shape[0] > 100
        assert z["ft_des"].shape[1:] == (3, 6)
        assert z["thrust"].shape[1:] == (3, 4)


def test_resolved_config_reruns_identically(short_run: tuple[Path, dict], tmp_path: Path) -> None:
    out, summary = short_run
    again = run(load_scenario(out / "config.yaml"), tmp_path)
    with np.load(out / "log.npz") as a, np.load(tmp_path / "log.npz") as b:
        np.testing.assert_array_equal(a["q"], b["q"])
    assert again.summary["final_position_error_m"] == summary["final_position_error_m"]


def test_climbs_towards_the_goal(short_run: tuple[Path, dict]) -> None:
    out, summary = short_run
    with np.load(out / "log.npz") as z:
        err = np.linalg.norm(z["position"] - z["goal"], axis=1)
    assert err[-1] < 0.6 * err[0]
    assert summary["max_tilt_rad"] < np.deg2rad(15)


def test_divergence_stops_with_reason_and_keeps_the_log(tmp_path: Path) -> None:
    sc = load_scenario(CONFIGS / "paper_triangle_tuned.yaml")
    sc = replace_field(sc, "initial_state.euler_zxy", [0.0, 0.9, 0.0])  # 52 deg, limit 45
    sc = replace_field(sc, "limits.max_tilt_deg", 45.0)
    res = run(sc, tmp_path)
    assert res.summary["exit_status"] == str(ExitStatus.TILT_LIMIT)
    assert (tmp_path / "summary.json").exists() and (tmp_path / "log.npz").exists()
    assert res.summary["duration_s"] < 0.01


def test_ctrl_c_keeps_the_run(tmp_path: Path) -> None:
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 5.0)
    calls = {"n": 0}

    def interrupt(sim: object, rec: object) -> None:
        calls["n"] += 1
        if calls["n"] == 500:
            raise KeyboardInterrupt

    res = run(sc, tmp_path, on_step=interrupt)
    assert res.summary["exit_status"] == "interrupted"
    assert abs(res.summary["duration_s"] - 0.5) < 0.01
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["exit_status"] == "interrupted"
    with np.load(tmp_path / "log.npz") as z:
        assert 0.45 < z["t"][-1] <= 0.5


def test_nan_sensor_reading_is_held(tmp_path: Path) -> None:
    """Every 10th control step drone 1's sensor reports NaN (its DROPOUT segment, set between
    steps): the run completes, every such reading is held, and the commands stay finite."""
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 1.0)
    held_at: list[int] = []

    def flaky(sim: Simulation, rec: StepRecord) -> None:
        k = sim.steps_taken  # the step just taken
        if rec.out.ft_held[0]:
            held_at.append(k)
            assert np.isnan(sim.views[Seg.F_MEAS][0]).all()
            assert np.isfinite(sim.views[Seg.F_USED][0]).all()
        assert not rec.out.ft_held[1:].any()
        sim.views[Seg.DROPOUT][0] = 1.0 if (k + 1) % 10 == 0 else 0.0  # for the next step

    res = run(sc, tmp_path, on_step=flaky)
    assert res.summary["exit_status"] == "completed"
    assert held_at == list(range(10, 1001, 10))
    assert res.summary["ft_readings_held"] == 100
    assert np.all(np.isfinite(res.log["thrust"]))
