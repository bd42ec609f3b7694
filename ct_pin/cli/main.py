"""The ``ct-pin`` command line: ``run``, ``plot``, ``compare``, ``replay`` and more.

Built as ``main(argv=None)`` over one argument parser so tests call it directly. Bad input (any
:class:`~ct_pin.errors.CtPinError`) becomes a one-line message on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ct_pin.errors import CtPinError

EXIT_BAD_INPUT = 2


def _repo_configs() -> Path:
    return Path(__file__).resolve().parent.parent / "configs"


DEFAULT_CONFIG = _repo_configs() / "paper_triangle.yaml"


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items())
    return str(v)


SUMMARY_ROWS = [
    ("exit_status", "exit status"),
    ("duration_s", "simulated time [s]"),
    ("final_position_error_m", "final position error [m]"),
    ("settle_time_s", "settle time (5 cm) [s]"),
    ("max_tilt_rad", "max tilt [rad]"),
    ("max_abs_yaw_rad", "max |yaw| [rad]"),
    ("peak_rotor_thrust_N", "peak rotor thrust [N]"),
    ("rotor_thrust_max_N", "rotor thrust limit [N]"),
    ("saturated_fraction", "saturated fraction"),
    ("contact_wrench_rms_error_last_5s", "contact-wrench RMS error, last 5 s"),
    ("real_time_factor", "real-time factor"),
]


def summary_table(summary: dict[str, Any]) -> str:
    """A short two-column text table of a run's summary."""
    width = max(len(label) for _, label in SUMMARY_ROWS)
    lines = [
        f"{summary.get('scenario')} ({summary.get('allocator')}, {summary.get('n_drones')} drones)"
    ]
    lines += [f"  {label:<{width}}  {_fmt(summary.get(key))}" for key, label in SUMMARY_ROWS]
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one scenario and write its run directory."""
    from ct_pin.experiments.loading import load_with_overrides
    from ct_pin.sim.run import default_out_dir, run

    sc = load_with_overrides(args.config, args.allocator, args.set)
    out = Path(args.out) if args.out else default_out_dir(sc)
    on_step = None
    viewer = None
    if args.meshcat:
        from viz.live import LiveViewer

        viewer = LiveViewer(
            rate_hz=args.meshcat_rate, realtime=args.realtime, max_fps=args.meshcat_max_fps
        )
        on_step = viewer
    try:
        result = run(sc, out, progress=not args.quiet, on_step=on_step)
    finally:
        if viewer is not None:
            viewer.close()
    print(summary_table(result.summary))
    if not args.no_plots:
        _plots(out)
    extra = "" if args.no_plots else ", plots/*.png"
    print(f"results: {out}/ (summary.json, log.npz, config.yaml{extra})")
    return 0


def _plots(run_dir: Path) -> list[Path]:
    from viz.plots import plot_run

    try:
        return plot_run(run_dir)
    except CtPinError:
        raise
    except Exception as exc:  # a plot failure must not lose the run
        print(f"warning: plots failed: {exc}", file=sys.stderr)
        return []


def cmd_plot(args: argparse.Namespace) -> int:
    """Write the paper's figures for a run directory."""
    run_dir = Path(args.run_dir)
    if not (run_dir / "log.npz").is_file():
        raise CtPinError(f"{run_dir}: not a run directory (no log.npz)")
    files = _plots(run_dir)
    for f in files:
        print(f)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay recorded runs in meshcat, or export a self-contained HTML file."""
    from viz.replay import replay

    dirs = [Path(d) for d in args.run_dirs]
    for d in dirs:
        if not (d / "log.npz").is_file():
            raise CtPinError(f"{d}: not a run directory (no log.npz)")
    where = replay(dirs, html=Path(args.html) if args.html else None, wait=not args.no_wait)
    print(where)
    return 0


def _extra_commands() -> list[Any]:
    """``register(subparsers)`` functions of the subcommands that live in their own modules."""
    from ct_pin.cli import compare, make_urdf

    commands = [compare.register, make_urdf.register]
    try:
        from ct_pin.cli import sweep
    except ImportError:  # the sweep module needs dask (an optional extra)
        return commands
    return [*commands, sweep.register]


_EXTRA_COMMANDS: list[Any] = []


def cmd_bench(args: argparse.Namespace) -> int:
    """Run ``benchmarks/bench.py`` of the source checkout with the remaining arguments."""
    import importlib.util

    script = Path(__file__).resolve().parent.parent / "benchmarks" / "bench.py"
    if not script.is_file():
        raise CtPinError(f"{script}: not found (the benchmark ships with the source checkout)")
    spec = importlib.util.spec_from_file_location("ct_pin_bench", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return int(module.main([a for a in args.bench_args if a != "--"]))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ct-pin``."""
    p = argparse.ArgumentParser(
        prog="ct-pin",
        description="Cooperative transport of an offset-CG payload by rigidly attached quadrotors.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate a scenario")
    r.add_argument(
        "config",
        nargs="?",
        default=str(DEFAULT_CONFIG),
        help="scenario YAML (default: the paper's)",
    )
    r.add_argument("--out", help="run directory (default runs/<scenario>-<timestamp>/)")
    r.add_argument(
        "--allocator",
        help="override allocator.type (pinv, weighted_pinv, qp, or a plug-in module:Class)",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a config field, e.g. --set duration=5",
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-plots", action="store_true", help="do not write plots")
    r.add_argument("--meshcat", action="store_true", help="stream the run to a meshcat viewer")
    r.add_argument(
        "--meshcat-rate", type=float, default=30.0, help="frames per simulated second (default 30)"
    )
    r.add_argument(
        "--meshcat-max-fps",
        type=float,
        default=60.0,
        help="and at most this many frames per wall-clock second (default 60; 0: no cap)",
    )
    r.add_argument(
        "--realtime", action="store_true", help="with --meshcat, pace the simulation to real time"
    )
    r.set_defaults(func=cmd_run)

    pl = sub.add_parser("plot", help="write the paper's figures for a run directory")
    pl.add_argument("run_dir")
    pl.set_defaults(func=cmd_plot)

    rp = sub.add_parser("replay", help="replay runs in the browser (meshcat animation)")
    rp.add_argument("run_dirs", nargs="+", help="one run directory, or several shown side by side")
    rp.add_argument("--html", help="write a self-contained HTML file instead of serving")
    rp.add_argument(
        "--no-wait", action="store_true", help="do not wait for Enter after opening the viewer"
    )
    rp.set_defaults(func=cmd_replay)

    b = sub.add_parser(
        "bench", help="run the benchmark (benchmarks/bench.py; --help for its options)"
    )
    b.add_argument("bench_args", nargs="*", help="options of benchmarks/bench.py (e.g. --quick)")
    b.set_defaults(func=cmd_bench)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    if not _EXTRA_COMMANDS:
        _EXTRA_COMMANDS.extend(_extra_commands())
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["bench"]:  # the benchmark parses its own options
        argv = ["bench", "--", *argv[1:]]
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CtPinError as exc:
        print(f"ct-pin: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("ct-pin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["main"]
