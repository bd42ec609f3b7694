"""The figures of a run directory (``ct-pin plot``), of a comparison, and the paper's Fig. 3-6.

:func:`plot_run` writes into ``RUN_DIR/plots/`` (``--drone all``, the default):

============================  ==============================================================
``overview``                  position error, tilt, each drone's highest and lowest rotor
                              thrust against the bounds, the unallocated wrench
``payload_position``          the payload-frame origin's x, y, z against the goal (m, world):
                              the paper's main result
``payload_attitude``          roll, pitch, yaw (Z-X-Y Euler angles, deg) against the reference
``contact_drones``            every drone's contact force and torque at its mount (world axes):
                              desired ``ft_des``, true ``ft_true``, measured ``ft_meas``
``fl_drones``                 every drone's FL inputs (normalised) and outputs (deg)
``thrust_drones``             every drone's four rotor thrusts (N) against the bounds
``fig3_fl_surface``           Fig. 3: membership functions and control surface
``fig4_pose_drone1``, ...     the paper's Fig. 4-6, for drone 1 as in the paper
============================  ==============================================================

With ``drone=N`` (``--drone N``) the grids give way to drone N's own figures:
``fig4_pose_droneN``, ``fig5_fl_droneN``, ``fig6_contact_droneN``, ``thrust_droneN``.

Readable at any length. A *long* run (more than :data:`LONG_RUN_S` of simulated time, or more
than :data:`MAX_LINE_SAMPLES` samples) draws each time series over the whole run as an
*envelope*: the minimum and maximum in each of :data:`ENVELOPE_BINS` time bins (a filled band
with its edges for a true value, the edges alone for the others), so that an oscillation shows
as a band of its true amplitude instead of a solid block of line; and the payload figures add
two zoom columns, the first and the last :data:`ZOOM_S` seconds, drawn sample by sample, where
the oscillation itself shows.

Coinciding lines stay visible. A desired value is drawn wide, dashed and underneath, the true
value thin and solid above it, the measured one dotted on top (:data:`KIND_STYLE`); several
series of one kind (rotors, allocators) take distinct colours, dash patterns and widths, widest
first, plus markers at staggered places (:data:`SERIES_STYLES`). Every drawn line is in a legend.

Every file is written atomically (a temporary file in the same folder, then a rename), as PNG
(:data:`DEFAULT_DPI`), SVG or PDF. A corrupt ``summary.json`` or ``config.yaml`` is a
CtPinError naming it.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import subprocess
import sys
import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.errors import ConfigError, CtPinError
from ct_pin.io import (
    atomic_file,
    available_cores,
    deferred_signals,
    make_dirs,
    read_json,
    read_yaml,
)
from ct_pin.spatial import rotation_from_quat_xyzw

#: Output formats of the figures (``--format``).
FORMATS = ("png", "svg", "pdf")
#: Resolution of PNG figures (dots per inch).
DEFAULT_DPI = 150.0
#: zlib compression level of PNG files (1 fastest, 9 smallest).
PNG_COMPRESS_LEVEL = 1
#: A run longer than this (s, simulated) is *long*: envelopes and zoom panels.
LONG_RUN_S = 120.0
#: A log with more samples than this is drawn as envelopes too (keeps SVG and PDF small).
MAX_LINE_SAMPLES = 20_000
#: Time bins of an envelope over the whole run.
ENVELOPE_BINS = 600
#: Length of the zoom panels on the first and last seconds of a long run (s).
ZOOM_S = 5.0

#: How each kind of series is drawn: desired (goal, reference) wide, dashed and underneath,
#: true (actual) thin and solid above it, measured dotted on top, a bound dotted grey.
KIND_STYLE: dict[str, dict[str, Any]] = {
    "desired": {"color": "#d62728", "linestyle": (0, (5.0, 2.5)), "linewidth": 2.4, "zorder": 2},
    "actual": {"color": "#1f4e9c", "linestyle": "-", "linewidth": 1.0, "zorder": 3},
    "measured": {"color": "#2ca02c", "linestyle": (0, (1.0, 1.6)), "linewidth": 1.9, "zorder": 4},
    "bound": {"color": "0.3", "linestyle": ":", "linewidth": 1.3, "zorder": 1},
}

#: Styles of several series of one kind (rotors, FL inputs, allocators), in order: each has its
#: own colour, dash pattern, width (widest first, drawn lowest) and marker.
SERIES_STYLES: tuple[dict[str, Any], ...] = (
    {"color": "C0", "linestyle": "-", "linewidth": 3.0, "marker": "o"},
    {"color": "C1", "linestyle": (0, (6.0, 2.0)), "linewidth": 2.1, "marker": "s"},
    {"color": "C2", "linestyle": (0, (4.0, 1.5, 1.0, 1.5)), "linewidth": 1.6, "marker": "^"},
    {"color": "C3", "linestyle": (0, (1.0, 1.3)), "linewidth": 1.6, "marker": "v"},
    {
        "color": "C4",
        "linestyle": (0, (8.0, 2.0, 1.0, 2.0, 1.0, 2.0)),
        "linewidth": 1.2,
        "marker": "D",
    },
    {"color": "C5", "linestyle": (0, (2.0, 2.0)), "linewidth": 1.0, "marker": "P"},
)


def series_style(k: int, markers: bool = False) -> dict[str, Any]:
    """Line properties of the ``k``-th series of one kind (cycling through SERIES_STYLES).

    Args:
        k: index of the series (0-based).
        markers: add the series' marker, at staggered places along the line (so that two
            coinciding lines show both markers).
    """
    n = len(SERIES_STYLES)
    style = dict(SERIES_STYLES[k % n])
    style["zorder"] = 2 + k
    marker = style.pop("marker")
    if markers:
        style.update(marker=marker, markersize=4.5, markevery=(0.03 + 0.045 * (k % n), 0.27))
        style["markerfacecolor"] = "none" if k % 2 else style["color"]
    return style


def _figure(
    figsize: tuple[float, float],
    *,
    left: float = 0.75,
    right: float = 0.2,
    top: float = 0.75,
    bottom: float = 0.5,
    wspace: float = 0.3,
    hspace: float = 0.45,
) -> Any:
    """A matplotlib figure on the Agg canvas (no pyplot state), its margins in inches.

    The layout is fixed here (``subplots_adjust``), not computed at every draw: matplotlib's
    constrained layout costs three times as much on a grid of panels.

    Args:
        figsize: width and height (in).
        left: left margin (in).
        right: right margin (in).
        top: top margin (in), for the title and a grid's legend.
        bottom: bottom margin (in).
        wspace: space between columns, as a fraction of a panel's width.
        hspace: space between rows, as a fraction of a panel's height.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = figsize
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        top=1 - top / h,
        bottom=bottom / h,
        wspace=wspace,
        hspace=hspace,
    )
    return fig


