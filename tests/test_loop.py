"""The one run loop against the staged numpy oracle (tests/oracles), every log array to 1e-9."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.errors import SimulationError
from ct_pin.sim import step as S  # noqa: N812
from ct_pin.sim.layout import SEGMENTS, Layout, Seg
from ct_pin.sim.loop import Simulation
from ct_pin.sim.run import run
from tests.conftest import CONFIGS
from tests.oracles.loop import run_oracle

TUNED = CONFIGS / "paper_triangle_tuned.yaml"


def _tuned(seconds: float, **fields: Any) -> Scenario:
    sc = replace_field(load_scenario(TUNED), "duration", seconds)
    for key, value in fields.items():
        sc = replace_field(sc, key.replace("__", "."), value)
    return sc


def _assert_same_logs(a: dict[str, Any], b: dict[str, Any], atol: float = 1e-9) -> None:
    assert a.keys() == b.keys()
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.shape == y.shape, key
        if x.dtype == bool:
            np.testing.assert_array_equal(x, y, err_msg=key)
        elif key != "alloc_time":
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=key)


def _fault(**kw: Any) -> dict[str, Any]:
    return kw  # a fault as the YAML writes it


#: The thrust law every unequal-share allocator needs (``check_thrust_law``).
FF = {"controller__thrust_law": "feedforward"}

CASES: dict[str, dict[str, Any]] = {
    "tuned (paper law, FT filter)": {},
    "feedforward, noise, bias, delay, motor lag, 2 substeps": {
        "controller__thrust_law": "feedforward",
        "sensors__force_noise_std": 0.1,
        "sensors__torque_noise_std": 0.01,
        "sensors__force_bias": (0.05, -0.02, 0.01),
        "sensors__delay_steps": 1,
        "rotors__time_constant": 0.02,
        "rates__sim_hz": 2000.0,
    },
    "linear controller, lambda reference, weighted pinv": {
        "controller__type": "linear",
        "controller__reference_velocity": "lambda",
        "allocator__type": "weighted_pinv",
        "controller__thrust_law": "feedforward",
        "controller__ft_filter_time_constant": 0.0,
    },
    "semi-implicit Euler": {"integrator": "euler"},
    "qp, daqp from Python": {**FF, "allocator__type": "qp", "allocator__solver": "daqp"},
    "qp, osqp from Python": {**FF, "allocator__type": "qp", "allocator__solver": "osqp"},
    "qp, structured, compiled in the step": {
        **FF,
        "allocator__type": "qp",
        "allocator__solver": "structured",
    },
    "believed payload differs from the URDF": {
        "belief__payload_mass": 1.2,
        "belief__cg_error": (0.02, -0.01, 0.0),
    },
    # a reference trajectory within the 1 s (goal first: it must equal the last waypoint)
    "trajectory, min snap, a dwell, yaw": {
        "goal__position": (0.4, 0.3, 0.6),
        "trajectory__kind": "min_snap",
        "trajectory__waypoints": [
            {"position": [0.2, 0.1, 0.3], "duration": 0.35, "dwell": 0.1},
            {"position": [0.3, 0.3, 0.5], "yaw": 0.2, "duration": 0.3},
            {"position": [0.4, 0.3, 0.6], "duration": 0.2},
        ],
    },
    "trajectory, min jerk through waypoints, lambda reference, qp from Python": {
        "goal__position": (0.2, -0.1, 0.4),
        **FF,
        "controller__reference_velocity": "lambda",
        "allocator__type": "qp",
        "allocator__solver": "daqp",
        "trajectory__max_speed": 1.0,
        "trajectory__max_acceleration": 4.0,
        "trajectory__waypoints": [
            {"position": [0.1, 0.1, 0.2]},
            {"position": [0.2, -0.1, 0.4]},
        ],
    },
}

FAULTS: dict[str, tuple[dict[str, Any], tuple[dict[str, Any], ...]]] = {
    "rotor loss, pinv": ({}, (_fault(kind="rotor_effectiveness", at=0.3, drone=1, rotor=1,
                                     effectiveness=0.5),)),
    "stuck rotor for 0.3 s, feedforward": (
        {"controller__thrust_law": "feedforward"},
        (_fault(kind="rotor_stuck", at=0.2, duration=0.3, drone=2, rotor=3, thrust=1.0),),
    ),
    "drone lost, qp informed": (
        {**FF, "allocator__type": "qp", "fault_detection__inform_allocator": True,
         "fault_detection__delay": 0.05},
        (_fault(kind="drone_lost", at=0.3, drone=3),),
    ),
    "drone lost, pinv, the FL reads the feedback (fl_inputs)": (
        {**FF, "controller__fl_inputs": "feedback"},
        (_fault(kind="drone_lost", at=0.3, drone=3),),
    ),
    "sensor bias, drift, noise, dropout (held NaN readings)": ({}, (
        _fault(kind="sensor_bias", at=0.1, drone=2, force=(0.2, 0.0, 0.1)),
        _fault(kind="sensor_drift", at=0.2, drone=1, force=(0.0, 0.3, 0.0)),
        _fault(kind="sensor_noise", at=0.3, drone=3, force_std=0.2, torque_std=0.01),
        _fault(kind="sensor_dropout", at=0.5, duration=0.2, drone=2),
    )),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_loop_equals_the_oracle(case: str) -> None:
    """Every log array of a 1 s run equals the staged numpy oracle's (the QP: daqp's)."""
    sc = _tuned(1.0, **CASES[case])
    res, oracle = run(sc), run_oracle(sc)
    atol = 1e-8 if "structured" in case else 1e-9  # two QP solvers
    _assert_same_logs(res.log, oracle.log, atol)
    assert res.summary["exit_status"] == oracle.exit
    assert res.summary["saturated_fraction"] == oracle.stats["saturated_steps"] / 1000
    assert res.summary["peak_rotor_thrust_N"] == pytest.approx(oracle.stats["peak"], abs=1e-9)


@pytest.mark.parametrize("case", list(FAULTS))
def test_faults_run_in_the_loop_and_equal_the_oracle(case: str) -> None:
    fields, faults = FAULTS[case]
    sc = replace_field(_tuned(1.0, **fields), "faults", list(faults))
    res, oracle = run(sc), run_oracle(sc)
    # the QP: the compiled structured solver against daqp, two solvers (per-solver tolerance)
    _assert_same_logs(res.log, oracle.log, 1e-8 if "qp" in case else 1e-9)
    assert res.summary["exit_status"] == oracle.exit
    assert res.summary["ft_readings_held"] == oracle.stats["held"]
    assert res.summary["fault_events"], "the faults switched on"
    if "dropout" in case:
        assert oracle.stats["held"] > 0 and res.log["ft_held"].any()


def test_a_faulted_run_runs_the_compiled_step() -> None:
    sc = replace_field(
        load_scenario(CONFIGS / "reliability" / "rotor_loss_50_pinv.yaml"), "duration", 0.2
    )
    res = run(sc)
    assert res.summary["loop"]["allocation"] == "compiled (pinv)"
    assert res.summary["loop"]["controller"] == "compiled (fuzzy)"


def test_structured_qp_with_active_bounds_equals_daqp() -> None:
    """The heavy payload with rotor bounds active in every step: the compiled QP flies the
    same run as the oracle with daqp (an independent solver), and a demand out of reach too."""
    sc = replace_field(load_scenario(CONFIGS / "heavy_offset.yaml"), "duration", 1.5)
    sc = replace_field(replace_field(sc, "allocator.type", "qp"), "rotors.thrust_max", 5.5)
    sim = Simulation(sc)
    active = 0
    for _ in range(300):
        sim.step()
        active += bool(sim.qp_active.any())
    assert active == 300  # a rotor bound is active in every step
    _assert_same_logs(run(sc).log, run_oracle(sc).log, atol=1e-8)
    sc = replace_field(sc, "rotors.thrust_max", 5.0)  # best effort: the slack stage decides
    res = run(sc)
    _assert_same_logs(res.log, run_oracle(sc).log, atol=1e-7)
    assert np.abs(res.log["unallocated"]).max() > 1e-3


def test_divergence_stops_like_the_oracle() -> None:
    sc = _tuned(3.0, initial_state__angular_velocity=(8.0, 0.0, 0.0), limits__max_tilt_deg=20.0)
    res, oracle = run(sc), run_oracle(sc)
    assert res.summary["exit_status"] == oracle.exit == "diverged: tilt beyond limit"
    _assert_same_logs(res.log, oracle.log)


def test_a_crash_inside_the_loop_keeps_the_log(tmp_path: Any, monkeypatch: Any) -> None:
    """A stage raising mid-run: SimulationError, and the run directory has log and summary."""
    sc = _tuned(1.0, allocator__type="qp", allocator__solver="daqp", **FF)
    calls = {"n": 0}
    original = Simulation._allocate

    def failing(self: Simulation) -> None:
        calls["n"] += 1
        if calls["n"] == 200:
            raise FloatingPointError("boom")
        original(self)

    monkeypatch.setattr(Simulation, "_allocate", failing)
    with pytest.raises(SimulationError, match="boom"):
        run(sc, out_dir=tmp_path / "r")
    log = np.load(tmp_path / "r" / "log.npz")
    # the crash is in step 200 (t = 0.199 s); the log ends at the last logged step before it,
    # whole: every logged row equals the oracle's
    assert log["t"][-1] == pytest.approx(0.18)
    oracle = run_oracle(replace_field(sc, "duration", 0.181)).log
    for key in ("q", "ft_des", "thrust", "u"):
        np.testing.assert_allclose(log[key], oracle[key][: len(log["t"])], atol=1e-8)
    summary = (tmp_path / "r" / "summary.json").read_text()
    assert "FloatingPointError: boom" in summary


def test_layout_segments_are_disjoint_and_cover_the_buffer() -> None:
    for n, m in ((1, 2), (3, 401), (48, 101)):
        L = Layout(n, m)
        spans = sorted((int(L.off[s]), int(L.off[s]) + int(np.prod(L.shapes[s]))) for s in Seg)
        assert spans[0][0] == 0 and spans[-1][1] == L.size
        assert all(a[1] == b[0] for a, b in itertools.pairwise(spans))
    assert [name for name, _, _ in SEGMENTS] == [s.name for s in Seg]


def test_components_write_their_segments_in_place() -> None:
    """The plant's motors and the faults' targets are views of the packed state."""
    sim = Simulation(_tuned(0.1))
    for seg, arr in (
        (Seg.ACTUAL_THRUST, sim.plant.motors.actual),
        (Seg.EFFECTIVENESS, sim.faults.targets.effectiveness),
        (Seg.BIAS, sim.faults.targets.bias),
    ):
        assert np.shares_memory(arr, sim.buf), seg.name
    sim.step()
    assert sim.steps_taken == 1
    assert S.state_check(sim.plant.q, sim.plant.v, sim.buf, sim.off) == S.CHECK_OK
