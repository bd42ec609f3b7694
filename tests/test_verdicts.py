"""Honest verdicts: a runaway is diverged, completed and converged are apart, and the
allocation's bound statistics; each against the staged numpy oracle or the allocators' own
diagnostics."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ct_pin.cli.main import main
from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.errors import EXIT_COMPLETED, EXIT_FAILED
from ct_pin.sim import step as S  # noqa: N812
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation, final_error_bound
from ct_pin.sim.run import SETTLE_TOLERANCE_M, run
from tests.conftest import CONFIGS
from tests.oracles.loop import run_oracle

TUNED = CONFIGS / "paper_triangle_tuned.yaml"
HEAVY = CONFIGS / "heavy_offset.yaml"


def _scenario(path: Path, **fields: Any) -> Scenario:
    sc = load_scenario(path)
    for key, value in fields.items():
        sc = replace_field(sc, key.replace("__", "."), value)
    return sc


def _run_tuned(out: Path, *settings: str) -> tuple[int, dict[str, Any], dict[str, np.ndarray]]:
    """``ct-pin run`` of the tuned triangle into ``out`` with ``--set`` ``settings``: the exit
    status, summary.json and log.npz."""
    sets = [arg for setting in settings for arg in ("--set", setting)]
    code = main(["run", str(TUNED), "--out", str(out), "--quiet", "--no-plots", *sets])
    summary = json.loads((out / "summary.json").read_text())
    return code, summary, dict(np.load(out / "log.npz"))


def _same_logs(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if key != "alloc_time":
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-9, err_msg=key)


def test_a_runaway_is_diverged_with_exit_status_1(tmp_path: Path) -> None:
    """Thrown off at 6 m/s, the tuned triangle passes twice its initial distance to the goal
    (the default envelope): the run stops there as diverged, exits 1, and flies like the
    oracle up to that step."""
    code, summary, log = _run_tuned(
        tmp_path / "runaway", "duration=2", "initial_state.velocity=[6.0, 0.0, 0.0]"
    )
    assert code == EXIT_FAILED
    assert summary["exit_status"] == "diverged: payload left the tracking envelope"
    assert summary["converged"] is False and summary["settle_time_s"] is None
    sc = _scenario(TUNED, duration=2.0, initial_state__velocity=(6.0, 0.0, 0.0))
    d0 = math.dist(sc.goal.position, sc.initial_state.position)
    assert summary["tracking_envelope_m"] == pytest.approx(max(1.0, 2.0 * d0))
    # it stopped at the first step beyond the envelope, long before the requested 2 s
    assert summary["final_position_error_m"] > summary["tracking_envelope_m"]
    err = np.linalg.norm(log["position"] - log["goal"], axis=1)
    assert np.all(err <= summary["tracking_envelope_m"])  # the samples before that step
    assert summary["duration_s"] < 1.0
    oracle = run_oracle(sc)
    assert oracle.exit == summary["exit_status"]
    _same_logs(log, oracle.log)


def test_leaving_the_workspace_is_diverged() -> None:
    sc = _scenario(
        TUNED,
        duration=2.0,
        initial_state__velocity=(4.0, 0.0, 0.0),
        limits__max_position_error=100.0,
        limits__workspace_min=(-2.0, -2.0, -2.0),
        limits__workspace_max=(2.0, 2.0, 2.0),
        limits__workspace_margin=0.5,
    )
    res = run(sc)
    assert res.summary["exit_status"] == "diverged: payload left the workspace"
    assert res.summary["tracking_envelope_m"] == 100.0
    assert res.summary["duration_s"] < 2.0
    oracle = run_oracle(sc)
    assert oracle.exit == res.summary["exit_status"]
    _same_logs(res.log, oracle.log)
    # the step that stops it is the first to take x beyond the bound grown by the margin
    sim = Simulation(sc)
    x_before = sim.plant.q[0]
    while (code := sim.step()) == S.CHECK_OK:
        x_before = sim.plant.q[0]
    assert code == S.CHECK_WORKSPACE and x_before <= 2.5 < sim.plant.q[0]
    assert sim.t + sim.control_dt == pytest.approx(res.summary["duration_s"])


def test_completed_and_converged_are_apart() -> None:
    """1 s from the start: completed but far from the goal; 1 s at the goal: converged."""
    away = run(_scenario(TUNED, duration=1.0)).summary
    assert away["exit_status"] == "completed" and away["converged"] is False
    assert away["final_position_error_m"] > SETTLE_TOLERANCE_M
    at_goal = run(_scenario(TUNED, duration=1.0, initial_state__position=(1.0, 1.0, 1.0)))
    s = at_goal.summary
    assert s["exit_status"] == "completed" and s["converged"] is True
    err = np.linalg.norm(at_goal.log["position"] - at_goal.log["goal"], axis=1)
    assert s["final_position_error_m"] <= SETTLE_TOLERANCE_M and s["settle_time_s"] is not None
    assert err.max() < s["tracking_envelope_m"] == 1.0  # the 1 m floor of the envelope


def test_a_run_that_does_not_arrive_ends_diverged_by_the_final_bound(tmp_path: Path) -> None:
    """1 s from the start the tuned triangle is still far from its goal. Given 0.5 s to arrive
    and the 0.5 m final bound, it ends diverged (exit 1, its whole duration flown and logged);
    given more time than it flew, or no bound, or a bound it is within, it completes; and the
    flight is the same to the bit in all of them (the verdict is read at the end)."""
    code, s, log = _run_tuned(tmp_path / "far", "duration=1", "limits.arrival_time=0.5")
    assert code == EXIT_FAILED
    assert s["exit_status"] == "diverged: payload ended beyond the final bound"
    assert s["final_bound_m"] == 0.5 < s["final_position_error_m"]
    assert s["converged"] is False and s["duration_s"] == pytest.approx(1.0)
    final = s["final_position_error_m"]
    for fields, bound in (
        ({"limits__arrival_time": 1.5}, None),  # it had less than its arrival time
        ({"limits__arrival_time": 0.5, "limits__max_final_error": 0.0}, None),  # no bound
        ({"limits__arrival_time": 0.5, "limits__max_final_error": final + 0.01}, final + 0.01),
    ):
        res = run(_scenario(TUNED, duration=1.0, **fields))
        assert res.summary["exit_status"] == "completed", fields
        assert res.summary["final_bound_m"] == bound
        assert res.summary["final_position_error_m"] == final
        _same_logs(log, res.log)


def test_a_trajectorys_arrival_is_its_end_time() -> None:
    """With a trajectory the arrival time counts from the reference's arrival at the goal."""
    sc = load_scenario(CONFIGS / "trajectory_square.yaml")
    sim = Simulation(sc)
    assert sim.trajectory is not None
    end = sim.trajectory.end_time
    assert sim.arrival_s == end > 0.0
    wait = sc.limits.arrival_time
    assert final_error_bound(sc, sim.arrival_s, end + wait - 0.01) is None
    assert final_error_bound(sc, sim.arrival_s, end + wait) == sc.limits.max_final_error
    assert final_error_bound(load_scenario(TUNED), 0.0, wait - 0.01) is None  # a fixed goal: 0


