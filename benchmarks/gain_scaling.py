"""Gain scaling (issue 14 item 4): the shipped presets at payload masses 0.3..3 kg.

    python benchmarks/gain_scaling.py [--out FILE] [--duration S] [--jobs N] [--masses M ...]
        [--shapes LABEL ...] [--presets tuned|any_payload] [--allocator pinv|weighted_pinv|qp]
        [--set FIELD=VALUE ...]

Each shipped shape (rectangle_4, pentagon_5, l_shape_4, heavy_offset's triangle, the paper's
triangle with the tuned gains) is rebuilt at each payload mass, once with its CG at the
geometric centre and once with the shipped shape's CG offset (point masses scaled with the
plate, so the CG stays), and flown with its preset's gains and the pseudo-inverse (or
``--allocator``; ``--presets any_payload``: the shape's preset in ``configs/any_payload/``, with
its own allocator, the qp), with
``controller.gain_scaling: none`` (the gains as written) and ``payload`` (the gains as written
hold for the preset's own payload mass, rescaled to this one; ``ct_pin/control/gains.py``).
Writes a Markdown table (default ``benchmarks/results/gain_scaling.md``) and prints it; the
URDFs go to a temporary folder. At most ``--jobs`` runs at once (default 2).
"""

from __future__ import annotations

import argparse
import copy
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ct_pin.config.scenario import replace_field
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.io import read_yaml, write_text
from ct_pin.model.shapes import write_shape
from ct_pin.sim.run import run

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
SHAPES = ROOT / "urdf" / "shapes"
TRIANGLE_SIDES = [0.54, 0.41, 0.35]  # the paper's triangle (docs/design.md section 4.1)

#: (label, preset, shape description at the preset's own payload)
PRESETS: list[tuple[str, str, dict[str, Any]]] = [
    ("rectangle_4", "rectangle_4.yaml", dict(read_yaml(SHAPES / "rectangle_4.yaml"))),
    ("pentagon_5", "pentagon_5.yaml", dict(read_yaml(SHAPES / "pentagon_5.yaml"))),
    ("l_shape_4", "l_shape_4.yaml", dict(read_yaml(SHAPES / "l_shape_4.yaml"))),
    (
        "heavy_offset",
        "heavy_offset.yaml",
        {"preset": "triangle", "sides": TRIANGLE_SIDES, "mass": 1.5, "cg": [0.2, -0.05, 0.0]},
    ),
    (
        "paper_triangle_tuned",
        "paper_triangle_tuned.yaml",
        {"preset": "triangle", "sides": TRIANGLE_SIDES, "mass": 0.2, "cg": [0.08, 0.07, 0.0]},
    ),
]


def own_mass(shape: dict[str, Any]) -> float:
    """The shape's total payload mass (kg): the prism plus its point masses."""
    return float(shape["mass"]) + sum(float(p["mass"]) for p in shape.get("point_masses", []))


def at_mass(shape: dict[str, Any], mass: float, centred: bool) -> dict[str, Any]:
    """The shape with a payload of ``mass`` kg: CG at the geometric centre, or the shape's CG.

    Centred: one uniform prism of that mass (point masses dropped, no CG shift). Offset: the
    prism and every point mass scaled by the same factor, which keeps the CG.
    """
    s = copy.deepcopy(shape)
    s.pop("name", None)
    if centred:
        s.pop("point_masses", None)
        s["mass"] = mass
        s["cg"] = [0.0, 0.0, 0.0]
        return s
    f = mass / own_mass(shape)
    s["mass"] = float(shape["mass"]) * f
    for p in s.get("point_masses", []):
        p["mass"] = float(p["mass"]) * f
    return s


Job = tuple[str, str, str, float, str, str, float, tuple[str, ...], str | None]


def fly(job: Job) -> dict[str, Any]:
    """One run: (label, preset file, URDF, mass, cg, scaling, duration, --set, allocator) ->
    its numbers."""
    label, preset, urdf, mass, cg, scaling, duration, sets, allocator = job
    sc = load_with_overrides(CONFIGS / preset, None, list(sets))
    sc = replace_field(sc, "urdf", urdf)
    sc = replace_field(sc, "duration", duration)
    if allocator:  # else the preset's own
        sc = replace_field(sc, "allocator.type", allocator)
    sc = replace_field(sc, "name", f"{label}_{mass:g}_{cg}_{scaling}")
    if scaling == "none":
        sc = replace_field(sc, "controller.gain_scaling", "none")
    else:
        ref = sc.controller.reference_mass or own_mass(dict(PRESETS_BY_LABEL[label]))
        sc = replace_field(
            sc, "controller", {"gain_scaling": "payload", "reference_mass": float(ref)}
        )
    s = run(sc).summary
    return {
        "shape": label,
        "mass": mass,
        "cg": cg,
        "scaling": scaling,
        "status": s["exit_status"].split(":")[0],
        "final_error": s["final_position_error_m"],
        "settle": s["settle_time_s"],
        "max_tilt": s["max_tilt_rad"],
        "saturated": s["saturated_fraction"],
    }


