"""What every run directory must look like after anything happened to its writer (issue 15).

A directory is either complete and self-consistent (config.yaml rereads as a scenario, and it,
summary.json and log.npz describe one run) or recognisably incomplete: it holds an INCOMPLETE
marker, or it is a hidden ``.NAME.part-*`` work directory. :func:`check_tree` checks every
directory under a folder and returns each one's state.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ct_pin.config.scenario import Scenario, load_scenario
from ct_pin.io import MARKER, STAMP, is_staging

RUN_FILES = ("config.yaml", "summary.json", "log.npz")


def check_complete(d: Path) -> tuple[Scenario, dict]:
    """Assert that ``d`` is a complete, self-consistent run directory; its scenario, summary."""
    assert not (d / MARKER).exists(), f"{d}: complete but marked {MARKER}"
    for name in RUN_FILES:
        assert (d / name).is_file(), f"{d}: complete but without {name}"
    sc = load_scenario(d / "config.yaml")  # enough to rerun
    summary = json.loads((d / "summary.json").read_text())
    with np.load(d / "log.npz") as z:
        t, q, thrust = z["t"], z["q"], z["thrust"]
    assert summary["scenario"] == sc.name, f"{d}: summary and config of different runs"
    assert summary["requested_duration_s"] == sc.duration, f"{d}: summary and config differ"
    assert summary["allocator"] == sc.allocator.type, f"{d}: summary and config differ"
    assert q.shape == (len(t), 7) and thrust.shape[:2] == (len(t), summary["n_drones"])
    if len(t):
        assert t[-1] <= summary["duration_s"] + 1e-9, f"{d}: the log outlasts the summary"
        assert np.all(np.diff(t) > 0)
    return sc, summary


def state(d: Path) -> str:
    """``complete`` (checked), ``incomplete`` or ``staging``, asserting the rules on the way."""
    if is_staging(d.name):
        return "staging"
    if (d / MARKER).exists():
        assert (d / STAMP).exists(), f"{d}: an INCOMPLETE directory ct-pin did not write"
        return "incomplete"
    check_complete(d)
    return "complete"


def check_tree(root: Path) -> dict[str, str]:
    """The state of every directory directly under ``root`` (name -> state)."""
    out: dict[str, str] = {}
    if not root.is_dir():
        return out
    for d in sorted(root.iterdir()):
        if d.is_dir():
            out[d.name] = state(d)
    return out
