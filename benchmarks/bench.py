"""ct-pin's benchmark: everything as ratios to the bare plant loop, measured in one process.

    python benchmarks/bench.py [--quick] [--sizes 3,6,12,24,48,96] [--out DIR] [--no-long]
    ct-pin bench [same options]

Measures, for each number of drones n:

- **floor**: a bare loop of the same Pinocchio plant (``Plant.step``: RKMK4 with ``aba``,
  constant thrust command);
- **full**: the closed loop as ``ct-pin run`` runs it (the one run loop: sensors, reference,
  object wrench, allocation, n drone controllers with the FL as used in runs, plant, logging),
  with ``pinv``, ``pinv`` with faults (a rotor at half effectiveness and a biased, drifting
  sensor from t = 0.1 s), ``qp`` (each QP solver) with no bound active, ``qp`` on a heavy
  payload in a narrow thrust box, whose bounds are active (the share of steps is reported),
  and the two plug-in examples (a Python allocator, a Python per-drone controller);
- **paired**: the structured QP with bounds active against pinv, stepped in alternating
  rounds of whole flights in this process, each timed by the thread's CPU time; the median of
  the rounds' ratios (``--paired-rounds``), the ratio issue 14's 1.3x target is read from
  (one-off cells of the table above swing by tens of per cent on a shared machine);
- a breakdown of one step into its calls from Python, and the FL paths;
- peak memory (tracemalloc of a short run; resident set of the 600 s paper run in a subprocess);
- the live meshcat viewer's cost at its default rate (if ``ct_pin.viz.live`` is available).

Writes ``bench.json`` and ``bench.md`` (default ``benchmarks/results/``). No timing is asserted
anywhere; this script is how we know.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
# Speeds are those of the full-speed kernels (ct_pin/jit.py, "two tiers"), never the quick tier
# a first run compiles; the cold-start timings below run the tiers as a user meets them.
os.environ.setdefault("CT_PIN_JIT", "full")

from ct_pin.config.scenario import Scenario, load_scenario, replace_field  # noqa: E402
from ct_pin.model.shapes import polygon_plate_shape, write_shape  # noqa: E402
from ct_pin.sim.run import RunLog, Simulation, run  # noqa: E402

TUNED = ROOT / "configs" / "paper_triangle_tuned.yaml"
#: The QP solvers measured (ct-pin's own first, then the qpsolvers backends it drives directly).
QP_SOLVERS = ("structured", "daqp", "osqp")
PAPER = ROOT / "configs" / "paper_triangle.yaml"
#: The plug-in examples (docs/api.md), flown through the same loop from Python.
EQUAL_SHARE = f"{ROOT / 'examples' / 'equal_share_allocator.py'}:EqualShareAllocator"
PD_CONTROLLER = f"{ROOT / 'examples' / 'pd_drone_controller.py'}:PdDroneController"
#: Faults for the "with faults" column: from 0.1 s on, in the compiled step like any other run.
FAULTS = (
    {"kind": "rotor_effectiveness", "at": 0.1, "drone": 1, "rotor": 1, "effectiveness": 0.8},
    {"kind": "sensor_drift", "at": 0.1, "drone": 2, "force": [0.0, 0.01, 0.0]},
)


def polygon_assembly(n: int, heavy: bool, folder: Path) -> Path:
    """The benchmarks' regular n-gon assembly (:func:`ct_pin.model.shapes.polygon_plate_shape`),
    written as a URDF into ``folder``."""
    shape = polygon_plate_shape(n, heavy)
    return write_shape(shape, folder / f"{shape['name']}.urdf")


def scenario(urdf: Path, allocator: str, solver: str, seconds: float, heavy: bool) -> Scenario:
    sc = load_scenario(TUNED)
    sc = replace_field(sc, "urdf", str(urdf))
    sc = replace_field(sc, "duration", seconds)
    sc = replace_field(sc, "controller.thrust_law", "feedforward")
    # The gains as written: the tuned preset's payload scaling is for its own 3 drones and
    # over-scales an n-drone polygon by about n / 3 (it diverges from n = 12; issue note).
    sc = replace_field(sc, "controller.gain_scaling", "none")
    sc = replace_field(sc, "allocator.type", allocator)
    sc = replace_field(sc, "allocator.solver", solver)
    if heavy:
        # A low thrust ceiling (hover is ~3.9 N per rotor): the QP's upper bounds are active in
        # every step at every n while the demand stays feasible (status ok; checked for n = 3,
        # 12, 48, 96; the share of steps is reported as active_bounds_fraction_qp).
        sc = replace_field(sc, "rotors.thrust_max", 6.0)
        sc = replace_field(sc, "allocator.margin", 0.5)
    return sc


def floor_us(sim: Simulation, steps: int) -> float:
    """Median-of-3 time per step (us) of the bare plant loop."""
    p = sim.plant
    q, v = p.q.copy(), p.v.copy()
    th = sim.hover_thrusts()
    out = []
    for _ in range(3):
        p.set_state(q, v)
        t0 = time.perf_counter()
        for _ in range(steps):
            p.step(th)
        out.append((time.perf_counter() - t0) / steps * 1e6)
    p.set_state(q, v)
    return float(np.median(out))


def _per_call_us(f: Any, reps: int) -> float:
    """Best of 3 of the mean time per call (us)."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            f()
        best = min(best, (time.perf_counter() - t0) / reps * 1e6)
    return best


