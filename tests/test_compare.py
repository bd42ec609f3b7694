"""`ct-pin compare`: one scenario per allocator, side by side."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ct_pin.cli.main import main
from tests.conftest import CONFIGS


def test_compare_writes_table_json_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    code = main(
        [
            "compare",
            str(CONFIGS / "heavy_offset.yaml"),
            "--out",
            str(out),
            "--quiet",
            "--set",
            "duration=1.5",
            "--replay",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "comparison.json").read_text())
    assert list(data) == ["pinv", "weighted_pinv", "qp"]
    for name, summary in data.items():
        assert summary["allocator"] == name
        assert (out / name / "summary.json").exists() and (out / name / "log.npz").exists()
    # the heavy payload: the pseudo-inverse saturates and flips, the QP stays within its box
    assert data["pinv"]["exit_status"].startswith("diverged")
    assert data["qp"]["exit_status"] == "completed"
    assert data["qp"]["peak_rotor_thrust_N"] < data["qp"]["rotor_thrust_max_N"]
    assert data["qp"]["saturated_fraction"] == 0.0
    table = (out / "comparison.md").read_text()
    assert "| exit status |" in table and "`qp`" in table and "| exit status |" in printed
    # the verdicts apart: pinv flipped; the others ran to the end, not yet within 5 cm
    counts = "runs: 3; completed 2 (converged 0), diverged 1, failed 0"
    assert counts in printed and counts in table
    assert not data["qp"]["converged"] and data["qp"]["final_position_error_m"] > 0.05
    # pinv asked the rotors for more than they have; the QP met no bound, so it flew
    # weighted_pinv's trajectory to round-off (two solvers of one problem), and the table says
    # so; pinv's differs
    assert data["pinv"]["max_bound_violation_N"] > 0.0 and data["pinv"]["bound_active_fraction"]
    assert data["qp"]["bound_active_fraction"] == 0.0
    q_qp, q_w = (np.load(out / name / "log.npz")["q"] for name in ("qp", "weighted_pinv"))
    np.testing.assert_allclose(q_qp, q_w, rtol=0, atol=1e-12)
    assert data["qp"]["same_trajectory_as"] == "weighted_pinv"
    assert "same_trajectory_as" not in data["pinv"] | data["weighted_pinv"]
    assert "no bound became active: qp = weighted_pinv (identical trajectories" in table
    assert "static hover (LP over every rotor thrust): feasible" in printed
    assert (out / "plots" / "comparison.png").stat().st_size > 10_000
    from ct_pin.viz.plots import figure_comparison

    runs = {name: out / name for name in data}
    fig = figure_comparison(runs, {"qp": "weighted_pinv"})
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert any(lb.startswith("qp (completed) = weighted_pinv") for lb in labels), labels
    envelope = data["qp"]["tracking_envelope_m"]
    assert f"tracking envelope {envelope:.3g} m (diverged beyond)" in labels
    # one offline page with every allocator's run: larger than the replay of one run alone
    from ct_pin.viz.replay import replay

    single = tmp_path / "single.html"
    replay([out / "qp"], html=single, wait=False)
    assert (out / "replay.html").stat().st_size > 1.5 * single.stat().st_size


def test_compare_rejects_an_unknown_allocator(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", str(CONFIGS / "heavy_offset.yaml"), "--allocators", "pinv,magic"]) == 2
    err = capsys.readouterr().err
    assert "magic" in err and "valid" in err and "Traceback" not in err


def test_compare_flies_the_qp_on_the_shared_belief_where_drones_fly_their_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An estimation scenario with ``per_drone_belief``: ``ct-pin run --allocator qp`` refuses
    it (one solve for every drone), ``compare`` flies the qp on the mean of the estimates,
    the pseudo-inverses on their own beliefs, and the notes say which flew which."""
    path = str(CONFIGS / "estimation" / "both_wrong.yaml")
    own = ["--set", "estimation.per_drone_belief=true", "--set", "duration=1"]
    assert main(["run", path, "--allocator", "qp", "--out", str(tmp_path / "r"), *own]) == 2
    assert "per_drone_belief" in capsys.readouterr().err
    out = tmp_path / "cmp"
    assert main(["compare", path, "--out", str(out), "--quiet", "--no-plots", *own]) == 0
    data = json.loads((out / "comparison.json").read_text())
    assert [data[a]["per_drone_belief"] for a in ("pinv", "weighted_pinv", "qp")] == [
        True, True, False,
    ]  # fmt: skip
    assert data["qp"]["exit_status"] == "completed"
    text = (out / "comparison.md").read_text()
    assert "beliefs: pinv per drone, weighted_pinv per drone, qp shared" in text
