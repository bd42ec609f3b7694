"""One scenario flown once per allocator, side by side (the library of ``ct-pin compare``).

Writes ``OUT/<allocator>/`` (a full run directory each; a plug-in ``module:Class`` in
``OUT/Class/``), ``comparison.json`` (allocator name ->
that run's summary), ``comparison.md`` (the table, then the notes of :func:`comparison_notes`:
how many runs completed, converged and diverged, the static hover feasibility of the assembly
and what each unconstrained allocator asks at hover, and which allocators flew identical
trajectories, :func:`same_trajectories`; such a run's summary in ``comparison.json`` has
``same_trajectory_as``) and overlay plots in ``OUT/plots/``. ``OUT``
is one transaction like a run directory (:class:`~ct_pin.io.RunDirectory`): built aside, moved
into place at the end, marked ``INCOMPLETE`` when a run is missing or was interrupted. The
command line is :mod:`ct_pin.cli.compare`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.errors import RunFailedError
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.io import RunDirectory, deferred_signals, write_json, write_text

DEFAULT_ALLOCATORS = ("pinv", "weighted_pinv", "qp")

COLUMNS: list[tuple[str, str]] = [
    ("exit_status", "exit status"),
    ("converged", "converged (5 cm at the end)"),
    ("settle_time_s", "settle time [s]"),
    ("final_position_error_m", "final error [m]"),
    ("max_tilt_rad", "max tilt [deg]"),
    ("peak_rotor_thrust_N", "peak thrust / limit [N]"),
    ("saturated_fraction", "steps with a rotor saturated [%]"),
    ("bound_active_fraction", "steps with a thrust bound active [%]"),
    ("max_bound_violation_N", "largest implied thrust outside the box [N]"),
    ("contact_wrench_rms_error_last_5s", "contact RMS err (N, N m)"),
    ("allocation_time_s", "alloc time mean / max [us]"),
]


def _cell(key: str, s: dict[str, Any]) -> str:
    v = s.get(key)
    if key == "max_tilt_rad" and v is not None:
        import math

        return f"{math.degrees(v):.2f}"
    if key == "peak_rotor_thrust_N":
        per_drone = s.get("rotor_thrust_limits_per_drone_N")
        if per_drone:  # drones that differ: the range of their upper limits
            highs = [float(hi) for _, hi in per_drone]
            return f"{v:.2f} / {min(highs):.2f}-{max(highs):.2f}"
        return f"{v:.2f} / {s.get('rotor_thrust_max_N'):.2f}"
    if key in ("saturated_fraction", "bound_active_fraction") and v is not None:
        return f"{100.0 * v:.3g}"  # a fraction of the steps, shown in per cent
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
    if isinstance(v, bool):
        return "yes" if v else "no"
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


def verdict_counts(results: dict[str, dict[str, Any]]) -> dict[str, int]:
    """How many runs completed, converged, diverged, failed or were stopped.

    ``converged`` counts completed runs that ended within the settle tolerance (a subset of
    ``completed``); every run is in exactly one of ``completed``, ``diverged``, ``failed``
    (``error: ...``) and ``stopped`` (interrupted or terminated).
    """
    statuses = [str(s.get("exit_status")) for s in results.values()]
    return {
        "runs": len(statuses),
        "completed": sum(st == "completed" for st in statuses),
        "converged": sum(
            st == "completed" and bool(s.get("converged"))
            for st, s in zip(statuses, results.values(), strict=True)
        ),
        "diverged": sum(st.startswith("diverged") for st in statuses),
        "failed": sum(st.startswith("error") for st in statuses),
        "stopped": sum(st in ("interrupted", "terminated") for st in statuses),
    }


#: Two runs flew the same trajectory when their logged times are equal and their poses (``q``:
#: position in m, quaternion) differ by at most this. Two solvers of one problem differ by
#: round-off (about 1e-15); an allocation that differs in one step moves the pose far more.
SAME_TRAJECTORY_ATOL = 1e-9


def same_trajectories(logs: dict[str, dict[str, np.ndarray]]) -> dict[str, str]:
    """Which runs flew the trajectory of an earlier one (:data:`SAME_TRAJECTORY_ATOL`).

    Args:
        logs: allocator name -> its log (``t``, ``q`` at least), in the comparison's order.

    Returns:
        Allocator name -> the first earlier allocator whose trajectory it flew (only those
        that flew one).
    """
    same: dict[str, str] = {}
    names = list(logs)
    for j, b in enumerate(names):
        for a in names[:j]:
            if a in same:  # compare with the first of each group only
                continue
            la, lb = logs[a], logs[b]
            if (
                la["t"].shape == lb["t"].shape
                and np.array_equal(la["t"], lb["t"])
                and np.allclose(la["q"], lb["q"], rtol=0.0, atol=SAME_TRAJECTORY_ATOL)
            ):
                same[b] = a
                break
    return same


def _groups(results: dict[str, dict[str, Any]]) -> list[list[str]]:
    """Groups of allocators that flew one trajectory (``same_trajectory_as``)."""
    groups: dict[str, list[str]] = {}
    for name, s in results.items():
        first = s.get("same_trajectory_as")
        if first in results:
            groups.setdefault(str(first), [str(first)]).append(name)
    return list(groups.values())


def _demand_line(name: str, d: dict[str, Any], t_min: float, t_max: float) -> str:
    where = "inside the box" if d["within_box"] else ""
    if d["above_box_N"] > 0:
        where = f"{d['above_box_N']:.3f} N above the box"
    if d["below_box_N"] > 0:
        where += (" and " if where else "") + f"{d['below_box_N']:.3f} N below the box"
    return (
        f"at level hover `{name}` asks rotor thrusts in [{d['min_thrust_N']:.3f}, "
        f"{d['max_thrust_N']:.3f}] N: {where} [{t_min:g}, {t_max:g}] N"
    )


def comparison_notes(results: dict[str, dict[str, Any]]) -> list[str]:
    """The lines under the table: verdict counts, hover feasibility, identical flights."""
    if not results:
        return []
    c = verdict_counts(results)
    lines = [
        f"runs: {c['runs']}; completed {c['completed']} (converged {c['converged']}), "
        f"diverged {c['diverged']}, failed {c['failed']}"
        + (f", stopped {c['stopped']}" if c["stopped"] else "")
    ]
    laws = {name: s["thrust_law"] for name, s in results.items() if s.get("thrust_law")}
    beliefs = {
        n: "per drone" if s["per_drone_belief"] else "shared"
        for n, s in results.items()
        if "per_drone_belief" in s
    }
    for label, values, why in (
        ("thrust laws", laws, "the paper law gives every drone m_o/n of the weight and fights "
         "an allocation of unequal shares: docs/allocation.md section 6"),
        ("beliefs", beliefs, "the QP allocates for every drone in one solve, so it flies the "
         'mean of the drones\' estimates: docs/estimation.md, "The QP with the belief fed back"'),
    ):  # fmt: skip
        if len(set(values.values())) > 1:  # the runs differ in it: say how
            lines.append(
                f"{label}: " + ", ".join(f"{n} {v}" for n, v in values.items()) + f" ({why})"
            )
    feas = next((s["feasibility"] for s in results.values() if s.get("feasibility")), None)
    if feas is not None and "hover" in feas:
        h = feas["hover"]
        lo, hi = h["thrust_min_N"], h["thrust_max_N"]
        if h["min_max_thrust_N"] is None:
            lines.append(
                f"static hover (LP over every rotor thrust): infeasible: no thrusts >= {lo:g} N "
                "hold the assembly level"
            )
        else:
            lines.append(
                "static hover (LP over every rotor thrust): "
                + ("feasible" if h["feasible"] else "infeasible")
                + f": the smallest possible largest rotor thrust is {h['min_max_thrust_N']:.3f} N "
                f"of {hi:g} N (headroom {h['headroom_above']:.1%}), the largest possible "
                f"smallest {h['max_min_thrust_N']:.3f} N (headroom {h['headroom_below']:.1%} "
                f"above {lo:g} N)"
            )
        for name, d in feas["allocators_at_hover"].items():
            lines.append(_demand_line(name, d, lo, hi))
    for group in _groups(results):
        if (
            "qp" in group
            and "weighted_pinv" in group
            and results["qp"].get("bound_active_fraction") == 0.0
        ):
            others = [g for g in group if g not in ("qp", "weighted_pinv")]
            lines.append(
                "no bound became active: qp = weighted_pinv (identical trajectories, poses "
                f"within {SAME_TRAJECTORY_ATOL:g})"
                + (f", and = {' = '.join(others)}" if others else "")
            )
        else:
            lines.append(
                f"identical trajectories: {' = '.join(group)} (poses within "
                f"{SAME_TRAJECTORY_ATOL:g})"
            )
    return lines


def comparison_report(results: dict[str, dict[str, Any]]) -> str:
    """``comparison.md``: the title, the table and the notes."""
    title = next(iter(results.values()))["scenario"]
    notes = "".join(f"- {line}\n" for line in comparison_notes(results))
    return f"# {title}: allocators compared\n\n{comparison_table(results)}\n\n{notes}"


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
    from ct_pin.sim.loop import Simulation
    from ct_pin.sim.run import run

    scenarios = {
        # an allocator the scenario's paper thrust law cannot fly gets the feedforward law
        # (docs/allocation.md section 6); comparison.md says so
        name: load_with_overrides(
            str(config), name, overrides or [], adapt_thrust_law=True, adapt_belief=True
        )
        for name in allocators
    }
    rd = RunDirectory(out, replace=replace, kind="comparison")
    work = rd.open()
    # The structured QP is most of a cold comparison's compile: a helper process compiles it
    # while the allocators before it compile and fly (ct_pin.sim.precompile).
    qp_first = next(
        (name for name, sc in scenarios.items()
         if sc.allocator.type == "qp" and sc.allocator.solver == "structured"),
        None,
    )  # fmt: skip
    early = None
    if qp_first is not None and qp_first != next(iter(scenarios)):
        try:
            early = Simulation(scenarios[qp_first]).start_compile_helper(["allocate_qp"])
        except Exception:  # the run itself will say what is wrong with its scenario
            early = None
    results: dict[str, dict[str, Any]] = {}
    runs: dict[str, Path] = {}
    logs: dict[str, dict[str, np.ndarray]] = {}  # times and poses, to find identical flights
    stopped: BaseException | None = None
    try:
        for name, sc in scenarios.items():
            run_dir = work / run_dir_name(name)
            if name == qp_first and early is not None:
                early.wait()  # its kernels are in the cache now (or the run compiles them)
            try:
                result = run(sc, run_dir, progress=progress)
                summary = result.summary
                logs[name] = {"t": result.log["t"], "q": result.log["q"]}
            except RunFailedError as exc:  # its run directory holds what it could write
                if exc.summary is None:
                    raise
                summary = exc.summary
            summary["thrust_law"] = sc.controller.thrust_law
            if sc.estimation.type == "decentralised" and sc.estimation.feed_back:
                summary["per_drone_belief"] = sc.estimation.per_drone_belief
            results[name] = summary
            runs[name] = run_dir
            # Keep what is done so far if a later allocator is interrupted or fails.
            write_json(work / "comparison.json", results)
            if summary["exit_status"] in ("interrupted", "terminated"):
                break
        same_as = same_trajectories(logs)
        for name, first in same_as.items():
            results[name]["same_trajectory_as"] = first
        if results:
            write_json(work / "comparison.json", results)
            write_text(work / "comparison.md", comparison_report(results))
        if plots and results:
            from ct_pin.viz.plots import plot_comparison

            try:
                plot_comparison(runs, work / "plots", same_as=same_as)
            except Exception as exc:  # a plot failure must not lose the comparison
                print(f"warning: comparison plot failed: {exc}", file=sys.stderr)
        if replay and results:
            from ct_pin.viz.replay import replay as replay_runs

            replay_runs(list(runs.values()), html=work / "replay.html", wait=False)
    except BaseException as exc:  # Ctrl-C, SIGTERM, a full disk: keep what is done
        stopped = exc
    finally:
        if early is not None:
            early.close()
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