def breakdown_us(sc: Scenario, reps: int) -> dict[str, float]:
    """Cost (us) of each call of one control step from Python, on the loop's own state.

    The whole step is ``aba`` + ``step_pinv`` (= ``sense`` + ``allocate_pinv`` +
    ``control_drones``) + the plant's integration + the divergence check.
    """
    import pinocchio as pin

    from ct_pin.sim import step as S  # noqa: N812

    sim = Simulation(sc)
    for _ in range(50):
        sim.step()
    p = sim.plant
    log = RunLog(sim.n, 2)

    def log_one() -> None:
        log.i = 0
        log.append(sim.record())

    a = pin.aba(p.model, p.data, p.q, p.v, p.tau0, p.fext)
    buf, off, flags, fext = sim.buf, sim.off, sim.flags, p.fext_vector
    q, v = p.q.copy(), p.v.copy()
    decim = max(1, round(sc.rates.control_hz / sc.rates.log_hz))
    out = {
        "sensor acceleration (aba)": _per_call_us(
            lambda: pin.aba(p.model, p.data, q, v, p.tau0, p.fext), reps
        ),
        "sense (object state, F/T, reference, F_o^d)": _per_call_us(
            lambda: S.sense(q, v, a, buf, off, flags), reps
        ),
        "allocate_pinv": _per_call_us(lambda: S.allocate_pinv(buf, off, flags), reps),
        "control_drones (readings, eq. 23-26, FL, mixer, motors)": _per_call_us(
            lambda: S.control_drones(buf, off, flags, fext), reps
        ),
        "step_pinv (the three in one call)": _per_call_us(
            lambda: S.step_pinv(q, v, a, buf, off, flags, fext), reps
        ),
        "plant integration (4 aba + 4 integrate + stages)": _per_call_us(p.integrate, reps),
        "divergence check": _per_call_us(lambda: S.state_check(q, v, buf, off), reps),
        f"logging per logged step (1 in {decim})": _per_call_us(log_one, reps),
        "whole step (Simulation.step)": _per_call_us(sim.step, reps),
    }
    return out


def full_us(sc: Scenario, repeat_below_s: float = 0.0) -> tuple[float, dict[str, Any]]:
    """Time per control step (us) of ``run`` (loop only, setup excluded), and its summary.

    A run shorter than ``repeat_below_s`` of wall time is repeated twice more and the median
    kept (short runs are the noisiest).
    """
    times = []
    for _ in range(3):
        res = run(sc)
        s = res.summary
        steps = max(1, round(s["duration_s"] * sc.rates.control_hz))
        times.append(s["wall_time_s"] / steps * 1e6)
        if s["wall_time_s"] >= repeat_below_s:
            break
    return float(np.median(times)), s


