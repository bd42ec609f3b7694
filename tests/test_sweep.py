"""Sweeps: spec validation, point expansion, the results table, and a real Dask run.

The must-show test runs a 6-point sweep on a local Dask cluster of 2 worker processes over
loopback, interrupts it after two results, resumes it on an existing cluster (the --scheduler
path), and checks that every point ran exactly once and matches the same run done alone.
"""

from __future__ import annotations

import argparse
import collections
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml

from ct_pin.cli.sweep import register
from ct_pin.errors import ConfigError, CtPinError, UrdfError
from ct_pin.experiments.sweep import (
    ResultsTable,
    expand,
    load_sweep,
    make_task,
    read_results,
    run_point,
    run_sweep,
    sweep_from_dict,
    table_columns,
    task_scenario,
)
from ct_pin.sim.run import run
from tests.conftest import CONFIGS, PAPER_URDF, ROOT

TUNED = str(CONFIGS / "paper_triangle_tuned.yaml")
DETERMINISTIC = (
    "final_position_error_m",
    "settle_time_s",
    "max_tilt_rad",
    "max_abs_yaw_rad",
    "peak_rotor_thrust_N",
    "saturated_fraction",
    "duration_s",
)


def _write(tmp: Path, data: dict[str, Any], name: str = "sweep.yaml") -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _tiny(tmp: Path) -> Path:
    """6 points of 1.5 s: 2 allocators x (completes, diverges on a 1 deg tilt limit, fails)."""
    return _write(
        tmp,
        {
            "name": "tiny",
            "base": TUNED,
            "set": {"duration": 1.5, "controller.thrust_law": "feedforward"},
            "grid": {
                "allocator.type": ["pinv", "qp"],
                "case": {
                    "limits.max_tilt_deg": [60.0, 1.0, 60.0],
                    "urdf": [str(PAPER_URDF), str(PAPER_URDF), str(tmp / "missing.urdf")],
                },
            },
        },
    )


# ---------------------------------------------------------------------------- the Dask run
def test_interrupt_resume_every_point_once_and_equal_to_a_lone_run(tmp_path: Path) -> None:
    from distributed import LocalCluster

    spec_path = _tiny(tmp_path)
    out = tmp_path / "out"
    spec = load_sweep(spec_path)
    points = expand(spec, out)
    assert len(points) == 6 and len({p.id for p in points}) == 6

    # 1. A local cluster of 2 workers (the default path); stop after two results as Ctrl-C would.
    seen: list[dict[str, Any]] = []

    def stop_after_two(row: dict[str, Any]) -> None:
        seen.append(row)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec_path, out, workers=2, progress=False, on_result=stop_after_two)
    first = read_results(out / "results.csv")
    assert [r["id"] for r in first] == [r["id"] for r in seen]
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["sessions"][0]["status"] == "interrupted"
    assert manifest["sessions"][0]["backend"] == "local cluster of 2 workers"
    assert len({r["worker"] for r in first}) >= 1

    # 2. Resume on an existing cluster over loopback (the --scheduler path).
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        table = run_sweep(spec_path, out, scheduler=cluster.scheduler_address, progress=False)
    rows = read_results(table)
    counts = collections.Counter(r["id"] for r in rows)
    assert set(counts) == {p.id for p in points}
    assert set(counts.values()) == {1}, "a point ran twice"
    assert rows[:2] == first, "finished rows were rewritten"
    assert {r["session"] for r in rows[2:]} == {2}
    manifest = json.loads((out / "sweep.json").read_text())
    assert [(s["to_run"], s["ran"], s["status"]) for s in manifest["sessions"]] == [
        (6, 2, "interrupted"),
        (4, 4, "completed"),
    ]

    # 3. Every row equals the same point run alone, in this process.
    by_id = {r["id"]: r for r in rows}
    statuses = set()
    for p in points:
        r = by_id[p.id]
        assert r["index"] == p.index and r["allocator.type"] == p.scenario.allocator.type
        if p.values["urdf"].endswith("missing.urdf"):
            with pytest.raises(UrdfError) as exc:
                run(p.scenario)
            assert r["status"] == f"error: UrdfError: {exc.value}"
            assert r["success"] is False and r["summary"] is None
            statuses.add("error")
            continue
        alone = run(p.scenario).summary
        assert r["status"] == alone["exit_status"]
        for key in DETERMINISTIC:
            assert r[key] == alone[key] or (r[key] is None and alone[key] is None), key
            assert r["summary"][key] == alone[key], key
        assert r["summary"]["contact_wrench_rms_error_last_5s"] == pytest.approx(
            alone["contact_wrench_rms_error_last_5s"], rel=1e-12
        )
        statuses.add(r["status"].split(":")[0])
    assert statuses == {"completed", "diverged", "error"}

    # 4. Nothing left: a third run starts no cluster and changes nothing.
    run_sweep(spec_path, out, workers=2, progress=False)
    assert read_results(table) == rows
    last = json.loads((out / "sweep.json").read_text())["sessions"][-1]
    assert (last["to_run"], last["ran"], last["status"]) == (0, 0, "completed")
    report = (out / "report.md").read_text()
    assert "| `pinv` | 3 | 0 | 0% |" in report
    assert "error: UrdfError" in report
    # completed, converged (within 5 cm at the end) and diverged apart, from the rows
    pinv = [r for r in rows if r["allocator.type"] == "pinv"]
    completed = sum(r["status"] == "completed" for r in pinv)
    converged = sum(
        r["status"] == "completed" and r["final_position_error_m"] <= 0.05 for r in pinv
    )
    diverged = sum(r["status"].startswith("diverged") for r in pinv)
    assert (completed, converged, diverged) == (1, 0, 1)  # 1.5 s is too short to settle
    assert f"| `pinv` | 3 | 0 | 0% | - | - | {completed} | {converged} | {diverged} | 1 |" in report


