"""Run directories you can trust (issue 15): output paths, one transaction per directory, a
lock against a second writer, --force, file modes, atomic plots, exit statuses.

The subprocess tests (kill -9, SIGTERM, Ctrl-C, a full disk at random points of a run and of a
sweep) are in tests/test_signals.py.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from ct_pin.cli.main import main
from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.errors import OutputError, RunFailedError
from ct_pin.io import MARKER, STAMP, RunDirectory, atomic_file, write_json, write_text
from ct_pin.sim.run import run
from tests.conftest import CONFIGS
from tests.rundir_invariants import check_complete, check_tree

TUNED = str(CONFIGS / "paper_triangle_tuned.yaml")
SHORT = ["--quiet", "--set", "duration=0.05"]


def _one_line_exit(args: list[str], capsys: pytest.CaptureFixture[str], code: int = 2) -> str:
    got = main(args)
    err = capsys.readouterr().err
    assert got == code, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("warning:")]
    assert len(lines) == 1, err
    return lines[0]


@contextlib.contextmanager
def _read_only_dir(path: Path) -> Iterator[Path]:
    """A directory nobody may write into: chmod for users, a read-only tmpfs for root."""
    path.mkdir()
    if os.geteuid() != 0:
        path.chmod(0o555)
        try:
            yield path
        finally:
            path.chmod(0o755)
        return
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(path)],
        capture_output=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"root cannot mount a read-only tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=False)


def _a_run(tmp_path: Path) -> Path:
    out = tmp_path / "made"
    if not out.exists():
        run(replace_field(load_scenario(TUNED), "duration", 0.05), out)
    return out


def _command(kind: str, out: Path, tmp_path: Path) -> list[str]:
    if kind == "run":
        return ["run", TUNED, "--out", str(out), "--no-plots", *SHORT]
    if kind == "compare":
        return ["compare", TUNED, "--allocators", "pinv", "--out", str(out), "--no-plots", *SHORT]
    if kind == "make-urdf":
        return ["make-urdf", "--preset", "polygon", "--sides", "5", "--radius", "0.3", "--mass",
                "0.4", "--out", str(out / "x.urdf")]  # fmt: skip
    if kind == "replay --html":
        return ["replay", str(_a_run(tmp_path)), "--html", str(out / "x.html")]
    if kind == "sweep":
        pytest.importorskip("distributed")
        spec = tmp_path / "s.yaml"
        spec.write_text(f"base: {TUNED}\nset: {{duration: 0.05}}\ngrid: {{seed: [0, 1]}}\n")
        return ["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]
    raise AssertionError(kind)


COMMANDS = ["run", "compare", "make-urdf", "replay --html", "sweep"]


@pytest.mark.parametrize("kind", COMMANDS)
@pytest.mark.parametrize("where", ["a file", "under a file", "read-only"])
def test_unwritable_output_paths_exit_2_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str, where: str
) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("not a directory\n")
    with contextlib.ExitStack() as stack:
        if where == "a file":  # --out names a file (make-urdf, replay: a file's folder)
            out = blocker if kind in ("run", "compare", "sweep") else blocker / ".."
            args = _command(kind, out, tmp_path)
            if kind in ("make-urdf", "replay --html"):  # a directory where a file is expected
                args[-1 if kind == "replay --html" else args.index("--out") + 1] = str(tmp_path)
        elif where == "under a file":
            args = _command(kind, blocker / "deeper" / "out", tmp_path)
        else:
            ro = stack.enter_context(_read_only_dir(tmp_path / "ro"))
            args = _command(kind, ro / "out", tmp_path)
        before = sorted(p.name for p in tmp_path.iterdir())
        line = _one_line_exit(args, capsys)
        assert line.startswith("ct-pin") and str(tmp_path) in line, line
        assert blocker.read_text() == "not a directory\n"
        if where == "read-only":
            assert not any(ro.iterdir())
        after = sorted(p.name for p in tmp_path.iterdir())
    assert [n for n in after if n not in before] == [], "something was written"


def test_a_rerun_replaces_the_whole_directory_or_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    assert main(["run", TUNED, "--out", str(out), *SHORT]) == 0
    assert (out / "plots" / "overview.png").is_file() and (out / STAMP).is_file()
    first = check_complete(out)[1]
    # a non-empty --out is refused, and left as it was
    line = _one_line_exit(["run", TUNED, "--out", str(out), "--no-plots", *SHORT], capsys)
    assert "not empty" in line and "--force" in line
    assert json.loads((out / "summary.json").read_text()) == first
    # --force replaces it as a whole: no old plot survives a --no-plots rerun
    args = ["run", TUNED, "--out", str(out), "--no-plots", "--force", "--quiet"]
    assert main([*args, "--set", "duration=0.1"]) == 0
    sc, summary = check_complete(out)
    assert sc.duration == summary["requested_duration_s"] == 0.1
    assert not (out / "plots").exists()
    assert check_tree(tmp_path) == {"r": "complete"}  # no work directory left beside it
    assert not list(tmp_path.glob(".r.*"))  # nor its lock file
    capsys.readouterr()


def test_force_replaces_only_what_ct_pin_wrote(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("precious\n")
    line = _one_line_exit(
        ["run", TUNED, "--out", str(mine), "--force", "--no-plots", *SHORT], capsys
    )
    assert "--force replaces only a directory ct-pin wrote" in line
    assert (mine / "chapter1.tex").read_text() == "precious\n"
    empty = tmp_path / "empty"
    empty.mkdir()  # an empty directory is taken without --force
    assert main(["run", TUNED, "--out", str(empty), "--no-plots", *SHORT]) == 0
    check_complete(empty)
    capsys.readouterr()


def test_a_second_writer_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "busy"
    with RunDirectory(out) as first:
        line = _one_line_exit(["run", TUNED, "--out", str(out), "--no-plots", *SHORT], capsys)
        assert "another ct-pin process is writing" in line
        write_text(first.work / "note.txt", "the first writer's\n")
        first.commit(complete=False, why="test")
    assert (out / "note.txt").read_text() == "the first writer's\n"
    assert (out / MARKER).read_text().startswith("ct-pin: this run directory is incomplete: test")
    assert check_tree(tmp_path) == {"busy": "incomplete"}


def test_a_default_path_taken_meanwhile_gets_a_suffix(tmp_path: Path) -> None:
    sc = replace_field(load_scenario(TUNED), "duration", 0.05)
    out = tmp_path / "runs" / "x"
    with RunDirectory(out):  # another run holds runs/x
        res = run(sc, out, unique=True)
    assert res.out_dir == Path(f"{out}-2")
    check_complete(Path(f"{out}-2"))


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_new_files_get_the_mode_the_umask_gives(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        run(replace_field(load_scenario(TUNED), "duration", 0.05), tmp_path / "r")
    finally:
        os.umask(old)
    want = 0o666 & ~umask
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == want
    for name in ("config.yaml", "summary.json", "log.npz"):
        assert (tmp_path / "r" / name).stat().st_mode & 0o777 == want, name
    assert (tmp_path / "r").stat().st_mode & 0o777 == 0o777 & ~umask


def test_an_interrupted_write_leaves_no_partial_file(tmp_path: Path) -> None:
    target = tmp_path / "plot.png"

    def half(fh: object) -> None:
        fh.write(b"\x89PNG" + b"x" * 120)  # type: ignore[attr-defined]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_file(target, half)
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        atomic_file(target, half)
    assert target.read_bytes() == b"old" and len(list(tmp_path.iterdir())) == 1


def test_ctrl_c_while_plotting_keeps_the_run_and_no_truncated_png(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import matplotlib.figure

    calls = {"n": 0}
    real = matplotlib.figure.Figure.savefig

    def savefig(self: matplotlib.figure.Figure, fname: object, **kw: object) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            fname.write(b"\x89PNG partial")  # type: ignore[attr-defined]
            raise KeyboardInterrupt
        real(self, fname, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    out = tmp_path / "r"
    assert main(["run", TUNED, "--out", str(out), *SHORT]) == 130
    check_complete(out)
    # the parent's first figure, and what its helper process (the other half of the figures,
    # ct_pin.viz.plots.plot_run) finished before it was stopped: each whole, none half-written
    pngs = list((out / "plots").iterdir())
    assert (out / "plots" / "overview.png") in pngs and len(pngs) < 10
    for png in pngs:
        data = png.read_bytes()
        assert png.suffix == ".png" and data[:8] == b"\x89PNG\r\n\x1a\n", png
        assert data[-12:-8] == b"\x00\x00\x00\x00" and data[-8:-4] == b"IEND", png
    capsys.readouterr()


def test_a_full_disk_keeps_the_small_files_and_says_so_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import errno

    from ct_pin import io
    from ct_pin.sim import run as run_module

    def full(path: str | Path, arrays: object) -> None:
        raise io.output_error(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), path)

    monkeypatch.setattr(run_module, "write_npz", full)
    out = tmp_path / "r"
    line = _one_line_exit(["run", TUNED, "--out", str(out), *SHORT], capsys, code=1)
    assert f"{out}/log.npz" in line and "No space left on device" in line and "INCOMPLETE" in line
    assert json.loads((out / "summary.json").read_text())["exit_status"] == "completed"
    load_scenario(out / "config.yaml")
    assert "log.npz could not be written" in (out / MARKER).read_text()
    assert not (out / "plots").exists()  # no plots of an incomplete run
    assert check_tree(tmp_path) == {"r": "incomplete"}
    with pytest.raises(RunFailedError, match="incomplete") as exc:
        run(replace_field(load_scenario(TUNED), "duration", 0.05), tmp_path / "api")
    assert exc.value.summary is not None and exc.value.out_dir == tmp_path / "api"


@pytest.mark.parametrize(
    ("sets", "code", "status"),
    [
        ([], 0, "completed"),
        (["limits.ground_z=0.5"], 1, "diverged: payload below the ground plane"),
    ],
)
def test_exit_status_says_how_the_run_ended(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sets: list[str], code: int, status: str
) -> None:
    out = tmp_path / "r"
    extra = [x for s in sets for x in ("--set", s)]
    assert main(["run", TUNED, "--out", str(out), "--no-plots", *SHORT, *extra]) == code
    assert check_complete(out)[1]["exit_status"] == status
    capsys.readouterr()


def test_a_crash_after_writing_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from ct_pin.sim import loop

    def boom(self: loop.Simulation) -> int:
        raise RuntimeError("boom")

    monkeypatch.setattr(loop.Simulation, "step", boom)
    out = tmp_path / "r"
    line = _one_line_exit(["run", TUNED, "--out", str(out), "--no-plots", *SHORT], capsys, 1)
    assert "RuntimeError: boom" in line
    assert check_complete(out)[1]["exit_status"].startswith("error: RuntimeError: boom")


@pytest.mark.parametrize(("stop", "code"), [(KeyboardInterrupt, 130), ("terminated", 143)])
def test_ctrl_c_and_sigterm_while_starting_up_are_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], stop: object, code: int
) -> None:
    """Ctrl-C (or SIGTERM) while the subcommands' modules import: one line, 130 (143)."""
    import importlib

    from ct_pin.errors import Terminated

    cli = importlib.import_module("ct_pin.cli.main")

    exc = Terminated() if stop == "terminated" else KeyboardInterrupt()

    def slow_imports() -> list[object]:
        raise exc

    monkeypatch.setattr(cli, "_EXTRA_COMMANDS", [])
    monkeypatch.setattr(cli, "_extra_commands", slow_imports)
    line = _one_line_exit(["run", TUNED], capsys, code)
    assert line in ("ct-pin: interrupted", "ct-pin: terminated")


