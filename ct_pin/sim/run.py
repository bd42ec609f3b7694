"""Running a scenario: the step loop of :class:`~ct_pin.sim.loop.Simulation`, its log and summary.

:func:`run` writes a run directory (``config.yaml``, ``summary.json``, ``log.npz``) and never
loses it: a diverging run, Ctrl-C or SIGTERM stops the loop, and what was simulated so far is
written. Before anything is written the scenario is built (bad input fails there) and the log is
checked to fit in memory and on the disk (:func:`check_fits`). The directory is one
transaction (:class:`~ct_pin.io.RunDirectory`): built in a hidden sibling, moved into place when
complete, or marked ``INCOMPLETE`` when a file could not be written (a full disk).
"""

from __future__ import annotations

import enum
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin import jit
from ct_pin.config.scenario import Scenario, scenario_to_dict
from ct_pin.control.allocation import AllocationLimits, make_allocator
from ct_pin.errors import (
    AllocationError,
    ConfigError,
    OutputError,
    RunFailedError,
    SimulationError,
    Terminated,
    stop_noted,
)
from ct_pin.io import (
    RunDirectory,
    available_memory,
    deferred_signals,
    free_disk,
    write_json,
    write_npz,
    write_yaml,
)
from ct_pin.jit import CompileWatch
from ct_pin.model.feasibility import hover_feasibility
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim import step as S  # noqa: N812
from ct_pin.sim.layout import Stat
from ct_pin.sim.loop import Simulation, final_error_bound, rotor_bounds
from ct_pin.sim.records import RunLog, StepRecord


class ExitStatus(enum.StrEnum):
    """Why a run ended; the values read as reasons."""

    COMPLETED = "completed"
    TILT_LIMIT = "diverged: tilt beyond limit"
    NON_FINITE = "diverged: non-finite state"
    BELOW_GROUND = "diverged: payload below the ground plane"
    ENVELOPE = "diverged: payload left the tracking envelope"
    WORKSPACE = "diverged: payload left the workspace"
    FINAL_ERROR = "diverged: payload ended beyond the final bound"
    INTERRUPTED = "interrupted"
    TERMINATED = "terminated"
    ERROR = "error"


SETTLE_TOLERANCE_M = 0.05


def _stop_status(kind: type[KeyboardInterrupt]) -> ExitStatus:
    """How a run stopped by a signal ended: SIGTERM (:class:`Terminated`) or Ctrl-C."""
    return ExitStatus.TERMINATED if issubclass(kind, Terminated) else ExitStatus.INTERRUPTED


@dataclass
class RunResult:
    """A finished (or stopped) run.

    Attributes:
        summary: the ``summary.json`` content.
        log: the time series (see :class:`RunLog`).
        out_dir: where it was written, or None.
    """

    summary: dict[str, Any]
    log: dict[str, np.ndarray]
    out_dir: Path | None