# ---------------------------------------------------------------------------- validation
BASE: dict[str, Any] = {"base": TUNED, "grid": {"seed": [0, 1]}}


@pytest.mark.parametrize(
    ("change", "fieldname", "fragment"),
    [
        ({"colour": "red"}, "colour", "unknown key"),
        ({"base": "nope.yaml"}, "base", "scenario file not found"),
        ({"grid": None}, None, "nothing to vary"),
        ({"grid": {"controller.gains.nope": [1]}}, "grid.controller.gains.nope", "no such field"),
        (
            {"grid": {"sensors.force_noise_std": [0.1, -1.0]}},
            "grid.sensors.force_noise_std",
            ">= 0",
        ),
        ({"grid": {"allocator.type": ["pinv", "lsq"]}}, "grid.allocator.type", "'lsq'"),
        ({"grid": {"seed": []}}, "grid.seed", "a list of values (non-empty) or a mapping with"),
        ({"grid": {"duration": {"linspace": [1, 2]}}}, "grid.duration.linspace", "[low, high"),
        ({"grid": {"goal.position[3]": [1.0]}}, "grid.goal.position[3]", "out of range"),
        ({"grid": {"seed[0]": [1]}}, "grid.seed[0]", "not a vector"),
        ({"grid": {"seed": [1, 1]}}, "grid", "listed twice"),
        (
            {"grid": {"noise": {"sensors.force_noise_std": [0, 1], "seed": [1, 2, 3]}}},
            "grid.noise",
            "same number of values",
        ),
        ({"grid": {"shape.mass": [1.0]}}, "shape.mass", "needs a shape: section"),
        (
            {"shape": {"preset": "triangle", "sides": [1, 1, 5], "mass": 1}},
            "shape.sides",
            "triangle inequality",
        ),
        ({"grid": {"shape.colour": [1]}}, "grid.shape.colour", "unknown shape key"),
        ({"random": {"samples": 0, "vars": {"seed": {"integers": [0, 9]}}}}, "random.samples", ""),
        (
            {"random": {"samples": 2, "vars": {"seed": {"poisson": [3]}}}},
            "random.vars.seed.poisson",
            "valid keys here: uniform, loguniform, normal, integers, choice",
        ),
        ({"random": {"samples": 2, "vars": {"duration": {"uniform": [5, 1]}}}}, None, "low"),
        ({"set": {"duration": -1.0}}, "set.duration", "> 0"),
        ({"report": {"group_by": ["seedz"]}}, "report.group_by", "neither"),
        ({"success": {"max_final_error_m": 0}}, "success.max_final_error_m", "> 0"),
    ],
)
def test_invalid_specs_name_the_file_and_field(
    tmp_path: Path, change: dict[str, Any], fieldname: str | None, fragment: str
) -> None:
    data = {**BASE, **change}
    path = _write(tmp_path, {k: v for k, v in data.items() if v is not None})
    with pytest.raises(ConfigError) as exc:
        expand(load_sweep(path), tmp_path / "out", write_urdfs=False)
    assert exc.value.path == str(path)
    if fieldname is not None:
        assert exc.value.field == fieldname
    assert fragment in str(exc.value)


