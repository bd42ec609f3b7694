"""The allocation envelope (issue 14 item 5): success maps over payload mass x CG offset.

    python benchmarks/allocation_envelope.py [--masses N] [--offsets N] [--jobs 2]
        [--geometries rectangle triangle] [--thrust-max 5] [--duration 30] [--set FIELD=VALUE]
        [--presets tuned|any_payload] [--gain-scaling preset|none] [--rules PATH]
        [--cache FILE] [--report FILE] [--figures DIR] [--no-cases]

Two geometries, each flown from its shipped preset (gains, ``controller.gain_scaling`` as the
preset sets it, rates, goal (1, 1, 1) m; ``--gain-scaling none`` flies the gains as written):

- ``rectangle``: the plate of ``urdf/shapes/rectangle_4.yaml`` (0.6 x 0.4 m, four 1 kg
  drones at the corners), ``configs/rectangle_4.yaml``; the CG moved from the centre toward
  drone 3's corner (0.3, 0.2) m.
- ``triangle``: the paper's triangle (``paper_triangle_spec`` in ``ct_pin/model/shapes.py``:
  sides 0.54, 0.41, 0.35 m, three 1 kg drones at the vertices, B at the centroid),
  ``configs/paper_triangle_tuned.yaml``; the CG moved along the paper's own offset direction
  (0.08, 0.07) m.

The payload is a uniform plate whose mass ranges over 0.3..3 kg and whose CG lies at a distance
0..90 % of the way from B to where that direction leaves the mount polygon. Each grid point is
one URDF (``ct_pin.model.shapes.write_shape``, in a temporary folder), flown for ``--duration``
seconds once per allocator (``pinv``, ``weighted_pinv``, ``qp``), every allocator with the
``feedforward`` thrust law (``docs/allocation.md`` section 6; the ``paper`` law is refused with
the unequal-share allocators) and the rotor bounds ``[0, --thrust-max]`` N (default 5 N, chosen
so that the static feasibility boundary crosses both grids). The QP derives its margins.

A run **flies** when it completed, ends within 2 cm of the goal and never tilted 15 deg or more;
otherwise it **completed off** (completed, but not that) or **diverged** (any other exit status).
Static hover is **feasible with 5 % headroom** when the LP of ``ct_pin/model/feasibility.py``
leaves at least 5 % of ``thrust_max`` free above its min-max split and below its max-min split.

Outputs: a JSON cache (default ``benchmarks/results/allocation_envelope.json``; a rerun skips the
points it holds for the same settings), a Markdown report (default
``benchmarks/results/allocation_envelope.md``, also printed: per map the counts and the targets'
verdicts, then the named cases of ``configs/allocation/``, each flown with every allocator) and
one figure per geometry (default ``docs/allocation_envelope_<geometry>.png``, with
``_unscaled`` before ``.png`` under ``--gain-scaling none``): one panel per
allocator, colour = flies / completed off / diverged, with the 5 %-headroom feasibility
boundary (solid) and the plain feasibility boundary (dashed) drawn as contours of the LP on a
fine grid. At most ``--jobs`` runs at once (default 2).

``--presets any_payload`` flies the maps from ``configs/any_payload/`` instead (the presets for
any payload of 0.3-3 kg: the tuned gains with the odd-symmetric rules, attitude torques as a
couple, the FL reading the feedback and the QP); the named cases fly as written either way.

``--set FIELD=VALUE`` changes a field of every run (maps and named cases), for example
``controller.attitude_torque=couple``; each value enters the cache keys and, after the rule
base's stem, the figures' and the report's names (``_couple``).

``--rules PATH`` flies every run (maps and named cases) with that FL rule base instead of the
preset's (Table 1), for example ``configs/fuzzy/odd_symmetric.yaml``. The rule base's content
enters the cache keys, and the figures and the report take ``_<file stem>`` before their
extension (``docs/allocation_envelope_rectangle_odd_symmetric.png``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ct_pin.config.scenario import replace_field
from ct_pin.control.fuzzy import load_rule_base, rule_base_to_dict
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.model.feasibility import hover_feasibility
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.shapes import write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim.run import ExitStatus, run

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
ALLOCATORS = ("pinv", "weighted_pinv", "qp")
CASES = (
    "upper_bound",
    "lower_bound",
    "both_bounds",
    "rotor_lost",
    "drone_lost_four",
    "mixed_drones",
)

#: What "flies" means (the issue's targets): completed, within this distance (m) of the goal at
#: the end, and the tilt always below this angle (rad).
FLY_ERROR_M = 0.02
FLY_TILT_RAD = math.radians(15.0)
#: Static hover counts as feasible "with headroom" when both LP headrooms reach this fraction.
HEADROOM = 0.05
#: Target: qp flies at this fraction of the points feasible with headroom, on each map.
QP_TARGET = 0.95
#: Target: no completed run ends farther than this (m) from its goal.
COMPLETED_FAR_M = 0.5
#: The exit status of a run that flew its whole duration and ended beyond the final bound.
FINAL_BOUND_STATUS = str(ExitStatus.FINAL_ERROR)
#: "qp ends worse than weighted_pinv": a worse outcome class, or both completed and qp's final
#: error more than this (m) above weighted_pinv's.
WORSE_TOL_M = 0.01
#: The fraction of the way from B to the mount polygon's edge that the largest CG offset takes.
OFFSET_FRACTION = 0.9

OUTCOMES = ("flies", "completed_off", "diverged")


@dataclass(frozen=True)
class MapGeometry:
    """One map's geometry: the preset it flies and the payload shape it varies.

    Attributes:
        label: ``rectangle`` or ``triangle``.
        preset: the scenario file (under configs/) whose gains, rates and goal every run uses.
        shape: the shape description (``urdf/shapes/*.yaml`` format) without mass and CG.
        direction: the unit direction of the CG offset in B (x, y).
        title: a figure title.
    """

    label: str
    preset: str
    shape: dict[str, Any]
    direction: tuple[float, float]
    title: str


def _unit(x: float, y: float) -> tuple[float, float]:
    r = math.hypot(x, y)
    return (x / r, y / r)


GEOMETRIES: dict[str, MapGeometry] = {
    "rectangle": MapGeometry(
        "rectangle",
        "rectangle_4.yaml",
        {
            "preset": "rectangle",
            "size": [0.6, 0.4],
            "thickness": 0.01,
            "mounts": "vertices",
            "drones": 4,
            "drone": {"type": "hector"},
        },
        _unit(0.3, 0.2),
        "rectangle_4 (0.6 x 0.4 m, 4 drones), CG toward drone 3's corner",
    ),
    "triangle": MapGeometry(
        "triangle",
        "paper_triangle_tuned.yaml",
        {
            "preset": "triangle",
            "sides": [0.54, 0.41, 0.35],
            "thickness": 0.01,
            "drone": {"type": "hector"},
        },
        _unit(0.08, 0.07),
        "paper triangle (3 drones), CG along the paper's (0.08, 0.07) direction",
    ),
}


#: ``--presets``: the scenario (under configs/) each map flies, by geometry. ``tuned``: the
#: shipped tuned presets (Table 1, attitude torques of their own); ``any_payload``: the presets
#: for any payload of 0.3-3 kg (configs/any_payload/: the odd-symmetric rules, attitude torques
#: as a couple, the FL reading the feedback, the QP).
PRESETS: dict[str, dict[str, str]] = {
    "tuned": {label: geo.preset for label, geo in GEOMETRIES.items()},
    "any_payload": {
        "rectangle": "any_payload/rectangle_4.yaml",
        "triangle": "any_payload/paper_triangle.yaml",
    },
}


def preset_of(geo: MapGeometry, args: argparse.Namespace) -> str:
    """The scenario file (under configs/) that ``geo``'s map flies with ``--presets``."""
    return PRESETS[args.presets][geo.label]


def shape_at(geo: MapGeometry, mass_kg: float, offset_m: float) -> dict[str, Any]:
    """The geometry's shape with a uniform plate of ``mass_kg`` and its CG ``offset_m`` along
    the map's direction (m, in B)."""
    ux, uy = geo.direction
    return {**geo.shape, "mass": mass_kg, "cg": [offset_m * ux, offset_m * uy, 0.0]}


def ray_exit_distance(geometry: AssemblyGeometry, direction: tuple[float, float]) -> float:
    """Distance (m) from B's origin along ``direction`` to the edge of the mounts' convex hull.

    The mounts (x, y in B) must surround the origin.
    """
    from scipy.spatial import ConvexHull

    pts = np.array([d.p_body_sensor[:2] for d in geometry.drones])
    hull = ConvexHull(pts)
    u = np.asarray(direction)
    best = math.inf
    for a_idx, b_idx in hull.simplices:
        a, b = pts[a_idx], pts[b_idx]
        # r u = a + s (b - a), 0 <= s <= 1, r > 0
        m = np.column_stack([u, a - b])
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        r, s = np.linalg.solve(m, a)
        if r > 0 and -1e-12 <= s <= 1 + 1e-12:
            best = min(best, float(r))
    return best


def base_geometry(geo: MapGeometry, tmp: Path) -> AssemblyGeometry:
    """The geometry's assembly with a 1 kg centred plate (the LP takes mass and CG apart)."""
    urdf = tmp / f"{geo.label}_base.urdf"
    write_shape(shape_at(geo, 1.0, 0.0), urdf)
    return AssemblyModel(urdf).geometry


def headroom(
    geometry: AssemblyGeometry,
    thrust_max: float,
    drag: float,
    mass_kg: float,
    offset_m: float,
    direction: tuple[float, float],
) -> float:
    """The smaller of the two LP headrooms (fraction of thrust_max; -inf: no balancing split)."""
    cg = np.array([offset_m * direction[0], offset_m * direction[1], 0.0])
    h = hover_feasibility(geometry, 0.0, thrust_max, drag, payload_mass=mass_kg, p_body_cg=cg)
    return float(min(h.headroom_above, h.headroom_below))


def outcome(summary: dict[str, Any]) -> str:
    """``flies``, ``completed_off`` or ``diverged`` (module docstring)."""
    if summary["exit_status"] != "completed":
        return "diverged"
    err = summary["final_position_error_m"]
    if err <= FLY_ERROR_M and summary["max_tilt_rad"] < FLY_TILT_RAD:
        return "flies"
    return "completed_off"


def _numbers(summary: dict[str, Any]) -> dict[str, Any]:
    return {
        "exit_status": summary["exit_status"],
        "final_error_m": float(summary["final_position_error_m"]),
        "max_tilt_rad": float(summary["max_tilt_rad"]),
        "saturated_fraction": float(summary["saturated_fraction"]),
        "duration_s": float(summary["duration_s"]),
        "outcome": outcome(summary),
    }


def fly(job: dict[str, Any]) -> dict[str, Any]:
    """One run: the job's preset on its URDF with one allocator -> its numbers (and the key)."""
    sets = ["controller.thrust_law=feedforward", *job["sets"]]
    sc = load_with_overrides(Path(job["preset"]), job["allocator"], sets)
    if job.get("urdf"):
        sc = replace_field(sc, "urdf", job["urdf"])
    if job.get("thrust_max") is not None:
        sc = replace_field(sc, "rotors.thrust_min", 0.0)
        sc = replace_field(sc, "rotors.thrust_max", float(job["thrust_max"]))
    if job.get("duration") is not None:
        sc = replace_field(sc, "duration", float(job["duration"]))
    if job.get("unscaled"):
        sc = replace_field(sc, "controller.gain_scaling", "none")
    if job.get("rules"):
        sc = replace_field(sc, "controller.fuzzy.rules", job["rules"])
    return {"key": job["key"], **_numbers(run(sc).summary)}


def rules_path(args: argparse.Namespace) -> str | None:
    """The ``--rules`` file as an absolute path (None: the presets' own rule base)."""
    return None if args.rules is None else str(Path(args.rules).resolve())


def _with_rules(settings: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """Add the ``--rules`` rule base's content (not its path) to a cache tag's settings; the
    presets' own rule base adds nothing, so the tags of earlier results stay valid."""
    path = rules_path(args)
    if path is None:
        return settings
    return {**settings, "rules": rule_base_to_dict(load_rule_base(path))}


def settings_tag(args: argparse.Namespace) -> str:
    """A short hash of everything besides the grid point that a map's run depends on."""
    settings = {
        "duration": args.duration,
        "thrust_max": args.thrust_max,
        "sets": args.set,
        "gain_scaling": args.gain_scaling,
    }
    if args.presets != "tuned":  # the tuned presets add nothing: earlier tags stay valid
        settings["presets"] = args.presets
    text = json.dumps(_with_rules(settings, args), sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def cases_tag(args: argparse.Namespace) -> str:
    """A short hash of what a named case's run depends on besides its file (--set, --rules)."""
    text = json.dumps(_with_rules({"sets": args.set}, args), sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def point_key(label: str, mass: float, offset: float, allocator: str, tag: str) -> str:
    return f"{label}|m={mass:.4f}|r={offset:.4f}|{allocator}|{tag}"


def case_key(case: str, allocator: str, tag: str) -> str:
    return f"case:{case}|{allocator}|{tag}"


class Cache:
    """Results by key in one JSON file, rewritten (atomically) after every new result."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: dict[str, dict[str, Any]] = {}
        if path.exists():
            self.data = json.loads(path.read_text())

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def __getitem__(self, key: str) -> dict[str, Any]:
        return self.data[key]

    def put(self, key: str, value: dict[str, Any]) -> None:
        self.data[key] = value
        self.path.parent.mkdir(parents=True, exist_ok=True)
        part = self.path.with_suffix(".json.part")
        part.write_text(json.dumps(self.data, indent=1, sort_keys=True))
        os.replace(part, self.path)


def run_jobs(jobs: Sequence[dict[str, Any]], cache: Cache, workers: int) -> None:
    """Fly the jobs not in the cache, at most ``workers`` at once, printing progress."""
    todo = [j for j in jobs if j["key"] not in cache]
    if not todo:
        return
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {pool.submit(fly, j): j for j in todo}
        for done, fut in enumerate(as_completed(futures), 1):
            job = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # a run that raises is a result, not a crash
                res = {"key": job["key"], "exit_status": f"error: {exc}", "outcome": "diverged",
                       "final_error_m": math.nan, "max_tilt_rad": math.nan,
                       "saturated_fraction": math.nan, "duration_s": 0.0}  # fmt: skip
            cache.put(job["key"], {k: v for k, v in res.items() if k != "key"})
            el = time.perf_counter() - t0
            sys.stdout.write(
                f"[{done}/{len(todo)}] {job['key']}: {res['outcome']} "
                f"({res['exit_status']}, {res['final_error_m']:.3g} m); "
                f"{el:.0f} s, about {el / done * (len(todo) - done):.0f} s left\n"
            )
            sys.stdout.flush()


@dataclass
class MapResult:
    """One geometry's grid and what flew there.

    Attributes:
        geo: the geometry.
        masses: payload masses (kg), shape (M,).
        offsets: CG offsets (m), shape (R,).
        edge: the distance (m) to the mount polygon's edge along the direction.
        headroom: the LP's smaller headroom at each point, shape (M, R).
        outcomes: per allocator, the outcome index (0 flies, 1 completed off, 2 diverged), (M, R).
        errors: per allocator, the final error (m), shape (M, R).
        statuses: per allocator, the exit status of each point, (M, R) nested lists.
        fine: (masses, offsets, headroom) on a fine grid, for the contours.
    """

    geo: MapGeometry
    masses: npt.NDArray[np.float64]
    offsets: npt.NDArray[np.float64]
    edge: float
    headroom: npt.NDArray[np.float64]
    outcomes: dict[str, npt.NDArray[np.int64]]
    errors: dict[str, npt.NDArray[np.float64]]
    statuses: dict[str, list[list[str]]]
    fine: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]


def verdicts(m: MapResult) -> dict[str, Any]:
    """The targets on one map: qp's success share where hover is feasible with headroom, the
    points where qp ends worse than weighted_pinv, completed runs far from the goal."""
    feasible = m.headroom >= HEADROOM
    qp_flies = m.outcomes["qp"] == 0
    n_feasible = int(feasible.sum())
    share = float((qp_flies & feasible).sum() / n_feasible) if n_feasible else math.nan
    worse = []
    q, w = m.outcomes["qp"], m.outcomes["weighted_pinv"]
    qe, we = m.errors["qp"], m.errors["weighted_pinv"]
    for i, j in np.ndindex(q.shape):
        if q[i, j] > w[i, j] or (q[i, j] == w[i, j] < 2 and qe[i, j] > we[i, j] + WORSE_TOL_M):
            worse.append((float(m.masses[i]), float(m.offsets[j])))
    # completed far off; diverged by the final bound (flew its time, did not arrive)
    far: list[tuple[str, float, float, float]] = []
    ended_far: list[tuple[str, float, float, float]] = []
    for a in ALLOCATORS:
        for i, j in np.ndindex(m.outcomes[a].shape):
            point = (a, float(m.masses[i]), float(m.offsets[j]), float(m.errors[a][i, j]))
            if m.outcomes[a][i, j] < 2 and m.errors[a][i, j] > COMPLETED_FAR_M:
                far.append(point)
            if m.statuses[a][i][j] == FINAL_BOUND_STATUS:
                ended_far.append(point)
    return {
        "n_points": int(feasible.size),
        "n_feasible": n_feasible,
        "qp_share": share,
        "qp_target_met": bool(n_feasible and share >= QP_TARGET),
        "qp_worse": worse,
        "far": far,
        "ended_far": ended_far,
    }


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.0f} %"


def _points(points: list[tuple[str, float, float, float]]) -> str:
    """``(allocator, mass, offset, final error)`` runs as a sentence (``none.`` if none)."""
    if not points:
        return "none."
    return ", ".join(f"{a} at ({mm:g} kg, {r:.3f} m): {e:.2f} m" for a, mm, r, e in points) + "."


def map_report(m: MapResult, args: argparse.Namespace) -> str:
    """The Markdown section of one map: grid, counts per allocator, the targets' verdicts."""
    v = verdicts(m)
    feasible = m.headroom >= HEADROOM
    out = [
        f"### {m.geo.title}",
        "",
        f"Preset `configs/{preset_of(m.geo, args)}`; payload {m.masses[0]:g}..{m.masses[-1]:g} kg "
        f"({len(m.masses)} values) x CG offset 0..{m.offsets[-1]:.3f} m ({len(m.offsets)} "
        f"values; the mounts' edge lies at {m.edge:.3f} m in that direction); rotors "
        f"[0, {args.thrust_max:g}] N; {args.duration:g} s per run. Static hover is feasible "
        f"with 5 % headroom at {v['n_feasible']} of {v['n_points']} points.",
        "",
        "| allocator | flies | completed off | diverged | flies where feasible (5 %) "
        "| flies where infeasible |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for a in ALLOCATORS:
        o = m.outcomes[a]
        fl = o == 0
        nf = int(feasible.sum())
        ni = int((~feasible).sum())
        out.append(
            f"| `{a}` | {int(fl.sum())} | {int((o == 1).sum())} | {int((o == 2).sum())} | "
            f"{int((fl & feasible).sum())} of {nf} ({_pct((fl & feasible).sum() / nf if nf else math.nan)}) | "
            f"{int((fl & ~feasible).sum())} of {ni} |"
        )  # fmt: skip
    ok = "met" if v["qp_target_met"] else "**not met**"
    worse = v["qp_worse"]
    far = v["far"]
    out += [
        "",
        f"- qp flies at {_pct(v['qp_share'])} of the points feasible with 5 % headroom "
        f"(target 95 %): {ok}.",
        "- qp ends worse than clipped weighted_pinv (a worse outcome, or both completed and qp "
        f"more than {100 * WORSE_TOL_M:g} cm farther): "
        + (
            "at no point."
            if not worse
            else f"at {len(worse)} points (mass kg, offset m): "
            + ", ".join(f"({a:g}, {b:.3f})" for a, b in worse)
            + "."
        ),
        f"- completed runs ending more than {COMPLETED_FAR_M:g} m from the goal: " + _points(far),
        "- diverged at the end, beyond the final bound (flew the whole run, ended more than "
        "`limits.max_final_error` from the goal): " + _points(v["ended_far"]),
        "",
    ]
    return "\n".join(out)


def case_report(cache: Cache, tag: str) -> str:
    """The named cases, every allocator: outcome, exit status, final error, tilt, saturation."""
    out = [
        "### Named cases (`configs/allocation/`)",
        "",
        "Each case as written (its own rotor bounds, gains and duration), every allocator with "
        "the feedforward thrust law. Final error [m], max tilt [deg], saturated steps [%].",
        "",
        "| case | `pinv` | `weighted_pinv` | `qp` |",
        "|---|---|---|---|",
    ]
    for case in CASES:
        cells = []
        for a in ALLOCATORS:
            k = case_key(case, a, tag)
            if k not in cache:
                cells.append("-")
                continue
            r = cache[k]
            status = r["exit_status"]
            if status.startswith("diverged: "):
                status = f"diverged at {r['duration_s']:.2f} s ({status[len('diverged: ') :]})"
            cells.append(
                f"{status}; {r['final_error_m']:.3g}; {math.degrees(r['max_tilt_rad']):.1f}; "
                f"{100 * r['saturated_fraction']:.1f}"
            )
        if any(c != "-" for c in cells):
            out.append(f"| `{case}` | " + " | ".join(cells) + " |")
    dl = case_key("drone_lost_four", "qp", tag)
    if dl in cache:
        r = cache[dl]
        met = r["exit_status"] == "completed" and r["final_error_m"] <= 0.05
        out += [
            "",
            "- One drone of four lost at t = 8 s, informed (`drone_lost_four`): qp "
            + ("completes within 5 cm: met." if met else "does not complete within 5 cm: **not met**."),
        ]  # fmt: skip
    return "\n".join(out) + "\n"


COLOURS = ("#4daf4a", "#ff9f1c", "#d62728")
LABELS = ("flies", "completed, off", "diverged")


def figure(m: MapResult, path: Path, args: argparse.Namespace) -> None:
    """One panel per allocator: outcome per grid point, feasibility contours of the LP."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.artist import Artist
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cmap = ListedColormap(COLOURS)
    norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], cmap.N)

    def edges(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        mid = 0.5 * (x[1:] + x[:-1])
        return np.concatenate([[x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]])

    fig, axes = plt.subplots(1, len(ALLOCATORS), figsize=(4.2 * len(ALLOCATORS), 4.2), sharey=True)
    fm, fr, fh = m.fine
    for ax, a in zip(axes, ALLOCATORS, strict=True):
        ax.pcolormesh(
            edges(m.offsets), edges(m.masses), m.outcomes[a], cmap=cmap, norm=norm,
            edgecolors="white", linewidth=0.5,
        )  # fmt: skip
        finite = np.where(np.isfinite(fh), fh, -1.0)
        ax.contour(fr, fm, finite, levels=[HEADROOM], colors="k", linewidths=1.8)
        ax.contour(fr, fm, finite, levels=[0.0], colors="k", linewidths=1.2, linestyles="--")
        n_fly = int((m.outcomes[a] == 0).sum())
        ax.set_title(f"{a}: flies at {n_fly} of {m.outcomes[a].size}")
        ax.set_xlabel("CG offset from B [m]")
    axes[0].set_ylabel("payload mass [kg]")
    handles: list[Artist] = [
        Patch(color=c, label=lab) for c, lab in zip(COLOURS, LABELS, strict=True)
    ]
    handles += [
        Line2D([], [], color="k", lw=1.8, label="hover feasible with 5 % headroom"),
        Line2D([], [], color="k", lw=1.2, ls="--", label="hover feasible (LP)"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, frameon=False, fontsize=9)
    fig.suptitle(
        f"{m.geo.title}; rotors [0, {args.thrust_max:g}] N, {args.duration:g} s, "
        f"feedforward thrust law; flies = completed, within 2 cm, tilt < 15 deg",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def grid(n: int, lo: float, hi: float) -> npt.NDArray[np.float64]:
    return np.round(np.linspace(lo, hi, n), 4)


def build_map(
    geo: MapGeometry, args: argparse.Namespace, tmp: Path, tag: str, cache: Cache
) -> tuple[MapResult, list[dict[str, Any]]]:
    """The grid, the LP headrooms and the jobs of one geometry (results filled in later)."""
    base = base_geometry(geo, tmp)
    edge = ray_exit_distance(base, geo.direction)
    masses = grid(args.masses, 0.3, 3.0)
    offsets = grid(args.offsets, 0.0, OFFSET_FRACTION * edge)
    drag = 0.016
    hr = np.array([[headroom(base, args.thrust_max, drag, mm, r, geo.direction) for r in offsets]
                   for mm in masses])  # fmt: skip
    fm = np.linspace(masses[0], masses[-1], 46)
    fr = np.linspace(0.0, offsets[-1], 46)
    fh = np.array([[headroom(base, args.thrust_max, drag, mm, r, geo.direction) for r in fr]
                   for mm in fm])  # fmt: skip
    jobs = []
    for mm in masses:
        for r in offsets:
            keys = {a: point_key(geo.label, mm, r, a, tag) for a in ALLOCATORS}
            if all(k in cache for k in keys.values()):
                continue
            urdf = tmp / f"{geo.label}_{mm:.4f}_{r:.4f}.urdf"
            write_shape(shape_at(geo, float(mm), float(r)), urdf)
            for a, k in keys.items():
                jobs.append({
                    "key": k, "preset": str(CONFIGS / preset_of(geo, args)), "allocator": a,
                    "urdf": str(urdf), "thrust_max": args.thrust_max, "duration": args.duration,
                    "sets": list(args.set), "unscaled": args.gain_scaling == "none",
                    "rules": rules_path(args),
                })  # fmt: skip
    shape = (len(masses), len(offsets))
    m = MapResult(geo, masses, offsets, edge, hr,
                  {a: np.zeros(shape, dtype=np.int64) for a in ALLOCATORS},
                  {a: np.zeros(shape) for a in ALLOCATORS},
                  {a: [[""] * shape[1] for _ in range(shape[0])] for a in ALLOCATORS},
                  (fm, fr, fh))  # fmt: skip
    return m, jobs


def fill(m: MapResult, cache: Cache, tag: str) -> None:
    """Copy the cached results of the map's points into its arrays."""
    for i, mm in enumerate(m.masses):
        for j, r in enumerate(m.offsets):
            for a in ALLOCATORS:
                res = cache[point_key(m.geo.label, mm, r, a, tag)]
                m.outcomes[a][i, j] = OUTCOMES.index(res["outcome"])
                m.errors[a][i, j] = res["final_error_m"]
                m.statuses[a][i][j] = res["exit_status"]


def case_jobs(tag: str, sets: Iterable[str], rules: str | None = None) -> list[dict[str, Any]]:
    """Every named case of configs/allocation/ with every allocator, as written (with the
    rule base ``rules`` when given)."""
    jobs = []
    for case in CASES:
        path = CONFIGS / "allocation" / f"{case}.yaml"
        if not path.exists():
            continue
        for a in ALLOCATORS:
            jobs.append({"key": case_key(case, a, tag), "preset": str(path), "allocator": a,
                         "sets": list(sets), "rules": rules})  # fmt: skip
    return jobs


def suffix_of(args: argparse.Namespace) -> str:
    """The figures' and report's name suffix: none for the tuned presets as they are, then
    ``_any_payload``, ``_unscaled``, the rule base's file stem and each ``--set``'s value, in
    that order."""
    suffix = "" if args.presets == "tuned" else f"_{args.presets}"
    suffix += "_unscaled" if args.gain_scaling == "none" else ""
    if args.rules is not None:
        suffix += f"_{Path(args.rules).stem}"
    for setting in args.set:
        value = setting.partition("=")[2]
        suffix += "_" + "".join(ch if ch.isalnum() else "_" for ch in value)
    return suffix


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--geometries", nargs="+", default=list(GEOMETRIES), choices=list(GEOMETRIES))
    ap.add_argument("--masses", type=int, default=10, help="payload masses in 0.3..3 kg")
    ap.add_argument("--offsets", type=int, default=8, help="CG offsets in 0..90 %% of the edge")
    ap.add_argument("--thrust-max", type=float, default=5.0, help="rotor upper bound (N)")
    ap.add_argument("--duration", type=float, default=30.0, help="seconds per run")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once")
    ap.add_argument(
        "--gain-scaling",
        choices=["preset", "none"],
        default="preset",
        help="preset: controller.gain_scaling as the preset ships it; none: the gains as "
        "written at every payload mass (ct_pin/control/gains.py)",
    )
    ap.add_argument(
        "--presets",
        choices=list(PRESETS),
        default="tuned",
        help="tuned: configs/rectangle_4.yaml and configs/paper_triangle_tuned.yaml (Table 1); "
        "any_payload: configs/any_payload/ (the presets for payloads of 0.3-3 kg)",
    )
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="change a field of every run (as ct-pin run --set)")  # fmt: skip
    ap.add_argument(
        "--rules",
        default=None,
        metavar="PATH",
        help="FL rule base YAML for every run (default: the presets' own, Table 1), e.g. "
        "configs/fuzzy/odd_symmetric.yaml",
    )
    ap.add_argument("--cache", default=str(ROOT / "benchmarks/results/allocation_envelope.json"))
    ap.add_argument(
        "--report",
        default=None,
        help="Markdown report (default benchmarks/results/allocation_envelope[_unscaled][_STEM].md)",
    )
    ap.add_argument("--figures", default=str(ROOT / "docs"), help="folder of the figures")
    ap.add_argument("--no-cases", action="store_true", help="skip the named cases")
    args = ap.parse_args(argv)
    tag = settings_tag(args)
    cache = Cache(Path(args.cache))
    t0 = time.perf_counter()
    maps = []
    with tempfile.TemporaryDirectory(prefix="ct-pin-envelope-") as tmp_name:
        tmp = Path(tmp_name)
        jobs: list[dict[str, Any]] = []
        for label in args.geometries:
            m, js = build_map(GEOMETRIES[label], args, tmp, tag, cache)
            maps.append(m)
            jobs += js
        if not args.no_cases:
            jobs += case_jobs(cases_tag(args), args.set, rules_path(args))
        todo = sum(j["key"] not in cache for j in jobs)
        sys.stdout.write(f"{todo} runs to fly ({len(cache.data)} cached results)\n")
        run_jobs(jobs, cache, args.jobs)
    parts = [
        f"Measured with `python benchmarks/allocation_envelope.py --masses {args.masses} "
        f"--offsets {args.offsets} --thrust-max {args.thrust_max:g} --duration {args.duration:g}"
        + (f" --presets {args.presets}" if args.presets != "tuned" else "")
        + (" --gain-scaling none" if args.gain_scaling == "none" else "")
        + "".join(f" --set {s}" for s in args.set)
        + (f" --rules {args.rules}" if args.rules is not None else "")
        + "`.",
        "",
    ]
    for m in maps:
        fill(m, cache, tag)
        parts.append(map_report(m, args))
        name = f"allocation_envelope_{m.geo.label}{suffix_of(args)}.png"
        figure(m, Path(args.figures) / name, args)
    if not args.no_cases:
        parts.append(case_report(cache, cases_tag(args)))
    text = "\n".join(parts)
    text += f"\n({time.perf_counter() - t0:.0f} s wall time for this invocation.)\n"
    report = Path(
        args.report or ROOT / "benchmarks" / "results" / f"allocation_envelope{suffix_of(args)}.md"
    )
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
