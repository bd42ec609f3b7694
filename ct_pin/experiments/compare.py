"""One scenario flown once per allocator, side by side (the library of ``ct-pin compare``).

Writes ``OUT/<allocator>/`` (a full run directory each; a plug-in ``module:Class`` in
``OUT/Class/``), ``comparison.json`` (allocator name ->
that run's summary), ``comparison.md`` (the table) and overlay plots in ``OUT/plots/``. The
command line is :mod:`ct_pin.cli.compare`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ct_pin.experiments.loading import load_with_overrides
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


def run_dir_name(allocator: str) -> str:
    """The run directory of an allocator: its name, or a plug-in's attribute name."""
    return allocator.rpartition(":")[2] if ":" in allocator else allocator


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
    from ct_pin.sim.run import run

    results: dict[str, dict[str, Any]] = {}
    runs: dict[str, Path] = {}
    for name in allocators:
        sc = load_with_overrides(str(config), name, overrides or [])
        run_dir = out / run_dir_name(name)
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