def test_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("base: x.yaml\ngrid:\n  seed: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: line \d+: YAML syntax error"):
        load_sweep(p)


# ---------------------------------------------------------------------------- expansion
def test_shape_points_generate_deterministic_urdfs(tmp_path: Path) -> None:
    spec = load_sweep(ROOT / "configs" / "sweeps" / "cg_offset_map.yaml")
    points = expand(spec, tmp_path)
    assert len(points) == 98 == spec.n_points
    assert {p.scenario.allocator.type for p in points} == {"pinv", "qp"}
    # one URDF per distinct CG, shared by both allocators, referenced by absolute path
    assert len({p.urdf for p in points}) == 49 == len(list((tmp_path / "urdf").glob("*.urdf")))
    heavy = [
        p for p in points if p.values["shape.cg[0]"] == 0.2 and p.values["shape.cg[1]"] == -0.05
    ]
    assert len(heavy) == 2 and heavy[0].urdf is not None
    # the grid point at the heavy_offset CG is exactly the shipped heavy_offset URDF
    generated = heavy[0].urdf.read_text().replace(f"{heavy[0].urdf.stem}_payload", "PAYLOAD")
    shipped = (ROOT / "urdf" / "heavy_offset.urdf").read_text()
    assert generated == shipped.replace("heavy_offset_payload", "PAYLOAD")
    assert heavy[0].scenario.urdf_path == heavy[0].urdf.resolve()
    again = expand(load_sweep(ROOT / "configs" / "sweeps" / "cg_offset_map.yaml"), tmp_path / "b")
    assert [p.id for p in again] == [p.id for p in points]
    assert [p.urdf.name for p in again if p.urdf] == [p.urdf.name for p in points if p.urdf]


def test_random_draws_are_seeded_and_independent_per_variable(tmp_path: Path) -> None:
    def spec(vars_: dict[str, Any], seed: int = 7) -> Any:
        return sweep_from_dict(
            {"base": TUNED, "random": {"samples": 5, "seed": seed, "vars": vars_}}, "<dict>"
        )

    one = {"sensors.force_noise_std": {"uniform": [0.0, 2.0]}}
    two = {**one, "seed": {"integers": [0, 10]}}
    a = expand(spec(one), tmp_path, write_urdfs=False)
    b = expand(spec(two), tmp_path, write_urdfs=False)
    c = expand(spec(one, seed=8), tmp_path, write_urdfs=False)
    noise = [p.values["sensors.force_noise_std"] for p in a]
    assert noise == [p.values["sensors.force_noise_std"] for p in b]  # adding a var: same draws
    assert noise != [p.values["sensors.force_noise_std"] for p in c]
    assert all(0.0 <= x <= 2.0 for x in noise) and len(set(noise)) == 5
    assert [p.values["sample"] for p in a] == list(range(5))
    assert all(p.scenario.sensors.force_noise_std == x for p, x in zip(a, noise, strict=True))
    assert all(0 <= p.scenario.seed <= 10 for p in b)


def test_shipped_noise_sweep(tmp_path: Path) -> None:
    spec = load_sweep(ROOT / "configs" / "sweeps" / "noise_robustness.yaml")
    points = expand(spec, tmp_path, write_urdfs=False)
    assert len(points) == 40
    assert {p.scenario.controller.type for p in points} == {"fuzzy", "linear"}
    for p in points:  # the linked group moves force and torque noise together
        assert p.scenario.sensors.torque_noise_std == pytest.approx(
            p.scenario.sensors.force_noise_std / 10
        )
        assert p.scenario.duration == 30.0
    assert not (tmp_path / "urdf").exists()


