"""``report.md`` and ``plots/*.png`` of a sweep, from its results table."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.experiments.sweep.expand import Point, _canon, expand
from ct_pin.experiments.sweep.results import is_success, read_results
from ct_pin.experiments.sweep.spec import SweepSpec
from ct_pin.io import atomic_file, make_dirs, write_text


def _group_of(row: Mapping[str, Any], point: Point, group_by: Sequence[str]) -> str:
    parts: list[str] = []
    for g in group_by:
        if g == "allocator":
            parts.append(point.scenario.allocator.type)
        elif g == "controller":
            parts.append(point.scenario.controller.type)
        else:
            parts.append(_label(point.values.get(g)))
    return " / ".join(parts)


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, str):
        return v
    return _canon(v)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


@dataclass
class _Axis:
    """A report axis: a grid axis or a random variable, with the column that labels it."""

    name: str
    column: str
    values: list[Any]
    numeric: bool
    binned: bool
    edges: np.ndarray | None = None
    members: tuple[str, ...] = ()
    grid: bool = True

    def value(self, values: Mapping[str, Any]) -> Any:
        """A point's value on this axis (a list for a linked group)."""
        if len(self.members) > 1:
            return [values[c] for c in self.members]
        return values[self.column]

    def key_of(self, values: Mapping[str, Any]) -> Any:
        """The table row / map cell a point falls in."""
        v = self.value(values)
        if not self.binned:
            return _canon(v)
        assert self.edges is not None
        i = int(np.clip(np.searchsorted(self.edges, v, side="right") - 1, 0, len(self.edges) - 2))
        return i

    def keys(self) -> list[Any]:
        if self.binned:
            assert self.edges is not None
            return list(range(len(self.edges) - 1))
        return sorted({_canon(v) for v in self.values}, key=self._order)

    def _first(self, k: str) -> Any:
        v = json.loads(k)
        return v[0] if len(self.members) > 1 else v

    def _order(self, k: str) -> Any:
        v = self._first(k)
        return (0, v, k) if _is_num(v) else (1, 0, k)

    def label(self, k: Any) -> str:
        if self.binned:
            assert self.edges is not None
            return f"[{self.edges[k]:.4g}, {self.edges[k + 1]:.4g})"
        v = json.loads(k)
        return ", ".join(_label(x) for x in v) if len(self.members) > 1 else _label(v)

    def coord(self, k: Any) -> float:
        if self.binned:
            assert self.edges is not None
            return float(0.5 * (self.edges[k] + self.edges[k + 1]))
        return float(self._first(k))


def _report_axes(spec: SweepSpec, points: list[Point]) -> list[_Axis]:
    alias = {"allocator": "allocator.type", "controller": "controller.type"}
    skip = set(spec.group_by) | {alias[g] for g in spec.group_by if g in alias}
    axes: list[_Axis] = []
    grid_names = {ax.name for ax in spec.grid}
    cols: list[tuple[str, tuple[str, ...]]] = [
        (ax.name, tuple(v.name for v in ax.variables)) for ax in spec.grid
    ]
    cols += [(r.variable.name, (r.variable.name,)) for r in spec.random]
    for name, members in cols:
        col = members[0]
        if col in skip or name in skip or col == "seed":  # seeds are replicates, not an axis
            continue
        firsts = [p.values[col] for p in points]
        vals = [[p.values[c] for c in members] if len(members) > 1 else p.values[col]
                for p in points]  # fmt: skip
        distinct = {_canon(v) for v in vals}
        if len(distinct) < 2:
            continue
        numeric = all(_is_num(v) for v in firsts)
        binned = numeric and len(members) == 1 and len(distinct) > 12
        edges = None
        if binned:
            lo, hi = float(min(firsts)), float(max(firsts))
            edges = np.linspace(lo, hi, 6)
            edges[-1] = np.nextafter(hi, np.inf)
        elif len(distinct) > 12:
            continue
        label = name if name == col else f"{name} ({', '.join(members)})"
        axes.append(
            _Axis(label, col, vals, numeric, binned, edges, members, grid=name in grid_names)
        )
    return axes


def _converged(row: Mapping[str, Any]) -> bool:
    """Whether a row's run completed within the settle tolerance at its end.

    ``summary.json: converged``; for rows of older runs, whether a settle time exists.
    """
    summary = row.get("summary") or {}
    if "converged" in summary:
        return bool(summary["converged"])
    return row["status"] == "completed" and row.get("settle_time_s") is not None


def _stats(rows: Sequence[Mapping[str, Any]], max_err: float) -> dict[str, Any]:
    n = len(rows)
    succ = [r for r in rows if is_success(r["status"], r.get("final_position_error_m"), max_err)]
    settle = np.array([r["settle_time_s"] for r in succ if r.get("settle_time_s") is not None])
    errors = sum(1 for r in rows if str(r["status"]).startswith("error"))
    diverged = sum(1 for r in rows if str(r["status"]).startswith("diverged"))
    return {
        "n": n,
        "success": len(succ),
        "rate": len(succ) / n if n else float("nan"),
        "settle_median": float(np.median(settle)) if settle.size else None,
        "settle_p90": float(np.percentile(settle, 90)) if settle.size else None,
        "errors": errors,
        "diverged": diverged,
        "completed": sum(1 for r in rows if r["status"] == "completed"),
        "converged": sum(1 for r in rows if _converged(r)),
    }


