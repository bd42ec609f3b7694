"""The ``ct-pin`` command line: ``run``, ``plot``, ``compare``, ``replay`` and more.

Built as ``main(argv=None)`` over one argument parser so tests call it directly. Bad input (any
:class:`~ct_pin.errors.CtPinError`) becomes a one-line message on stderr and exit status 2;
the exit statuses are :data:`~ct_pin.errors.EXIT_STATUS_TEXT` (``docs/reliability.md``).
SIGTERM stops a run like Ctrl-C (:class:`~ct_pin.errors.Terminated`).
"""

from __future__ import annotations

import argparse
import atexit
import functools
import gc
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from ct_pin.errors import (
    EXIT_BAD_INPUT,
    EXIT_COMPLETED,
    EXIT_INTERRUPTED,
    EXIT_STATUS_TEXT,
    EXIT_TERMINATED,
    CtPinError,
    Terminated,
    clear_stop,
    note_stop,
    run_exit_status,
    stop_noted,
)


def _checkout() -> Path:
    """The source checkout's root (ct_pin/cli/main.py -> the folder holding ct_pin/)."""
    return Path(__file__).resolve().parents[2]


def _repo_configs() -> Path:
    return _checkout() / "configs"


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
    ("converged", "converged (5 cm at the end)"),
    ("tracking_error_m", "tracking error along the path [m]"),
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
    """Simulate one scenario and write its run directory; the exit status says how it ended."""
    from ct_pin.experiments.loading import load_with_overrides
    from ct_pin.sim.run import default_out_dir, run

    sc = load_with_overrides(args.config, args.allocator, args.set)
    out = Path(args.out) if args.out else default_out_dir(sc)
    finish: Callable[[Path], Any] | None = None
    plot_helper = None
    if not args.no_plots:
        from ct_pin.io import available_cores
        from ct_pin.viz.plots import PlotHelper

        # Its imports now, while this process loads, compiles and flies: the figures then
        # start at once (docs/performance.md, "Cold start").
        plot_helper = PlotHelper.start() if available_cores() >= 2 else None
        finish = functools.partial(_plots, helper=plot_helper)
    on_step = None
    viewer = None
    if args.meshcat:
        from ct_pin.viz.live import LiveViewer

        viewer = LiveViewer(
            rate_hz=args.meshcat_rate, realtime=args.realtime, max_fps=args.meshcat_max_fps
        )
        on_step = viewer
    try:
        result = run(
            sc,
            out,
            progress=not args.quiet,
            on_step=on_step,
            replace=args.force,
            unique=not args.out,
            finish=finish,
        )
    finally:
        if viewer is not None:
            viewer.close()
        if plot_helper is not None:  # the run failed before its figures
            plot_helper.close()
    print(summary_table(result.summary))
    extra = "" if args.no_plots else ", plots/*.png"
    print(f"results: {result.out_dir}/ (summary.json, log.npz, config.yaml{extra})")
    return run_exit_status(str(result.summary.get("exit_status")))


