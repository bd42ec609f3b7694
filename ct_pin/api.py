"""The public Python API (``docs/api.md``): load a scenario, run it, load a run back.

::

    import ct_pin

    sc = ct_pin.load_scenario("configs/paper_triangle_tuned.yaml", {"duration": 10})
    result = ct_pin.run(sc)                     # in memory
    result = ct_pin.run(sc, out_dir="runs/x")   # and written to a run directory
    back = ct_pin.load_run("runs/x")            # summary, scenario, log
    ds = back.dataset                           # the log as an xarray.Dataset
    df = back.frame()                           # and as a tidy pandas DataFrame

The log's arrays, their dimensions, units, frames and points are described once, in
:data:`ct_pin.sim.records.LOG_ARRAYS` (and in every ``log.npz`` as its ``_meta`` array);
``docs/log-format.md`` prints that table. ``xarray`` and ``pandas`` are imported on first use.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ct_pin.config.scenario import Scenario, check_thrust_law, replace_field
from ct_pin.config.scenario import load_scenario as _load_file
from ct_pin.errors import ConfigError
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.sim.records import LOG_ARRAYS, decode_meta, log_meta
from ct_pin.sim.run import RunResult
from ct_pin.sim.run import run as _run

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr


def load_scenario(
    path: str | Path,
    overrides: Mapping[str, Any] | Sequence[str] = (),
    allocator: str | None = None,
) -> Scenario:
    """A scenario YAML, validated, with overrides applied.

    Args:
        path: the scenario file (``base:`` chains are followed).
        overrides: field values by dotted path, as a mapping (``{"duration": 5,
            "controller.gains.kp": [1, 1, 1]}``) or as ``FIELD=VALUE`` strings with YAML values
            (the CLI's ``--set``).
        allocator: ``allocator.type`` to use instead of the file's: a built-in name (``pinv``,
            ``weighted_pinv``, ``qp``) or a plug-in ``module:Class`` / ``file.py:Class``.

    Raises:
        ConfigError: naming the file and the field, for anything the scenario does not accept.
    """
    if isinstance(overrides, Mapping):
        sc = _load_file(path, check=False)
        if allocator:
            sc = replace_field(sc, "allocator.type", allocator)
        for key, value in overrides.items():
            sc = replace_field(sc, key, value)
        check_thrust_law(sc)
        return sc
    return load_with_overrides(path, allocator, list(overrides))


def run(
    scenario: Scenario | str | Path,
    out_dir: str | Path | None = None,
    progress: bool = False,
    replace: bool = False,
) -> RunResult:
    """Fly a scenario to its end (or until it diverges or is interrupted).

    Args:
        scenario: a :class:`~ct_pin.config.scenario.Scenario` or the path of a scenario YAML.
        out_dir: a run directory to write (``config.yaml``, ``log.npz``, ``summary.json``);
            None keeps everything in memory.
        progress: a progress bar on stderr.
        replace: replace an existing, non-empty ``out_dir`` written by ct-pin (the CLI's
            ``--force``); without it such a directory is refused.

    Returns:
        ``summary`` (the ``summary.json`` content), ``log`` (the time series, arrays by name,
        ``docs/log-format.md``; :func:`log_dataset` makes it a Dataset) and ``out_dir``.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return _run(sc, out_dir=out_dir, progress=progress, replace=replace)


@dataclass(frozen=True)
class Run:
    """A run directory read back.

    Attributes:
        path: the directory.
        summary: ``summary.json``.
        scenario: ``config.yaml``, validated (enough to fly the run again).
        log: ``log.npz``, arrays by name (``docs/log-format.md`` lists them).
    """

    path: Path
    summary: dict[str, Any]
    scenario: Scenario
    log: dict[str, np.ndarray]

    @functools.cached_property
    def dataset(self) -> xr.Dataset:
        """The log as an ``xarray.Dataset`` (:func:`log_dataset`), built on first access."""
        return log_dataset(self.log, self.summary, source=str(self.path / "log.npz"))

    def frame(self, wide: bool = False) -> pd.DataFrame:
        """The log as a pandas DataFrame (:func:`dataset_frame`): tidy, or one row per sample."""
        return dataset_frame(self.dataset, wide=wide)