def _fmt_s(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def write_report(spec: SweepSpec, out_dir: str | Path, points: list[Point] | None = None) -> Path:
    """Write ``report.md`` and ``plots/*.png`` from ``results.csv`` (the latest row per point).

    Returns:
        The report path.
    """
    out = Path(out_dir)
    pts = points if points is not None else expand(spec, out, write_urdfs=False)
    by_id = {p.id: p for p in pts}
    latest: dict[str, dict[str, Any]] = {}
    for r in read_results(out / "results.csv"):
        if r["id"] in by_id:
            latest[r["id"]] = r
    rows = [latest[p.id] for p in pts if p.id in latest]
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_group_of(r, by_id[r["id"]], spec.group_by), []).append(r)
    gnames = list(groups)
    me = spec.max_final_error_m
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        *([spec.description.strip(), ""] if spec.description.strip() else []),
        f"Base scenario: `{spec.base.source}`. Points: {len(pts)}, finished: {len(rows)}"
        + (
            f" ({len(pts) - len(rows)} still to run: rerun the sweep to resume)."
            if len(rows) < len(pts)
            else "."
        ),
        "",
        f"**Success** = the run completed (no divergence, no error) and its final position error "
        f"is below {me * 100:.3g} cm. Settle time: last time the error exceeded 5 cm, over the "
        "successful runs.",
        "",
        "Every run is counted once as completed (ran to its end), diverged (stopped by a "
        "divergence check: tilt, ground, tracking envelope, workspace; `docs/reliability.md`) "
        "or an error; **converged** = completed and within 5 cm of the goal at the end.",
        "",
        f"## Per {' / '.join(spec.group_by)}",
        "",
        "| group | runs | successes | rate | settle median [s] | settle p90 [s] | completed "
        "| converged | diverged | errors |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in gnames:
        s = _stats(groups[g], me)
        lines.append(
            f"| `{g}` | {s['n']} | {s['success']} | {s['rate']:.0%} | {_fmt_s(s['settle_median'])}"
            f" | {_fmt_s(s['settle_p90'])} | {s['completed']} | {s['converged']} "
            f"| {s['diverged']} | {s['errors']} |"
        )
    lines.append("")
    axes = _report_axes(spec, pts)
    for ax in axes:
        lines += [
            f"## Against `{ax.name}`" + (" (binned)" if ax.binned else ""),
            "",
            "| value | "
            + " | ".join(f"`{g}` success | `{g}` settle med / p90 [s]" for g in gnames)
            + " |",
            "|---" * (1 + 2 * len(gnames)) + "|",
        ]
        for k in ax.keys():
            cells = []
            for g in gnames:
                sub = [r for r in groups[g] if ax.key_of(by_id[r["id"]].values) == k]
                s = _stats(sub, me)
                cells.append(f"{s['success']}/{s['n']}" if s["n"] else "-")
                cells.append(f"{_fmt_s(s['settle_median'])} / {_fmt_s(s['settle_p90'])}")
            lines.append(f"| {ax.label(k)} | " + " | ".join(cells) + " |")
        lines.append("")
    errs: dict[str, int] = {}
    for r in rows:
        if str(r["status"]).startswith("error"):
            errs[r["status"]] = errs.get(r["status"], 0) + 1
    if errs:
        lines += ["## Failed runs", ""]
        lines += [f"- {n} x `{msg}`" for msg, n in sorted(errs.items(), key=lambda kv: -kv[1])]
        lines.append("")
    plots = _plots(spec, out, pts, by_id, groups, axes)
    if plots:
        lines += ["## Plots", ""] + [f"![{p.stem}](plots/{p.name})" for p in plots] + [""]
    report = out / "report.md"
    write_text(report, "\n".join(lines))
    return report


def _plots(
    spec: SweepSpec,
    out: Path,
    pts: list[Point],
    by_id: dict[str, Point],
    groups: dict[str, list[dict[str, Any]]],
    axes: list[_Axis],
) -> list[Path]:
    if not groups:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pdir = make_dirs(out / "plots")
    files: list[Path] = []
    me = spec.max_final_error_m
    for ax in axes:
        if not ax.numeric:
            continue
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
        for g, rows in groups.items():
            xs, rate, med = [], [], []
            for k in ax.keys():
                sub = [r for r in rows if ax.key_of(by_id[r["id"]].values) == k]
                if not sub:
                    continue
                s = _stats(sub, me)
                xs.append(ax.coord(k))
                rate.append(s["rate"])
                med.append(np.nan if s["settle_median"] is None else s["settle_median"])
            a1.plot(xs, rate, "o-", label=g)
            a2.plot(xs, med, "o-", label=g)
        a1.set_ylabel("success rate")
        a1.set_ylim(-0.05, 1.05)
        a2.set_ylabel("settle time, median of successes [s]")
        for a in (a1, a2):
            a.set_xlabel(ax.name)
            a.grid(alpha=0.3)
        a1.legend()
        fig.suptitle(f"{spec.name}: against {ax.name}")
        fig.tight_layout()
        f = pdir / f"vs_{_slug(ax.column)}.png"
        _save_png(plt, fig, f, dpi=110)
        files.append(f)
    num = [a for a in axes if a.numeric and not a.binned and a.grid]
    if len(num) >= 2:
        files.append(_success_map(spec, pdir, by_id, groups, num[0], num[1]))
    return files


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_")


