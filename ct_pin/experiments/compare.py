"""One scenario flown once per allocator, side by side (the library of ``ct-pin compare``).

Writes ``OUT/<allocator>/`` (a full run directory each; a plug-in ``module:Class`` in
``OUT/Class/``), ``comparison.json`` (allocator name ->
that run's summary), ``comparison.md`` (the table) and overlay plots in ``OUT/plots/``. ``OUT``
is one transaction like a run directory (:class:`~ct_pin.io.RunDirectory`): built aside, moved
into place at the end, marked ``INCOMPLETE`` when a run is missing or was interrupted. The
command line is :mod:`ct_pin.cli.compare`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from ct_pin.errors import RunFailedError
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.io import RunDirectory, deferred_signals, write_json, write_text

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
    *,
    replace: bool = False,
    replay: bool = False,
) -> dict[str, dict[str, Any]]:
    """Run the scenario once per allocator and write the comparison into ``out``.

    Every allocator's scenario is loaded before anything is written. A run that diverges or
    fails (its run directory written) does not stop the others; Ctrl-C or SIGTERM stops the
    comparison after the run it interrupts, and what is done is kept (marked ``INCOMPLETE``).

    Args:
        config: the scenario YAML.
        allocators: allocator names or plug-ins ``module:Class``.
        out: the comparison's directory.
        overrides: ``FIELD=VALUE`` items applied to every run.
        progress: progress bars.
        plots: write ``plots/comparison.png``.
        replace: replace a non-empty ``out`` (``--force``).
        replay: also write ``replay.html`` (every run side by side, offline).

    Returns:
        Allocator name -> summary (those that ran).

    Raises:
        ConfigError: bad input (nothing written). OutputError: ``out`` cannot be written.
        KeyboardInterrupt: after keeping what is done.
    """
    from ct_pin.sim.run import run

    scenarios = {
        name: load_with_overrides(str(config), name, overrides or []) for name in allocators
    }
    rd = RunDirectory(out, replace=replace, kind="comparison")
    work = rd.open()
    results: dict[str, dict[str, Any]] = {}
    runs: dict[str, Path] = {}
    stopped: BaseException | None = None
    try:
        for name, sc in scenarios.items():
            run_dir = work / run_dir_name(name)
            try:
                summary = run(sc, run_dir, progress=progress).summary
            except RunFailedError as exc:  # its run directory holds what it could write
                if exc.summary is None:
                    raise
                summary = exc.summary
            results[name] = summary
            runs[name] = run_dir
            # Keep what is done so far if a later allocator is interrupted or fails.
            write_json(work / "comparison.json", results)
            if summary["exit_status"] in ("interrupted", "terminated"):
                break
        if results:
            write_text(
                work / "comparison.md",
                f"# {next(iter(results.values()))['scenario']}: allocators compared\n\n"
                f"{comparison_table(results)}\n",
            )
        if plots and results:
            from ct_pin.viz.plots import plot_comparison

            try:
                plot_comparison(runs, work / "plots")
            except Exception as exc:  # a plot failure must not lose the comparison
                print(f"warning: comparison plot failed: {exc}", file=sys.stderr)
        if replay and results:
            from ct_pin.viz.replay import replay as replay_runs

            replay_runs(list(runs.values()), html=work / "replay.html", wait=False)
    except BaseException as exc:  # Ctrl-C, SIGTERM, a full disk: keep what is done
        stopped = exc
    missing = [name for name in allocators if name not in results]
    cut = [n for n, s in results.items() if s["exit_status"] in ("interrupted", "terminated")]
    why = "; ".join(
        part
        for part in (
            f"not run: {', '.join(missing)}" if missing else "",
            f"interrupted: {', '.join(cut)}" if cut else "",
            f"stopped by {type(stopped).__name__}: {stopped}" if stopped is not None else "",
        )
        if part
    )
    with deferred_signals():
        rd.commit(complete=not (missing or cut), why=why)
    if stopped is not None:
        raise stopped
    return results