def test_compare_is_one_transaction_and_exits_0_whatever_the_verdicts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    args = ["compare", TUNED, "--allocators", "pinv,qp", "--out", str(out), "--no-plots"]
    args += ["--quiet", "--set", "duration=0.3", "--set", "limits.max_tilt_deg=0.01"]
    assert main(args) == 0  # both diverge: every run was carried out
    data = json.loads((out / "comparison.json").read_text())
    assert all(s["exit_status"].startswith("diverged") for s in data.values())
    assert check_tree(out) == {"pinv": "complete", "qp": "complete"}
    assert not (out / MARKER).exists()
    line = _one_line_exit(args, capsys)
    assert "not empty" in line
    assert main([*args, "--force"]) == 0
    assert not list(tmp_path.glob(".cmp.*"))
    capsys.readouterr()


def test_an_interrupted_compare_keeps_what_ran_marked_incomplete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from ct_pin.sim import run as run_module

    real = run_module._loop
    calls = {"n": 0}

    def second_interrupted(*a: object, **kw: object) -> object:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(run_module, "_loop", second_interrupted)
    out = tmp_path / "cmp"
    args = ["compare", TUNED, "--allocators", "pinv,weighted_pinv,qp", "--out", str(out)]
    assert main([*args, "--no-plots", *SHORT]) == 130
    data = json.loads((out / "comparison.json").read_text())
    assert [s["exit_status"] for s in data.values()] == ["completed", "interrupted"]
    marker = (out / MARKER).read_text()
    assert "not run: qp" in marker and "interrupted: weighted_pinv" in marker
    assert check_tree(out) == {"pinv": "complete", "weighted_pinv": "complete"}
    capsys.readouterr()


def test_stale_work_directories_of_killed_writers_are_cleared(tmp_path: Path) -> None:
    stale = tmp_path / ".r.part-99999-abcdef"
    stale.mkdir()
    (stale / MARKER).write_text("killed\n")
    other = tmp_path / ".q.part-99999-abcdef"  # another directory's: not ours to remove
    other.mkdir()
    run(replace_field(load_scenario(TUNED), "duration", 0.05), tmp_path / "r")
    assert not stale.exists() and other.exists()
    shutil.rmtree(other)
    assert check_tree(tmp_path) == {"r": "complete"}


def test_commit_refuses_a_directory_that_appeared_meanwhile(tmp_path: Path) -> None:
    out = tmp_path / "r"
    rd = RunDirectory(out)
    work = rd.open()
    write_text(work / "config.yaml", "x: 1\n")
    out.mkdir()
    (out / "theirs.txt").write_text("someone else's\n")  # not through ct-pin: no lock
    with pytest.raises(OutputError, match="cannot move"):
        rd.commit()
    assert (out / "theirs.txt").read_text() == "someone else's\n"
    assert (work / "config.yaml").is_file()  # named in the message; kept