def test_vector_element_and_dotted_fields(tmp_path: Path) -> None:
    s = sweep_from_dict(
        {
            "base": TUNED,
            "grid": {"controller.gains.kp[2]": [0.3, 0.9], "controller.fuzzy.theta_max_deg": [10]},
        }
    )
    pts = expand(s, tmp_path, write_urdfs=False)
    assert [p.scenario.controller.gains.kp for p in pts] == [(0.6, 0.6, 0.3), (0.6, 0.6, 0.9)]
    assert all(p.scenario.controller.fuzzy.theta_max_deg == 10 for p in pts)


def test_a_worker_without_the_sweep_files_gets_them_from_the_task(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "worker-tmp"))
    spec = load_sweep(ROOT / "configs" / "sweeps" / "cg_offset_map.yaml")
    p = expand(spec, tmp_path / "client")[0]
    assert p.urdf is not None
    text = p.urdf.read_text()
    task = make_task(p)
    task["scenario"]["duration"] = 0.05
    shutil.rmtree(tmp_path / "client")  # e.g. a worker on another machine
    sc = task_scenario(task)
    assert sc.urdf_path.read_text() == text
    assert str(sc.urdf_path).startswith(str(tmp_path / "worker-tmp"))
    assert (sc.urdf_path.parent / "meshes" / f"{p.urdf.stem}_payload.obj").is_file()
    out = run_point(task)
    assert out["summary"]["exit_status"] == "completed", out
    assert out["summary"]["duration_s"] == pytest.approx(0.05)
    assert "log" not in out


# ---------------------------------------------------------------------------- the table
def test_table_survives_a_torn_last_line_and_refuses_another_sweep(tmp_path: Path) -> None:
    spec = load_sweep(_tiny(tmp_path))
    path = tmp_path / "results.csv"
    t = ResultsTable(path, table_columns(spec))
    t.append({"id": "a", "index": 0, "status": "error: x, y", "success": False})
    t.close()
    with open(path, "a") as fh:
        fh.write('b,1,completed,true,"pin')  # an interrupted write
    assert [r["id"] for r in read_results(path)] == ["a"]
    ResultsTable(path, table_columns(spec)).close()  # reopening cuts the partial line
    assert path.read_text().endswith("\n") and len(path.read_text().splitlines()) == 2
    assert read_results(path)[0]["status"] == "error: x, y"
    with pytest.raises(CtPinError, match="another sweep"):
        ResultsTable(path, ["id", "index", "status", "success", "other"])


def test_cli_dry_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="ct-pin")
    register(parser.add_subparsers(dest="command", required=True))
    out = str(tmp_path / "out")
    args = parser.parse_args(["sweep", str(_tiny(tmp_path)), "--out", out, "--dry-run"])
    assert args.func(args) == 0
    assert "tiny: 6 points" in capsys.readouterr().out
    bad = parser.parse_args(["sweep", str(_tiny(tmp_path)), "--workers", "2", "--scheduler", "x"])
    with pytest.raises(CtPinError, match="--workers"):
        bad.func(bad)


# ---------------------------------------------------------------------------- issue 15
def _table_with(tmp_path: Path, mutate: Any) -> tuple[Path, Path]:
    """A sweep folder whose results.csv holds one real row, then corrupted by ``mutate``."""
    spec_path = _tiny(tmp_path)
    out = tmp_path / "out"
    spec = load_sweep(spec_path)
    p = expand(spec, out, write_urdfs=False)[0]
    t = ResultsTable(out / "results.csv", table_columns(spec))
    from ct_pin.experiments.sweep.results import _row

    t.append(_row(p, run_point(make_task(_short(p))), spec, 1))
    t.close()
    path = out / "results.csv"
    path.write_bytes(mutate(path.read_bytes()))
    return spec_path, out


def _short(p: Any) -> Any:
    import dataclasses

    from ct_pin.config.scenario import replace_field

    return dataclasses.replace(p, scenario=replace_field(p.scenario, "duration", 0.02))


