"""The log in the tools people use: xarray Dataset, pandas frames, ct-pin export, the sweep loader,
the self-describing log.npz, docs/log-format.md, and config.yaml paths (issue 17, item 3)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

import ct_pin
from ct_pin.cli.main import main
from ct_pin.config.scenario import load_scenario, scenario_to_dict
from ct_pin.errors import ConfigError
from ct_pin.experiments.sweep.results import SUMMARY_COLUMNS, ResultsTable
from ct_pin.io import write_yaml
from ct_pin.sim.records import COMPONENT_UNITS, LOG_ARRAYS, LOG_COORDS, log_format_table

ROOT = Path(__file__).resolve().parents[1]
TUNED = ROOT / "configs" / "paper_triangle_tuned.yaml"
QUIET = ["--quiet", "--no-plots"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short run of the tuned preset (0.4 s, 50 Hz log), written to a run directory."""
    out = tmp_path_factory.mktemp("data") / "run"
    sc = ct_pin.load_scenario(TUNED, {"duration": 0.4})
    ct_pin.run(sc, out_dir=out)
    return out


@pytest.fixture(scope="module")
def loaded(run_dir: Path) -> ct_pin.Run:
    return ct_pin.load_run(run_dir)


def test_dataset_dims_coords_and_units(loaded: ct_pin.Run) -> None:
    ds, log = loaded.dataset, loaded.log
    n = loaded.summary["n_drones"]
    T = len(log["t"])
    assert n == 3 and T > 10
    # every described array is there, by name; t is the time coordinate
    assert set(ds.data_vars) == set(LOG_ARRAYS) - {"t"}
    assert ds.sizes["time"] == T and ds.sizes["drone"] == n
    np.testing.assert_array_equal(ds["time"].values, log["t"])
    assert ds["time"].attrs["units"] == "s"
    assert ds["drone"].values.tolist() == list(range(1, n + 1))
    # named dimensions in the described order, component names as coordinates
    assert ds.ft_meas.dims == ("time", "drone", "component")
    assert ds.thrust.dims == ("time", "drone", "rotor")
    assert ds.position.dims == ("time", "axis")
    assert ds.euler_zxy.dims == ("time", "euler")
    assert ds.goal.dims == ("axis",)
    assert ds["component"].values.tolist() == ["fx", "fy", "fz", "tx", "ty", "tz"]
    assert ds["axis"].values.tolist() == ["x", "y", "z"]
    assert ds["euler"].values.tolist() == ["phi", "theta", "psi"]
    assert ds["rotor"].values.tolist() == [1, 2, 3, 4]
    assert ds["component_unit"].values.tolist() == ["N", "N", "N", "N m", "N m", "N m"]
    # units, frames and points as attributes
    assert ds.position.attrs["units"] == "m" and ds.position.attrs["frame"] == "world"
    assert ds.velocity.attrs["units"] == "m/s" and ds.omega.attrs["units"] == "rad/s"
    assert ds.thrust.attrs["units"] == "N" and ds.euler_zxy.attrs["units"] == "rad"
    assert ds.ft_true.attrs["units"] == "N, N m" and "mount" in ds.ft_true.attrs["point"]
    assert ds.wrench_obj_des.attrs["point"] == "the payload CG"
    assert "units" not in ds.saturated.attrs and ds.saturated.dtype == bool
    for name in ds.data_vars:
        assert ds[name].attrs["long_name"], name
    # the summary's identity as dataset attributes
    assert ds.attrs["scenario"] == loaded.summary["scenario"]
    assert ds.attrs["n_drones"] == n and ds.attrs["exit_status"] == "completed"
    # the same numbers as the raw arrays, addressed by name
    np.testing.assert_array_equal(
        ds.ft_meas.sel(drone=2, component="fz").values, log["ft_meas"][:, 1, 2]
    )
    np.testing.assert_array_equal(ds.thrust.sel(drone=3, rotor=4).values, log["thrust"][:, 2, 3])
    np.testing.assert_array_equal(ds.goal.values, log["goal"])