def _edges(c: np.ndarray) -> np.ndarray:
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _success_map(
    spec: SweepSpec,
    pdir: Path,
    by_id: dict[str, Point],
    groups: dict[str, list[dict[str, Any]]],
    ax_x: _Axis,
    ax_y: _Axis,
) -> Path:
    """A grid image per group, side by side: success rate over the two axes (others pooled).

    Each cell is labelled with the median settle time of its successes (x: none succeeded).
    """
    import matplotlib.pyplot as plt

    kx, ky = ax_x.keys(), ax_y.keys()
    cx = np.array([ax_x.coord(k) for k in kx])
    cy = np.array([ax_y.coord(k) for k in ky])
    ng = len(groups)
    fig, axs = plt.subplots(
        1, ng, figsize=(4.6 * ng + 0.8, 4.4), squeeze=False, layout="constrained"
    )
    outline = (
        _shape_outline(spec)
        if {ax_x.column, ax_y.column} == {"shape.cg[0]", "shape.cg[1]"}
        else None
    )
    me = spec.max_final_error_m
    im = None
    pooled = any(len(rows) > len(kx) * len(ky) for rows in groups.values())
    for a, (g, rows) in zip(axs[0], groups.items(), strict=True):
        rate = np.full((len(ky), len(kx)), np.nan)
        text: dict[tuple[int, int], str] = {}
        for i, yk in enumerate(ky):
            for j, xk in enumerate(kx):
                sub = [
                    r
                    for r in rows
                    if ax_x.key_of(by_id[r["id"]].values) == xk
                    and ax_y.key_of(by_id[r["id"]].values) == yk
                ]
                if not sub:
                    continue
                s = _stats(sub, me)
                rate[i, j] = s["rate"]
                text[(i, j)] = "x" if not s["success"] else _fmt_s(s["settle_median"])
        im = a.pcolormesh(
            _edges(cx), _edges(cy), rate, cmap="RdYlGn", vmin=0, vmax=1, shading="flat"
        )
        for (i, j), t in text.items():
            a.text(cx[j], cy[i], t, ha="center", va="center", fontsize=7)
        if outline is not None:
            verts, mounts = outline
            loop = np.vstack([verts, verts[:1]])
            a.plot(loop[:, 0], loop[:, 1], "k-", lw=1.2)
            a.plot(mounts[:, 0], mounts[:, 1], "ks", ms=6, mfc="none", label="drone mounts")
            a.plot([0], [0], "k+", ms=9, label="geometric centre")
            a.set_aspect("equal")
        n_ok = int(np.nansum(rate == 1.0))
        cells = int(np.sum(~np.isnan(rate)))
        a.set_title(f"{g}: {n_ok} of {cells} cells " + ("all succeed" if pooled else "succeed"))
        a.set_xlabel(_axis_label(ax_x))
        if a is axs[0][0]:
            a.set_ylabel(_axis_label(ax_y))
    if im is not None:
        fig.colorbar(im, ax=list(axs[0]), label="success rate", shrink=0.9)
    fig.suptitle(f"{spec.name}: success map (cell text: median settle time [s], x: failed)")
    f = pdir / "success_map.png"
    _save_png(plt, fig, f, dpi=120, bbox_inches="tight")
    return f


def _save_png(plt: Any, fig: Any, path: Path, **options: Any) -> None:
    """Write a figure as a PNG atomically (an interrupted plot leaves no truncated file)."""
    try:
        atomic_file(path, lambda fh: fig.savefig(fh, format="png", **options))
    finally:
        plt.close(fig)


def _axis_label(ax: _Axis) -> str:
    m = re.fullmatch(r"shape\.cg\[([012])\]", ax.column)
    if m:
        return f"CG offset {'xyz'[int(m.group(1))]} from the geometric centre [m] ({ax.column})"
    return ax.name


def _shape_outline(spec: SweepSpec) -> tuple[np.ndarray, np.ndarray] | None:
    """The base payload's outline and mounts in the payload frame B (xy), for the CG map."""
    if spec.shape is None:
        return None
    from ct_pin.model.shapes import build_assembly, polygon_area_centroid, shape_from_dict

    try:
        asm = build_assembly(shape_from_dict(spec.shape, spec.source))
    except Exception:
        return None
    verts = np.asarray(asm.plate.vertices, dtype=float)
    _, c = polygon_area_centroid(verts)
    mounts = np.asarray(asm.mounts, dtype=float)[:, :2]
    return verts - c, mounts
