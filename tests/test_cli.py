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
