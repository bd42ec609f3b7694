"""kill -9, SIGTERM, Ctrl-C and a full disk at random points of a run and of a sweep (issue 15).

Afterwards every run directory is either complete and self-consistent or recognisably
incomplete (tests/rundir_invariants.py), a rerun never leaves old and new files mixed, and a
sweep resumes with each point run exactly once. The points are random but seeded (the seed is
in the test id), so a failure can be replayed. Nothing here asserts a time: every wait polls for
a condition within the generous budget of tests/conftest.py.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.io import MARKER
from ct_pin.sim.run import run
from tests.conftest import CONFIGS, WAIT_BUDGET_S
from tests.rundir_invariants import check_complete, check_tree

TUNED = str(CONFIGS / "paper_triangle_tuned.yaml")
SIGNALS = {"kill -9": signal.SIGKILL, "SIGTERM": signal.SIGTERM, "Ctrl-C": signal.SIGINT}
#: The exit status of a process stopped by each signal (kill -9: the shell's 128 + 9).
EXIT_OF = {signal.SIGKILL: -signal.SIGKILL, signal.SIGTERM: 143, signal.SIGINT: 130}


class Cli:
    """``python -m ct_pin.cli.main ARGS`` in its own process group, stderr collected."""

    def __init__(self, args: list[str], limit_file_size: int | None = None) -> None:
        def preexec() -> None:
            if limit_file_size is not None:
                resource.setrlimit(resource.RLIMIT_FSIZE, (limit_file_size, limit_file_size))

        env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONWARNINGS="ignore::RuntimeWarning")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ct_pin.cli.main", *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            start_new_session=True,  # its Dask workers too: cleaned up by killpg at the end
            preexec_fn=preexec,
        )
        self.err: list[str] = []
        assert self.proc.stderr is not None
        stream = self.proc.stderr
        self._reader = threading.Thread(target=lambda: self.err.extend(stream), daemon=True)
        self._reader.start()

    def wait_until(self, condition: Callable[[], bool], what: str) -> bool:
        """Poll ``condition``; False if the process ended first."""
        deadline = time.monotonic() + WAIT_BUDGET_S
        while not condition():
            if self.proc.poll() is not None:
                return condition()
            if time.monotonic() > deadline:
                self.kill_group()
                pytest.fail(f"timed out waiting for {what}:\n{self.stderr()}")
            time.sleep(0.02)
        return True

    def finish(self) -> int:
        code = self.proc.wait(timeout=WAIT_BUDGET_S)
        self._reader.join(timeout=WAIT_BUDGET_S)
        self.kill_group()  # orphaned workers of a killed sweep
        return code

    def kill_group(self) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)

    def stderr(self) -> str:
        return "".join(self.err)

    def error_lines(self) -> list[str]:
        return [ln for ln in self.stderr().splitlines() if ln.startswith("ct-pin")]


def _assert_clean_stderr(cli: Cli) -> None:
    text = cli.stderr()
    assert "Traceback" not in text, text
    assert len(cli.error_lines()) <= 1, text


_FRAGILE = """
import importlib, os, signal, sys
cli = importlib.import_module("ct_pin.cli.main")  # ct_pin.cli.main is also the function

class Fragile:  # llvmlite's OutputString: __del__ reads a field __init__ sets last
    def __init__(self, stop):
        if stop:
            os.kill(os.getpid(), signal.SIGTERM)  # lands here, before the field is set
            for _ in range(10**7):  # the handler runs at the next bytecode
                pass
        self._ptr = None

    def __del__(self):
        self._ptr

def fake_main(argv):
    if sys.argv[1] == "stop":
        Fragile(stop=True)
    f = Fragile(stop=False)
    del f._ptr
    del f  # a failing finalizer with no stop: reported as usual
    return 0