def flight_cpu_us(sc: Scenario) -> tuple[float, int, int]:
    """One flight of ``sc`` stepped from Python: CPU us per step (this thread), steps, and
    steps whose allocation had a rotor bound active (its kernels compiled beforehand)."""
    from ct_pin.sim.layout import Stat

    sim = Simulation(sc)
    sim.compile()
    steps = round(sc.duration * sc.rates.control_hz)
    done = 0
    t0 = time.thread_time()
    for _ in range(steps):
        done += 1
        if sim.step():
            break
    us = (time.thread_time() - t0) / done * 1e6
    return us, done, int(sim.stats[Stat.BOUND_STEPS])


def paired_ratio(base: Scenario, other: Scenario, rounds: int) -> dict[str, Any]:
    """``other``'s cost per step over ``base``'s, from ``rounds`` alternating pairs of flights.

    Each round flies both (order alternating), so a slow minute of a shared machine falls on
    both sides of most ratios; the median of the per-round ratios is the figure.
    """
    ratios, us_base, us_other, bound_share = [], [], [], []
    for k in range(rounds):
        if k % 2 == 0:
            b, _, _ = flight_cpu_us(base)
            o, steps, bound = flight_cpu_us(other)
        else:
            o, steps, bound = flight_cpu_us(other)
            b, _, _ = flight_cpu_us(base)
        ratios.append(o / b)
        us_base.append(b)
        us_other.append(o)
        bound_share.append(bound / steps)
    return {
        "median": float(np.median(ratios)),
        "min": float(min(ratios)),
        "max": float(max(ratios)),
        "rounds": rounds,
        "base_us_median": float(np.median(us_base)),
        "other_us_median": float(np.median(us_other)),
        "bound_active_share": float(np.median(bound_share)),
    }


def fl_paths_us(n: int) -> dict[str, float]:
    """Time (us) to evaluate the FL for n drones (2n input pairs) on each path."""
    from ct_pin.control.drone import fuzzy_surface
    from ct_pin.control.fuzzy import mamdani_exact, paper_rule_base

    rb = paper_rule_base()
    surf = fuzzy_surface(rb, 401)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1, 1, 2 * n), rng.uniform(-1, 1, 2 * n)
    reps = 2000

    def timeit(f: Any, k: int) -> float:
        t0 = time.perf_counter()
        for _ in range(k):
            f()
        return (time.perf_counter() - t0) / k * 1e6

    return {
        "surface (compiled lookup, from Python)": timeit(lambda: surf(x, y), reps),
        "exact Mamdani": timeit(lambda: mamdani_exact(rb, x, y), 50),
    }


def peak_memory_short(sc: Scenario) -> float:
    """tracemalloc peak (MB) of a run (Python allocations, numpy arrays included)."""
    tracemalloc.start()
    run(sc)
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return peak