def summarize(
    sc: Scenario,
    n: int,
    log: dict[str, np.ndarray],
    stats: dict[str, Any],
    status: ExitStatus,
    wall_time: float,
) -> dict[str, Any]:
    """Compute ``summary.json`` from a run's log and per-step statistics.

    The verdict is three facts apart: ``exit_status`` (``completed`` or why the run stopped),
    ``converged`` (completed and within :data:`SETTLE_TOLERANCE_M` of the goal at the end,
    the condition of a settle time) and, from ``exit_status``, whether it diverged.
    ``bound_active_fraction`` is the fraction of steps whose allocation asked a rotor for a
    thrust at or beyond the allocator's box, ``max_bound_violation_N`` the farthest it asked
    outside the physical box (``Stat.BOUND_STEPS``, ``Stat.MAX_BOUND_VIOLATION``).
    """
    t = log["t"]
    goal = np.array(sc.goal.position)
    err = np.linalg.norm(log["position"] - goal, axis=1) if len(t) else np.array([np.nan])
    sim_time = float(stats["sim_time"])
    final_err = float(stats["final_error"])
    above = np.nonzero(err > SETTLE_TOLERANCE_M)[0]
    if final_err > SETTLE_TOLERANCE_M or status != ExitStatus.COMPLETED:
        settle: float | None = None
    elif len(above) == 0:
        settle = 0.0
    else:
        settle = float(t[min(above[-1] + 1, len(t) - 1)])
    last = t >= (t[-1] - 5.0) if len(t) else np.zeros(0, bool)
    df = (log["ft_true"] - log["ft_des"])[last] if len(t) else np.zeros((0, n, 6))
    rms_f = float(np.sqrt(np.mean(np.sum(df[..., :3] ** 2, axis=-1)))) if df.size else None
    rms_t = float(np.sqrt(np.mean(np.sum(df[..., 3:] ** 2, axis=-1)))) if df.size else None
    tracking: dict[str, float] | None = None  # |r_o - r_o^d(t)| over the run (trajectories)
    if sc.trajectory.waypoints and len(t):
        e_path = np.linalg.norm(log["position"] - log["desired_position"], axis=1)
        tracking = {"rms": float(np.sqrt(np.mean(e_path**2))), "max": float(e_path.max())}
    return {
        "scenario": sc.name,
        "allocator": sc.allocator.type,
        "controller": sc.controller.type,
        "thrust_law": sc.controller.thrust_law,
        "n_drones": n,
        "duration_s": sim_time,
        "requested_duration_s": sc.duration,
        "exit_status": str(status),
        "converged": settle is not None,
        "final_position_error_m": final_err,
        "settle_time_s": settle,
        "tracking_error_m": tracking,
        "tracking_envelope_m": float(stats["envelope_m"]),
        "final_bound_m": stats["final_bound_m"],
        "max_abs_yaw_rad": float(stats["max_abs_yaw"]),
        "max_tilt_rad": float(stats["max_tilt"]),
        "peak_rotor_thrust_N": float(stats["peak_thrust"]),
        "rotor_thrust_max_N": sc.rotors.thrust_max,
        **(
            {
                "rotor_thrust_limits_per_drone_N": [
                    list(b) for b in zip(*rotor_bounds(sc, n), strict=True)
                ]
            }
            if sc.rotors.differ
            else {}
        ),
        "saturated_fraction": float(stats["saturated_steps"] / max(stats["steps"], 1)),
        "bound_active_fraction": float(stats["bound_steps"] / max(stats["steps"], 1)),
        "max_bound_violation_N": float(stats["max_bound_violation"]),
        "contact_wrench_rms_error_last_5s": {"force_N": rms_f, "torque_Nm": rms_t},
        "allocation_time_s": {
            "mean": float(stats["alloc_time_sum"] / max(stats["steps"], 1)),
            "max": float(stats["alloc_time_max"]),
        },
        "ft_readings_held": int(stats["ft_held"]),
        "wall_time_s": wall_time,
        "real_time_factor": sim_time / wall_time if wall_time > 0 else None,
    }


#: The allocators whose demand at level hover :func:`allocator_hover_demand` reports: the
#: unconstrained ones (the QP's answer is within its box, or the LP says it cannot be).
HOVER_DEMAND_ALLOCATORS = ("pinv", "weighted_pinv")


def allocator_hover_demand(sc: Scenario, geometry: AssemblyGeometry, name: str) -> dict[str, Any]:
    """The rotor thrusts an allocator asks at level hover, against the rotor box.

    The allocator (built with the scenario's rotor bounds, drag and weights) splits the payload's
    weight ``F_o^d = [0, 0, m_o g, 0, 0, 0]`` (about the CG, world axes) at ``R = I``; its implied
    static thrusts (``docs/allocation.md`` section 3) carry the drones' weights too.

    Returns:
        ``max_thrust_N``, ``min_thrust_N``, how far a thrust lies farthest above its rotor's
        ``thrust_max`` and below its ``thrust_min`` (N, 0 when inside; each drone's own bounds)
        and ``within_box``.
    """
    r, a = sc.rotors, sc.allocator
    lo, hi = rotor_bounds(sc, geometry.n)
    limits = AllocationLimits(
        thrust_min=r.thrust_min, thrust_max=r.thrust_max, drag_coefficient=r.drag_coefficient,
        force_weight=a.force_weight, torque_weight=a.torque_weight, drone_thrust_min=lo,
        drone_thrust_max=hi,
    )  # fmt: skip
    wrench_world_at_cg = np.array([0.0, 0.0, geometry.payload_mass * geometry.gravity, 0, 0, 0])
    thrusts = make_allocator(name, geometry, limits).allocate(np.eye(3), wrench_world_at_cg)
    t = thrusts.rotor_thrusts
    bounds = limits.rotor_bounds(geometry.n)
    above = max(0.0, float((t - bounds[1]).max()))
    below = max(0.0, float((bounds[0] - t).max()))
    return {
        "max_thrust_N": float(t.max()),
        "min_thrust_N": float(t.min()),
        "above_box_N": above,
        "below_box_N": below,
        "within_box": above == 0.0 and below == 0.0,
    }


