"""examples/quickstart.py, executed cell by cell as a notebook would be (short flight, headless)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "examples" / "quickstart.py"


def _cells(path: Path) -> list[str]:
    """The code cells of a percent-format notebook (markdown cells dropped)."""
    parts = re.split(r"^# %%(.*)$", path.read_text(), flags=re.M)
    cells = []
    for header, body in zip(parts[1::2], parts[2::2], strict=True):
        if "[markdown]" not in header:
            cells.append(body)
    return cells


def _execute(cells: list[str], ns: dict[str, Any]) -> None:
    for k, cell in enumerate(cells):
        exec(compile(cell, f"{QUICKSTART}:cell{k + 1}", "exec"), ns)


@pytest.fixture(scope="module")
def notebook(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The quickstart's namespace after a headless run, from the examples/ folder as Jupyter
    would start it (no ``__file__``), with a 1 s flight into a temporary folder."""
    out = tmp_path_factory.mktemp("quickstart")
    mp = pytest.MonkeyPatch()
    mp.setenv("CT_PIN_QUICKSTART_DURATION", "1")
    mp.setenv("CT_PIN_QUICKSTART_OUT", str(out))
    mp.chdir(ROOT / "examples")
    backend = matplotlib.get_backend()
    ns: dict[str, Any] = {"__name__": "__main__"}
    try:
        matplotlib.use("Agg")
        _execute(_cells(QUICKSTART), ns)
    finally:
        mp.undo()
        matplotlib.use(backend)
    ns["_out"] = out
    return ns


def test_quickstart_is_a_percent_notebook() -> None:
    text = QUICKSTART.read_text()
    assert text.startswith("# %% [markdown]")
    assert len(_cells(QUICKSTART)) >= 6


def test_quickstart_runs_headless_and_plots_from_the_dataset(notebook: dict[str, Any]) -> None:
    ns = notebook
    assert ns["IN_JUPYTER"] is False
    run = ns["run"]
    assert run.path.parent == ns["_out"]  # the run went where the environment said
    assert run.summary["duration_s"] == pytest.approx(1.0, abs=0.01)
    ds = ns["ds"]
    assert ds.sizes["drone"] == run.summary["n_drones"]
    assert float(ds.time[-1]) == pytest.approx(run.summary["duration_s"], abs=0.02)
    figure = ns["figure_path"]
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    df = ns["df"]
    assert set(df["variable"].unique()) >= {"position", "ft_true", "thrust"}


def test_quickstart_replay_cell_shows_meshcat_inline(
    notebook: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The last cell as Jupyter runs it: meshcat's Jupyter cell (an iframe on the viewer)."""
    from IPython import display as ipd

    from ct_pin.viz.scene import stop_server

    shown: list[Any] = []
    monkeypatch.setattr(ipd, "display", lambda obj: shown.append(obj))
    ns = dict(notebook, IN_JUPYTER=True)
    try:
        _execute(_cells(QUICKSTART)[-1:], ns)
        assert len(shown) == 1
        html = shown[0]._repr_html_() if hasattr(shown[0], "_repr_html_") else str(shown[0])
        assert "<iframe" in html and ns["vis"].url() in html
    finally:
        if "vis" in ns:
            stop_server(ns["vis"])