def paper_run_rss() -> dict[str, float]:
    """Peak resident set (MB) and wall time of the full 600 s paper run, in a fresh process."""
    code = (
        "import resource, time, sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from numba.core import event\n"
        "compiled = []\n"
        "class Count(event.Listener):\n"
        "    def on_start(self, e): compiled.append(1)\n"
        "    def on_end(self, e): pass\n"
        "event.register('numba:compile', Count())\n"
        "from ct_pin.config.scenario import load_scenario\n"
        "from ct_pin.sim.run import run\n"
        f"sc = load_scenario({str(PAPER)!r})\n"
        "t = time.perf_counter(); s = run(sc).summary\n"
        "peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
        "try:  # ru_maxrss may carry the forking parent's high-water mark; VmHWM is this one's\n"
        "    status = open('/proc/self/status').read().split('VmHWM:')[1]\n"
        "    peak = int(status.split()[0]) / 1024\n"
        "except (OSError, IndexError, ValueError):\n"
        "    pass\n"
        "print(peak, "
        "time.perf_counter() - t, s['real_time_factor'], s['final_position_error_m'], "
        "len(compiled))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rss, wall, rtf, err, compiled = (float(x) for x in out.stdout.split()[-5:])
    # A kernel compiled in that process (numba's cache stale, e.g. right after an edit) costs
    # ~100 MB of LLVM memory that a run from a warm cache does not have: reported, not hidden.
    return {
        "peak_rss_MB": rss, "wall_s": wall, "real_time_factor": rtf, "final_error_m": err,
        "kernels_compiled_in_process": int(compiled),
    }  # fmt: skip


def cold_start(repeats: int = 3) -> dict[str, Any]:
    """Wall time (s) of a newcomer's first commands, with no cache at all, then again warm.

    Each command runs in a fresh process with ``CT_PIN_CACHE_DIR`` pointing at an empty folder
    (no numba cache, no FL surface): the first run compiles what its scenario uses at the quick
    tier and starts the background build of the full tier (``ct_pin/jit.py``); once that has
    finished (its READY marker), the command runs again, warm: ``ct-pin run`` of the tuned
    preset (30 s simulated, plots included) and ``ct-pin compare`` of its three allocators.
    Also the background build's own wall time.

    This machine's speed swings by half within a minute (``docs/performance.md``), so each cold
    command runs ``repeats`` times, each from an empty cache: the median is reported, every
    time is kept (``..., cold, each``). The repeats before the last force the quick tier
    (``CT_PIN_JIT=quick``, the tier a cold cache selects anyway), which starts no background
    build to compete with the next; the last one runs as a user's does.
    """
    exe = str(Path(sys.executable).with_name("ct-pin"))
    tuned = str(TUNED)
    commands = {
        "run tuned preset": [exe, "run", tuned, "--quiet"],
        "compare 3 allocators": [exe, "compare", tuned, "--quiet"],
    }
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        base = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "CT_PIN_"))}
        cache = Path(tmp) / "cache"
        numba_dir = cache / "numba"

        def timed(cmd: list[str], target: Path, env: dict[str, str]) -> tuple[float, float]:
            t0 = time.perf_counter()
            subprocess.run([*cmd, "--out", str(target)], env=env, check=True,
                           capture_output=True)  # fmt: skip
            wall = time.perf_counter() - t0
            compile_s = sum(
                json.loads(p.read_text()).get("compile_time_s") or 0.0
                for p in sorted(target.rglob("summary.json"))
            )
            return wall, compile_s

        for label, cmd in commands.items():
            cold: list[tuple[float, float]] = []
            for k in range(repeats):
                shutil.rmtree(cache, ignore_errors=True)  # every cold run meets an empty cache
                env = {**base, "CT_PIN_CACHE_DIR": str(cache)}
                if k < repeats - 1:
                    env["CT_PIN_JIT"] = "quick"
                target = Path(tmp) / f"{label.replace(' ', '_')}-cold-{k}"
                cold.append(timed(cmd, target, env))
            walls = [w for w, _ in cold]
            median = sorted(range(repeats), key=lambda i: walls[i])[(repeats - 1) // 2]
            out[f"{label}, cold"] = walls[median]
            out[f"{label}, cold, compile"] = cold[median][1]
            out[f"{label}, cold, each"] = walls
            t_wait = time.perf_counter()  # the full tier, once the last run's build is done
            while not list(numba_dir.glob("full-*/READY")) and time.perf_counter() - t_wait < 900:
                time.sleep(0.5)
            if label.startswith("run"):
                out["full-tier build after the first run"] = time.perf_counter() - t_wait
            target = Path(tmp) / f"{label.replace(' ', '_')}-warm"
            out[f"{label}, warm"], out[f"{label}, warm, compile"] = timed(
                cmd, target, {**base, "CT_PIN_CACHE_DIR": str(cache)}
            )
    return out


def meshcat_ratio(sc: Scenario) -> dict[str, float] | None:
    """Wall time of a run with the live viewer at its default rate over the same run without."""
    try:
        from ct_pin.viz.live import LiveViewer
    except Exception:
        return None
    run(replace_field(sc, "duration", 0.2))  # loads every compiled kernel
    steps = round(sc.duration * sc.rates.control_hz)
    without, with_ = [], []
    for _ in range(3):  # alternated, medians: the machine's noise hits both alike
        without.append(full_us(sc)[0])
        viewer = LiveViewer(quiet=True)
        try:  # a fresh viewer each time: its scene start-up is part of the cost
            with_.append(run(sc, on_step=viewer).summary["wall_time_s"] / steps * 1e6)
        finally:
            viewer.close()
    base, with_viewer = float(np.median(without)), float(np.median(with_))
    return {"without_us": base, "with_us": with_viewer, "ratio": with_viewer / base}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write bench.json / bench.md."""
    ap = argparse.ArgumentParser(description="ct-pin benchmark (ratios to the bare plant loop)")
    ap.add_argument("--sizes", default="3,6,12,24,48,96", help="numbers of drones")
    ap.add_argument("--quick", action="store_true", help="short runs (noisier)")
    ap.add_argument("--no-long", action="store_true", help="skip the 600 s paper run (memory)")
    ap.add_argument(
        "--no-cold", action="store_true", help="skip the cold-start (no numba cache) timings"
    )
    ap.add_argument(
        "--cold-repeats", type=int, default=3,
        help="cold runs of each command, each from an empty cache (the median is reported)",
    )  # fmt: skip
    ap.add_argument(
        "--paired-rounds", type=int, default=9,
        help="alternating pinv / qp-with-bounds flights for the paired ratio (0: skip)",
    )  # fmt: skip
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    seconds = 1.0 if args.quick else 3.0
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
        },
        "simulated_seconds_per_measure": seconds,
        "sizes": {},
    }
    solvers = _qp_solvers()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        # Warm-up: numba kernels and the FL surface are built once per process.
        warm = replace_field(load_scenario(TUNED), "duration", 0.2)
        run(warm)
        run(replace_field(warm, "faults", list(FAULTS)))
        run(replace_field(warm, "allocator.type", EQUAL_SHARE))
        run(replace_field(warm, "controller.type", PD_CONTROLLER))
        warm_qp = replace_field(  # the QP flies the feedforward law (docs/allocation.md 6)
            replace_field(warm, "controller.thrust_law", "feedforward"), "allocator.type", "qp"
        )
        for solver in solvers:  # each QP path's kernels are loaded once, outside the timings
            run(replace_field(warm_qp, "allocator.solver", solver))
        for n in sizes:
            print(f"n = {n} ...", flush=True)
            light = (
                polygon_assembly(n, False, folder)
                if n != 3
                else ROOT / "urdf" / "paper_triangle.urdf"
            )
            heavy = polygon_assembly(n, True, folder)
            row: dict[str, Any] = {}
            sc_pinv = scenario(light, "pinv", "osqp", seconds, False)
            sim = Simulation(sc_pinv)
            row["floor_us"] = floor_us(sim, int(seconds * 1000))
            cases = {
                "pinv": sc_pinv,
                "pinv, faults": replace_field(sc_pinv, "faults", list(FAULTS)),
                "plug-in allocator (Python)": replace_field(sc_pinv, "allocator.type", EQUAL_SHARE),
                "plug-in controller (Python)": replace_field(
                    sc_pinv, "controller.type", PD_CONTROLLER
                ),
            }
            for solver in solvers:
                cases[f"qp {solver}"] = scenario(light, "qp", solver, seconds, False)
            for solver in solvers:
                cases[f"qp {solver}, bounds active"] = scenario(heavy, "qp", solver, seconds, True)
            for name, sc in cases.items():
                us, summary = full_us(sc, repeat_below_s=2.0)
                row[name] = {
                    "us_per_step": us,
                    "ratio_to_floor": us / row["floor_us"],
                    "real_time_factor": 1e6 / us / sc.rates.control_hz,
                    "exit_status": summary["exit_status"],
                    "saturated_fraction": summary["saturated_fraction"],
                    "allocation_us_mean": summary["allocation_time_s"]["mean"] * 1e6,
                }
            row["active_bounds_fraction_qp"] = _active_fraction(cases["qp daqp, bounds active"])
            if "structured" in solvers and args.paired_rounds > 0:
                row["paired_qp_bounds_over_pinv"] = paired_ratio(
                    sc_pinv, cases["qp structured, bounds active"], args.paired_rounds
                )
            row["breakdown_us"] = breakdown_us(sc_pinv, int(seconds * 500))
            row["fl_us"] = fl_paths_us(n)
            results["sizes"][str(n)] = row
            print(
                json.dumps(
                    {
                        k: (v["us_per_step"] if isinstance(v, dict) and "us_per_step" in v else v)
                        for k, v in row.items()
                        if k not in ("breakdown_us", "fl_us", "paired_qp_bounds_over_pinv")
                    }
                ),
                flush=True,
            )
        # The paper's own scenario (paper gains and thrust law, log_hz 20), pinv, n = 3: the
        # figure issue 8 asks for, beside the table's tuned/feedforward configuration.
        sc_paper = replace_field(load_scenario(PAPER), "duration", seconds)
        sim = Simulation(sc_paper)
        floor = floor_us(sim, int(seconds * 1000))
        us, summary = full_us(sc_paper, repeat_below_s=2.0)
        results["paper_scenario_pinv"] = {
            "floor_us": floor,
            "us_per_step": us,
            "ratio_to_floor": us / floor,
            "real_time_factor": 1e6 / us / sc_paper.rates.control_hz,
            "exit_status": summary["exit_status"],
        }
        results["tracemalloc_peak_MB_tuned_30s"] = peak_memory_short(
            replace_field(load_scenario(TUNED), "duration", 30.0)
        )
        # the tuned scenario's own 30 s: scene start-up (~0.05 s) is part of the cost
        results["meshcat"] = meshcat_ratio(load_scenario(TUNED))
    if not args.no_cold:
        print("cold start (no numba cache) ...", flush=True)
        if args.cold_repeats < 1:
            ap.error(f"--cold-repeats {args.cold_repeats}: must be at least 1")
        results["cold_start_s"] = cold_start(args.cold_repeats)
    if not args.no_long:
        print("600 s paper run (peak memory) ...", flush=True)
        results["paper_600s"] = paper_run_rss()
    (out_dir / "bench.json").write_text(json.dumps(results, indent=2))
    (out_dir / "bench.md").write_text(markdown(results))
    print(markdown(results))
    print(f"written: {out_dir / 'bench.json'}, {out_dir / 'bench.md'}")
    _ = resource
    return 0


def _qp_solvers() -> list[str]:
    """The solvers of QP_SOLVERS that this installation accepts."""
    from ct_pin.errors import ConfigError

    out = []
    for solver in QP_SOLVERS:
        try:
            sc = replace_field(load_scenario(TUNED), "allocator.type", "qp")
            replace_field(sc, "allocator.solver", solver)
        except ConfigError:
            print(f"(qp solver {solver!r} not available: skipped)", flush=True)
            continue
        out.append(solver)
    return out


def _active_fraction(sc: Scenario) -> float:
    """Share of control steps in which the QP reports an active rotor bound."""
    from ct_pin.sim.layout import Seg

    sim = Simulation(sc)
    steps = 300
    active = 0
    for _ in range(steps):
        sim.step()
        V = sim.views
        res = sim.allocator.allocate(V[Seg.R].copy(), V[Seg.WRENCH_OBJ_DES].copy())
        active += bool(np.abs(res.active_bounds).any())
    return active / steps


def markdown(r: dict[str, Any]) -> str:
    """The results as Markdown tables."""
    sizes = r["sizes"]
    first = next(iter(sizes.values()))
    cols = [c for c, x in first.items() if isinstance(x, dict) and "us_per_step" in x]
    lines = [
        "# ct-pin benchmark",
        "",
        f"Python {r['machine']['python']}, {r['machine']['cpus']} CPUs; {r['simulated_seconds_per_measure']} s simulated per figure.",
        "Each cell: microseconds per 1 kHz control step / ratio to the bare plant loop (floor) / real-time factor.",
        "Floor: `Plant.step` (RKMK4: 4 `aba` + 4 `integrate` around the compiled stage arithmetic).",
        "",
        "| n | floor [us] | " + " | ".join(cols) + " | QP steps with an active bound |",
        "|---" * (len(cols) + 3) + "|",
    ]
    for n, row in sizes.items():
        cells = []
        for c in cols:
            x = row[c]
            cells.append(
                f"{x['us_per_step']:.0f} / {x['ratio_to_floor']:.2f}x / {x['real_time_factor']:.1f}x"
            )
        lines.append(
            f"| {n} | {row['floor_us']:.1f} | "
            + " | ".join(cells)
            + f" | {row['active_bounds_fraction_qp']:.0%} |"
        )
    paired = {n: row["paired_qp_bounds_over_pinv"] for n, row in sizes.items()
              if "paired_qp_bounds_over_pinv" in row}  # fmt: skip
    if paired:
        lines += [
            "",
            "Structured QP with bounds active over pinv, paired (alternating flights, thread CPU "
            "time; the median of the rounds' ratios, issue 14's target 1.3x):",
            "",
            "| n | median | min..max | rounds | pinv [us] | qp, bounds active [us] | steps with a bound active |",
            "|---|---|---|---|---|---|---|",
        ]
        for n, x in paired.items():
            lines.append(
                f"| {n} | {x['median']:.2f}x | {x['min']:.2f}..{x['max']:.2f} | {x['rounds']} | "
                f"{x['base_us_median']:.1f} | {x['other_us_median']:.1f} | "
                f"{x['bound_active_share']:.0%} |"
            )
    lines += ["", "Exit status of each measured run:", ""]
    for n, row in sizes.items():
        lines.append(f"- n = {n}: " + ", ".join(f"{c}: {row[c]['exit_status']}" for c in cols))
    lines += ["", "One step with pinv, its calls from Python [us]:", ""]
    names = list(next(iter(sizes.values()))["breakdown_us"])
    lines += ["| n | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for n, row in sizes.items():
        f = row["breakdown_us"]
        lines.append(f"| {n} | " + " | ".join(f"{f[s]:.2f}" for s in names) + " |")
    lines += [
        "",
        "FL evaluation for all drones (2n input pairs) [us] (runs call the same lookup inside the compiled step):",
        "",
    ]
    lines += ["| n | surface (compiled lookup) | exact Mamdani |", "|---|---|---|"]
    for n, row in sizes.items():
        f = row["fl_us"]
        lines.append(
            f"| {n} | {f['surface (compiled lookup, from Python)']:.1f} | {f['exact Mamdani']:.0f} |"
        )
    lines += [""]
    if r.get("paper_scenario_pinv"):
        p = r["paper_scenario_pinv"]
        lines.append(
            f"Paper scenario (`configs/paper_triangle.yaml`, n = 3, pinv, FL surface): "
            f"{p['us_per_step']:.1f} us per step, floor {p['floor_us']:.1f} us, "
            f"{p['ratio_to_floor']:.2f}x the floor, {p['real_time_factor']:.1f}x real time"
        )
        lines.append("")
    lines += [
        f"tracemalloc peak of a 30 s tuned run: {r['tracemalloc_peak_MB_tuned_30s']:.1f} MB",
    ]
    if r.get("paper_600s"):
        p = r["paper_600s"]
        lines.append(
            f"600 s paper run: peak RSS {p['peak_rss_MB']:.0f} MB, {p['wall_s']:.0f} s wall "
            f"({p['real_time_factor']:.1f}x real time), final error {p['final_error_m']:.4f} m, "
            f"{p.get('kernels_compiled_in_process', '?')} kernels compiled in that process"
        )
    if r.get("cold_start_s"):
        c = r["cold_start_s"]
        lines += [
            "",
            "A newcomer's first commands [s of wall time] (no cache at all: quick-tier kernels;"
            " then warm, once the background build of the full tier is done):",
            "",
        ]
        lines += [
            "| command | cold (median) | of which compiling | each cold run | warm |",
            "|---|---|---|---|---|",
        ]
        for label in ("run tuned preset", "compare 3 allocators"):
            each = ", ".join(f"{w:.1f}" for w in c.get(f"{label}, cold, each", []))
            lines.append(
                f"| `ct-pin {label.split()[0]}` ({label}) | {c[f'{label}, cold']:.1f} | "
                f"{c[f'{label}, cold, compile']:.1f} | {each} | {c[f'{label}, warm']:.1f} |"
            )
        if "full-tier build after the first run" in c:
            lines.append(
                f"\nThe background build of the full tier finished "
                f"{c['full-tier build after the first run']:.0f} s after the first run ended."
            )
        lines.append("")
    if r.get("meshcat"):
        m = r["meshcat"]
        lines.append(
            f"live meshcat at the default rate: {m['with_us']:.0f} us vs {m['without_us']:.0f} us per step, ratio {m['ratio']:.2f}"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