def feasibility_report(sc: Scenario, model: AssemblyModel) -> dict[str, Any]:
    """``summary.json: feasibility``: static level hover of the true assembly, once per run.

    ``hover``: the LP yardstick (:func:`ct_pin.model.feasibility.hover_feasibility`) with the
    scenario's rotor bounds; ``allocators_at_hover``: what the unconstrained allocators ask
    (:func:`allocator_hover_demand`). Both use the URDF's payload, not a ``belief:``.
    """
    r = sc.rotors
    geo = model.geometry
    lo, hi = rotor_bounds(sc, geo.n)
    hover = hover_feasibility(geo, lo, hi, r.drag_coefficient)
    return {
        "hover": hover.to_dict(),
        "allocators_at_hover": {
            name: allocator_hover_demand(sc, geo, name) for name in HOVER_DEMAND_ALLOCATORS
        },
    }


def _path_component(name: str) -> str:
    """``name`` as one file name: no separators, no leading dots (never a path out of root)."""
    safe = re.sub(r"[^\w.+-]+", "_", name).lstrip(".")
    return safe or "scenario"


def default_out_dir(sc: Scenario, root: str | Path = "runs") -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>/`` (with a suffix if it exists), always inside root.

    :func:`run` with ``unique=True`` takes the next suffix if another run claims it first.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{_path_component(sc.name)}-{stamp}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = Path(f"{base}-{k}")
    return out


def _gib(n: float) -> str:
    """A size in bytes as MiB, GiB or TiB."""
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 2**20:.3g} MiB"