def load_run(run_dir: str | Path) -> Run:
    """Read a run directory written by :func:`run` or ``ct-pin run``.

    Raises:
        ConfigError: the directory is not a run directory, or a file in it is unreadable
            (naming the file).
    """
    d = Path(run_dir)
    missing = [f for f in ("summary.json", "config.yaml", "log.npz") if not (d / f).is_file()]
    if missing:
        raise ConfigError(f"not a run directory: missing {', '.join(missing)}", str(d))
    try:
        summary = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"unreadable summary.json: {exc}", str(d / "summary.json")) from None
    scenario = _load_file(d / "config.yaml")
    try:
        with np.load(d / "log.npz") as z:
            log = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"unreadable log.npz: {exc}", str(d / "log.npz")) from None
    if "t" not in log:
        raise ConfigError("not a run log: no array 't'", str(d / "log.npz"))
    return Run(d, summary, scenario, log)


# ---------------------------------------------------------------------------- Dataset, frames
_SUMMARY_ATTRS = (
    "scenario",
    "allocator",
    "controller",
    "thrust_law",
    "n_drones",
    "exit_status",
    "duration_s",
    "final_position_error_m",
)


def _drone_count(log: Mapping[str, np.ndarray], meta: Mapping[str, Any] | None) -> int:
    if meta is not None and isinstance(meta.get("n_drones"), int):
        return int(meta["n_drones"])
    for name, info in LOG_ARRAYS.items():
        if "drone" in info.dims and name in log:
            return int(np.shape(log[name])[info.dims.index("drone")])
    return 0


def _description(log: Mapping[str, np.ndarray], source: str) -> dict[str, Any]:
    """The log's own ``_meta``, or (an older log without one) the code's table."""
    meta: Mapping[str, Any] | None = None
    if "_meta" in log:
        try:
            meta = decode_meta(log["_meta"])
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"unreadable _meta array: {exc}", source) from None
    if meta is None or "arrays" not in meta:
        meta = log_meta(_drone_count(log, meta))
    return dict(meta)