def _plots(run_dir: Path, strict: bool = False, helper: Any = None) -> list[Path]:
    """Write a run's plots; a failure is a warning (``strict``: bad input stays an error).

    ``helper``: a :class:`~ct_pin.viz.plots.PlotHelper` started earlier, or None.
    """
    from ct_pin.viz.plots import plot_run

    try:
        return plot_run(run_dir, helper=helper)
    except CtPinError as exc:
        if strict:
            raise
        print(f"warning: plots failed: {exc}", file=sys.stderr)
    except Exception as exc:  # a plot failure must not lose the run
        print(f"warning: plots failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    return []


def _check_run_dir(run_dir: Path) -> None:
    """A directory ``plot`` and ``replay`` can read (complete, or at least with its log)."""
    from ct_pin.io import MARKER

    if not (run_dir / "log.npz").is_file():
        why = ""
        if (run_dir / MARKER).is_file():
            text = (run_dir / MARKER).read_text(errors="replace").strip()
            why = f"; {text}" if text else "; marked INCOMPLETE"
        raise CtPinError(f"{run_dir}: not a run directory (no log.npz{why})")
    if (run_dir / MARKER).is_file():
        print(f"warning: {run_dir} is marked INCOMPLETE", file=sys.stderr)


def cmd_plot(args: argparse.Namespace) -> int:
    """Write the figures of a run directory (every drone, or ``--drone N``) into its plots/."""
    from ct_pin.errors import ConfigError
    from ct_pin.viz.plots import check_format, parse_drone, plot_run

    run_dir = Path(args.run_dir)
    _check_run_dir(run_dir)
    drone = parse_drone(args.drone)
    fmt = check_format(args.format)
    if not (args.dpi > 0 and args.dpi < 10_000):
        raise ConfigError(f"--dpi {args.dpi}: must be a positive number of dots per inch")
    for f in plot_run(run_dir, drone=drone, fmt=fmt, dpi=args.dpi):
        print(f)
    return EXIT_COMPLETED


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay recorded runs in meshcat, or export a self-contained HTML file."""
    from ct_pin.viz.replay import replay

    dirs = [Path(d) for d in args.run_dirs]
    for d in dirs:
        _check_run_dir(d)
    if args.video:
        from ct_pin.errors import ConfigError
        from ct_pin.viz.video import DEFAULT_VIDEO_FPS, export_video

        if args.html:
            raise ConfigError("--video and --html: one at a time")
        try:
            w, h = (int(x) for x in args.size.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--size {args.size!r}: must be WIDTHxHEIGHT, e.g. 960x540") from None
        video = export_video(
            dirs,
            Path(args.video),
            fps=DEFAULT_VIDEO_FPS if args.fps is None else args.fps,
            speed=args.speed,
            size=(w, h),
        )
        print(f"{video.path} ({video.frames} frames, {video.fps:g} fps, {video.speed:g}x)")
        return EXIT_COMPLETED
    html = Path(args.html) if args.html else None
    if html is not None:  # an unwritable --html fails now, not after building the scene
        from ct_pin.errors import OutputError
        from ct_pin.io import make_dirs

        make_dirs(html.parent)
        if html.is_dir():
            raise OutputError(f"{html}: is a directory; --html takes a file name", str(html))
    fps = {} if args.fps is None else {"fps": args.fps}
    where = replay(dirs, html=html, wait=not args.no_wait, **fps)
    print(where)
    return EXIT_COMPLETED


def _extra_commands() -> list[Any]:
    """``register(subparsers)`` functions of the subcommands that live in their own modules."""
    from ct_pin.cli import compare, export, make_urdf

    commands = [compare.register, make_urdf.register, export.register]
    try:
        from ct_pin.cli import sweep
    except ImportError:  # the sweep module needs dask (an optional extra)
        return commands
    return [*commands, sweep.register]


_EXTRA_COMMANDS: list[Any] = []


def cmd_bench(args: argparse.Namespace) -> int:
    """Run ``benchmarks/bench.py`` of the source checkout with the remaining arguments."""
    import importlib.util

    script = _checkout() / "benchmarks" / "bench.py"
    if not script.is_file():
        raise CtPinError(f"{script}: not found (the benchmark ships with the source checkout)")
    spec = importlib.util.spec_from_file_location("ct_pin_bench", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    argv0 = sys.argv[0]
    sys.argv[0] = "ct-pin bench"  # the benchmark's own parser names itself after argv[0]
    try:
        return int(module.main([a for a in args.bench_args if a != "--"]))
    finally:
        sys.argv[0] = argv0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ct-pin``."""
    p = argparse.ArgumentParser(
        prog="ct-pin",
        description="Cooperative transport of an offset-CG payload by rigidly attached quadrotors.",
        epilog=EXIT_STATUS_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from ct_pin import __version__

    p.add_argument(
        "--version", action="version", version=f"ct-pin {__version__}", help="print the version"
    )
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser(
        "run",
        help="simulate a scenario",
        epilog=EXIT_STATUS_TEXT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument(
        "config",
        nargs="?",
        default=str(DEFAULT_CONFIG),
        help="scenario YAML (default: the paper's)",
    )
    r.add_argument("--out", help="run directory (default runs/<scenario>-<timestamp>/)")
    r.add_argument(
        "--force",
        action="store_true",
        help="replace --out if it holds an earlier run (it is removed once the new run is "
        "complete); without it a non-empty --out is refused",
    )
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
    pl.add_argument(
        "run_dir",
        metavar="RUN_DIR",
        help="a run directory (what ct-pin run writes: log.npz, summary.json, config.yaml)",
    )
    pl.add_argument(
        "--drone",
        default="all",
        metavar="all|N",
        help="all: every drone, in grids of panels (default); N: drone N's own figures",
    )
    pl.add_argument(
        "--format", default="png", choices=["png", "svg", "pdf"], help="file format (default png)"
    )
    pl.add_argument(
        "--dpi", type=float, default=150.0, help="resolution of PNG figures (default 150)"
    )
    pl.set_defaults(func=cmd_plot)

    rp = sub.add_parser("replay", help="replay runs in the browser (meshcat animation)")
    rp.add_argument("run_dirs", nargs="+", help="one run directory, or several shown side by side")
    rp.add_argument("--html", help="write a self-contained HTML file instead of serving")
    rp.add_argument(
        "--no-wait", action="store_true", help="do not wait for Enter after opening the viewer"
    )
    rp.add_argument(
        "--video",
        metavar="FILE.gif|FILE.mp4",
        help="export the replay as an animated GIF or an MP4 video (needs headless Chromium)",
    )
    rp.add_argument(
        "--fps",
        type=float,
        help="with --video, frames per second of video (default 15); else animation frames "
        "per simulated second (default 30)",
    )
    rp.add_argument(
        "--speed",
        type=float,
        help="with --video, simulated seconds per second of video (default 1, or faster for "
        "a run longer than 20 s, so that its video lasts 20 s)",
    )
    rp.add_argument(
        "--size", default="960x540", help="with --video, frame size WIDTHxHEIGHT in px (even)"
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


def _in_finalizer(frame: FrameType | None) -> bool:
    """Whether the interrupted code runs inside a ``__del__``.

    Python would swallow an exception raised there and print "Exception ignored" with a
    traceback, and the signal would be lost.
    """
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _redeliver_later(signum: int) -> None:
    """Send ``signum`` to this process again in 50 ms, once the finalizer is done."""
    threading.Timer(0.05, os.kill, (os.getpid(), signum)).start()


def _terminate(signum: int, frame: FrameType | None) -> None:
    """SIGTERM handler: stop like Ctrl-C does (results are written, exit status 143)."""
    if _in_finalizer(frame):
        _redeliver_later(signum)
        return
    note_stop(Terminated)
    raise Terminated


def _interrupt(signum: int, frame: FrameType | None) -> None:
    """SIGINT handler: Python's own, except inside a finalizer (delivered again after it)."""
    if _in_finalizer(frame):
        _redeliver_later(signum)
        return
    note_stop(KeyboardInterrupt)
    raise KeyboardInterrupt


def _unraisable_hook(
    previous: Callable[[Any], object],
) -> Callable[[Any], object]:
    """``sys.unraisablehook`` that is silent once a stop signal has been raised.

    The signal's exception can land inside a library's constructor (llvmlite's
    ``OutputString.__init__`` while numba compiles, for one) before the object has the fields
    its ``__del__`` reads; that finalizer then fails when the object is collected, and Python
    would print "Exception ignored in ..." with a traceback under the one-line "ct-pin:
    terminated". Such a failure is a consequence of the stop, not news, and so is the stop's
    own exception when a ctypes callback swallows it ("Exception ignored on calling ctypes
    callback function"; the run still stops: :func:`~ct_pin.errors.note_stop`). Before a stop
    every unraisable exception is reported as usual.
    """

    def hook(unraisable: Any) -> object:
        if stop_noted() is not None:
            return None
        return previous(unraisable)

    return hook


def _forget_caught_keyboard_interrupt() -> None:
    """Clear CPython's "unhandled KeyboardInterrupt" flag (a no-op where it does not exist).

    CPython 3.11 sets it when a ``KeyboardInterrupt`` leaves code that ``exec()`` runs from a
    string (numba compiles through such code), even when the exception is caught further up;
    at exit the interpreter then kills itself with SIGINT instead of exiting with
    :func:`main`'s status (a parent process sees -2, not 130). :func:`main` has handled every
    interrupt by the time it returns.
    """
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (AttributeError, ImportError, OSError, ValueError):  # not CPython, or no such flag
        pass


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (:data:`~ct_pin.errors.EXIT_STATUS_TEXT`)."""
    previous = previous_int = None
    previous_hook = sys.unraisablehook
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
        previous_int = signal.signal(signal.SIGINT, _interrupt)
        clear_stop()
        sys.unraisablehook = _unraisable_hook(previous_hook)
    try:
        return _main(argv)
    except Terminated:
        print("ct-pin: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("ct-pin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except CtPinError as exc:
        print(f"ct-pin: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_status
    except OSError as exc:  # the environment (a file ct-pin did not expect to fail): one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"ct-pin: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if stop_noted() is not None:  # half-built objects in reference cycles: finalized now,
            gc.collect()  # quietly
            _forget_caught_keyboard_interrupt()
        sys.unraisablehook = previous_hook
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)


def _main(argv: Sequence[str] | None) -> int:
    """Parse the arguments and run the subcommand.

    The subcommands' imports happen here, under :func:`main`'s handlers, so that Ctrl-C while
    they load is one line too.
    """
    if not _EXTRA_COMMANDS:
        _EXTRA_COMMANDS.extend(_extra_commands())
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["bench"]:  # the benchmark parses its own options
        argv = ["bench", "--", *argv[1:]]
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


def entry() -> NoReturn:
    """The installed ``ct-pin`` command and ``python -m ct_pin``: :func:`main`, then exit at once.

    Once :func:`main` returns, everything is written and flushed to disk; what is left is the
    interpreter's teardown of what a run loaded (numba's and LLVM's compiled code, Pinocchio's
    models, matplotlib), 0.7 s of a 12.6 s first ``ct-pin run`` on this project's machine
    (``docs/performance.md``, "Cold start: the exit"). It is skipped: the exit handlers still
    run (the full tier's background build starts from one), the output streams are flushed,
    then the process ends with :func:`main`'s status. When another (non-daemon) thread is still
    running, which the interpreter would wait for, the exit is the usual one.
    """
    status = main()
    others = [t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon]
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's, called by exit
    if others or run_exit_handlers is None:
        sys.exit(status)
    try:
        run_exit_handlers()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe (``ct-pin ... | head``), a closed stream
                pass
        os._exit(status)


if __name__ == "__main__":
    entry()

__all__ = ["entry", "main"]