PRESETS_BY_LABEL = {label: shape for label, _, shape in PRESETS}

#: ``--presets any_payload``: the preset for any payload of each shape (configs/any_payload/)
ANY_PAYLOAD = {
    "rectangle_4": "any_payload/rectangle_4.yaml",
    "pentagon_5": "any_payload/pentagon_5.yaml",
    "l_shape_4": "any_payload/l_shape_4.yaml",
    "heavy_offset": "any_payload/heavy_offset.yaml",
    "paper_triangle_tuned": "any_payload/paper_triangle.yaml",
}


def table(rows: list[dict[str, Any]], duration: float, allocator: str = "pinv") -> str:
    """The Markdown table: one line per (shape, CG, mass), none and payload side by side."""
    by = {(r["shape"], r["cg"], r["mass"], r["scaling"]): r for r in rows}

    def cell(r: dict[str, Any]) -> str:
        status = "" if r["status"] == "completed" else f" ({r['status']})"
        settle = "-" if r["settle"] is None else f"{r['settle']:.1f}"
        return (
            f"{r['final_error']:.3g}{status} | {settle} | {r['max_tilt']:.3f} | "
            f"{100 * r['saturated']:.1f}"
        )

    out = [
        f"{allocator} allocator, {duration:g} s, goal (1, 1, 1) m. Final error [m], settle time [s] "
        "(within 5 cm for good; - never), max tilt [rad], saturated steps [%]; without "
        "(`none`) and with (`payload`) gain scaling.",
        "",
        "| shape | CG | payload [kg] | none: final error | settle | max tilt | saturated % "
        "| payload: final error | settle | max tilt | saturated % |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted({(r["shape"], r["cg"], r["mass"]) for r in rows}, key=_order)
    for shape, cg, mass in keys:
        none, pay = by.get((shape, cg, mass, "none")), by.get((shape, cg, mass, "payload"))
        if none is None or pay is None:
            continue
        out.append(f"| {shape} | {cg} | {mass:g} | {cell(none)} | {cell(pay)} |")
    return "\n".join(out) + "\n"


def _order(key: tuple[str, str, float]) -> tuple[int, int, float]:
    labels = [label for label, _, _ in PRESETS]
    return (labels.index(key[0]), 0 if key[1] == "centred" else 1, key[2])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "gain_scaling.md"))
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--masses", type=float, nargs="+", default=[0.3, 1.0, 2.0, 3.0])
    ap.add_argument("--shapes", nargs="+", default=[label for label, _, _ in PRESETS])
    ap.add_argument(
        "--presets",
        choices=["tuned", "any_payload"],
        default="tuned",
        help="tuned: each shape's preset in configs/; any_payload: configs/any_payload/",
    )
    ap.add_argument(
        "--allocator",
        default=None,
        choices=["pinv", "weighted_pinv", "qp"],
        help="default: pinv with the tuned presets, the preset's own (qp) with any_payload",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="change a field of every preset first (as ct-pin run --set)",
    )
    args = ap.parse_args(argv)
    if args.allocator is None and args.presets == "tuned":
        args.allocator = "pinv"
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ct-pin-gain-scaling-") as tmp:
        jobs = []
        for label, preset, shape in PRESETS:
            if label not in args.shapes:
                continue
            if args.presets == "any_payload":
                preset = ANY_PAYLOAD[label]
            for mass in args.masses:
                for cg in ("centred", "offset"):
                    urdf = Path(tmp) / f"{label}_{mass:g}_{cg}.urdf"
                    write_shape(at_mass(shape, mass, cg == "centred"), urdf)
                    for scaling in ("none", "payload"):
                        jobs.append(
                            (label, preset, str(urdf), mass, cg, scaling, args.duration,
                             tuple(args.set), args.allocator)
                        )  # fmt: skip
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            rows = list(pool.map(fly, jobs))
    text = table(rows, args.duration, args.allocator or "the presets'")
    text += f"\n{len(rows)} runs in {time.perf_counter() - t0:.0f} s wall time.\n"
    write_text(args.out, text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