def log_dataset(
    log: Mapping[str, np.ndarray],
    summary: Mapping[str, Any] | None = None,
    source: str = "log",
) -> xr.Dataset:
    """A run's log as an ``xarray.Dataset`` with named dimensions, coordinates and units.

    Dimensions: ``time`` (coordinate: simulated time, s), ``drone`` (1..n), and one component
    dimension per kind of vector: ``axis`` (x y z), ``component`` (fx fy fz tx ty tz, with the
    ``component_unit`` coordinate N / N m), ``euler`` (phi theta psi), ``tilt`` (phi theta),
    ``pose`` (x y z qx qy qz qw), ``fl_input`` (pitch_force roll_force pitch_torque
    roll_torque), ``rotor`` (1..4). Each variable's attributes: ``units``, ``long_name``,
    ``frame``, ``point`` (``docs/log-format.md``). The dataset's attributes: the summary's
    scenario, allocator, controller, n_drones, exit_status, ...

    Args:
        log: the arrays, as :func:`run` returns them or ``log.npz`` holds them.
        summary: the run's summary (its main fields become dataset attributes).
        source: the file named in errors.

    Raises:
        ConfigError: an array's shape does not match its described dimensions.
    """
    import xarray as xr

    meta = _description(log, source)
    described: Mapping[str, Any] = meta["arrays"]
    comp_coords: Mapping[str, Sequence[Any]] = meta.get("coords", {})
    comp_units: Mapping[str, Sequence[str]] = meta.get("component_units", {})
    if "t" not in log:
        raise ConfigError("not a run log: no array 't'", source)
    t = np.asarray(log["t"], dtype=float)
    sizes: dict[str, int] = {"time": len(t), "drone": _drone_count(log, meta)}
    sizes.update({d: len(v) for d, v in comp_coords.items() if d not in ("drone", "time")})
    data_vars: dict[str, Any] = {}
    used: set[str] = set()
    for name, value in log.items():
        if name.startswith("_") or name == "t":
            continue
        a = np.asarray(value)
        info = described.get(name)
        if info is None:  # an array this version does not describe: keep it, dims generic
            dims = ["time" if a.ndim and a.shape[0] == len(t) else f"{name}_dim0"]
            dims += [f"{name}_dim{k}" for k in range(1, a.ndim)]
            info = {"unit": "", "frame": "", "point": "", "description": ""}
        else:
            dims = list(info["dims"])
        if len(dims) != a.ndim or any(
            d in sizes and sizes[d] != s for d, s in zip(dims, a.shape, strict=False)
        ):
            want = ", ".join(f"{d}={sizes.get(d, '?')}" for d in dims)
            raise ConfigError(f"array {name!r} has shape {a.shape}, expected ({want})", source)
        var_attrs = {
            "long_name": info["description"],
            "units": info["unit"],
            "frame": info["frame"],
            "point": info["point"],
        }
        data_vars[name] = (dims, a, {k: v for k, v in var_attrs.items() if v})
        used.update(dims)
    coords: dict[str, Any] = {
        "time": ("time", t, {"units": "s", "long_name": "simulated time"}),
        "drone": (
            "drone",
            np.arange(1, sizes["drone"] + 1),
            {"long_name": "drone number (drone i + 1 of the code's 0-based index i)"},
        ),
    }
    for dim, labels in comp_coords.items():
        if dim in ("drone", "time") or dim not in used:
            continue
        coords[dim] = (dim, np.asarray(labels))
        if dim in comp_units:
            coords[f"{dim}_unit"] = (dim, np.asarray(comp_units[dim]))
    ds_attrs: dict[str, Any] = {
        "title": "ct-pin run log",
        "log_format_version": int(meta.get("version", 0)),
        "source": source,
    }
    for key in _SUMMARY_ATTRS:
        v = (summary or {}).get(key)
        if isinstance(v, str | int | float) and not isinstance(v, bool):
            ds_attrs[key] = v
    return xr.Dataset(data_vars, coords, ds_attrs)


def _label(dim: str, value: Any) -> str:
    """A component's name in a frame: ``x``, ``fx``, ``phi``, ``r1`` (rotor 1)."""
    return f"r{value}" if dim == "rotor" else str(value)


