"""The figures of a run (ct-pin plot): every drone's panels, long runs, formats, visible lines."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ct_pin.cli.main import main
from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.sim.run import run
from ct_pin.viz import plots as vp
from tests.conftest import CONFIGS


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s run of the tuned paper scenario (3 drones)."""
    out = tmp_path_factory.mktemp("figures") / "run"
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 1.0)
    run(sc, out)
    return out


@pytest.fixture(scope="module")
def logged(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any], dict[str, Any]]:
    return vp.load_run(run_dir)


def _long(log: dict[str, np.ndarray], seconds: float) -> dict[str, np.ndarray]:
    """The log repeated end to end until it spans more than ``seconds`` of simulated time."""
    t = log["t"]
    span = float(t[-1] - t[0]) + float(t[1] - t[0])
    k = int(np.ceil(seconds / span)) + 1
    out = {
        name: np.concatenate([a] * k) if a.shape[:1] == t.shape else a for name, a in log.items()
    }
    out["t"] = np.concatenate([t + j * span for j in range(k)])
    return out


def _axes_titled(fig: Any, title: str) -> Any:
    (ax,) = [a for a in fig.axes if a.get_title(loc="right") == title]
    return ax


def _line(ax: Any, label: str) -> Any:
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


def test_every_drone_has_its_panels(logged: Any) -> None:
    log, summary, config = logged
    n = log["ft_des"].shape[1]
    assert n == 3
    contact = vp.figure_contact(log, range(n))
    fl = vp.figure_fl(log, range(n))
    t_min, t_max = vp.thrust_bounds(summary, config)
    thrust = vp.figure_thrust(log, range(n), (t_min, t_max))
    for i in range(n):
        for k, name in enumerate(vp._WRENCH_LABELS):
            ax = _axes_titled(contact, f"drone {i + 1}: {name}")
            np.testing.assert_array_equal(_line(ax, "desired").get_ydata(), log["ft_des"][:, i, k])
            np.testing.assert_array_equal(_line(ax, "true").get_ydata(), log["ft_true"][:, i, k])
            np.testing.assert_array_equal(
                _line(ax, "measured").get_ydata(), log["ft_meas"][:, i, k]
            )
        ax = _axes_titled(fl, f"drone {i + 1}: pitch FL output $\\theta^d$ [deg]")
        np.testing.assert_allclose(
            ax.get_lines()[0].get_ydata(), np.rad2deg(log["attitude_des"][:, i, 1])
        )
        ax = _axes_titled(fl, f"drone {i + 1}: roll FL inputs [1]")
        np.testing.assert_array_equal(
            _line(ax, "torque input").get_ydata(), log["fl_inputs"][:, i, 3]
        )
        ax = _axes_titled(thrust, f"drone {i + 1}")
        for r in range(4):
            ydata = _line(ax, f"rotor {r + 1}").get_ydata()
            np.testing.assert_array_equal(ydata, log["thrust"][:, i, r])
        bound = _line(ax, f"T_max = {t_max:g} N").get_ydata()
        assert np.all(np.asarray(bound) == config["rotors"]["thrust_max"])
    # The paper's main result: the payload's x, y, z against the goal.
    pos = vp.figure_payload_position(log, summary)
    for k, name in enumerate("xyz"):
        ax = pos.axes[k]
        np.testing.assert_array_equal(_line(ax, name).get_ydata(), log["position"][:, k])
        goal = _line(ax, f"goal {name} = {log['goal'][k]:g} m").get_ydata()
        assert np.all(np.asarray(goal) == log["goal"][k])


def test_plot_writes_every_drone_by_default_and_one_drone_on_request(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plot", str(run_dir)]) == 0
    printed = {Path(p).name for p in capsys.readouterr().out.split()}
    expected = {"overview", "payload_position", "payload_attitude", "contact_drones", "fl_drones"}
    expected |= {"thrust_drones", "fig3_fl_surface", "fig4_pose_drone1", "fig6_contact_drone1"}
    assert {f"{n}.png" for n in expected} <= printed
    plots = run_dir / "plots"
    assert not [p for p in plots.iterdir() if p.name.startswith(".")]  # no temporary file left
    assert main(["plot", str(run_dir), "--drone", "3", "--dpi", "60"]) == 0
    printed = {Path(p).name for p in capsys.readouterr().out.split()}
    assert {"fig6_contact_drone3.png", "thrust_drone3.png", "fig5_fl_drone3.png"} <= printed
    assert not any("drones" in p for p in printed)
    for bad in ("4", "0", "two"):
        assert main(["plot", str(run_dir), "--drone", bad]) == 2
        err = capsys.readouterr().err
        assert "--drone" in err and len(err.strip().splitlines()) == 1


def test_envelope_brackets_every_sample() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0, 600, 20_000))
    y = np.sin(2 * np.pi * 0.8 * t) * (1 + t / 600) + rng.normal(0, 0.05, t.size)
    mid, lo, hi = vp.envelope(t, y, 300)
    assert len(mid) <= 300 and np.all(np.diff(mid) > 0)
    assert lo.min() == y.min() and hi.max() == y.max()
    # Each bin is the minimum and maximum of the samples in its time range (the last one
    # closed), empty bins left out: computed here bin by bin.
    edges = np.linspace(t[0], t[-1], 301)
    ref = []
    for k in range(300):
        m = (t >= edges[k]) & ((t < edges[k + 1]) if k < 299 else (t <= edges[k + 1]))
        if m.any():
            ref.append((y[m].min(), y[m].max(), t[m].mean()))
    ref_lo, ref_hi, _ = np.array(ref).T
    np.testing.assert_array_equal(lo, ref_lo)
    np.testing.assert_array_equal(hi, ref_hi)