def test_tidy_frame_names_units_and_values(loaded: ct_pin.Run) -> None:
    ds, log = loaded.dataset, loaded.log
    df = loaded.frame()
    assert list(df.columns) == ["time", "variable", "drone", "component", "value", "unit"]
    assert str(df["drone"].dtype) == "Int64" and df["value"].dtype == np.float64
    # one row per value of every time series (goal has no time and stays in the Dataset)
    timed = [k for k in ds.data_vars if "time" in ds[k].dims]
    assert len(df) == sum(ds[k].size for k in timed)
    assert set(df["variable"].unique()) == set(timed)
    sel = df[(df.variable == "ft_meas") & (df.drone == 2) & (df.component == "fz")]
    np.testing.assert_array_equal(sel["value"].to_numpy(), log["ft_meas"][:, 1, 2])
    np.testing.assert_array_equal(sel["time"].to_numpy(), log["t"])
    assert set(sel["unit"]) == {"N"}
    torque = df[(df.variable == "ft_des") & (df.component == "ty")]
    assert set(torque["unit"]) == {"N m"}
    pos = df[df.variable == "position"]
    assert pos["drone"].isna().all() and set(pos["component"]) == {"x", "y", "z"}
    assert set(pos["unit"]) == {"m"}
    thrust = df[(df.variable == "thrust") & (df.drone == 1) & (df.component == "r3")]
    np.testing.assert_array_equal(thrust["value"].to_numpy(), log["thrust"][:, 0, 2])
    flag = df[df.variable == "saturated"]
    assert set(flag["value"].unique()) <= {0.0, 1.0} and set(flag["component"]) == {""}