CORRUPTIONS = {
    "binary garbage": lambda b: b"\xff\xfe\x00garbage\n" + b,
    "an int column": lambda b: b.replace(b",0,", b",zero,", 1),
    "a torn summary": lambda b: b.replace(b'"{', b'"{{', 1),
    "a missing field": lambda b: b.rstrip(b"\n").rsplit(b",", 1)[0] + b"\n",
    "an unclosed quote mid-file": lambda b: b + b'x,1,"unclosed\n' + b.splitlines(True)[1],
}


@pytest.mark.parametrize("how", list(CORRUPTIONS))
def test_a_corrupt_results_table_is_one_line_on_resume_and_dry_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], how: str
) -> None:
    from ct_pin.cli.main import main

    spec_path, out = _table_with(tmp_path, CORRUPTIONS[how])
    before = (out / "results.csv").read_bytes()
    for extra in (["--dry-run"], ["--workers", "1", "--quiet"], ["--report-only"]):
        code = main(["sweep", str(spec_path), "--out", str(out), *extra])
        err = capsys.readouterr().err
        assert code == 2, (extra, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert "results.csv: line" in err, err
    assert (out / "results.csv").read_bytes() == before  # not "repaired" behind the user's back


def test_a_torn_last_line_is_not_corruption(tmp_path: Path) -> None:
    _, out = _table_with(tmp_path, lambda b: b + b'y,1,completed,true,"pin')
    assert len(read_results(out / "results.csv")) == 1


def test_sweep_refuses_a_folder_that_is_not_a_sweeps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ct_pin.cli.main import main

    spec_path = _tiny(tmp_path)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("mine\n")
    for extra in (["--dry-run"], ["--workers", "1", "--quiet"]):
        assert main(["sweep", str(spec_path), "--out", str(other), *extra]) == 2
        err = capsys.readouterr().err
        assert "not a sweep's folder" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]


def test_a_custom_rule_file_is_identified_by_its_content_not_its_path(tmp_path: Path) -> None:
    from ct_pin.config.scenario import load_scenario
    from ct_pin.experiments.sweep import scenario_identity

    ids = []
    for folder in ("a", "b"):
        d = tmp_path / folder
        d.mkdir()
        shutil.copy(ROOT / "configs" / "fuzzy" / "paper_table1.yaml", d / "rules.yaml")
        (d / "s.yaml").write_text(f"base: {TUNED}\ncontroller: {{fuzzy: {{rules: rules.yaml}}}}\n")
        ident = scenario_identity(load_scenario(d / "s.yaml"))
        assert str(tmp_path) not in json.dumps(ident) and "rules_sha256" in ident
        ids.append(ident)
    assert ids[0] == ids[1]


def test_the_ctrl_c_traceback_filter_drops_only_distributed_sync_cancel() -> None:
    """distributed's ``sync`` logs a NameError from its ``cancel`` when Ctrl-C lands early.

    The filter the sweep installs on tornado's logger must drop that record (a user who
    pressed Ctrl-C would read a traceback) and keep every other error it logs.
    """
    import logging
    import sys

    from ct_pin.experiments.sweep.execute import _SYNC_CANCEL_FILTER

    def record_of(source: str, filename: str) -> logging.LogRecord:
        namespace: dict[str, Any] = {}
        exec(compile(source, filename, "exec"), namespace)
        try:
            namespace["cancel"]()
        except Exception:
            exc_info = sys.exc_info()
        return logging.LogRecord(
            "tornado.application",
            logging.ERROR,
            filename,
            1,
            "Exception in callback",
            None,
            exc_info,
        )

    # the shape of distributed.utils.sync.<locals>.cancel before `future` is bound
    the_bug = "def cancel():\n    if future is not None:\n        future.cancel()\n"
    assert not _SYNC_CANCEL_FILTER.filter(record_of(the_bug, "/x/distributed/utils.py"))
    # the same error in someone else's code, another error in distributed: kept
    assert _SYNC_CANCEL_FILTER.filter(record_of(the_bug, "/x/mine/utils.py"))
    other = "def cancel():\n    raise RuntimeError('future')\n"
    assert _SYNC_CANCEL_FILTER.filter(record_of(other, "/x/distributed/utils.py"))
    plain = logging.LogRecord("tornado.application", logging.ERROR, "f", 1, "m", None, None)
    assert _SYNC_CANCEL_FILTER.filter(plain)