def test_long_run_draws_envelopes_and_zooms(logged: Any) -> None:
    log, summary, _ = logged
    long = _long(log, vp.LONG_RUN_S + 10)
    t = long["t"]
    assert vp.is_long(t) and not vp.is_long(log["t"])
    fig = vp.figure_payload_attitude(long, summary)
    assert len(fig.axes) == 9  # three angles x (whole run, first and last seconds)
    whole = fig.axes[3]  # pitch over the whole run
    (band,) = [c for c in whole.collections if c.get_label().startswith("payload")]
    ys = band.get_paths()[0].vertices[:, 1]
    pitch = np.rad2deg(long["euler_zxy"][:, 1])
    assert ys.min() == pytest.approx(pitch.min()) and ys.max() == pytest.approx(pitch.max())
    assert not [ln for ln in whole.get_lines() if ln.get_label() == "payload"]  # no raw line
    first, last = fig.axes[4], fig.axes[5]
    xf = _line(first, "payload").get_xdata()
    xl = _line(last, "payload").get_xdata()
    assert xf[0] == t[0] and xf[-1] - t[0] <= vp.ZOOM_S + 1e-9
    assert xl[-1] == t[-1] and t[-1] - xl[0] <= vp.ZOOM_S + 1e-9
    np.testing.assert_array_equal(_line(last, "payload").get_ydata(), pitch[-len(xl) :])
    # A short run draws every sample and has no zoom columns.
    short = vp.figure_payload_attitude(log, summary)
    assert len(short.axes) == 3 and not short.axes[1].collections


def test_svg_and_pdf_files_are_valid(run_dir: Path, logged: Any, tmp_path: Path) -> None:
    assert main(["plot", str(run_dir), "--drone", "1", "--format", "svg"]) == 0
    svgs = sorted((run_dir / "plots").glob("*.svg"))
    assert len(svgs) >= 7
    for f in svgs:
        assert ET.parse(f).getroot().tag.endswith("svg")
    log, summary, config = logged
    pdf = vp.save_figure(vp.figure_overview(log, summary, config), tmp_path / "o.pdf", "pdf")
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF-") and data.rstrip().endswith(b"%%EOF")
    with pytest.raises(vp.CtPinError, match="format"):
        vp.check_format("jpeg")


def test_coinciding_lines_stay_visible(run_dir: Path, logged: Any) -> None:
    # The same run under two names: the allocators' lines coincide exactly.
    fig = vp.figure_comparison({"a": run_dir, "b": run_dir})
    for ax in fig.axes:
        a, b = (ln for ln in ax.get_lines() if ln.get_label().split()[0] in "ab")
        np.testing.assert_array_equal(a.get_ydata(), b.get_ydata())
        assert (a.get_linestyle(), a.get_linewidth(), a.get_marker()) != (
            b.get_linestyle(),
            b.get_linewidth(),
            b.get_marker(),
        )
        assert a.get_marker() not in ("None", "", None) and b.get_marker() != a.get_marker()
        # The wider one lies underneath: the narrower one on top leaves its edges showing.
        assert a.get_linewidth() > b.get_linewidth() and a.get_zorder() < b.get_zorder()
    # Desired, true and measured contact forces (true == measured without noise).
    log = logged[0]
    ax = vp.figure_contact_drone(log, 0).axes[2]
    des, true, meas = (_line(ax, k) for k in ("desired", "true", "measured"))
    np.testing.assert_array_equal(true.get_ydata(), meas.get_ydata())
    looks = {
        (str(ln.get_linestyle()), ln.get_linewidth(), ln.get_color()) for ln in (des, true, meas)
    }
    assert len(looks) == 3
    assert des.get_zorder() < true.get_zorder() < meas.get_zorder()
    assert des.get_linewidth() > meas.get_linewidth() > true.get_linewidth()


def test_overview_legend_lists_every_line(logged: Any) -> None:
    log, summary, config = logged
    for data in (log, _long(log, vp.LONG_RUN_S + 10)):
        fig = vp.figure_overview(data, summary, config)
        n = log["thrust"].shape[1]
        for ax in fig.axes:
            drawn = [a.get_label() for a in [*ax.get_lines(), *ax.collections]]
            assert drawn and not [d for d in drawn if d.startswith("_")], drawn
            legend = [t.get_text() for t in ax.get_legend().get_texts()]
            assert sorted(legend) == sorted(drawn)
        thrust_labels = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
        for i in range(n):
            assert any(s.startswith(f"drone {i + 1} max") for s in thrust_labels)
            assert any(s.startswith(f"drone {i + 1} min") for s in thrust_labels)