def test_bound_statistics_equal_the_oracle_and_the_allocators() -> None:
    """pinv on the heavy payload asks beyond the rotor box: the compiled statistics equal the
    oracle's (the allocator's own implied thrusts), and the per-step implied thrusts equal
    ``PinvAllocator.allocate(...).rotor_thrusts``."""
    sc = _scenario(HEAVY, duration=0.4)
    res, oracle = run(sc), run_oracle(sc)
    steps = oracle.stats["steps"]
    assert res.summary["bound_active_fraction"] == oracle.stats["bound_steps"] / steps
    assert res.summary["max_bound_violation_N"] == pytest.approx(
        oracle.stats["max_bound_violation"], abs=1e-9
    )
    assert res.summary["max_bound_violation_N"] > 0.1  # pinv asks well outside [0, 8] N
    sim = Simulation(sc)
    V = sim.views
    for _ in range(50):
        sim.step()
        expected = sim.allocator.allocate(V[Seg.R].copy(), V[Seg.WRENCH_OBJ_DES].copy())
        np.testing.assert_allclose(V[Seg.IMPLIED_THRUST], expected.rotor_thrusts, atol=1e-10)


def test_qp_bound_steps_are_the_qps_active_bounds() -> None:
    """The compiled QP with a low thrust limit: a bound is active in every step, by its own
    active-set output, and the statistic counts exactly those steps; its implied thrusts are
    the QP's."""
    sc = _scenario(HEAVY, duration=0.2, allocator__type="qp", rotors__thrust_max=5.5)
    sim = Simulation(sc)
    active = 0
    for _ in range(200):
        sim.step()
        active += bool(sim.qp_active.any())
        np.testing.assert_allclose(sim.views[Seg.IMPLIED_THRUST], sim.qp_thrusts, atol=1e-9)
    assert active == 200
    assert run(sc).summary["bound_active_fraction"] == active / 200
    # the same scenario with the healthy 8 N limit: weighted_pinv's split stays inside
    calm = run(_scenario(HEAVY, duration=0.2, allocator__type="qp")).summary
    assert calm["bound_active_fraction"] == 0.0 and calm["max_bound_violation_N"] == 0.0


def test_compare_counts_converged_and_diverged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """At the goal, the heavy payload: pinv flips (diverged), weighted_pinv holds (converged);
    the counts printed and written equal those of the runs' own summary.json files."""
    out = tmp_path / "cmp"
    code = main(
        [
            "compare", str(HEAVY), "--allocators", "pinv,weighted_pinv", "--out", str(out),
            "--quiet", "--no-plots", "--set", "duration=1.5",
            "--set", "initial_state.position=[1.0, 1.0, 1.0]",
        ]
    )  # fmt: skip
    assert code == EXIT_COMPLETED  # every run carried out, whatever its verdict
    printed = capsys.readouterr().out
    summaries = {
        n: json.loads((out / n / "summary.json").read_text()) for n in ("pinv", "weighted_pinv")
    }
    statuses = [s["exit_status"] for s in summaries.values()]
    completed = sum(s == "completed" for s in statuses)
    diverged = sum(s.startswith("diverged") for s in statuses)
    converged = sum(
        s["exit_status"] == "completed" and s["final_position_error_m"] <= SETTLE_TOLERANCE_M
        for s in summaries.values()
    )
    assert (completed, converged, diverged) == (1, 1, 1)
    line = f"runs: 2; completed {completed} (converged {converged}), diverged {diverged}, failed 0"
    assert line in printed and line in (out / "comparison.md").read_text()
    # the feasibility yardstick and each unconstrained allocator's hover demand
    assert "static hover (LP over every rotor thrust): feasible" in printed
    assert "at level hover `pinv` asks" in printed and "below the box" in printed
    assert "at level hover `weighted_pinv` asks" in printed and "inside the box" in printed