def log_bytes(sc: Scenario, n: int) -> int:
    """The size of a run's log in memory (and, uncompressed, in ``log.npz``) (bytes).

    Args:
        sc: the scenario (``duration``, ``rates.control_hz``, ``rates.log_hz``).
        n: the number of drones.
    """
    steps = round(sc.duration * sc.rates.control_hz)
    decim = max(1, round(sc.rates.control_hz / sc.rates.log_hz))
    rail = sc.payload.rail.motion != "none"  # (a locked rail's 4 floats a sample: not counted)
    per_sample = sum(a.nbytes for a in RunLog(n, 1, sc.estimation.type != "none", rail).a.values())
    return (steps // decim + 2) * per_sample


#: Bytes per FL surface node while the surface is built and packed (float64 copies).
SURFACE_BYTES_PER_NODE = 48


def check_fits(sc: Scenario, n: int, out_dir: str | Path | None = None) -> None:
    """Refuse, before anything is written, a run whose log or FL surface cannot fit.

    The log's size follows from ``duration``, ``rates.log_hz`` and the number of drones
    (:func:`log_bytes`); it must fit in the memory available and (uncompressed, an upper bound
    of ``log.npz``) on the disk of ``out_dir``. The FL surface takes about
    :data:`SURFACE_BYTES_PER_NODE` bytes per node (``controller.fuzzy.grid`` squared).

    Raises:
        ConfigError: naming the scenario file and the field to change.
    """
    need_log = log_bytes(sc, n)
    grid = sc.controller.fuzzy.grid
    need_surface = SURFACE_BYTES_PER_NODE * grid * grid if sc.controller.type == "fuzzy" else 0
    memory = available_memory()
    if memory is not None and need_surface > memory:
        raise ConfigError(
            f"a {grid} x {grid} FL surface needs about {_gib(need_surface)} of memory, more than "
            f"the {_gib(memory)} available; use fewer grid points (default 401)",
            sc.source or None,
            "controller.fuzzy.grid",
        )
    where = (
        f"a {sc.duration:g} s run logged at rates.log_hz = {sc.rates.log_hz:g} Hz with {n} "
        f"drones needs about {_gib(need_log)} for its log"
    )
    if memory is not None and need_log + need_surface > memory:
        raise ConfigError(
            f"{where}, more than the {_gib(memory)} of memory available; shorten the run or "
            "lower rates.log_hz",
            sc.source or None,
            "duration",
        )
    if out_dir is not None:
        free = free_disk(out_dir)
        if free is not None and need_log > free:
            raise ConfigError(
                f"{where} (uncompressed), more than the {_gib(free)} free on the disk of "
                f"{out_dir}; shorten the run, lower rates.log_hz or choose another --out",
                sc.source or None,
                "duration",
            )


def build(sc: Scenario, model: AssemblyModel | None = None) -> Simulation:
    """The :class:`Simulation` of a scenario; an allocator that cannot be built names the file.

    Raises:
        ConfigError, UrdfError: bad input (the scenario file and field, or the URDF element).
    """
    try:
        return Simulation(sc, model)
    except AllocationError as exc:
        raise ConfigError(str(exc), sc.source or None, "allocator") from None


_EXIT_BY_CODE = {
    S.CHECK_NON_FINITE: ExitStatus.NON_FINITE,
    S.CHECK_TILT: ExitStatus.TILT_LIMIT,
    S.CHECK_BELOW_GROUND: ExitStatus.BELOW_GROUND,
    S.CHECK_ENVELOPE: ExitStatus.ENVELOPE,
    S.CHECK_WORKSPACE: ExitStatus.WORKSPACE,
}


def _loop(
    sim: Simulation,
    steps: int,
    decim: int,
    log: RunLog,
    on_step: Callable[[Simulation, StepRecord], None] | None,
    bar: Any,
) -> ExitStatus:
    """The steps of :func:`run`; statistics stay in ``sim.stats``."""
    step, record = sim.step, sim.record
    # A callback with a ``wants(t)`` method (the live viewer) gets a record only when it would
    # use one, and the run's last step in any case; building one costs more than a step.
    wants = getattr(on_step, "wants", None)
    passed = -1
    status = ExitStatus.COMPLETED
    try:
        for k in range(steps):
            code = step()
            if k % decim == 0:
                log.append(record())
            if on_step is not None and (wants is None or wants(sim.t)):
                on_step(sim, record(copy=True))
                passed = k
            if bar is not None and k % 1000 == 0:
                bar.update(min(1000, steps - bar.n))
            if code:
                status = _EXIT_BY_CODE[code]
                break
    finally:
        last = sim.steps_taken - 1
        if on_step is not None and wants is not None and last >= 0 and passed != last:
            on_step(sim, record(copy=True))
    return status


def _compile_notice(sc: Scenario, bar: Any) -> Callable[[], None] | None:
    """A one-line notice when the first run compiles (with a progress bar only)."""
    if bar is None:
        return None

    def notice() -> None:
        quick = (
            "; quick kernels now, full-speed ones built in the background after this run"
            if jit.TIER == "quick"
            else ""
        )
        bar.write(
            f"{sc.name}: compiling the control step for this scenario (first run after an "
            f"install or an edit; cached for later runs{quick}) ...",
            file=sys.stderr,
        )

    return notice


def run(
    sc: Scenario,
    out_dir: str | Path | None = None,
    progress: bool = False,
    on_step: Callable[[Simulation, StepRecord], None] | None = None,
    model: AssemblyModel | None = None,
    *,
    replace: bool = False,
    unique: bool = False,
    finish: Callable[[Path], None] | None = None,
) -> RunResult:
    """Simulate a scenario to its end (or until it diverges or is interrupted).

    Args:
        sc: the scenario.
        out_dir: the run directory to write (``config.yaml``, ``summary.json``, ``log.npz``;
            None: keep everything in memory only). It is built aside and moved into place when
            complete (:class:`~ct_pin.io.RunDirectory`).
        progress: show a progress bar on stderr.
        on_step: called after every control step (live viewers); must be cheap.
        model: a preloaded assembly model.
        replace: replace a non-empty ``out_dir`` (``--force``); otherwise it is refused.
        unique: ``out_dir`` is a default path: take ``out_dir-2``, ... if it is taken.
        finish: called with the directory being written once the results are in it, before it
            is moved into place (the command line writes the plots there). Ctrl-C inside it
            keeps the complete run and is raised again afterwards.

    Returns:
        The summary, the log and the run directory's final path.

    Raises:
        ConfigError, UrdfError: bad input; nothing was written.
        OutputError: ``out_dir`` cannot be written (a file, a read-only or full disk, in use,
            not empty without ``replace``); nothing was written.
        RunFailedError: the loop raised, or a result file could not be written (a full disk);
            what could be written is in the directory, marked ``INCOMPLETE`` if a file is
            missing.
    """
    target = Path(out_dir) if out_dir is not None else None
    am = model or AssemblyModel.from_scenario(sc)
    check_fits(sc, am.n, target)
    sim = build(sc, am)  # bad input fails here, before anything is written
    rd: RunDirectory | None = None
    if target is not None:
        rd = RunDirectory(target, replace=replace, unique=unique)
        try:
            with deferred_signals():
                rd.open()
                write_yaml(rd.work / "config.yaml", scenario_to_dict(sc, relative_to=rd.path))
        except OutputError as exc:  # nothing is kept: name the directory the user asked for
            work = rd.work
            rd.discard()
            raise OutputError(str(exc).replace(str(work), str(rd.path)), str(rd.path)) from None
        except BaseException:  # Ctrl-C before the flight: nothing worth keeping
            rd.discard()
            raise
    try:
        return _fly(sc, sim, rd, progress, on_step, finish)
    finally:
        if rd is not None:
            rd.release()


def _fly(
    sc: Scenario,
    sim: Simulation,
    rd: RunDirectory | None,
    progress: bool,
    on_step: Callable[[Simulation, StepRecord], None] | None,
    finish: Callable[[Path], None] | None,
) -> RunResult:
    """The loop of :func:`run`, then its summary and its files."""
    n = sim.n
    control_hz = sc.rates.control_hz
    steps = round(sc.duration * control_hz)
    decim = max(1, round(control_hz / sc.rates.log_hz))
    log = RunLog(n, steps // decim + 2, sim.estimation is not None, sim.rail is not None)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc=sc.name, mininterval=0.5, leave=False)
    status = ExitStatus.COMPLETED
    crash: Exception | None = None
    compiling = CompileWatch(on_first=_compile_notice(sc, bar))
    wall0: float | None = None
    feasibility: dict[str, Any] = {"error": "not computed (the run was stopped first)"}
    try:
        # Static, so before the flight, inside this block: a signal that lands during the LP
        # stops the run like any other, never between the flight and its results.
        def report_feasibility() -> None:
            nonlocal feasibility
            try:  # a diagnostic: it must never cost the run its results
                feasibility = feasibility_report(sc, sim.am)
            except Exception as exc:
                feasibility = {"error": f"{type(exc).__name__}: {exc}"}

        with compiling:  # before the clock starts: reported apart (compile_time_s); the LP
            sim.compile(meanwhile=report_feasibility)  # while a compile helper finishes
        lost = stop_noted()
        if lost is not None:  # a stop signal whose exception a library's callback swallowed
            raise lost
        wall0 = time.perf_counter()
        status = _loop(sim, steps, decim, log, on_step, bar)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM in the command line
        status = _stop_status(type(exc))
    except Exception as exc:  # a bug or a numerical failure: save what we have, then re-raise
        lost = stop_noted()
        if lost is not None:  # a stop's exception lost in a callback, and the library then
            # failed for want of what the callback would have stored (numba: "no compiled
            # object yet"): the stop is what happened
            status = _stop_status(lost)
        else:
            status = ExitStatus.ERROR
            crash = exc
    finally:
        if bar is not None:
            bar.close()

    def results() -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The run's summary and log arrays (called where a signal waits: see below)."""
        nonlocal status  # a completed run that ends beyond the final bound is diverged
        wall = time.perf_counter() - wall0 if wall0 is not None else 0.0
        st = sim.stats
        stats: dict[str, Any] = {
            "steps": int(st[Stat.STEPS]),
            "saturated_steps": int(st[Stat.SATURATED_STEPS]),
            "max_abs_yaw": float(st[Stat.MAX_ABS_YAW]),
            "peak_thrust": float(st[Stat.PEAK_THRUST]),
            "ft_held": int(st[Stat.HELD]),
            "max_tilt": float(st[Stat.MAX_TILT]),
            "bound_steps": int(st[Stat.BOUND_STEPS]),
            "max_bound_violation": float(st[Stat.MAX_BOUND_VIOLATION]),
            "envelope_m": sim.envelope_m,
            "alloc_time_sum": sim.alloc_time_sum,
            "alloc_time_max": sim.alloc_time_max,
        }
        # Keep the last step, unless the run stopped inside one (an exception, Ctrl-C): that
        # step's signals are only partly written, so the log ends at the last logged step.
        stopped_inside = (ExitStatus.ERROR, ExitStatus.INTERRUPTED, ExitStatus.TERMINATED)
        if sim.steps_taken > 0 and status not in stopped_inside:
            rec = sim.record()
            if log.i == 0 or log.a["t"][log.i - 1] != rec.t:
                log.append(rec)
        stats["sim_time"] = sim.plant.t
        q_end = sim.plant.q
        stats["final_error"] = (
            float(np.linalg.norm(q_end[:3] - sim.goal))
            if np.all(np.isfinite(q_end))
            else float("nan")
        )
        bound = final_error_bound(sc, sim.arrival_s, sim.plant.t)
        stats["final_bound_m"] = bound
        if status == ExitStatus.COMPLETED and bound is not None and stats["final_error"] > bound:
            status = ExitStatus.FINAL_ERROR  # it flew its time and did not arrive
        arrays = log.arrays()
        arrays["goal"] = sim.goal
        summary = summarize(sc, n, arrays, stats, status, wall)
        summary["compile_time_s"] = compiling.seconds
        summary["compile_tier"] = jit.TIER  # docs/performance.md, "Cold start"
        summary["fault_events"] = [{"t": e.t, "event": e.description} for e in sim.faults.events]
        summary["loop"] = sim.describe()
        if sim.estimation is not None:  # docs/estimation.md section 6
            summary["estimation"] = sim.estimation.report(arrays, sim.true_geometry())
        summary["feasibility"] = feasibility
        if crash is not None:
            summary["exit_status"] = f"{ExitStatus.ERROR}: {type(crash).__name__}: {crash}"
        return summary, arrays

    # The flight is over: from here a signal waits until summary.json and log.npz are
    # written (_write_results builds them inside its deferred block).
    if rd is not None:
        out, summary, arrays = _write_results(rd, results, finish)
    else:
        out = None
        summary, arrays = results()
    if crash is not None:
        raise RunFailedError(
            f"the run stopped with {type(crash).__name__}: {crash}"
            + (f" (log and summary kept in {out})" if out is not None else ""),
            summary,
            out,
        ) from crash
    return RunResult(summary, arrays, out)


def _write_results(
    rd: RunDirectory,
    results: Callable[[], tuple[dict[str, Any], dict[str, np.ndarray]]],
    finish: Callable[[Path], None] | None,
) -> tuple[Path, dict[str, Any], dict[str, np.ndarray]]:
    """Build the results; write summary.json (small and vital: first), then log.npz; commit.

    Returns the run directory, the summary and the arrays; ``finish`` (the plots) runs between
    the writes and the commit. Signals wait until the results are built and the files written:
    a signal between the flight and its files would otherwise leave the work directory
    behind. A file that cannot be written (a full disk) does not stop the others; the
    directory is then moved into place marked ``INCOMPLETE`` and a :class:`RunFailedError`
    says, in one line, what is missing.
    """
    failed: list[tuple[str, OutputError]] = []
    interrupted: KeyboardInterrupt | None = None
    files_written = False
    try:
        with deferred_signals():
            summary, arrays = results()
            for name, write in (
                ("summary.json", lambda p: write_json(p, summary)),
                ("log.npz", lambda p: write_npz(p, arrays)),
            ):
                try:
                    write(rd.work / name)
                except OutputError as exc:
                    failed.append((name, exc))
            files_written = True
    except KeyboardInterrupt as stop:  # a signal that waited for the files: keep the run
        if not files_written:  # a second Ctrl-C, at once: the files are not all there
            raise
        interrupted = stop  # (it is raised as the block ends, before the commit below)
    if finish is not None and not failed and interrupted is None:
        try:
            finish(rd.work)
        except KeyboardInterrupt as stop:  # the run is complete: keep it, then stop
            interrupted = stop
    missing = [name for name, _ in failed]
    work = rd.work
    with deferred_signals():
        out = rd.commit(
            complete=not failed,
            why=f"{', '.join(missing)} could not be written ({failed[0][1]})" if failed else "",
        )
    if failed:
        first = failed[0][1]
        written = ["config.yaml"] + [f for f in ("summary.json", "log.npz") if f not in missing]
        reason = str(first).replace(str(work), str(out))
        raise RunFailedError(
            f"{reason}; {out} is incomplete (marked INCOMPLETE): it has {', '.join(written)}, "
            f"not {', '.join(missing)}",
            summary,
            out,
        )
    if interrupted is not None:
        raise interrupted
    return out, summary, arrays


__all__ = [
    "SURFACE_BYTES_PER_NODE",
    "ExitStatus",
    "RunFailedError",
    "RunLog",
    "RunResult",
    "Simulation",
    "SimulationError",
    "allocator_hover_demand",
    "build",
    "check_fits",
    "default_out_dir",
    "feasibility_report",
    "log_bytes",
    "run",
    "summarize",
]