#: Panel titles at a fixed height: matplotlib's automatic title placement (above any tick
#: labels) measures every axis at each draw, half the cost of a grid of panels.
_TITLE: dict[str, Any] = {"y": 1.0, "pad": 3.0, "fontsize": 8, "loc": "right"}


def _title(fig: Any, text: str) -> None:
    """Finish a figure: its title, and short tick labels on every linear y axis.

    The title is top left (a grid's legend takes the top right); tick labels use powers of ten
    outside 1e-3 .. 1e4, and no offsets.
    """
    fig.suptitle(text, x=0.01, y=0.995, ha="left", va="top", fontsize=11)
    for ax in fig.axes:
        if ax.name == "rectilinear" and ax.get_yscale() == "linear":
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useOffset=False)


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS` (lower-cased).

    Raises:
        ConfigError: any other format.
    """
    f = str(fmt).lower().lstrip(".")
    if f not in FORMATS:
        raise ConfigError(f"figure format {fmt!r}: must be one of {', '.join(FORMATS)}")
    return f


def save_figure(fig: Any, path: Path, fmt: str = "png", dpi: float = DEFAULT_DPI) -> Path:
    """Write ``fig`` to ``path`` atomically (temporary file in the same folder, then a rename).

    SVG and PDF files carry no date, so the same figure gives the same file.
    """
    fmt = check_format(fmt)
    metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
    # zlib level 1, not PIL's 6: a third of the encoding time for files about 13 % larger
    pil = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if fmt == "png" else {}
    atomic_file(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi, metadata=metadata, **pil))
    return path


# ---------------------------------------------------------------------------- reading a run
def load_run(run_dir: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any], dict[str, Any]]:
    """Read ``log.npz``, ``summary.json`` and ``config.yaml`` of a run directory.

    Raises:
        CtPinError: no or an unreadable log, a corrupt summary or config (naming the file).
    """
    d = Path(run_dir)
    try:
        with np.load(d / "log.npz") as z:
            log = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CtPinError(f"{d}: not a run directory (no log.npz)") from None
    except Exception as exc:
        raise CtPinError(f"{d / 'log.npz'}: unreadable ({exc})") from None
    summary = read_json(d / "summary.json") if (d / "summary.json").exists() else {}
    if not isinstance(summary, dict):
        raise CtPinError(f"{d / 'summary.json'}: corrupt (not a JSON object)")
    config = read_yaml(d / "config.yaml") if (d / "config.yaml").exists() else {}
    if config is None:
        config = {}
    if not isinstance(config, dict):
        raise CtPinError(f"{d / 'config.yaml'}: corrupt (not a mapping of scenario fields)")
    return log, summary, config


def _mount_offsets(config: dict[str, Any]) -> np.ndarray | None:
    try:
        from ct_pin.model.urdf import AssemblyModel

        am = AssemblyModel(config["urdf"], urdf_args=config.get("urdf_args") or None)
        return np.array([d.p_body_sensor for d in am.geometry.drones])
    except Exception:
        return None


def thrust_bounds(summary: dict[str, Any], config: dict[str, Any]) -> tuple[float, float]:
    """Rotor thrust bounds ``(T_min, T_max)`` (N) of a run: config.yaml ``rotors``, else summary."""
    rotors = config.get("rotors") if isinstance(config.get("rotors"), dict) else {}
    assert isinstance(rotors, dict)
    try:
        lo = float(rotors.get("thrust_min", 0.0))
        hi = float(rotors.get("thrust_max", summary.get("rotor_thrust_max_N", math.nan)))
    except (TypeError, ValueError):
        lo, hi = 0.0, math.nan
    return lo, hi


def _quat_to_R(q: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) of free-flyer poses ``[x y z qx qy qz qw]`` (T, 7)."""
    return rotation_from_quat_xyzw(q[..., 3:7])


def _tilt_deg(log: dict[str, np.ndarray]) -> np.ndarray:
    """Angle between the payload's z axis and the world's (deg), (T,)."""
    R = _quat_to_R(log["q"])
    return np.asarray(np.rad2deg(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0))))


# ---------------------------------------------------------------------------- long runs
def is_long(t: np.ndarray) -> bool:
    """Whether a log of times ``t`` (s) is drawn as envelopes with zoom panels."""
    return len(t) > 1 and (float(t[-1] - t[0]) > LONG_RUN_S or len(t) > MAX_LINE_SAMPLES)


def envelope(
    t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum and maximum of ``y`` in equal time bins.

    Args:
        t: times (s), increasing, (T,).
        y: values, (T,); NaN samples are ignored (a bin of NaN only is NaN).
        bins: number of time bins over ``t[0]`` .. ``t[-1]`` (empty bins are dropped).

    Returns:
        The time at each bin's middle (s), and the bins' minimum and maximum, (B,) each.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    edges = np.linspace(t[0], t[-1], bins + 1)
    starts = np.unique(np.searchsorted(t, edges[:-1], side="left"))
    starts = starts[starts < len(t)]
    ends = np.append(starts[1:], len(t))
    lo = np.fmin.reduceat(y, starts)
    hi = np.fmax.reduceat(y, starts)
    mid = 0.5 * (t[starts] + t[ends - 1])
    return mid, lo, hi


@dataclass(frozen=True)
class _Column:
    """One column of time panels: the whole run, or a zoom window."""

    title: str
    window: slice  # samples shown
    envelope: bool  # drawn as envelopes


def _columns(t: np.ndarray, zoom: bool) -> list[_Column]:
    """The whole run; for a long run with ``zoom``, also its first and last ZOOM_S seconds."""
    long = is_long(t)
    cols = [_Column("whole run" if long and zoom else "", slice(None), long)]
    if long and zoom:
        first = int(np.searchsorted(t, t[0] + ZOOM_S, side="right"))
        last = int(np.searchsorted(t, t[-1] - ZOOM_S, side="left"))
        cols += [
            _Column(f"first {ZOOM_S:g} s", slice(0, max(first, 2)), False),
            _Column(f"last {ZOOM_S:g} s", slice(min(last, len(t) - 2), None), False),
        ]
    return cols


def draw_series(
    ax: Any,
    t: np.ndarray,
    y: np.ndarray,
    label: str,
    style: dict[str, Any],
    envelope_bins: int | None = None,
    fill: bool = False,
) -> Any:
    """Draw one time series on ``ax``: a line, or (``envelope_bins``) its min/max envelope.

    A constant series is always a line. An envelope is a translucent band with its edges in
    the series' colour and dash pattern (``fill``: a true value), or the edges alone (a desired
    or measured value, one of several series: an outline over others stays visible); its
    legend label says ``min-max per <bin width>``.

    Args:
        ax: the axes.
        t: times (s), (T,).
        y: values, (T,).
        label: legend label.
        style: line properties (:data:`KIND_STYLE`, :func:`series_style`).
        envelope_bins: draw an envelope with this many bins (None: a line).
        fill: fill the envelope (else its edges only).

    Returns:
        The artist drawn (a Line2D or a PolyCollection).
    """
    y = np.asarray(y, dtype=float)
    finite = y[np.isfinite(y)]
    constant = finite.size == 0 or float(np.ptp(finite)) <= 1e-12 * max(
        1.0, float(np.abs(finite).max())
    )
    if envelope_bins is None or constant or len(t) <= 2 * envelope_bins:
        (line,) = ax.plot(t, y, label=label, **style)
        return line
    mid, lo, hi = envelope(t, y, envelope_bins)
    width = (float(t[-1]) - float(t[0])) / envelope_bins
    colour = style.get("color", "C0")
    band = ax.fill_between(
        mid,
        lo,
        hi,
        facecolor=colour if fill else "none",
        alpha=0.35 if fill else None,
        edgecolor=colour,
        linestyle=style.get("linestyle", "-"),
        linewidth=min(float(style.get("linewidth", 1.0)), 1.2 if fill else 2.4),
        zorder=style.get("zorder", 2),
        label=f"{label} (min-max per {width:.2g} s)",
    )
    if fill:  # the alpha above also fades the edges: draw them solid
        band.set_edgecolor(colour)
    return band


def _legend(ax: Any, **kw: Any) -> Any:
    kw.setdefault("fontsize", 7)
    kw.setdefault("loc", "upper right")
    kw.setdefault("framealpha", 0.85)
    return ax.legend(**kw)


def _time_grid(
    fig: Any,
    t: np.ndarray,
    rows: Sequence[tuple[str, Sequence[tuple[np.ndarray, str, str]]]],
    *,
    zoom: bool,
) -> np.ndarray:
    """Rows of time panels, each with its series, over the columns of :func:`_columns`.

    Args:
        fig: the figure.
        t: times (s), (T,).
        rows: ``(y label, [(values (T,), legend label, kind of KIND_STYLE), ...])`` per row.
        zoom: add zoom columns for a long run.

    Returns:
        The axes, (rows, columns).
    """
    cols = _columns(t, zoom)
    widths = [3.0] + [1.0] * (len(cols) - 1)
    axes = np.atleast_2d(
        fig.subplots(len(rows), len(cols), squeeze=False, gridspec_kw={"width_ratios": widths})
    )
    for c, col in enumerate(cols):
        for r, (ylabel, series) in enumerate(rows):
            ax = axes[r, c]
            tw = t[col.window]
            for y, label, kind in series:
                draw_series(
                    ax,
                    tw,
                    np.asarray(y)[col.window],
                    label,
                    KIND_STYLE[kind],
                    ENVELOPE_BINS if col.envelope else None,
                    fill=kind == "actual",
                )
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(ylabel)
            if r == 0 and col.title:
                ax.set_title(col.title, **{**_TITLE, "fontsize": 9})
            if r == len(rows) - 1:
                ax.set_xlabel("t [s]")
        for r in range(1, len(rows)):
            axes[r, c].sharex(axes[0, c])
    for r in range(len(rows)):
        _legend(axes[r, 0])
    return axes


# ---------------------------------------------------------------------------- payload
def figure_payload_position(log: dict[str, np.ndarray], summary: dict[str, Any]) -> Any:
    """The payload-frame origin's x, y, z against the goal (m, world): the paper's main result.

    With a reference trajectory (``desired_position`` varies in time) the desired line is the
    trajectory ``r_o^d(t)``, and the title gives the tracking error (``summary.json``).
    """
    t = log["t"]
    goal = np.asarray(log.get("goal", log["position"][-1]), dtype=float).reshape(3)
    desired = log.get("desired_position")
    moving = desired is not None and len(t) > 0 and bool(np.any(desired != desired[:1]))
    rows = []
    for k, name in enumerate("xyz"):
        g = np.asarray(desired)[:, k] if moving else np.full(len(t), goal[k])
        label = (
            f"reference {name}(t) -> {goal[k]:g} m" if moving else f"goal {name} = {goal[k]:g} m"
        )
        rows.append(
            (
                f"{name} [m]",
                [(g, label, "desired"), (log["position"][:, k], name, "actual")],
            )
        )
    fig = _figure((12, 7.5))
    _time_grid(fig, t, rows, zoom=True)
    goal_text = ", ".join(f"{v:g}" for v in goal)
    against = f"the goal ({goal_text}) m"
    tracking = summary.get("tracking_error_m")
    if moving:
        against = f"the reference trajectory to ({goal_text}) m"
        if tracking:
            against += f"; tracking error RMS {tracking['rms']:.3g} m, max {tracking['max']:.3g} m"
    scenario = summary.get("scenario", "")
    _title(fig, f"{scenario}: payload position (frame B origin, world) against {against}")
    return fig


def figure_payload_attitude(log: dict[str, np.ndarray], summary: dict[str, Any]) -> Any:
    """The payload's roll, pitch, yaw (Z-X-Y Euler angles, deg) against the reference."""
    t = log["t"]
    eta = np.rad2deg(log["euler_zxy"])
    ref = np.rad2deg(log["ref_euler"]) if "ref_euler" in log else np.zeros_like(eta)
    names = ["roll $\\phi$", "pitch $\\theta$", "yaw $\\psi$"]
    rows = [
        (f"{n} [deg]", [(ref[:, k], "reference", "desired"), (eta[:, k], "payload", "actual")])
        for k, n in enumerate(names)
    ]
    fig = _figure((12, 7.5))
    _time_grid(fig, t, rows, zoom=True)
    _title(fig, f"{summary.get('scenario', '')}: payload attitude (Z-X-Y Euler angles)")
    return fig


# ---------------------------------------------------------------------------- overview
def figure_overview(
    log: dict[str, np.ndarray], summary: dict[str, Any], config: dict[str, Any] | None = None
) -> Any:
    """Position error, tilt, every drone's highest and lowest rotor thrust, unallocated wrench."""
    config = config or {}
    t = log["t"]
    bins = ENVELOPE_BINS if is_long(t) else None
    err = np.linalg.norm(log["position"] - log["goal"], axis=1)
    thrust = log["thrust"]
    fig = _figure((12, 7.5), top=0.45, hspace=0.12, wspace=0.22)
    axes = fig.subplots(2, 2, sharex=True)
    ax = axes[0, 0]
    draw_series(ax, t, np.maximum(err, 1e-6), "|p - goal|", KIND_STYLE["actual"], bins, fill=True)
    ax.axhline(0.05, label="5 cm (settled)", **KIND_STYLE["bound"])
    ax.set_yscale("log")
    ax.set_ylabel("position error [m]")
    ax = axes[0, 1]
    draw_series(ax, t, _tilt_deg(log), "tilt", KIND_STYLE["actual"], bins, fill=True)
    ax.set_ylabel("payload tilt [deg]")
    ax = axes[1, 0]
    for i in range(thrust.shape[1]):
        style = series_style(i)  # drones coincide at hover: each its own dashes and width
        draw_series(ax, t, thrust[:, i].max(axis=1), f"drone {i + 1} max", style, bins)
        draw_series(ax, t, thrust[:, i].min(axis=1), f"drone {i + 1} min", style, bins)
    t_min, t_max = thrust_bounds(summary, config)
    if math.isfinite(t_max):
        ax.axhline(t_max, label=f"T_max = {t_max:g} N", **KIND_STYLE["bound"])
    if math.isfinite(t_min):
        ax.axhline(
            t_min, label=f"T_min = {t_min:g} N", **{**KIND_STYLE["bound"], "linestyle": "-."}
        )
    ax.set_ylabel("rotor thrust, max and min [N]")
    ax = axes[1, 1]
    force = np.linalg.norm(log["unallocated"][:, :3], axis=1)
    torque = np.linalg.norm(log["unallocated"][:, 3:], axis=1)
    draw_series(ax, t, force, "|force| [N]", series_style(0), bins)
    draw_series(ax, t, torque, "|torque| [N m]", series_style(1), bins)
    ax.set_ylabel("unallocated wrench")
    for a in axes.ravel():
        a.grid(alpha=0.3)
        _legend(a, ncol=2 if a is axes[1, 0] else 1)
    for a in axes[-1]:
        a.set_xlabel("t [s]")
    _title(
        fig,
        f"{summary.get('scenario', '')} [{summary.get('allocator', '')}]: "
        f"{summary.get('exit_status', '')}",
    )
    return fig


# ---------------------------------------------------------------------------- per drone
_WRENCH_LABELS = (
    "$f_x$ [N]",
    "$f_y$ [N]",
    "$f_z$ [N]",
    "$\\tau_x$ [N m]",
    "$\\tau_y$ [N m]",
    "$\\tau_z$ [N m]",
)


def _contact_series(
    log: dict[str, np.ndarray], i: int, k: int
) -> list[tuple[np.ndarray, str, str]]:
    out = [
        (log["ft_des"][:, i, k], "desired", "desired"),
        (log["ft_true"][:, i, k], "true", "actual"),
    ]
    if "ft_meas" in log:
        out.append((log["ft_meas"][:, i, k], "measured", "measured"))
    return out


def _draw_panel(ax: Any, t: np.ndarray, series: Sequence[tuple[np.ndarray, str, str]]) -> None:
    bins = ENVELOPE_BINS if is_long(t) else None
    for y, label, kind in series:
        draw_series(ax, t, y, label, KIND_STYLE[kind], bins, fill=kind == "actual")
    ax.grid(alpha=0.3)


def _grid_legend(fig: Any, ax: Any) -> None:
    """One legend for a grid of panels that all draw the same series (from ``ax``)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="upper right",
        bbox_to_anchor=(0.995, 0.995),
        ncol=len(labels),
        fontsize=8,
    )


def figure_contact(log: dict[str, np.ndarray], drones: Sequence[int]) -> Any:
    """Contact force and torque of each drone in ``drones`` (0-based), one row per drone.

    Desired ``ft_des``, true ``ft_true`` and measured ``ft_meas`` at the mount, world axes.
    """
    t = log["t"]
    n = len(drones)
    fig = _figure((15, 1.9 * n + 1.2), left=0.65, wspace=0.42)
    axes = np.atleast_2d(fig.subplots(n, 6, sharex=True, squeeze=False))
    for r, i in enumerate(drones):
        for k in range(6):
            ax = axes[r, k]
            _draw_panel(ax, t, _contact_series(log, i, k))
            ax.set_title(f"drone {i + 1}: {_WRENCH_LABELS[k]}", **_TITLE)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _grid_legend(fig, axes[0, 0])
    _title(fig, "contact wrench at each mount (world axes): desired, true and measured")
    return fig


def figure_contact_drone(log: dict[str, np.ndarray], drone: int = 0) -> Any:
    """Fig. 6: desired, true and measured contact force and torque of one drone (0-based)."""
    t = log["t"]
    fig = _figure((12, 6.5))
    axes = fig.subplots(2, 3, sharex=True)
    for k in range(6):
        ax = axes[k // 3, k % 3]
        _draw_panel(ax, t, _contact_series(log, drone, k))
        ax.set_ylabel(_WRENCH_LABELS[k])
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _legend(axes[0, 0])
    _title(fig, f"Drone {drone + 1}: desired, true and measured contact wrench (world axes)")
    return fig


def figure_fl(log: dict[str, np.ndarray], drones: Sequence[int]) -> Any:
    """FL inputs and outputs of each drone in ``drones`` (0-based), one row per drone.

    Columns: the pitch channel's inputs (force and torque, normalised to the universe) and its
    output theta^d (deg), the same for roll and phi^d, and the desired vertical acceleration.
    """
    t = log["t"]
    fli = log["fl_inputs"]
    att = np.rad2deg(log["attitude_des"])
    n = len(drones)
    fig = _figure((15, 1.9 * n + 1.2), left=0.65, wspace=0.42)
    axes = np.atleast_2d(fig.subplots(n, 5, sharex=True, squeeze=False))
    bins = ENVELOPE_BINS if is_long(t) else None
    titles = (
        "pitch FL inputs [1]",
        "pitch FL output $\\theta^d$ [deg]",
        "roll FL inputs [1]",
        "roll FL output $\\phi^d$ [deg]",
        "$\\ddot r_{iz}^d$ [m/s$^2$]",
    )
    for r, i in enumerate(drones):
        panels: list[list[tuple[np.ndarray, str]]] = [
            [(fli[:, i, 0], "force input"), (fli[:, i, 2], "torque input")],
            [(att[:, i, 1], "$\\theta^d$")],
            [(fli[:, i, 1], "force input"), (fli[:, i, 3], "torque input")],
            [(att[:, i, 0], "$\\phi^d$")],
            [(log["rddot_z_des"][:, i], "$\\ddot r_{iz}^d$")] if "rddot_z_des" in log else [],
        ]
        for c, series in enumerate(panels):
            ax = axes[r, c]
            for k, (y, label) in enumerate(series):
                draw_series(ax, t, y, label, series_style(k), bins, fill=len(series) == 1)
            ax.grid(alpha=0.3)
            ax.set_title(f"drone {i + 1}: {titles[c]}", **_TITLE)
            if len(series) > 1 and r == 0:
                _legend(ax)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _title(fig, "FL inputs (normalised to the universe) and outputs of each drone")
    return fig


def figure_fl_drone(log: dict[str, np.ndarray], drone: int = 0) -> Any:
    """Fig. 5: FL inputs and outputs (x, y) and the z controller of one drone (0-based)."""
    t = log["t"]
    u = log["u"][:, drone]
    att = np.rad2deg(log["attitude_des"][:, drone])
    rows = [
        (
            u[:, 0],
            "$u_{f_x}$ [N]",
            u[:, 4],
            "$u_{\\tau_\\theta}$ [N m]",
            att[:, 1],
            "$\\theta^d$ [deg]",
        ),
        (
            u[:, 1],
            "$u_{f_y}$ [N]",
            u[:, 3],
            "$u_{\\tau_\\phi}$ [N m]",
            att[:, 0],
            "$\\phi^d$ [deg]",
        ),
        (
            u[:, 2],
            "$u_{f_z}$ [N]",
            log["ft_des"][:, drone, 2],
            "$F_{iz}^d$ [N]",
            log["rddot_z_des"][:, drone],
            "$\\ddot r_{iz}^d$ [m/s$^2$]",
        ),
    ]
    bins = ENVELOPE_BINS if is_long(t) else None
    fig = _figure((12, 8))
    axes = fig.subplots(3, 3, sharex=True)
    for r, row in enumerate(rows):
        for c in range(3):
            ax = axes[r, c]
            style = KIND_STYLE["actual"] if c < 2 else {**KIND_STYLE["actual"], "color": "C3"}
            y, label = np.asarray(row[2 * c]), str(row[2 * c + 1])
            draw_series(ax, t, y, label, style, bins, fill=True)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _title(
        fig,
        f"Drone {drone + 1}: FL inputs (left, middle) and outputs (right); z controller (bottom)",
    )
    return fig


def figure_pose_drone(log: dict[str, np.ndarray], mounts: np.ndarray | None, drone: int = 0) -> Any:
    """Fig. 4: position (m) and orientation (deg) of one drone's mount, desired vs actual."""
    t = log["t"]
    goal = log["goal"]
    if mounts is not None:
        R = _quat_to_R(log["q"])
        pos = log["position"] + np.einsum("tij,j->ti", R, mounts[drone])
        des = np.broadcast_to(goal + mounts[drone], pos.shape)
    else:
        pos, des = log["position"], np.broadcast_to(goal, log["position"].shape)
    bins = ENVELOPE_BINS if is_long(t) else None
    fig = _figure((12, 6.5))
    axes = fig.subplots(2, 3, sharex=True)
    for k, name in enumerate("xyz"):
        ax = axes[0, k]
        draw_series(ax, t, des[:, k], "desired", KIND_STYLE["desired"], bins)
        draw_series(ax, t, pos[:, k], "actual", KIND_STYLE["actual"], bins, fill=True)
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    for k, name in enumerate(["roll $\\phi$", "pitch $\\theta$", "yaw $\\psi$"]):
        ax = axes[1, k]
        ref = np.rad2deg(log["ref_euler"][:, k])
        draw_series(ax, t, ref, "reference", KIND_STYLE["desired"], bins)
        eta = np.rad2deg(log["euler_zxy"][:, k])
        draw_series(ax, t, eta, "actual", KIND_STYLE["actual"], bins, fill=True)
        ax.set_ylabel(f"{name} [deg]")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    _legend(axes[0, 0])
    _legend(axes[1, 0])
    _title(fig, f"Drone {drone + 1}: position and orientation")
    return fig


def figure_thrust(
    log: dict[str, np.ndarray],
    drones: Sequence[int],
    bounds: tuple[float, float] = (0.0, math.nan),
) -> Any:
    """The four rotor thrusts (N) of each drone in ``drones`` (0-based) against the bounds."""
    t = log["t"]
    n = len(drones)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig = _figure((4.6 * ncol + 0.6, 3.0 * nrow + 1.0))
    axes = np.atleast_1d(fig.subplots(nrow, ncol, sharex=True, sharey=True, squeeze=False).ravel())
    bins = ENVELOPE_BINS if is_long(t) else None
    t_min, t_max = bounds
    for r, i in enumerate(drones):
        ax = axes[r]
        for k in range(log["thrust"].shape[2]):
            draw_series(ax, t, log["thrust"][:, i, k], f"rotor {k + 1}", series_style(k), bins)
        if math.isfinite(t_max):
            ax.axhline(t_max, label=f"T_max = {t_max:g} N", **KIND_STYLE["bound"])
        if math.isfinite(t_min):
            ax.axhline(
                t_min, label=f"T_min = {t_min:g} N", **{**KIND_STYLE["bound"], "linestyle": "-."}
            )
        ax.set_title(f"drone {i + 1}", **{**_TITLE, "fontsize": 9})
        if r % ncol == 0:
            ax.set_ylabel("rotor thrust [N]")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    _grid_legend(fig, axes[0])
    _title(fig, "rotor thrusts against their bounds")
    return fig


def figure_fl_surface(rule_base: Any) -> Any:
    """Fig. 3: membership functions and the FL control surface (pitch)."""
    from ct_pin.control.fuzzy import mamdani_exact

    x = np.linspace(rule_base.input_universe[0], rule_base.input_universe[1], 401)
    y = np.linspace(rule_base.output_universe[0], rule_base.output_universe[1], 401)
    fig = _figure((12, 8))
    for idx, (title, grid, mfs) in enumerate(
        [
            ("input $u_{f_x}$ (normalised)", x, rule_base.input_mfs),
            ("input $u_{\\tau_\\theta}$ (normalised)", x, rule_base.input_mfs),
            ("output $\\theta^d / \\theta_{max}$", y, rule_base.output_mfs),
        ]
    ):
        ax = fig.add_subplot(2, 2, idx + 1)
        for k, mf in enumerate(mfs):
            style = series_style(k)
            style["linewidth"] = 1.5
            ax.plot(grid, mf(grid), label=mf.label, **style)
        ax.set_title(title, **{**_TITLE, "fontsize": 10})
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=5, loc="upper center")
    g = np.linspace(rule_base.input_universe[0], rule_base.input_universe[1], 61)
    F, T = np.meshgrid(g, g)
    Z = mamdani_exact(rule_base, F, T)
    ax3 = fig.add_subplot(2, 2, 4, projection="3d")
    ax3.plot_surface(F, T, Z, cmap="viridis", linewidth=0)
    ax3.set_xlabel("$u_{f_x}$")
    ax3.set_ylabel("$u_{\\tau_\\theta}$")
    ax3.set_zlabel("$\\theta^d/\\theta_{max}$")
    ax3.set_title("control surface (Table 1)")
    return fig


# ---------------------------------------------------------------------------- a run
def parse_drone(value: str | int | None) -> int | None:
    """``--drone``: ``"all"`` (or None) -> None, else the drone's number (1-based) as an int.

    Raises:
        ConfigError: neither ``all`` nor a positive integer.
    """
    if value is None or (isinstance(value, str) and value.strip().lower() == "all"):
        return None
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"--drone {value!r}: must be 'all' or a drone number (1, 2, ...)"
        ) from None
    if n < 1:
        raise ConfigError(f"--drone {value!r}: drones are numbered from 1")
    return n


def _rule_base(config: dict[str, Any], d: Path) -> Any:
    from ct_pin.control.fuzzy import load_rule_base, paper_rule_base

    controller = config.get("controller")
    fuzzy = controller.get("fuzzy") if isinstance(controller, dict) else None
    rules = fuzzy.get("rules", "paper") if isinstance(fuzzy, dict) else "paper"
    # config.yaml holds an absolute path; an older one's relative path means its folder
    return paper_rule_base() if rules == "paper" else load_rule_base(d / str(rules))


def plot_run(
    run_dir: str | Path,
    *,
    drone: int | None = None,
    fmt: str = "png",
    dpi: float = DEFAULT_DPI,
    only: Collection[str] | None = None,
    jobs: int | None = None,
    helper: PlotHelper | None = None,
) -> list[Path]:
    """Write the figures of a run into ``RUN_DIR/plots/`` (see the module's table).

    Args:
        run_dir: the run directory.
        drone: None: every drone (grids, and the paper's Fig. 4-6 for drone 1); N: drone N's
            figures (1-based).
        fmt: ``png``, ``svg`` or ``pdf``.
        dpi: resolution of PNG files.
        only: the figures to write, by file stem (default all).
        jobs: processes drawing at once (default: 2 where the machine has 2 or more cores);
            a helper process draws every other figure (matplotlib draws in one thread).
        helper: a :class:`PlotHelper` started earlier (its imports done meanwhile), used as
            that process; it is closed when not needed. None: one is started here.

    Returns:
        The files written.

    Raises:
        CtPinError: not a run directory, a corrupt file (naming it), or no drone ``drone``.
    """
    try:
        return _plot_run(Path(run_dir), drone, fmt, dpi, only, jobs, helper)
    finally:
        if helper is not None:  # not given a share (or its share is drawn): let it go
            helper.close()


def _plot_run(
    d: Path,
    drone: int | None,
    fmt: str,
    dpi: float,
    only: Collection[str] | None,
    jobs: int | None,
    early: PlotHelper | None,
) -> list[Path]:
    """:func:`plot_run`, ``early`` its caller's helper (closed by :func:`plot_run`)."""
    fmt = check_format(fmt)
    log, summary, config = load_run(d)
    n = int(log["ft_des"].shape[1]) if "ft_des" in log else 0
    if drone is not None and not 1 <= drone <= n:
        raise ConfigError(f"--drone {drone}: {d} has drones 1 to {n}")
    out = make_dirs(d / "plots")
    if len(log["t"]) == 0:
        return []
    bounds = thrust_bounds(summary, config)
    mounts = _mount_offsets(config)
    one = 0 if drone is None else drone - 1
    figures: list[tuple[str, Any]] = [
        ("overview", lambda: figure_overview(log, summary, config)),
        ("payload_position", lambda: figure_payload_position(log, summary)),
        ("payload_attitude", lambda: figure_payload_attitude(log, summary)),
    ]
    if drone is None:
        every = list(range(n))
        figures += [
            ("contact_drones", lambda: figure_contact(log, every)),
            ("fl_drones", lambda: figure_fl(log, every)),
            ("thrust_drones", lambda: figure_thrust(log, every, bounds)),
        ]
    figures += [
        (f"fig4_pose_drone{one + 1}", lambda: figure_pose_drone(log, mounts, one)),
        (f"fig5_fl_drone{one + 1}", lambda: figure_fl_drone(log, one)),
        (f"fig6_contact_drone{one + 1}", lambda: figure_contact_drone(log, one)),
    ]
    if drone is not None:
        figures.append((f"thrust_drone{drone}", lambda: figure_thrust(log, [one], bounds)))
    figures.append(("fig3_fl_surface", lambda: figure_fl_surface(_rule_base(config, d))))
    if only is not None:
        figures = [(name, make) for name, make in figures if name in only]
    order = {f"{name}.{fmt}": k for k, (name, _) in enumerate(figures)}  # the files' order
    helper: PlotHelper | None = None
    theirs: list[str] = []
    files = []
    try:
        if (jobs if jobs is not None else min(2, available_cores())) >= 2 and len(figures) >= 4:
            theirs = [name for name, _ in figures[1::2]]  # alternate: grids fall on both sides
            # a signal that lands while the helper starts waits until ``helper`` holds it, so
            # the except below can stop it (it writes into a run directory not yet committed)
            with deferred_signals():
                helper = early if early is not None and early.alive() else PlotHelper.start()
                if helper is not None and not helper.send(d, theirs, drone, fmt, dpi):
                    helper = None
            if helper is not None:
                figures = figures[0::2]
        for name, make in figures:
            try:
                fig = make()
            except CtPinError as exc:  # the run's rule file moved or changed: skip that one
                print(f"warning: {name}.{fmt} skipped: {exc}", file=sys.stderr)
                continue
            files.append(save_figure(fig, out / f"{name}.{fmt}", fmt, dpi))
        code = helper.wait() if helper is not None else 0
    except BaseException:  # Ctrl-C, SIGTERM, a failure: the helper stops before we return
        if helper is not None:
            helper.stop()
        raise
    if helper is not None:
        if code == 0:  # its files (a figure it skipped with a warning has none)
            files += [f for f in (out / f"{name}.{fmt}" for name in theirs) if f.is_file()]
        else:  # it failed: draw its share here
            files += plot_run(d, drone=drone, fmt=fmt, dpi=dpi, only=theirs, jobs=1)
    return sorted(files, key=lambda f: order.get(f.name, len(order)))


#: What a :class:`PlotHelper` runs: the imports and a first drawing (fonts, mathtext), then
#: one line on its stdin, the JSON of its share: ``plot_run(..., only=names, jobs=1)``.
_HELPER_CODE = """\
import json, sys
try:
    from ct_pin.viz.plots import plot_run, warm_up
    warm_up()
    line = sys.stdin.readline()  # empty: the caller needs no figure from us
    if line.strip():
        job = json.loads(line)
        plot_run(job["run_dir"], drone=job["drone"], fmt=job["fmt"], dpi=job["dpi"],
                 only=job["only"], jobs=1)
except KeyboardInterrupt:  # from the parent, or Ctrl-C: the parent reports it
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(130)
"""


def warm_up() -> None:
    """Draw a small figure with text and mathtext to memory: fonts and parsers loaded."""
    import io

    fig = _figure((2.0, 1.5))
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label=r"$F_x$")
    ax.set_title(r"$\tau_y$ [N m]")
    ax.legend()
    fig.savefig(io.BytesIO(), format="png", dpi=20)


class PlotHelper:
    """A second process drawing figures for :func:`plot_run` (matplotlib draws in one thread).

    Started early (:meth:`start`), it imports matplotlib and this module and draws a first small
    figure while its caller does other work (``ct-pin run`` starts one before it compiles and
    flies), then waits for the share of a run's figures it is sent (:meth:`send`). It writes
    its files atomically, warns on our stderr, and dies with its parent (Linux:
    ``PR_SET_PDEATHSIG``), so it never writes into a directory its parent left behind.
    """

    def __init__(self, proc: subprocess.Popen[bytes]) -> None:
        self.proc = proc

    @classmethod
    def start(cls) -> PlotHelper | None:
        """Start one (None if the process cannot be started)."""
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c", _HELPER_CODE], stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL, preexec_fn=_child_of_this_process,
            )  # fmt: skip
        except OSError:
            return None
        return cls(proc)

    def alive(self) -> bool:
        """Running and not yet sent a share."""
        stdin = self.proc.stdin
        return self.proc.poll() is None and stdin is not None and not stdin.closed

    def send(self, d: Path, names: list[str], drone: int | None, fmt: str, dpi: float) -> bool:
        """Give it figures ``names`` of run directory ``d`` to draw; False if it is gone."""
        job: dict[str, Any] = {
            "run_dir": str(d), "only": list(names), "drone": drone, "fmt": fmt, "dpi": float(dpi)
        }  # fmt: skip
        stdin = self.proc.stdin
        if stdin is None:
            return False
        try:
            stdin.write((json.dumps(job) + "\n").encode())
            stdin.close()
        except (BrokenPipeError, ValueError, OSError):
            self.stop()
            return False
        return True

    def wait(self) -> int:
        """Wait until it has drawn its share; its exit status."""
        return self.proc.wait()

    def close(self) -> None:
        """Let it go once its share is drawn.

        One never sent a share is killed (it writes nothing before); one still drawing is
        stopped (:meth:`stop`).
        """
        if self.alive():
            self.proc.kill()
        self.stop()

    def stop(self) -> None:
        """Stop it and wait for it; it must be gone before its run directory is committed.

        SIGINT first (its files are written atomically, so it leaves none half-written), then
        SIGKILL after 10 s or on a second Ctrl-C.
        """
        proc = self.proc
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        while proc.poll() is None:
            try:
                proc.wait(timeout=max(0.01, deadline - time.monotonic()))
            except (subprocess.TimeoutExpired, KeyboardInterrupt):
                proc.kill()
        with contextlib.suppress(OSError, ValueError):
            if proc.stdin is not None:
                proc.stdin.close()


def _child_of_this_process() -> None:  # pragma: no cover - runs in the child, before exec
    """In a helper, before it starts: die with the parent (Linux: ``PR_SET_PDEATHSIG``).

    So that a helper of a killed parent never writes into the directory it left behind.
    """
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1


# ---------------------------------------------------------------------------- comparison
def figure_comparison(runs: dict[str, Path], same_as: dict[str, str] | None = None) -> Any:
    """Position error, tilt and peak rotor thrust against time, one line per allocator.

    Each allocator has its own colour, dash pattern, width (widest first, drawn first) and
    markers at staggered places, so that two allocators whose lines coincide both show. The
    position panel also shows the tracking envelope (``summary.json: tracking_envelope_m``).

    Args:
        runs: allocator name -> its run directory, in drawing order.
        same_as: allocator name -> an earlier allocator whose trajectory it flew (its label
            then says ``= weighted_pinv``; :func:`ct_pin.experiments.compare.same_trajectories`).
    """
    fig = _figure((10, 9), top=0.45, hspace=0.1)
    axes = fig.subplots(3, 1, sharex=True)
    limit = None
    envelope_m = None
    for k, (name, d) in enumerate(runs.items()):
        log, summary, _ = load_run(d)
        if len(log["t"]) == 0:
            continue
        t = log["t"]
        bins = ENVELOPE_BINS if is_long(t) else None
        style = series_style(k, markers=bins is None)
        label = f"{name} ({summary.get('exit_status', '')})"
        if same_as and name in same_as:
            label += f" = {same_as[name]}"
        envelope_m = summary.get("tracking_envelope_m", envelope_m)
        err = np.linalg.norm(log["position"] - log["goal"], axis=1)
        draw_series(axes[0], t, np.maximum(err, 1e-6), label, style, bins)
        draw_series(axes[1], t, _tilt_deg(log), label, style, bins)
        peak = log["thrust"].reshape(len(t), -1).max(axis=1)
        draw_series(axes[2], t, peak, label, style, bins)
        limit = summary.get("rotor_thrust_max_N", limit)
    axes[0].axhline(0.05, label="5 cm (settled)", **KIND_STYLE["bound"])
    if envelope_m is not None:
        axes[0].axhline(
            envelope_m,
            label=f"tracking envelope {envelope_m:.3g} m (diverged beyond)",
            **{**KIND_STYLE["bound"], "linestyle": "--"},
        )
    axes[0].set_yscale("log")
    axes[0].set_ylabel("position error [m]")
    axes[1].set_ylabel("payload tilt [deg]")
    axes[2].set_ylabel("peak rotor thrust [N]")
    if limit is not None:
        axes[2].axhline(limit, label=f"thrust limit {limit:g} N", **KIND_STYLE["bound"])
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        _legend(ax, fontsize=8)
    _title(fig, "allocators compared")
    return fig


def plot_comparison(
    runs: dict[str, Path],
    out_dir: Path,
    *,
    fmt: str = "png",
    dpi: float = DEFAULT_DPI,
    same_as: dict[str, str] | None = None,
) -> list[Path]:
    """Write ``comparison.<fmt>`` (:func:`figure_comparison`) into ``out_dir``."""
    fmt = check_format(fmt)
    make_dirs(out_dir)
    fig = figure_comparison(runs, same_as)
    return [save_figure(fig, out_dir / f"comparison.{fmt}", fmt, dpi)]


__all__ = [
    "DEFAULT_DPI",
    "ENVELOPE_BINS",
    "FORMATS",
    "KIND_STYLE",
    "LONG_RUN_S",
    "SERIES_STYLES",
    "ZOOM_S",
    "draw_series",
    "envelope",
    "figure_comparison",
    "figure_contact",
    "figure_contact_drone",
    "figure_fl",
    "figure_fl_drone",
    "figure_fl_surface",
    "figure_overview",
    "figure_payload_attitude",
    "figure_payload_position",
    "figure_pose_drone",
    "figure_thrust",
    "is_long",
    "load_run",
    "parse_drone",
    "plot_comparison",
    "plot_run",
    "save_figure",
    "series_style",
    "thrust_bounds",
]
