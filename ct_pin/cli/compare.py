"""``ct-pin compare``: the command line of :func:`ct_pin.experiments.compare.compare`."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ct_pin.errors import (
    EXIT_COMPLETED,
    EXIT_FAILED,
    EXIT_STATUS_TEXT,
    CtPinError,
    run_exit_status,
)
from ct_pin.experiments.compare import (
    DEFAULT_ALLOCATORS,
    compare,
    comparison_notes,
    comparison_table,
)


def cmd_compare(args: argparse.Namespace) -> int:
    """The ``compare`` subcommand."""
    from ct_pin.control.allocation import ALLOCATORS
    from ct_pin.control.plugins import is_plugin

    names = [a.strip() for a in args.allocators.split(",") if a.strip()]
    unknown = [a for a in names if a not in ALLOCATORS and not is_plugin(a)]
    if unknown or not names:
        raise CtPinError(
            f"--allocators: unknown {unknown or names}; valid: {', '.join(ALLOCATORS)} or a "
            "plug-in 'package.module:Class' / 'file.py:Class' (docs/api.md)"
        )
    stem = Path(args.config).stem
    out = Path(args.out) if args.out else _default_out(stem)
    results = compare(
        args.config,
        names,
        out,
        args.set,
        not args.quiet,
        not args.no_plots,
        replace=args.force,
        replay=args.replay,
    )
    print(comparison_table(results))
    for line in comparison_notes(results):
        print(line)
    if args.replay:
        print(f"side-by-side replay: {out / 'replay.html'}")
    print(
        f"results: {out}/ (comparison.json, comparison.md, plots/, one run directory per allocator)"
    )
    statuses = [str(s.get("exit_status")) for s in results.values()]
    for stop in ("terminated", "interrupted"):
        if stop in statuses:
            return run_exit_status(stop)
    if any(s.startswith("error") for s in statuses):
        return EXIT_FAILED  # a run failed (its directory holds what it wrote)
    return EXIT_COMPLETED  # every run carried out, whatever its verdict


def _default_out(stem: str) -> Path:
    """``runs/compare-<scenario>-<timestamp>/`` (with a suffix if it exists)."""
    base = Path("runs") / f"compare-{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = Path(f"{base}-{k}")
    return out


def register(sub: Any) -> None:
    """Add ``compare`` to the ``ct-pin`` subcommands."""
    p = sub.add_parser(
        "compare",
        help="fly one scenario once per allocator and compare",
        epilog=EXIT_STATUS_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("config", help="scenario YAML")
    p.add_argument(
        "--allocators",
        default=",".join(DEFAULT_ALLOCATORS),
        help="comma-separated allocators: pinv, weighted_pinv, qp or plug-ins module:Class "
        "(default pinv,weighted_pinv,qp)",
    )
    p.add_argument("--out", help="output directory (default runs/compare-<scenario>-<timestamp>/)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace --out if it holds an earlier comparison (removed once the new one is "
        "complete); without it a non-empty --out is refused",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a config field for every allocator's run, e.g. --set duration=10",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-plots", action="store_true", help="do not write plots")
    p.add_argument(
        "--replay",
        action="store_true",
        help="also write OUT/replay.html: every allocator's run side by side, offline",
    )
    p.set_defaults(func=cmd_compare)
