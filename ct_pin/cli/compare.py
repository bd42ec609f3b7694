"""``ct-pin compare``: the command line of :func:`ct_pin.experiments.compare.compare`."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ct_pin.errors import CtPinError
from ct_pin.experiments.compare import (
    DEFAULT_ALLOCATORS,
    compare,
    comparison_table,
    run_dir_name,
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
    out = (
        Path(args.out)
        if args.out
        else Path("runs") / f"compare-{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    results = compare(args.config, names, out, args.set, not args.quiet, not args.no_plots)
    print(comparison_table(results))
    if args.replay:
        from viz.replay import replay

        html = out / "replay.html"
        replay([out / run_dir_name(name) for name in results], html=html, wait=False)
        print(f"side-by-side replay: {html}")
    print(
        f"results: {out}/ (comparison.json, comparison.md, plots/, one run directory per allocator)"
    )
    return 0


def register(sub: Any) -> None:
    """Add ``compare`` to the ``ct-pin`` subcommands."""
    p = sub.add_parser("compare", help="fly one scenario once per allocator and compare")
    p.add_argument("config", help="scenario YAML")
    p.add_argument(
        "--allocators",
        default=",".join(DEFAULT_ALLOCATORS),
        help="comma-separated allocators: pinv, weighted_pinv, qp or plug-ins module:Class "
        "(default pinv,weighted_pinv,qp)",
    )
    p.add_argument("--out", help="output directory (default runs/compare-<scenario>-<timestamp>/)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-plots", action="store_true", help="do not write plots")
    p.add_argument(
        "--replay",
        action="store_true",
        help="also write OUT/replay.html: every allocator's run side by side, offline",
    )
    p.set_defaults(func=cmd_compare)
