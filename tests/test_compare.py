"""`ct-pin compare`: one scenario per allocator, side by side."""

from __future__ import annotations

import json
from pathlib import Path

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
    assert (out / "plots" / "comparison.png").stat().st_size > 10_000
    # one offline page with every allocator's run: larger than the replay of one run alone
    from ct_pin.viz.replay import replay

    single = tmp_path / "single.html"
    replay([out / "qp"], html=single, wait=False)
    assert (out / "replay.html").stat().st_size > 1.5 * single.stat().st_size


def test_compare_rejects_an_unknown_allocator(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", str(CONFIGS / "heavy_offset.yaml"), "--allocators", "pinv,magic"]) == 2
    err = capsys.readouterr().err
    assert "magic" in err and "valid" in err and "Traceback" not in err