def dataset_frame(ds: xr.Dataset, wide: bool = False) -> pd.DataFrame:
    """A log Dataset (:func:`log_dataset`) as a pandas DataFrame.

    Args:
        ds: the Dataset.
        wide: False (default): tidy, one row per value, with the columns ``time`` (s),
            ``variable``, ``drone`` (1..n, missing for payload quantities), ``component``
            (``x``, ``fx``, ``phi``, ``r1``, ..., empty for scalars), ``value`` (float) and
            ``unit``. True: one row per sample, a ``time`` column and one column per component,
            named ``position_x``, ``ft_meas_d1_fx``, ``thrust_d2_r3``, ``saturated_d1``; the
            units are in ``frame.attrs["units"]`` (by column).

    Variables without a ``time`` dimension (``goal``) are left out; they stay in the Dataset.
    """
    import pandas as pd

    t = np.asarray(ds["time"].values, dtype=float)
    T = len(t)
    if wide:
        cols: dict[str, Any] = {"time": t}
        units: dict[str, str] = {"time": "s"}
        for name, da in ds.data_vars.items():
            if "time" not in da.dims:
                continue
            a = np.asarray(da.transpose("time", ...).values)
            rest = [d for d in da.dims if d != "time"]
            flat = a.reshape(T, -1)
            labels = [""]
            for d in rest:
                vals = [
                    f"d{v}" if d == "drone" else _label(str(d), v) for v in ds[d].values.tolist()
                ]
                labels = [f"{p}_{v}" if p else v for p in labels for v in vals]
            comp_dim = next((d for d in rest if d != "drone"), None)
            for k, lab in enumerate(labels):
                col = f"{name}_{lab}" if lab else str(name)
                cols[col] = flat[:, k]
                unit = str(da.attrs.get("units", ""))
                if comp_dim is not None and f"{comp_dim}_unit" in ds.coords:
                    per = ds[f"{comp_dim}_unit"].values.tolist()
                    unit = per[k % len(per)]
                units[col] = unit
        out = pd.DataFrame(cols)
        out.attrs["units"] = units
        return out
    parts: list[dict[str, Any]] = []
    drones_all = np.asarray(ds["drone"].values)
    for name, da in ds.data_vars.items():
        if "time" not in da.dims:
            continue
        order = ["time", *(["drone"] if "drone" in da.dims else [])]
        comp = [d for d in da.dims if d not in ("time", "drone")]
        a = np.asarray(da.transpose(*order, *comp).values)
        n = len(drones_all) if "drone" in da.dims else 1
        k = int(np.prod([ds.sizes[d] for d in comp])) if comp else 1
        unit = str(da.attrs.get("units", ""))
        labels = [""]
        for d in comp:  # one component dimension for every described array
            vals = [_label(str(d), v) for v in ds[d].values.tolist()]
            labels = [f"{p}_{v}" if p else v for p in labels for v in vals]
        ukey = f"{comp[0]}_unit" if len(comp) == 1 else ""
        per = ds[ukey].values.tolist() if ukey in ds.coords else [unit] * k
        parts.append(
            {
                "time": np.repeat(t, n * k),
                "variable": np.full(T * n * k, str(name), dtype=object),
                "drone": (np.tile(np.repeat(drones_all, k), T) if "drone" in da.dims else None),
                "component": np.tile(np.asarray(labels, dtype=object), T * n),
                "value": a.reshape(-1).astype(float),
                "unit": np.tile(np.asarray(per, dtype=object), T * n),
            }
        )
    if not parts:
        empty = pd.DataFrame(columns=["time", "variable", "drone", "component", "value", "unit"])
        return empty
    size = sum(len(p["time"]) for p in parts)
    drone = np.zeros(size, dtype=np.int64)
    has_drone = np.zeros(size, dtype=bool)
    i = 0
    for p in parts:
        m = len(p["time"])
        if p["drone"] is not None:
            drone[i : i + m] = p["drone"]
            has_drone[i : i + m] = True
        i += m
    return pd.DataFrame(
        {
            "time": np.concatenate([p["time"] for p in parts]),
            "variable": pd.Categorical(np.concatenate([p["variable"] for p in parts])),
            "drone": pd.arrays.IntegerArray(drone, ~has_drone),
            "component": pd.Categorical(np.concatenate([p["component"] for p in parts])),
            "value": np.concatenate([p["value"] for p in parts]),
            "unit": pd.Categorical(np.concatenate([p["unit"] for p in parts])),
        }
    )


def load_sweep_results(path: str | Path, latest: bool = True) -> pd.DataFrame:
    """A sweep's ``results.csv`` as a pandas DataFrame, one row per run.

    Args:
        path: the sweep's output directory (``ct-pin sweep --out``) or its ``results.csv``.
        latest: keep only the latest row of each point (as ``report.md`` counts them); False
            keeps every row (a point rerun after an error appears twice).

    Returns:
        The columns of ``results.csv`` (``docs/sweeps.md``) with their types, the swept
        variables as columns, and the run's whole summary flattened into ``summary.*``
        columns (``summary.contact_wrench_rms_error_last_5s.force_N``, ...).

    Raises:
        ConfigError: no ``results.csv`` there, or it is unreadable (naming the file).
    """
    from ct_pin.experiments.sweep.results import results_frame

    p = Path(path)
    csv_path = p / "results.csv" if p.is_dir() else p
    if not csv_path.is_file():
        raise ConfigError("not a sweep output: no results.csv", str(csv_path))
    return results_frame(csv_path, latest=latest)
