"""``ct-pin sweep``: the command line of :mod:`ct_pin.experiments.sweep` (``docs/sweeps.md``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ct_pin.errors import EXIT_COMPLETED, EXIT_STATUS_TEXT, CtPinError, Terminated
from ct_pin.experiments.sweep import (
    available_cores,
    check_out_dir,
    default_out_dir,
    expand,
    load_sweep,
    read_results,
    run_sweep,
    write_report,
)


def cmd_sweep(args: argparse.Namespace) -> int:
    """The ``sweep`` subcommand."""
    spec = load_sweep(args.sweep)
    out = Path(args.out) if args.out else default_out_dir(spec)
    if args.scheduler and args.workers:
        raise CtPinError("--workers sizes the local cluster; with --scheduler the cluster is yours")
    if args.workers is not None and args.workers < 1:
        raise CtPinError(f"--workers must be at least 1, got {args.workers}")
    if args.dry_run:
        check_out_dir(out)
        points = expand(spec, out, write_urdfs=False)
        done = {r["id"] for r in read_results(out / "results.csv")}
        todo = sum(1 for p in points if p.id not in done)
        print(
            f"{spec.name}: {len(points)} points ({', '.join(spec.columns)}); "
            f"{len(points) - todo} finished in {out}, {todo} to run"
        )
        return EXIT_COMPLETED
    if args.report_only:
        check_out_dir(out)
        print(write_report(spec, out))
        return EXIT_COMPLETED
    try:
        table = run_sweep(
            spec,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            logs=True if args.logs else None,
            max_runs=args.max_runs,
            retry_errors=args.retry_errors,
            progress=not args.quiet,
        )
    except KeyboardInterrupt as exc:
        how = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(
            f"sweep {how}: finished runs are in {out / 'results.csv'}; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        raise
    report = out / "report.md"
    print(report.read_text(encoding="utf-8", errors="replace") if report.is_file() else "")
    print(f"results: {table} (report.md, plots/, sweep.json in {out}/)")
    return EXIT_COMPLETED  # every point asked for has its row, whatever the runs' verdicts


def register(sub: Any) -> None:
    """Add ``sweep`` to the ``ct-pin`` subcommands."""
    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep / Monte Carlo study on Dask (docs/sweeps.md)",
        description="Run a sweep file's points on a Dask cluster, append every finished run to "
        "OUT/results.csv and write OUT/report.md. Rerunning resumes where it stopped.",
        epilog=EXIT_STATUS_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sweep", help="sweep YAML (e.g. configs/sweeps/cg_offset_map.yaml)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:8786) instead of a local cluster",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help=f"local cluster size (default: the cores available, {available_cores()})",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/sweeps/<name>/)")
    p.add_argument("--logs", action="store_true", help="keep every run's full log in OUT/runs/")
    p.add_argument(
        "--max-runs", type=int, metavar="K", help="run at most K of the remaining points now"
    )
    p.add_argument(
        "--retry-errors", action="store_true", help="run again the points whose row is an error"
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="validate, count the points and the finished ones, run nothing",
    )
    p.add_argument(
        "--report-only", action="store_true", help="rewrite report.md and plots from results.csv"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