def test_wide_frame_one_row_per_sample(loaded: ct_pin.Run) -> None:
    ds, log = loaded.dataset, loaded.log
    wide = loaded.frame(wide=True)
    T = len(log["t"])
    timed = [k for k in ds.data_vars if "time" in ds[k].dims]
    assert wide.shape == (T, 1 + sum(ds[k].size // T for k in timed))
    np.testing.assert_array_equal(wide["time"].to_numpy(), log["t"])
    np.testing.assert_array_equal(wide["ft_meas_d2_fz"].to_numpy(), log["ft_meas"][:, 1, 2])
    np.testing.assert_array_equal(wide["position_z"].to_numpy(), log["position"][:, 2])
    np.testing.assert_array_equal(wide["thrust_d3_r1"].to_numpy(), log["thrust"][:, 2, 0])
    units = wide.attrs["units"]
    assert units["ft_meas_d1_tx"] == "N m" and units["ft_meas_d1_fx"] == "N"
    assert units["position_x"] == "m" and units["time"] == "s"
    assert set(units) == set(wide.columns)


def test_log_npz_describes_itself(run_dir: Path, loaded: ct_pin.Run) -> None:
    with np.load(run_dir / "log.npz") as z:  # no pickle needed
        assert z["_meta"].dtype == np.uint8
        meta = json.loads(z["_meta"].tobytes())
        arrays = set(z.files)
    assert meta["format"] == "ct-pin log" and meta["n_drones"] == loaded.summary["n_drones"]
    assert meta["coords"]["component"] == list(LOG_COORDS["component"])
    assert meta["coords"]["drone"] == [1, 2, 3]
    assert meta["component_units"]["component"] == list(COMPONENT_UNITS["component"])
    # every array in the file is described, with dims matching its shape
    assert set(meta["arrays"]) == arrays - {"_meta"}
    for name, info in meta["arrays"].items():
        assert len(info["dims"]) == loaded.log[name].ndim, name
        assert info["unit"] == LOG_ARRAYS[name].unit


def test_a_log_without_meta_still_loads(run_dir: Path, tmp_path: Path) -> None:
    """An older log (no ``_meta``) reads with the code's description."""
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    with np.load(old / "log.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "_meta"}
    np.savez_compressed(old / "log.npz", **arrays)
    ds = ct_pin.load_run(old).dataset
    assert ds.ft_des.dims == ("time", "drone", "component") and ds.sizes["drone"] == 3
    assert ds.thrust.attrs["units"] == "N"


def test_in_memory_log_gives_the_same_dataset(run_dir: Path, loaded: ct_pin.Run) -> None:
    sc = ct_pin.load_scenario(TUNED, {"duration": 0.4})
    result = ct_pin.run(sc)
    ds = ct_pin.log_dataset(result.log, result.summary)
    assert ds.ft_true.dims == loaded.dataset.ft_true.dims
    np.testing.assert_allclose(ds.position.values, loaded.dataset.position.values, atol=1e-12)
    assert ct_pin.dataset_frame(ds).shape == loaded.frame().shape


def test_bad_logs_are_config_errors_naming_the_file(run_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"not a run directory: missing .*log\.npz"):
        ct_pin.load_run(tmp_path)
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    (broken / "log.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError) as info:
        ct_pin.load_run(broken)
    assert str(broken / "log.npz") in str(info.value)
    wrong = tmp_path / "wrong"
    shutil.copytree(run_dir, wrong)
    with np.load(wrong / "log.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["thrust"] = arrays["thrust"][:, :, :3]  # 3 rotors: not what the description says
    np.savez_compressed(wrong / "log.npz", **arrays)
    with pytest.raises(ConfigError, match="thrust") as info:
        _ = ct_pin.load_run(wrong).dataset
    assert str(wrong / "log.npz") in str(info.value)


def test_export_csv_round_trips(run_dir: Path, loaded: ct_pin.Run, tmp_path: Path) -> None:
    out = tmp_path / "log.csv"
    assert main(["export", str(run_dir), "--csv", "--out", str(out)]) == 0
    back = pd.read_csv(out)
    df = loaded.frame()
    assert list(back.columns) == list(df.columns) and len(back) == len(df)
    np.testing.assert_allclose(back["value"].to_numpy(), df["value"].to_numpy(), equal_nan=True)
    assert (back["variable"].to_numpy() == df["variable"].astype(str).to_numpy()).all()
    assert (back["drone"].isna().to_numpy() == df["drone"].isna().to_numpy()).all()
    assert (back["unit"].fillna("") == df["unit"].astype(str)).all()
    wide = tmp_path / "wide.csv"
    assert main(["export", str(run_dir), "--wide", "--out", str(wide)]) == 0
    w = pd.read_csv(wide)
    np.testing.assert_allclose(w["ft_true_d1_fz"], loaded.log["ft_true"][:, 0, 2])


def test_export_defaults_to_csv_in_the_run_directory(tmp_path: Path, run_dir: Path) -> None:
    copy = tmp_path / "r"
    shutil.copytree(run_dir, copy)
    assert main(["export", str(copy)]) == 0
    assert (copy / "log.csv").is_file()


def test_export_parquet_keeps_types(run_dir: Path, loaded: ct_pin.Run, tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    out = tmp_path / "log.parquet"
    assert main(["export", str(run_dir), "--parquet", "--out", str(out)]) == 0
    back = pd.read_parquet(out)
    df = loaded.frame()
    pd.testing.assert_frame_equal(back, df, check_categorical=False)
    wide = tmp_path / "wide.parquet"
    assert main(["export", str(run_dir), "--parquet", "--wide", "--out", str(wide)]) == 0
    w = pd.read_parquet(wide)
    assert w.attrs["units"]["ft_meas_d1_tz"] == "N m"  # units kept in the file's metadata


def test_export_errors_are_one_line_exit_2(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    assert main(["export", str(tmp_path / "nowhere"), "--csv"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ct-pin: error:") and "\n" not in err and "nowhere" in err
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a)
    )
    assert main(["export", str(run_dir), "--parquet", "--out", str(tmp_path / "x.pq")]) == 2
    err = capsys.readouterr().err.strip()
    assert "pyarrow" in err and "ct-pin[parquet]" in err and "\n" not in err
    assert not (tmp_path / "x.pq").exists()


def test_sweep_results_load_as_a_frame(loaded: ct_pin.Run, tmp_path: Path) -> None:
    columns = [
        "id",
        "index",
        "status",
        "success",
        "allocator.type",
        "shape.cg[0]",
        *SUMMARY_COLUMNS,
        "worker",
        "session",
        "finished_at",
        "summary",
    ]
    table = ResultsTable(tmp_path / "results.csv", columns)
    s = loaded.summary

    def row(pid: str, index: int, alloc: str, cg: float, session: int) -> dict[str, Any]:
        return {
            "id": pid,
            "index": index,
            "status": s["exit_status"],
            "success": True,
            "allocator.type": alloc,
            "shape.cg[0]": cg,
            **{c: s.get(c) for c in SUMMARY_COLUMNS},
            "worker": "host:1",
            "session": session,
            "finished_at": "2026-01-01T00:00:00",
            "summary": s,
        }

    table.append(row("a", 0, "pinv", -0.1, 1))
    table.append({"id": "b", "index": 1, "status": "error: X: y", "success": False})
    table.append(row("b", 1, "qp", 0.2, 2))  # point b rerun after its error
    table.close()
    df = ct_pin.load_sweep_results(tmp_path)
    assert len(df) == 2 and df["id"].tolist() == ["a", "b"]
    assert df["session"].tolist() == [1, 2]  # the latest row of b
    assert df["allocator.type"].tolist() == ["pinv", "qp"]
    assert df["shape.cg[0]"].tolist() == [-0.1, 0.2]
    assert df["success"].dtype == bool and df["success"].all()
    assert df["final_position_error_m"].tolist() == [s["final_position_error_m"]] * 2
    assert (df["summary.n_drones"] == s["n_drones"]).all()
    force = s["contact_wrench_rms_error_last_5s"]["force_N"]
    assert df["summary.contact_wrench_rms_error_last_5s.force_N"].tolist() == [force] * 2
    every = ct_pin.load_sweep_results(tmp_path / "results.csv", latest=False)
    assert len(every) == 3 and every["status"].iloc[1].startswith("error")
    with pytest.raises(ConfigError, match=r"results\.csv"):
        ct_pin.load_sweep_results(tmp_path / "empty")


def test_docs_log_format_lists_every_array() -> None:
    doc = (ROOT / "docs" / "log-format.md").read_text()
    assert log_format_table() in doc, "regenerate the table: log_format_table()"
    for dim, names in LOG_COORDS.items():
        assert f"| `{dim}` | {' '.join(str(v) for v in names)} |" in doc


# ---------------------------------------------------------------------------- config.yaml paths
def _fake_checkout(tmp_path: Path) -> Path:
    """A repository-like tree: .git, the paper URDF with its mesh, a rule table, a scenario."""
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    shutil.copytree(ROOT / "urdf", repo / "urdf")
    (repo / "configs" / "fuzzy").mkdir(parents=True)
    shutil.copy(ROOT / "configs" / "fuzzy" / "paper_table1.yaml", repo / "configs" / "fuzzy")
    data = yaml.safe_load(TUNED.read_text())
    data["urdf"] = "../urdf/paper_triangle.urdf"
    data.setdefault("controller", {}).setdefault("fuzzy", {})["rules"] = "fuzzy/paper_table1.yaml"
    data["duration"] = 0.1
    (repo / "configs" / "sc.yaml").write_text(yaml.safe_dump(data))
    return repo


def test_saved_paths_are_relative_inside_the_checkout(tmp_path: Path) -> None:
    repo = _fake_checkout(tmp_path)
    sc = load_scenario(repo / "configs" / "sc.yaml")
    run = repo / "runs" / "r1"
    d = scenario_to_dict(sc, relative_to=run)
    assert d["urdf"] == os.path.join("..", "..", "urdf", "paper_triangle.urdf")
    assert d["controller"]["fuzzy"]["rules"] == os.path.join(
        "..", "..", "configs", "fuzzy", "paper_table1.yaml"
    )
    # outside the checkout, and without relative_to: absolute, naming the same files
    elsewhere = scenario_to_dict(sc, relative_to=tmp_path / "other" / "run")
    assert Path(elsewhere["urdf"]).is_absolute()
    assert Path(elsewhere["urdf"]) == (repo / "urdf" / "paper_triangle.urdf").resolve()
    plain = scenario_to_dict(sc)
    assert Path(plain["controller"]["fuzzy"]["rules"]).is_absolute()
    assert Path(plain["controller"]["fuzzy"]["rules"]).is_file()
    # the name "paper" is not a path
    assert scenario_to_dict(load_scenario(TUNED))["controller"]["fuzzy"]["rules"] == "paper"


def test_a_saved_config_reruns_from_any_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    repo = _fake_checkout(tmp_path)
    sc = load_scenario(repo / "configs" / "sc.yaml")
    run = repo / "runs" / "r1"
    run.mkdir(parents=True)
    write_yaml(run / "config.yaml", scenario_to_dict(sc, relative_to=run))
    moved = tmp_path / "moved"
    shutil.move(repo, moved)  # the whole checkout moves: relative paths still hold
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    again = load_scenario(moved / "runs" / "r1" / "config.yaml")
    assert again.urdf_path.resolve() == (moved / "urdf" / "paper_triangle.urdf").resolve()
    out = moved / "runs" / "rerun"
    rc = main(["run", str(moved / "runs" / "r1" / "config.yaml"), "--out", str(out), *QUIET])
    assert rc == 0
    assert ct_pin.load_run(out).summary["exit_status"] == "completed"


def test_ct_pin_run_of_a_run_directorys_config(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What ct-pin run wrote reruns from another working directory."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "again"
    cfg = run_dir / "config.yaml"
    assert main(["run", str(cfg), "--out", str(out), "--set", "duration=0.1", *QUIET]) == 0
    assert ct_pin.load_run(out).scenario.urdf_path.is_file()
