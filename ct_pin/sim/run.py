"""Running a scenario: the step loop of :class:`~ct_pin.sim.loop.Simulation`, its log and summary.

:func:`run` writes a run directory (``config.yaml``, ``log.npz``, ``summary.json``) and never
loses it: a diverging run or Ctrl-C stops the loop, and what was simulated so far is written.
"""

from __future__ import annotations

import enum
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.config.scenario import Scenario, scenario_to_dict
from ct_pin.errors import SimulationError
from ct_pin.io import write_json, write_npz, write_yaml
from ct_pin.jit import CompileWatch
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim import step as S  # noqa: N812
from ct_pin.sim.layout import Stat
from ct_pin.sim.loop import Simulation
from ct_pin.sim.records import RunLog, StepRecord


class ExitStatus(enum.StrEnum):
    """Why a run ended; the values read as reasons."""

    COMPLETED = "completed"
    TILT_LIMIT = "diverged: tilt beyond limit"
    NON_FINITE = "diverged: non-finite state"
    BELOW_GROUND = "diverged: payload below the ground plane"
    INTERRUPTED = "interrupted"
    ERROR = "error"


SETTLE_TOLERANCE_M = 0.05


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
    """Compute ``summary.json`` from a run's log and per-step statistics."""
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
    return {
        "scenario": sc.name,
        "allocator": sc.allocator.type,
        "controller": sc.controller.type,
        "thrust_law": sc.controller.thrust_law,
        "n_drones": n,
        "duration_s": sim_time,
        "requested_duration_s": sc.duration,
        "exit_status": str(status),
        "final_position_error_m": final_err,
        "settle_time_s": settle,
        "max_abs_yaw_rad": float(stats["max_abs_yaw"]),
        "max_tilt_rad": float(stats["max_tilt"]),
        "peak_rotor_thrust_N": float(stats["peak_thrust"]),
        "rotor_thrust_max_N": sc.rotors.thrust_max,
        "saturated_fraction": float(stats["saturated_steps"] / max(stats["steps"], 1)),
        "contact_wrench_rms_error_last_5s": {"force_N": rms_f, "torque_Nm": rms_t},
        "allocation_time_s": {
            "mean": float(stats["alloc_time_sum"] / max(stats["steps"], 1)),
            "max": float(stats["alloc_time_max"]),
        },
        "ft_readings_held": int(stats["ft_held"]),
        "wall_time_s": wall_time,
        "real_time_factor": sim_time / wall_time if wall_time > 0 else None,
    }


def default_out_dir(sc: Scenario, root: str | Path = "runs") -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>/`` (with a suffix if it exists)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{sc.name}-{stamp}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = Path(f"{base}-{k}")
    return out


_EXIT_BY_CODE = {
    S.CHECK_NON_FINITE: ExitStatus.NON_FINITE,
    S.CHECK_TILT: ExitStatus.TILT_LIMIT,
    S.CHECK_BELOW_GROUND: ExitStatus.BELOW_GROUND,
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
        bar.write(
            f"{sc.name}: compiling the control step for this scenario (first run after an "
            "install or an edit; cached for later runs) ...",
            file=sys.stderr,
        )

    return notice


def run(
    sc: Scenario,
    out_dir: str | Path | None = None,
    progress: bool = False,
    on_step: Callable[[Simulation, StepRecord], None] | None = None,
    model: AssemblyModel | None = None,
) -> RunResult:
    """Simulate a scenario to its end (or until it diverges or is interrupted).

    Args:
        sc: the scenario.
        out_dir: where to write ``config.yaml``, ``log.npz`` and ``summary.json`` (None: keep
            everything in memory only).
        progress: show a progress bar on stderr.
        on_step: called after every control step (live viewers); must be cheap.
        model: a preloaded assembly model.

    Returns:
        The summary, the log and the output directory.
    """
    out = Path(out_dir) if out_dir is not None else None
    sim = Simulation(sc, model)  # bad input fails here, before anything is written
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_yaml(out / "config.yaml", scenario_to_dict(sc))
    n = sim.n
    control_hz = sc.rates.control_hz
    steps = round(sc.duration * control_hz)
    decim = max(1, round(control_hz / sc.rates.log_hz))
    log = RunLog(n, steps // decim + 2)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc=sc.name, mininterval=0.5, leave=False)
    with CompileWatch(on_first=_compile_notice(sc, bar)) as compiling:
        sim.compile()  # before the clock starts: reported apart (compile_time_s)
    status = ExitStatus.COMPLETED
    crash: Exception | None = None
    wall0 = time.perf_counter()
    try:
        status = _loop(sim, steps, decim, log, on_step, bar)
    except KeyboardInterrupt:
        status = ExitStatus.INTERRUPTED
    except Exception as exc:  # a bug or a numerical failure: save what we have, then re-raise
        status = ExitStatus.ERROR
        crash = exc
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    st = sim.stats
    stats: dict[str, Any] = {
        "steps": int(st[Stat.STEPS]),
        "saturated_steps": int(st[Stat.SATURATED_STEPS]),
        "max_abs_yaw": float(st[Stat.MAX_ABS_YAW]),
        "peak_thrust": float(st[Stat.PEAK_THRUST]),
        "ft_held": int(st[Stat.HELD]),
        "max_tilt": float(st[Stat.MAX_TILT]),
        "alloc_time_sum": sim.alloc_time_sum,
        "alloc_time_max": sim.alloc_time_max,
    }
    # Keep the last step, unless the run stopped inside one (an exception, Ctrl-C): that
    # step's signals are only partly written, so the log ends at the last logged step.
    if sim.steps_taken > 0 and status not in (ExitStatus.ERROR, ExitStatus.INTERRUPTED):
        rec = sim.record()
        if log.i == 0 or log.a["t"][log.i - 1] != rec.t:
            log.append(rec)
    stats["sim_time"] = sim.plant.t
    q_end = sim.plant.q
    stats["final_error"] = (
        float(np.linalg.norm(q_end[:3] - sim.goal)) if np.all(np.isfinite(q_end)) else float("nan")
    )
    arrays = log.arrays()
    arrays["goal"] = sim.goal
    summary = summarize(sc, n, arrays, stats, status, wall)
    summary["compile_time_s"] = compiling.seconds
    summary["fault_events"] = [{"t": e.t, "event": e.description} for e in sim.faults.events]
    summary["loop"] = sim.describe()
    if crash is not None:
        summary["exit_status"] = f"{ExitStatus.ERROR}: {type(crash).__name__}: {crash}"
    if out is not None:
        write_npz(out / "log.npz", arrays)
        write_json(out / "summary.json", summary)
    if crash is not None:
        raise SimulationError(
            f"the run stopped with {type(crash).__name__}: {crash}"
            + (f" (log and summary kept in {out})" if out is not None else "")
        ) from crash
    return RunResult(summary, arrays, out)


__all__ = [
    "ExitStatus",
    "RunLog",
    "RunResult",
    "Simulation",
    "SimulationError",
    "run",
    "summarize",
]
