"""``ct-pin export``: a run's log as CSV or Parquet (:meth:`ct_pin.api.Run.frame`)."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

from ct_pin.errors import CtPinError


def cmd_export(args: argparse.Namespace) -> int:
    """The ``export`` subcommand: write the log of RUN_DIR as one table."""
    from ct_pin.api import load_run

    fmt = "parquet" if args.parquet else "csv"
    if fmt == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise CtPinError(
            "--parquet needs pyarrow, an optional dependency: pip install 'ct-pin[parquet]' "
            "(or use --csv)"
        )
    run_dir = Path(args.run_dir)
    stem = "log_wide" if args.wide else "log"
    out = Path(args.out) if args.out else run_dir / f"{stem}.{fmt}"
    if out.is_dir():
        raise CtPinError(f"{out}: --out is a directory; give a file name")
    frame = load_run(run_dir).frame(wide=args.wide)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        if fmt == "parquet":
            frame.to_parquet(tmp, index=False)
        else:
            frame.to_csv(tmp, index=False)
        tmp.replace(out)
    except OSError as exc:
        raise CtPinError(f"{out}: cannot write ({exc.strerror or exc})") from None
    finally:
        tmp.unlink(missing_ok=True)
    shape = "one row per sample" if args.wide else "tidy: one row per value"
    print(f"{out} ({len(frame)} rows, {len(frame.columns)} columns, {shape})")
    return 0


def register(sub: Any) -> None:
    """Add ``export`` to the ``ct-pin`` subcommands."""
    p = sub.add_parser(
        "export",
        help="write a run's log as a CSV or Parquet table (docs/log-format.md)",
        description="Write the log of a run directory as one table: tidy by default (columns "
        "time, variable, drone, component, value, unit; one row per value), or with --wide one "
        "row per sample and one column per component (position_x, ft_meas_d1_fx, ...).",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (with log.npz)")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--csv", action="store_true", help="write CSV (the default)")
    fmt.add_argument(
        "--parquet", action="store_true", help="write Parquet (needs pyarrow: ct-pin[parquet])"
    )
    p.add_argument(
        "--wide",
        action="store_true",
        help="one row per sample and one column per component instead of the tidy table",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="output file (default RUN_DIR/log.csv or log.parquet; log_wide.* with --wide)",
    )
    p.set_defaults(func=cmd_export)