cli._main = fake_main
sys.exit(cli.main())
"""


@pytest.mark.parametrize("stop", [True, False], ids=["SIGTERM in a constructor", "no signal"])
def test_a_signal_inside_a_library_constructor_is_one_line(tmp_path: Path, stop: bool) -> None:
    """CI caught SIGTERM landing in llvmlite's ``OutputString.__init__`` while numba compiled:
    the half-built object's ``__del__`` failed and Python printed "Exception ignored" with a
    traceback under "ct-pin: terminated". After a stop that is quiet; before one it is not."""
    script = tmp_path / "fragile.py"
    script.write_text(_FRAGILE)
    proc = subprocess.run(
        [sys.executable, str(script), "stop" if stop else "go"],
        capture_output=True,
        text=True,
        timeout=WAIT_BUDGET_S,
    )
    if stop:
        assert proc.returncode == EXIT_OF[signal.SIGTERM], proc.stderr
        assert proc.stderr.strip() == "ct-pin: terminated", proc.stderr
    else:
        assert proc.returncode == 0, proc.stderr
        assert "Exception ignored" in proc.stderr and "AttributeError" in proc.stderr


_IN_LIBRARY = """
import ctypes, importlib, os, signal, sys
cli = importlib.import_module("ct_pin.cli.main")
from ct_pin.sim.loop import Simulation

def ctrl_c_here():
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(10**7):  # the handler runs at the next bytecode
        pass

where, then, out, config = sys.argv[1:]
if where == "exec":  # numba runs generated source through exec(); no other exec after it
    cli._main = lambda argv: exec("ctrl_c_here()", {"ctrl_c_here": ctrl_c_here})
    sys.exit(cli.main([]))
callback = ctypes.CFUNCTYPE(None)(ctrl_c_here)  # llvmlite's object-code hook: a ctypes
# callback, which swallows the exception


def compile_(self, meanwhile=None):
    callback()
    if then == "fails":  # numba's cache, lacking what the hook stores
        raise RuntimeError("no compiled object yet for <Library '_s'>")


