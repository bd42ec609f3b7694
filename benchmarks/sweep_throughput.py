"""Sweep throughput: runs per minute on a local Dask cluster of 1 and 2 workers.

The same small sweep (N runs of one scenario, by default the tuned paper scenario at its full
30 s, varied over ``seed`` only so that every run costs the same) is run once per cluster size,
each into a fresh folder, plus a serial in-process baseline (``run()`` in a loop, no Dask)::

    .venv/bin/python benchmarks/sweep_throughput.py                 # 12 runs x 30 s, 1 and 2
    .venv/bin/python benchmarks/sweep_throughput.py --runs 6 --duration 5

"runs/min" counts from the first submission to the last result (the cluster already started
and warmed up: the steady rate a long sweep sees); "incl. start" adds the cluster start and the
per-worker warm-up (imports, FL surface, numba kernels), which a long sweep pays once. The load
average is printed because the machine may be shared: other work on the cores lowers the rates.
"simulate" is the mean wall time of one run inside its worker (``wall_time_s`` of the table);
"per-run overhead" is workers x sweep time / runs minus that: what scheduling, transfer and
idle tails cost per run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def serial_baseline(scenario: str, duration: float, runs: int) -> float:
    """Runs per minute of ``run()`` in this process (after one warm-up run)."""
    from ct_pin.config.scenario import load_scenario, replace_field
    from ct_pin.sim.run import run

    sc = replace_field(load_scenario(scenario), "duration", duration)
    run(replace_field(sc, "duration", 0.01))
    t0 = time.perf_counter()
    for k in range(runs):
        run(replace_field(sc, "seed", k))
    return 60.0 * runs / (time.perf_counter() - t0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenario", default=str(ROOT / "configs" / "paper_triangle_tuned.yaml"))
    p.add_argument("--runs", type=int, default=12, help="runs per cluster size (default 12)")
    p.add_argument("--duration", type=float, default=30.0, help="simulated s per run (30)")
    p.add_argument("--workers", default="1,2", help="cluster sizes (default 1,2)")
    p.add_argument("--serial-runs", type=int, default=2, help="in-process baseline runs (2)")
    p.add_argument("--no-warm", action="store_true", help="skip the per-worker warm-up")
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args()

    from ct_pin.experiments.sweep import read_results, run_sweep, sweep_from_dict

    spec = sweep_from_dict(
        {
            "name": "throughput",
            "base": args.scenario,
            "set": {"duration": args.duration},
            "grid": {"seed": list(range(args.runs))},
        }
    )
    sizes = [int(w) for w in args.workers.split(",")]
    print(
        f"{args.runs} runs of {Path(args.scenario).name} ({args.duration:g} s simulated), "
        f"{os.cpu_count()} cores, load average before: {os.getloadavg()[0]:.2f}"
    )
    serial = serial_baseline(args.scenario, args.duration, args.serial_runs)
    print(f"serial in-process baseline: {serial:.1f} runs/min ({60 / serial:.2f} s per run)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="ct-pin-bench-") as tmp:
        for w in sizes:
            out = Path(tmp) / f"w{w}"
            t0 = time.perf_counter()
            run_sweep(spec, out, workers=w, progress=False, report=False, warm=not args.no_warm)
            total = time.perf_counter() - t0
            sess = json.loads((out / "sweep.json").read_text())["sessions"][-1]
            walls = [r["wall_time_s"] for r in read_results(out / "results.csv")]
            per_run = sess["sweep_s"] * w / sess["ran"]
            rows.append(
                {
                    "workers": w,
                    "runs": sess["ran"],
                    "startup_s": sess.get("startup_s"),
                    "warm_up_s": sess.get("warm_up_s", 0.0),
                    "sweep_s": sess["sweep_s"],
                    "runs_per_minute": 60.0 * sess["ran"] / sess["sweep_s"],
                    "runs_per_minute_incl_start": 60.0 * sess["ran"] / total,
                    "sim_s_per_run": sum(walls) / len(walls),
                    "overhead_s_per_run": per_run - sum(walls) / len(walls),
                    "load_after": os.getloadavg()[0],
                }
            )
            print(f"  {w} worker(s): {rows[-1]['runs_per_minute']:.1f} runs/min", flush=True)
    base = rows[0]["runs_per_minute"]
    print()
    print(
        "| workers | runs | cluster start [s] | warm-up [s] | sweep [s] | runs/min "
        "| runs/min incl. start | speed-up | simulate [s/run] | per-run overhead [s] "
        "| load avg after |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['workers']} | {r['runs']} | {r['startup_s']:.1f} | {r['warm_up_s']:.1f} "
            f"| {r['sweep_s']:.1f} | {r['runs_per_minute']:.1f} "
            f"| {r['runs_per_minute_incl_start']:.1f} | {r['runs_per_minute'] / base:.2f}x "
            f"| {r['sim_s_per_run']:.2f} | {r['overhead_s_per_run']:.2f} | {r['load_after']:.2f} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"serial": serial, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":  # required: Dask's worker processes re-import this module
    sys.exit(main())
