"""Microseconds per ``QpAllocator.allocate`` call: the compiled ``structured`` solver vs daqp and OSQP.

    python benchmarks/qp_kernel_bench.py [--sizes 3,12,48,96] [--steps 400] [--repeats 5]

For each number of drones n, a short closed-loop run of the bench's scenario (benchmarks/bench.py:
``polygon_assembly`` and ``scenario``, qp allocator on daqp) records the ``(R, F_o^d)`` pair of
every control step; each solver then replays that sequence through its own ``QpAllocator`` (warm
starts carry over from call to call as in a run). Cases:

- ``light``: 0.07 kg of payload per drone, thrust_max 8 N: no bound active;
- ``heavy``: 0.6 kg per drone, CG 60 % towards drone 1, thrust_max 6 N, margin 0.5 N: rotor
  bounds active in every step (the share of active rotor bounds is reported);
- ``heavy x1.5``: the heavy sequence with the demand scaled by 1.5 (mostly not reachable: the
  hard stage fails and the slack stage gives the best effort).

Per solver: the mean time per call (median over ``--repeats`` replays, each with a fresh
allocator, so one cold call per replay is included; the first replay, which also compiles, is
not counted) and the median and maximum of single calls. The structured solver's results are
compared with daqp's on every call (status, active bounds, max |F difference|). No timing is
asserted anywhere.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench import polygon_assembly, scenario  # noqa: E402

from ct_pin.control.allocation import AllocationLimits, QpAllocator  # noqa: E402
from ct_pin.model.geometry import AssemblyGeometry  # noqa: E402
from ct_pin.model.urdf import AssemblyModel  # noqa: E402
from ct_pin.sim.loop import Simulation, allocation_limits  # noqa: E402

SOLVERS = ("structured", "daqp", "osqp")
Calls = list[tuple[np.ndarray, np.ndarray]]


def record(urdf: Path, heavy: bool, steps: int) -> tuple[AssemblyGeometry, AllocationLimits, Calls]:
    """Geometry, limits and the ``(R, F_o^d)`` of ``steps`` control steps of a daqp qp run."""
    sc = scenario(urdf, "qp", "daqp", steps / 1000.0, heavy)
    sim = Simulation(sc)
    calls: Calls = []
    allocate = sim.allocator.allocate

    def recording(R: np.ndarray, wrench: np.ndarray) -> Any:
        calls.append((np.array(R, dtype=float), np.array(wrench, dtype=float)))
        return allocate(R, wrench)

    sim.allocator.allocate = recording  # type: ignore[method-assign]
    for _ in range(steps):
        sim.step()
    geometry = AssemblyModel(urdf).geometry
    return geometry, allocation_limits(sc, sim.controllers, sim.geometry), calls


def time_solver(
    geometry: AssemblyGeometry, limits: AllocationLimits, calls: Calls, solver: str, repeats: int
) -> tuple[dict[str, float], list[Any]]:
    """Microseconds per call and the results of the first (untimed) replay.

    ``mean``: median over the replays of the mean over the sequence (each replay starts with a
    fresh allocator, so its first, cold call is included); ``p50`` and ``max``: of the single
    calls, over all replays.
    """
    alloc = QpAllocator(geometry, dataclasses.replace(limits, solver=solver))
    first = [alloc.allocate(R, w) for R, w in calls]  # warm-up (and numba compilation)
    means = []
    single: list[float] = []
    clock = time.perf_counter
    for _ in range(repeats):
        alloc = QpAllocator(geometry, dataclasses.replace(limits, solver=solver))
        allocate = alloc.allocate
        t_start = clock()
        for R, w in calls:
            t0 = clock()
            allocate(R, w)
            single.append(clock() - t0)
        means.append((clock() - t_start) / len(calls) * 1e6)
    us = 1e6 * np.array(single)
    return {
        "mean": float(np.median(means)),
        "p50": float(np.median(us)),
        "max": float(us.max()),
    }, first


def run_benchmark(
    sizes: tuple[int, ...] = (3, 12, 48, 96), steps: int = 400, repeats: int = 5
) -> list[dict[str, Any]]:
    """Measure every case; return one row per (n, case) and print them as they come."""
    rows: list[dict[str, Any]] = []
    print("microseconds per allocate call: mean over the sequence (p50 / max of single calls)")
    print(
        f"{'n':>3} {'case':<11} "
        + " ".join(f"{s:>24}" for s in SOLVERS)
        + f" {'daqp/struct':>11} {'active':>7} {'statuses':<24} {'vs daqp':>8}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            for case in ("light", "heavy", "heavy x1.5"):
                heavy = case != "light"
                urdf = polygon_assembly(n, heavy, Path(tmp))
                geometry, limits, calls = record(urdf, heavy, steps)
                if case == "heavy x1.5":
                    calls = [(R, 1.5 * w) for R, w in calls]
                us: dict[str, dict[str, float]] = {}
                results: dict[str, list[Any]] = {}
                for solver in SOLVERS:
                    us[solver], results[solver] = time_solver(
                        geometry, limits, calls, solver, repeats
                    )
                ref, got = results["daqp"], results["structured"]
                active = np.mean([np.abs(r.active_bounds).mean() for r in ref])
                statuses = sorted({r.status for r in got})
                same = all(
                    a.status == b.status and np.array_equal(a.active_bounds, b.active_bounds)
                    for a, b in zip(got, ref, strict=True)
                )
                diff = max(
                    float(np.abs(a.wrenches_world - b.wrenches_world).max())
                    for a, b in zip(got, ref, strict=True)
                )
                row = {
                    "n": n,
                    "case": case,
                    "us_per_call": us,
                    "active_rotor_share": float(active),
                    "statuses": statuses,
                    "same_status_and_active_bounds": same,
                    "max_abs_F_difference_vs_daqp_N": diff,
                }
                rows.append(row)
                cells = [
                    f"{us[s]['mean']:8.1f} ({us[s]['p50']:.1f} / {us[s]['max']:.0f})"
                    for s in SOLVERS
                ]
                print(
                    f"{n:3d} {case:<11} "
                    + " ".join(f"{c:>24}" for c in cells)
                    + f" {us['daqp']['mean'] / us['structured']['mean']:10.0f}x {active:7.0%}"
                    + f" {','.join(statuses) + ('' if same else ' (DIFFER)'):<24} {diff:8.1e}",
                    flush=True,
                )
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3,12,48,96", help="numbers of drones")
    ap.add_argument("--steps", type=int, default=400, help="control steps recorded per case")
    ap.add_argument("--repeats", type=int, default=5, help="timed replays per solver")
    args = ap.parse_args(argv)
    run_benchmark(tuple(int(s) for s in args.sizes.split(",")), args.steps, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