Simulation.compile = compile_
sys.exit(cli.main(["run", config, "--out", out, "--no-plots", "--set", "duration=0.05"]))
"""


@pytest.mark.parametrize(
    ("where", "then"),
    [("exec", "-"), ("callback", "fails"), ("callback", "goes on")],
    ids=["in exec()", "in a ctypes callback, then the library fails", "in a ctypes callback"],
)
def test_ctrl_c_inside_compiler_machinery_stops_the_run_as_interrupted(
    tmp_path: Path, where: str, then: str
) -> None:
    """Two ways CI-like stress (Ctrl-C at random moments of a cold compile) went wrong.

    In ``exec()``, CPython 3.11 remembers the KeyboardInterrupt as unhandled although the
    command line caught it, and the process died by SIGINT (-2) instead of exiting 130 (unless
    a later ``exec()`` happened to reset the flag). In a ctypes callback
    (llvmlite's object-code hook) the exception is swallowed; numba then failed with "no compiled
    object yet" and the run reported that error (exit 1) and not the interrupt.
    """
    (tmp_path / "in_library.py").write_text(_IN_LIBRARY)
    out = tmp_path / "r"
    proc = subprocess.run(  # with -m, as `python -m ct_pin` runs: a script's sys.exit would
        [sys.executable, "-m", "in_library", where, then, str(out), TUNED],  # not show it
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=WAIT_BUDGET_S,
        env=dict(os.environ, PYTHONWARNINGS="ignore::RuntimeWarning"),
    )
    assert proc.returncode == EXIT_OF[signal.SIGINT], proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr
    if where == "callback":
        _, summary = check_complete(out)
        assert summary["exit_status"] == "interrupted"


# ---------------------------------------------------------------------------- a run
def _staged(parent: Path, name: str) -> Callable[[], bool]:
    return lambda: any(parent.glob(f".{name}.part-*")) or (parent / name).is_dir()


@pytest.mark.parametrize("seed", [11])
@pytest.mark.parametrize("rerun", [False, True], ids=["fresh", "rerun --force"])
@pytest.mark.parametrize("how", list(SIGNALS))
def test_a_signal_at_a_random_point_of_a_run(
    tmp_path: Path, how: str, rerun: bool, seed: int
) -> None:
    """The signal lands at a random moment after start-up: flying, writing or plotting."""
    rng = random.Random(f"{how}{rerun}{seed}")
    sig = SIGNALS[how]
    out = tmp_path / "r"
    if rerun:  # an old, complete run of another duration is being replaced
        run(replace_field(load_scenario(TUNED), "duration", 0.05), out)
    duration = rng.choice([3, 30, 120])  # short: it may be plotting when the signal lands
    args = ["run", TUNED, "--out", str(out), "--quiet", "--set", f"duration={duration}"]
    args += [] if duration == 3 else ["--no-plots"]
    cli = Cli([*args, "--force"] if rerun else args)
    if cli.wait_until(_staged(tmp_path, "r") if not rerun else lambda: any(
            tmp_path.glob(".r.part-*")), "the run's work directory"):  # fmt: skip
        time.sleep(rng.uniform(0.0, 4.0))  # a random point: the assertions hold at any
        with contextlib.suppress(ProcessLookupError):
            cli.proc.send_signal(sig)
    code = cli.finish()
    if code == -sig and sig != signal.SIGKILL:  # it landed while the interpreter shut down,
        code = 0  # its work done (Python restores the default handlers): as if it finished
    assert code in (EXIT_OF[sig], 0), cli.stderr()  # 0: it finished before the signal
    if sig != signal.SIGKILL:
        _assert_clean_stderr(cli)
    states = check_tree(tmp_path)  # every directory complete or recognisably incomplete
    old_or_new = {duration} | ({0.05} if rerun else set())
    if out.exists():  # in place: one run, complete and self-consistent, never a mix
        sc, summary = check_complete(out)
        assert sc.duration in old_or_new
        if code == 0:
            assert sc.duration == duration and summary["exit_status"] == "completed"
        elif sc.duration == duration:  # stopped: its results so far, saying so
            assert summary["exit_status"] in ("terminated", "interrupted", "completed")
    else:  # a first run stopped before anything worth keeping was written
        assert not rerun and code != 0
    if sig != signal.SIGKILL:  # a handled signal leaves nothing aside
        assert set(states.values()) == ({"complete"} if out.exists() else set()), states
    else:  # killed: at most its hidden work directory is left beside
        assert {st for name, st in states.items() if name != "r"} <= {"staging"}, states


@contextlib.contextmanager
def _small_tmpfs(path: Path, size: str) -> Iterator[Path]:
    path.mkdir()
    if os.geteuid() != 0:
        pytest.skip("a tmpfs needs root")
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _check_disk_full_outcome(cli: Cli, code: int, out: Path, parent: Path) -> str:
    """A full disk: a complete run (it fitted), or one line and the small files first."""
    _assert_clean_stderr(cli)
    states = check_tree(parent)
    if code in (0, 143):  # everything fitted
        check_complete(out)
        return "fitted"
    lines = cli.error_lines()
    assert len(lines) == 1, cli.stderr()
    if code == 2:  # could not even start: nothing kept
        assert not out.exists(), states
        return "refused"
    assert code == 1, cli.stderr()
    assert "incomplete" in lines[0] and ("too large" in lines[0] or "space" in lines[0])
    assert states[out.name] == "incomplete"
    written = {p.name for p in out.iterdir()}
    assert "config.yaml" in written and "log.npz" not in written
    load_scenario(out / "config.yaml")
    if "summary.json" in written:  # the small, vital file comes first
        json.loads((out / "summary.json").read_text())
    return "incomplete"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_file_size_limit_at_a_random_size(tmp_path: Path, seed: int) -> None:
    """``ulimit -f``: every file may grow to a random size, from nothing to enough."""
    limit = random.Random(seed).choice([0, 500, 2500, 4000, 20_000, 50_000, 10**8])
    out = tmp_path / "r"
    args = ["run", TUNED, "--out", str(out), "--quiet", "--no-plots", "--set", "duration=1"]
    cli = Cli(args, limit_file_size=limit)
    code = cli.finish()
    got = _check_disk_full_outcome(cli, code, out, tmp_path)
    if limit == 10**8:
        assert got == "fitted"


@pytest.mark.parametrize("seed", [5, 6])
def test_a_disk_that_fills_during_a_run(tmp_path: Path, seed: int) -> None:
    """A small tmpfs that another writer fills, leaving a random few kB, while the run flies."""
    free_left = random.Random(seed).choice([0, 600, 3000, 40_000])
    with _small_tmpfs(tmp_path / "disk", "48m") as disk:
        out = disk / "r"
        args = ["run", TUNED, "--out", str(out), "--quiet", "--no-plots", "--set", "duration=900"]
        cli = Cli(args)
        if cli.wait_until(_staged(disk, "r"), "the run's work directory"):
            with open(disk / "filler", "wb") as fh:  # fill the disk, leaving free_left bytes
                while (st := os.statvfs(disk)).f_bavail * st.f_frsize > free_left + 65536:
                    fh.write(b"\0" * 65536)
                    fh.flush()
                with contextlib.suppress(OSError):
                    fh.write(b"\0" * max(0, st.f_bavail * st.f_frsize - free_left))
            cli.proc.send_signal(signal.SIGTERM)  # stop it: now it writes its results
        code = cli.finish()
        (disk / "filler").unlink(missing_ok=True)
        _check_disk_full_outcome(cli, code, out, disk)


# ---------------------------------------------------------------------------- a sweep
def _rows(out: Path) -> list[dict]:
    from ct_pin.experiments.sweep import read_results

    return read_results(out / "results.csv")


def test_a_sweep_stopped_every_way_resumes_each_point_exactly_once(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    from ct_pin.experiments.sweep import expand, load_sweep

    spec_path = tmp_path / "s.yaml"
    spec_path.write_text(
        f"name: stops\nbase: {TUNED}\nset: {{duration: 1.0}}\nlogs: true\n"
        "grid: {seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]}\n"
    )
    out = tmp_path / "out"
    ids = {p.id for p in expand(load_sweep(spec_path), out, write_urdfs=False)}
    args = ["sweep", str(spec_path), "--out", str(out), "--workers", "1", "--quiet"]
    rng = random.Random(2026)
    expected: list[tuple[str, int]] = []  # (session status, exit status) when it is stopped
    for how in ("kill -9", "SIGTERM", "Ctrl-C"):
        before = len(_rows(out))
        more = rng.randint(1, 2)
        cli = Cli(args)
        if cli.wait_until(lambda b=before, m=more: len(_rows(out)) >= b + m, "new rows"):
            with contextlib.suppress(ProcessLookupError):
                cli.proc.send_signal(SIGNALS[how])
        code = cli.finish()
        if code == -SIGNALS[how] and how != "kill -9":  # landed during the shutdown: finished
            code = 0
        status = {"kill -9": "killed", "SIGTERM": "terminated", "Ctrl-C": "interrupted"}[how]
        assert code in (EXIT_OF[SIGNALS[how]], 0), cli.stderr()
        expected.append((status if code != 0 else "completed", code))
        if SIGNALS[how] != signal.SIGKILL:
            _assert_clean_stderr(cli)
        rows = _rows(out)
        assert len(rows) == len({r["id"] for r in rows}), "a point has two rows"
        # directories only: kill -9 during a point leaves its lock file (.ID.lock, CI)
        assert set(check_tree(out / "runs").values()) <= {"complete", "staging"}
    # a full disk (a file size limit just above what is written): one line, exit 1
    size = max(p.stat().st_size for p in (out / "results.csv", out / "sweep.json"))
    cli = Cli(args, limit_file_size=size + 1500)
    code = cli.finish()
    assert code in (1, 0), cli.stderr()
    _assert_clean_stderr(cli)
    if code == 1:
        assert "resume" in cli.error_lines()[0]
    expected.append(("failed" if code == 1 else "completed", code))
    # resume: every point exactly once, every log directory complete
    cli = Cli(args)
    assert cli.finish() == 0, cli.stderr()
    rows = _rows(out)
    counts = collections.Counter(r["id"] for r in rows)
    assert set(counts) == ids and set(counts.values()) == {1}, counts
    assert set(check_tree(out / "runs").values()) == {"complete"}
    assert sorted(d.name for d in (out / "runs").iterdir()) == sorted(ids)
    for r in rows:
        _, summary = check_complete(out / "runs" / r["id"])
        assert summary["exit_status"] == r["status"]
    sessions = json.loads((out / "sweep.json").read_text())["sessions"]
    assert [s["status"] for s in sessions] == [s for s, _ in expected] + ["completed"]
    assert not (out / MARKER).exists()
    shutil.rmtree(out)
