"""``ct-pin compare``: one scenario flown once per allocator, side by side.

Writes ``OUT/<allocator>/`` (a full run directory each), ``comparison.json`` (allocator name ->
that run's summary), ``comparison.md`` (the table) and overlay plots in ``OUT/plots/``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ct_pin.errors import CtPinError
from ct_pin.io import write_json, write_text

DEFAULT_ALLOCATORS = ("pinv", "weighted_pinv", "qp")

COLUMNS: list[tuple[str, str]] = [
    ("exit_status", "exit status"),
    ("settle_time_s", "settle time [s]"),
    ("final_position_error_m", "final error [m]"),
    ("max_tilt_rad", "max tilt [deg]"),
    ("peak_rotor_thrust_N", "peak thrust / limit [N]"),
    ("saturated_fraction", "saturated fraction"),
    ("contact_wrench_rms_error_last_5s", "contact RMS err (N, N m)"),
    ("allocation_time_s", "alloc time mean / max [us]"),
]


def _cell(key: str, s: dict[str, Any]) -> str:
    v = s.get(key)
    if key == "max_tilt_rad" and v is not None:
        import math

        return f"{math.degrees(v):.2f}"
    if key == "peak_rotor_thrust_N":
        return f"{v:.2f} / {s.get('rotor_thrust_max_N'):.2f}"
    if key == "contact_wrench_rms_error_last_5s":
        f, t = (v or {}).get("force_N"), (v or {}).get("torque_Nm")
        return "-" if f is None else f"{f:.3g}, {t:.3g}"
    if key == "allocation_time_s":
        times = v or {}
        mean, peak = times.get("mean"), times.get("max")
        if mean is None or peak is None or mean != mean:  # None or NaN: not measured
            return "- (inside the compiled step)"
        return f"{mean * 1e6:.1f} / {peak * 1e6:.1f}"
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def comparison_table(results: dict[str, dict[str, Any]]) -> str:
    """A Markdown table, one column per allocator."""
    names = list(results)
    lines = ["| | " + " | ".join(f"`{n}`" for n in names) + " |", "|---" * (len(names) + 1) + "|"]
    for key, label in COLUMNS:
        lines.append(f"| {label} | " + " | ".join(_cell(key, results[n]) for n in names) + " |")
    return "\n".join(lines)


def compare(
    config: str | Path,
    allocators: list[str],
    out: Path,
    overrides: list[str] | None = None,
    progress: bool = True,
    plots: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run the scenario once per allocator and write the comparison into ``out``.

    Returns:
        Allocator name -> summary.
    """
    from ct_pin.cli.main import _load
    from ct_pin.sim.run import run

    results: dict[str, dict[str, Any]] = {}
    runs: dict[str, Path] = {}
    for name in allocators:
        sc = _load(str(config), name, overrides or [])
        run_dir = out / name
        res = run(sc, run_dir, progress=progress)
        results[name] = res.summary
        runs[name] = run_dir
        # Keep what is done so far if a later allocator is interrupted or fails.
        write_json(out / "comparison.json", results)
        if res.summary["exit_status"] == "interrupted":
            break
    table = comparison_table(results)
    write_text(
        out / "comparison.md",
        f"# {next(iter(results.values()))['scenario']}: allocators compared\n\n{table}\n",
    )
    if plots:
        from viz.plots import plot_comparison

        plot_comparison(runs, out / "plots")
    return results


def cmd_compare(args: argparse.Namespace) -> int:
    """The ``compare`` subcommand."""
    from ct_pin.control.allocation import ALLOCATORS

    names = [a.strip() for a in args.allocators.split(",") if a.strip()]
    unknown = [a for a in names if a not in ALLOCATORS]
    if unknown or not names:
        raise CtPinError(
            f"--allocators: unknown {unknown or names}; valid: {', '.join(ALLOCATORS)}"
        )
    stem = Path(args.config).stem
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / f"compare-{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    results = compare(args.config, names, out, args.set, not args.quiet, not args.no_plots)
    print(comparison_table(results))
    if args.replay:
        from viz.replay import replay

        html = out / "replay.html"
        replay([out / name for name in results], html=html, wait=False)
        print(f"side-by-side replay: {html}")
    print(
        f"results: {out}/ (comparison.json, comparison.md, plots/, one run directory per allocator)"
    )
    return 0


def register(sub: Any) -> None:
    """Add ``compare`` to the ``ct-pin`` subcommands."""
    p = sub.add_parser("compare", help="fly one scenario once per allocator and compare")
    p.add_argument("config", help="scenario YAML")
    p.add_argument(
        "--allocators",
        default=",".join(DEFAULT_ALLOCATORS),
        help="comma-separated allocators (default pinv,weighted_pinv,qp)",
    )
    p.add_argument("--out", help="output directory (default runs/compare-<scenario>-<timestamp>/)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-plots", action="store_true", help="do not write plots")
    p.add_argument(
        "--replay",
        action="store_true",
        help="also write OUT/replay.html: every allocator's run side by side, offline",
    )
    p.set_defaults(func=cmd_compare)
