"""``ct-pin sweep``: parameter sweeps and Monte Carlo studies of scenarios, run on Dask.

A sweep file (``docs/sweeps.md``) names a base scenario and the fields to vary: a grid over lists
of values (optionally with linked fields that vary together) and/or random samples drawn from
distributions with a seed. Scenario fields vary by dotted path through
:func:`~ct_pin.config.scenario.replace_field`, so any field the scenario has
(now or later) can be swept.
Geometry lives in the URDF: a ``shape:`` section (the :mod:`ct_pin.model.shapes` YAML format) with
variables ``shape.<key>`` / ``shape.<key>[i]`` generates one URDF per distinct shape into the
sweep's output folder.

Execution: every point becomes one Dask task (:func:`run_point`) on a local cluster (default) or
an existing one (``--scheduler``). Only summaries travel back unless full logs are asked for.
Each finished run is appended as one line to ``results.csv`` (flushed and fsynced), so an
interrupted sweep keeps everything that finished; rerunning the same command resumes: points
are identified by a hash of the base scenario and their variable values, and those already in
the table are not run again. A run that raises becomes a row with status ``error: <message>``.

Outputs in the sweep folder: ``sweep.json`` (manifest: points, sessions), ``results.csv``,
``report.md`` and ``plots/*.png``, ``urdf/`` (generated shapes) and, with logs, ``runs/<id>/``.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import socket
import sys
import tempfile
import time
import uuid
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal
from xml.etree import ElementTree

import numpy as np

from ct_pin.config.scenario import (
    Scenario,
    load_scenario,
    replace_field,
    scenario_from_dict,
    scenario_to_dict,
)
from ct_pin.errors import ConfigError, CtPinError
from ct_pin.io import write_json, write_npz, write_text, write_yaml

SPEC_KEYS: dict[str, str] = {
    "name": "sweep name (default: the file's stem); the default output is runs/sweeps/<name>/",
    "description": "free text, copied into the report",
    "base": "the base scenario YAML, relative to the sweep file",
    "set": "fixed overrides applied to every point: {dotted.field: value}",
    "shape": "a payload shape (urdf_gen YAML format), a path to one, or {from: path, ...}",
    "grid": "{variable: [values] | {linspace: [lo, hi, n]} | {geomspace: [lo, hi, n]} | "
    "{linked group: {variable: [values], ...}}}",
    "random": "{samples: N, seed: S, vars: {variable: {uniform|normal|loguniform|integers|"
    "choice: [...]}}}",
    "success": "{max_final_error_m: 0.05}: what counts as a success",
    "report": "{group_by: [allocator]}: the series compared in the report",
    "logs": "true to bring every run's full log back into runs/<id>/ (default false)",
}
DISTRIBUTIONS: dict[str, str] = {
    "uniform": "[low, high]",
    "loguniform": "[low, high] (both > 0)",
    "normal": "[mean, std]",
    "integers": "[low, high] (both included)",
    "choice": "[value, value, ...]",
}
GENERATORS = ("linspace", "geomspace")
SUMMARY_COLUMNS: tuple[str, ...] = (
    "final_position_error_m",
    "settle_time_s",
    "max_tilt_rad",
    "max_abs_yaw_rad",
    "peak_rotor_thrust_N",
    "saturated_fraction",
    "duration_s",
    "wall_time_s",
)
"""Summary fields copied into their own columns (the whole summary is in ``summary`` too)."""
DEFAULT_MAX_FINAL_ERROR_M = 0.05
SHAPE_ALIASES = {"cg_offset": "cg"}
_VAR_RE = re.compile(
    r"^(?P<path>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)"
    r"(?:\[(?P<index>\d+)\])?$"
)


# ---------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class Variable:
    """One varied quantity.

    Attributes:
        name: its name in the sweep file and its column in the results (``shape.cg[0]``).
        target: ``scenario`` (a scenario field) or ``shape`` (a key of the ``shape:`` section).
        path: the dotted scenario field, or the shape key (aliases resolved: ``cg``).
        index: the element of a vector field to set, or None for the whole value.
    """

    name: str
    target: Literal["scenario", "shape"]
    path: str
    index: int | None = None


@dataclass(frozen=True)
class Axis:
    """One grid dimension: a single variable or a group of linked variables.

    Attributes:
        name: the grid key (a variable name, or the group's label).
        variables: the variables set together along this axis.
        values: one tuple per step, with one value per variable.
    """

    name: str
    variables: tuple[Variable, ...]
    values: tuple[tuple[Any, ...], ...]


@dataclass(frozen=True)
class RandomVar:
    """A variable drawn at random.

    Attributes:
        variable: what is set.
        dist: one of :data:`DISTRIBUTIONS`.
        params: the distribution's parameters as written.
    """

    variable: Variable
    dist: str
    params: tuple[Any, ...]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes:
        name: the sweep's name.
        source: the sweep file (for messages and relative paths).
        description: free text.
        base: the base scenario with the ``set`` overrides applied.
        shape: the base shape (urdf_gen YAML mapping, ``from:`` merged), or None.
        grid: the grid axes, slowest first.
        samples: random samples per grid point (0 without ``random``).
        seed: seed of the random draws.
        random: the random variables.
        max_final_error_m: success threshold on the final position error (m).
        group_by: the report's series (variable names or ``allocator`` / ``controller``).
        logs: bring full logs back.
        raw: the file's content (for the manifest).
    """

    name: str
    source: str
    description: str
    base: Scenario
    shape: dict[str, Any] | None
    grid: tuple[Axis, ...]
    samples: int
    seed: int
    random: tuple[RandomVar, ...]
    max_final_error_m: float = DEFAULT_MAX_FINAL_ERROR_M
    group_by: tuple[str, ...] = ("allocator",)
    logs: bool = False
    raw: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def variables(self) -> list[Variable]:
        """Every varied variable, grid first, in the file's order."""
        out = [v for ax in self.grid for v in ax.variables]
        return out + [r.variable for r in self.random]

    @property
    def columns(self) -> list[str]:
        """The variable columns of the results table (``sample`` when there are draws)."""
        cols = [v.name for v in self.variables]
        return [*cols, "sample"] if self.random else cols

    @property
    def n_points(self) -> int:
        """How many points the sweep has."""
        n = math.prod(len(ax.values) for ax in self.grid)
        return n * max(self.samples, 1) if self.random else n


@dataclass(frozen=True)
class Point:
    """One resolved sweep point.

    Attributes:
        index: position in the sweep (grid order, slowest axis first, samples fastest).
        id: stable identifier (hash of the base scenario, base shape and the values).
        values: column -> value.
        scenario: the scenario to run.
        shape: the point's shape mapping, or None.
        urdf: the point's generated URDF path (shape sweeps), or None.
    """

    index: int
    id: str
    values: dict[str, Any]
    scenario: Scenario
    shape: dict[str, Any] | None = None
    urdf: Path | None = None


def _err(message: str, source: str, fieldname: str | None = None) -> ConfigError:
    return ConfigError(message, source, fieldname)


def _parse_variable(name: Any, source: str, where: str) -> Variable:
    if not isinstance(name, str) or not (m := _VAR_RE.match(name)):
        raise _err(
            "a variable is a dotted scenario field (controller.gains.kp), optionally with an "
            "element index (sensors.force_bias[2]), or shape.<key> (shape.mass, shape.cg[0])",
            source,
            f"{where}.{name}",
        )
    path, index = m.group("path"), m.group("index")
    idx = int(index) if index is not None else None
    if path.startswith("shape."):
        from ct_pin.model.shapes import SHAPE_KEYS

        key = path[len("shape.") :]
        key = SHAPE_ALIASES.get(key, key)
        if key not in SHAPE_KEYS or key == "name":
            valid = ", ".join(k for k in SHAPE_KEYS if k != "name")
            raise _err(f"unknown shape key; valid: {valid}", source, f"{where}.{name}")
        return Variable(name, "shape", key, idx)
    if path == "shape":
        raise _err("vary a shape key: shape.<key>, e.g. shape.mass", source, f"{where}.{name}")
    return Variable(name, "scenario", path, idx)


def _number(v: Any, source: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(f"must be a finite number, got {v!r}", source, where)
    return float(v)


def _clean_float(x: float) -> float:
    """Round away the last-bit noise of ``linspace`` (0.30000000000000004 -> 0.3, 1e-17 -> 0)."""
    return float(f"{round(x, 12):.12g}") + 0.0  # + 0.0 turns -0.0 into 0.0


def _grid_values(value: Any, source: str, where: str) -> list[Any]:
    """The list of values of one grid variable (a list, linspace or geomspace)."""
    if isinstance(value, list):
        if not value:
            raise _err("needs at least one value", source, where)
        return list(value)
    if isinstance(value, Mapping) and len(value) == 1 and next(iter(value)) in GENERATORS:
        gen, args = next(iter(value.items()))
        if not isinstance(args, list) or len(args) != 3:
            raise _err(f"{gen} takes [low, high, count], got {args!r}", source, f"{where}.{gen}")
        lo = _number(args[0], source, f"{where}.{gen}[0]")
        hi = _number(args[1], source, f"{where}.{gen}[1]")
        n = args[2]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _err(f"count must be a positive integer, got {n!r}", source, f"{where}.{gen}[2]")
        if gen == "geomspace":
            if lo <= 0 or hi <= 0:
                raise _err("geomspace needs low and high > 0", source, f"{where}.{gen}")
            arr = np.geomspace(lo, hi, n)
        else:
            arr = np.linspace(lo, hi, n)
        return [_clean_float(float(x)) for x in arr]
    raise _err(
        "must be a list of values, {linspace: [low, high, count]} or {geomspace: [...]}",
        source,
        where,
    )


def _parse_grid(grid: Any, source: str) -> tuple[Axis, ...]:
    if grid is None:
        return ()
    if not isinstance(grid, Mapping):
        raise _err("must be a mapping of variable -> values", source, "grid")
    axes: list[Axis] = []
    for key, value in grid.items():
        where = f"grid.{key}"
        is_group = (
            isinstance(value, Mapping)
            and value
            and not (len(value) == 1 and next(iter(value)) in GENERATORS)
        )
        if is_group:
            assert isinstance(value, Mapping)
            if not isinstance(key, str) or not key:
                raise _err("a linked group needs a name", source, where)
            vars_, lists = [], []
            for vname, vvals in value.items():
                vars_.append(_parse_variable(vname, source, where))
                lists.append(_grid_values(vvals, source, f"{where}.{vname}"))
            lengths = {len(v) for v in lists}
            if len(lengths) != 1:
                raise _err(
                    "the linked variables of a group vary together and need the same number of "
                    f"values, got {[len(v) for v in lists]}",
                    source,
                    where,
                )
            axes.append(Axis(key, tuple(vars_), tuple(zip(*lists, strict=True))))
        else:
            var = _parse_variable(key, source, "grid")
            vals = _grid_values(value, source, where)
            axes.append(Axis(var.name, (var,), tuple((v,) for v in vals)))
    return tuple(axes)


def _parse_random(data: Any, source: str) -> tuple[int, int, tuple[RandomVar, ...]]:
    if data is None:
        return 0, 0, ()
    if not isinstance(data, Mapping):
        raise _err("must be a mapping with samples, seed and vars", source, "random")
    unknown = sorted(set(data) - {"samples", "seed", "vars"})
    if unknown:
        raise _err("unknown key; valid keys: samples, seed, vars", source, f"random.{unknown[0]}")
    samples = data.get("samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise _err(f"must be a positive integer, got {samples!r}", source, "random.samples")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(f"must be a non-negative integer, got {seed!r}", source, "random.seed")
    vs = data.get("vars")
    if not isinstance(vs, Mapping) or not vs:
        raise _err(
            "needs at least one variable: {variable: {uniform: [lo, hi]}}", source, "random.vars"
        )
    out: list[RandomVar] = []
    for name, spec in vs.items():
        where = f"random.vars.{name}"
        var = _parse_variable(name, source, "random.vars")
        if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
            valid = "; ".join(f"{k}: {v}" for k, v in DISTRIBUTIONS.items())
            raise _err(f"must be one distribution: {{{valid}}}", source, where)
        dist, params = next(iter(spec.items()))
        w = f"{where}.{dist}"
        if not isinstance(params, list):
            raise _err(f"takes {DISTRIBUTIONS[dist]}, got {params!r}", source, w)
        if dist == "choice":
            if not params:
                raise _err("needs at least one value", source, w)
        else:
            if len(params) != 2:
                raise _err(f"takes {DISTRIBUTIONS[dist]}, got {params!r}", source, w)
            a, b = (_number(p, source, f"{w}[{i}]") for i, p in enumerate(params))
            if dist == "normal" and b < 0:
                raise _err(f"std must be >= 0, got {b}", source, w)
            if dist in ("uniform", "loguniform", "integers") and a > b:
                raise _err(f"low must not exceed high, got {params}", source, w)
            if dist == "loguniform" and a <= 0:
                raise _err("loguniform needs low > 0", source, w)
            if dist == "integers" and not (float(a).is_integer() and float(b).is_integer()):
                raise _err(f"integers takes integer bounds, got {params}", source, w)
        out.append(RandomVar(var, dist, tuple(params)))
    return samples, seed, tuple(out)


def _load_yaml(path: Path, source: str, fieldname: str | None) -> Any:
    """Read a YAML file; an error is attributed to ``source`` (and ``fieldname``) when given."""
    from ct_pin.io import read_yaml

    if source == str(path):
        return read_yaml(path)
    try:
        return read_yaml(path)
    except ConfigError as exc:
        raise _err(f"{path}: {exc.detail}", source, fieldname) from None


def _parse_shape(data: Any, source: str, base_dir: Path) -> dict[str, Any] | None:
    if data is None:
        return None
    if isinstance(data, str):
        data = {"from": data}
    if not isinstance(data, Mapping):
        raise _err(
            "must be a shape mapping (urdf_gen YAML format) or a path to one", source, "shape"
        )
    shape: dict[str, Any] = {}
    if "from" in data:
        ref = data["from"]
        if not isinstance(ref, str):
            raise _err(f"must be a path to a shape YAML, got {ref!r}", source, "shape.from")
        p = Path(ref) if Path(ref).is_absolute() else base_dir / ref
        loaded = _load_yaml(p, source, "shape.from")
        if not isinstance(loaded, Mapping):
            raise _err("the shape file's top level must be a mapping", str(p))
        shape.update(loaded)
        shape.setdefault("name", p.stem)
    shape.update({k: v for k, v in data.items() if k != "from"})
    from ct_pin.model.shapes import ShapeError, shape_from_dict

    try:
        shape_from_dict(shape, source, default_name="sweep_shape")
    except ShapeError as exc:
        raise _err(exc.detail, source, f"shape.{exc.field}" if exc.field else "shape") from None
    shape.setdefault("name", "sweep_shape")
    return dict(shape)


def sweep_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> SweepSpec:
    """Build and validate a :class:`SweepSpec` from a mapping (a sweep YAML file's content).

    Relative paths (``base``, ``shape``) are resolved against ``source``'s folder (the current
    directory for ``<dict>``).

    Raises:
        ConfigError: naming ``source``, the field and what would be valid. Errors inside the
            base scenario file name that file.
    """
    if not isinstance(data, Mapping):
        raise _err("the top level must be a mapping of keys", source)
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise _err(f"unknown key; valid keys: {', '.join(SPEC_KEYS)}", source, unknown[0])
    base_dir = Path(source).parent if source != "<dict>" else Path.cwd()
    name = data.get("name", Path(source).stem if source != "<dict>" else "sweep")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise _err(
            f"must be a non-empty name of letters, digits, _ . -; got {name!r}", source, "name"
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err("must be text", source, "description")
    base_ref = data.get("base")
    if not isinstance(base_ref, str) or not base_ref:
        raise _err(
            "needs the base scenario file (a path relative to the sweep file)", source, "base"
        )
    base_path = Path(base_ref) if Path(base_ref).is_absolute() else base_dir / base_ref
    if not base_path.is_file():
        raise _err(f"scenario file not found: {base_path}", source, "base")
    base = load_scenario(base_path)
    fixed = data.get("set") or {}
    if not isinstance(fixed, Mapping):
        raise _err("must be a mapping of dotted.field: value", source, "set")
    for key, value in fixed.items():
        var = _parse_variable(key, source, "set")
        if var.target == "shape":
            raise _err("set shape keys in the shape: section", source, f"set.{key}")
        try:
            base = _apply_scenario(base, var, value)
        except ConfigError as exc:
            raise _err(exc.detail, source, f"set.{key}") from None
    shape = _parse_shape(data.get("shape"), source, base_dir)
    grid = _parse_grid(data.get("grid"), source)
    samples, seed, rvars = _parse_random(data.get("random"), source)
    if not grid and not rvars:
        raise _err("nothing to vary: give grid and/or random", source)
    names = [v.name for ax in grid for v in ax.variables] + [r.variable.name for r in rvars]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _err("varied more than once", source, dup[0])
    if "sample" in names:
        raise _err("'sample' is reserved (the random sample index)", source, "sample")
    for n in names:
        if n.startswith("shape.") and shape is None:
            raise _err("a shape variable needs a shape: section (the base shape)", source, n)
    success = data.get("success") or {}
    if not isinstance(success, Mapping) or set(success) - {"max_final_error_m"}:
        raise _err("valid keys: max_final_error_m", source, "success")
    max_err = _number(
        success.get("max_final_error_m", DEFAULT_MAX_FINAL_ERROR_M),
        source,
        "success.max_final_error_m",
    )
    if max_err <= 0:
        raise _err(f"must be > 0, got {max_err}", source, "success.max_final_error_m")
    report = data.get("report") or {}
    if not isinstance(report, Mapping) or set(report) - {"group_by"}:
        raise _err("valid keys: group_by", source, "report")
    gb = report.get("group_by", ["allocator"])
    if isinstance(gb, str):
        gb = [gb]
    if not isinstance(gb, list) or not all(isinstance(g, str) for g in gb):
        raise _err("must be a list of variable names", source, "report.group_by")
    for g in gb:
        if g not in ("allocator", "controller") and g not in names:
            raise _err(
                f"{g!r} is neither allocator, controller nor a swept variable ({', '.join(names)})",
                source,
                "report.group_by",
            )
    logs = data.get("logs", False)
    if not isinstance(logs, bool):
        raise _err("must be true or false", source, "logs")
    return SweepSpec(
        name=name,
        source=source,
        description=description,
        base=base,
        shape=shape,
        grid=grid,
        samples=samples,
        seed=seed,
        random=rvars,
        max_final_error_m=max_err,
        group_by=tuple(gb),
        logs=logs,
        raw=json.loads(json.dumps(dict(data), default=str)),
    )


def load_sweep(path: str | Path) -> SweepSpec:
    """Load and validate a sweep YAML file.

    Raises:
        ConfigError: missing file, YAML syntax (with its line), or invalid content.
    """
    p = Path(path)
    data = _load_yaml(p, str(p), None)
    return sweep_from_dict(data if data is not None else {}, str(p))


# ---------------------------------------------------------------------------- points
def _canon(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_plain)


def _plain(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not serialisable: {obj!r}")


def _sha(data: bytes | str) -> str:
    return hashlib.sha256(data.encode() if isinstance(data, str) else data).hexdigest()


def _file_sha(path: Path) -> str:
    try:
        return _sha(path.read_bytes())
    except OSError:
        return "missing"


def _diff(d: Any, default: Any) -> Any:
    """The part of the plain mapping ``d`` that differs from ``default``."""
    if isinstance(d, dict) and isinstance(default, dict):
        out = {}
        for k, v in d.items():
            if k not in default:
                out[k] = v
            elif v != default[k]:
                out[k] = _diff(v, default[k])
        return out
    return d


def scenario_identity(sc: Scenario, with_urdf: bool = True) -> dict[str, Any]:
    """The scenario as its differences from the code defaults, files replaced by content hashes.

    Stable across checkouts (no absolute paths) and across new fields with defaults.

    Args:
        sc: the scenario.
        with_urdf: include the URDF's content hash (False when a shape replaces it).
    """
    d = scenario_to_dict(sc)
    default = scenario_to_dict(Scenario())
    d.pop("urdf", None)
    default.pop("urdf", None)
    d.pop("name", None)  # the name labels runs; it does not change them
    default.pop("name", None)
    out: dict[str, Any] = _diff(d, default)
    if with_urdf:
        out["urdf_sha256"] = _file_sha(sc.urdf_path)
    rules = sc.controller.fuzzy.rules
    if rules != "paper":
        out["rules_sha256"] = _file_sha(_rules_path(sc))
    return out


def _rules_path(sc: Scenario) -> Path:
    p = Path(sc.controller.fuzzy.rules)
    if not p.is_absolute() and sc.source:
        p = Path(sc.source).parent / p
    return p


def _get_path(d: Mapping[str, Any], dotted: str) -> Any:
    node: Any = d
    for k in dotted.split("."):
        if not isinstance(node, Mapping) or k not in node:
            raise ConfigError("no such field", None, dotted)
        node = node[k]
    return node


def _with_index(current: Any, index: int, value: Any, name: str) -> list[Any]:
    if not isinstance(current, list | tuple):
        raise ConfigError(f"is not a vector (value {current!r}); drop the [{index}]", None, name)
    if index >= len(current):
        raise ConfigError(f"index out of range: the field has {len(current)} elements", None, name)
    new = list(current)
    new[index] = value
    return new


def _apply_scenario(sc: Scenario, var: Variable, value: Any) -> Scenario:
    if var.index is not None:
        current = _get_path(scenario_to_dict(sc), var.path)
        value = _with_index(current, var.index, value, var.name)
    return replace_field(sc, var.path, value)


def _apply_shape(shape: dict[str, Any], var: Variable, value: Any) -> None:
    if var.index is not None:
        current = shape.get(var.path, [0.0, 0.0, 0.0] if var.path == "cg" else None)
        if current is None:
            raise ConfigError(
                f"the base shape has no {var.path} to index; give it in shape:", None, var.name
            )
        value = _with_index(current, var.index, value, var.name)
    shape[var.path] = value


def _draws(rv: RandomVar, seed: int, samples: int) -> list[Any]:
    """The ``samples`` draws of one random variable.

    Each variable has its own stream, seeded by the sweep seed and its name: adding a variable
    does not change the others' draws.
    """
    rng = np.random.default_rng([seed, zlib.crc32(rv.variable.name.encode())])
    p = rv.params
    if rv.dist == "uniform":
        return [float(x) for x in rng.uniform(p[0], p[1], samples)]
    if rv.dist == "loguniform":
        return [float(x) for x in np.exp(rng.uniform(math.log(p[0]), math.log(p[1]), samples))]
    if rv.dist == "normal":
        return [float(x) for x in rng.normal(p[0], p[1], samples)]
    if rv.dist == "integers":
        return [int(x) for x in rng.integers(int(p[0]), int(p[1]), samples, endpoint=True)]
    idx = rng.integers(0, len(p), samples)
    return [copy.deepcopy(p[int(i)]) for i in idx]


def _iter_values(
    spec: SweepSpec,
) -> Iterator[tuple[dict[str, Any], list[tuple[Variable, Any, str]]]]:
    """Each point's column values and (variable, value, field-for-messages) assignments."""
    draws = {rv.variable.name: _draws(rv, spec.seed, spec.samples) for rv in spec.random}
    for combo in itertools.product(*(ax.values for ax in spec.grid)):
        base_assign: list[tuple[Variable, Any, str]] = []
        for ax, step in zip(spec.grid, combo, strict=True):
            for var, val in zip(ax.variables, step, strict=True):
                where = f"grid.{ax.name}" + (f".{var.name}" if ax.name != var.name else "")
                base_assign.append((var, val, where))
        for k in range(spec.samples if spec.random else 1):
            assign = list(base_assign)
            for rv in spec.random:
                assign.append(
                    (rv.variable, draws[rv.variable.name][k], f"random.vars.{rv.variable.name}")
                )
            values = {var.name: val for var, val, _ in assign}
            if spec.random:
                values["sample"] = k
            yield values, assign


def _shape_urdf_path(shape: Mapping[str, Any], urdf_dir: Path) -> Path:
    return urdf_dir / f"{shape['name']}-{_sha(_canon(shape))[:12]}.urdf"


def expand(spec: SweepSpec, out_dir: str | Path, write_urdfs: bool = True) -> list[Point]:
    """Resolve every point of a sweep (deterministic: the same spec gives the same points).

    Args:
        spec: the sweep.
        out_dir: the sweep's output folder; generated URDFs go to ``out_dir/urdf/``.
        write_urdfs: generate the URDFs of shape points (skipped when the file exists).

    Returns:
        The points in sweep order.

    Raises:
        ConfigError: a value a field does not accept, naming the sweep file and the variable.
    """
    from ct_pin.model.shapes import ShapeError, shape_from_dict, write_shape

    urdf_dir = Path(out_dir) / "urdf"
    base_identity = scenario_identity(spec.base, with_urdf=spec.shape is None)
    points: list[Point] = []
    seen: dict[str, int] = {}
    for index, (values, assign) in enumerate(_iter_values(spec)):
        sc = spec.base
        shape = copy.deepcopy(spec.shape) if spec.shape is not None else None
        urdf: Path | None = None
        for var, val, where in assign:
            if var.target != "shape":
                continue
            assert shape is not None
            try:
                _apply_shape(shape, var, val)
            except ConfigError as exc:
                raise _err(exc.detail, spec.source, where) from None
        if shape is not None:
            try:
                shape_spec = shape_from_dict(shape, spec.source)
            except ShapeError as exc:
                raise _err(
                    f"{exc.detail} (point {_canon(values)})", spec.source, f"shape.{exc.field}"
                ) from None
            urdf = _shape_urdf_path(shape, urdf_dir)
            if write_urdfs and not urdf.is_file():
                write_shape(shape_spec, urdf)
            sc = replace_field(sc, "urdf", str(urdf.resolve()))
        for var, val, where in assign:
            if var.target != "scenario":
                continue
            try:
                sc = _apply_scenario(sc, var, val)
            except ConfigError as exc:
                msg = exc.detail if repr(val) in exc.detail else f"{exc.detail} (value {val!r})"
                raise _err(msg, spec.source, where) from None
        sc = _named(sc, spec.name, index)
        pid = _sha(_canon({"base": base_identity, "shape": spec.shape, "values": values}))[:16]
        if pid in seen:
            raise _err(
                f"points {seen[pid]} and {index} are the same ({_canon(values)}): a value is "
                "listed twice",
                spec.source,
                "grid",
            )
        seen[pid] = index
        points.append(Point(index, pid, values, sc, shape, urdf))
    return points


def _named(sc: Scenario, name: str, index: int) -> Scenario:
    return replace_field(sc, "name", f"{name}-{index:05d}")


# ---------------------------------------------------------------------------- worker side
def _bundle(sc: Scenario, cache: dict[str, Any]) -> dict[str, Any]:
    """The files a run needs: the URDF, its relative meshes and a rules file.

    Sent with each task so that workers which do not share this filesystem can run it; cached
    per path in ``cache``.
    """
    out: dict[str, Any] = {}
    upath = sc.urdf_path.resolve()
    key = str(upath)
    if key not in cache:
        data = upath.read_bytes() if upath.is_file() else b""
        meshes: dict[str, bytes] = {}
        if data:
            with contextlib.suppress(ElementTree.ParseError):
                for el in ElementTree.fromstring(data).iter("mesh"):
                    fn = el.get("filename", "")
                    if fn and "://" not in fn and not Path(fn).is_absolute():
                        mp = upath.parent / fn
                        if mp.is_file() and ".." not in Path(fn).parts:
                            meshes[fn] = mp.read_bytes()
        cache[key] = {"path": key, "sha256": _sha(data), "data": data, "meshes": meshes}
    out["urdf"] = cache[key]
    if sc.controller.fuzzy.rules != "paper":
        rp = _rules_path(sc).resolve()
        rkey = str(rp)
        if rkey not in cache:
            data = rp.read_bytes() if rp.is_file() else b""
            cache[rkey] = {"path": rkey, "sha256": _sha(data), "data": data, "meshes": {}}
        out["rules"] = cache[rkey]
    return out


def make_task(
    point: Point, logs: bool = False, cache: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The Dask task of a point: plain data that :func:`run_point` runs anywhere.

    Args:
        point: the point.
        logs: ask for the full log back.
        cache: file bundles already read (shared across the tasks of a sweep).
    """
    return {
        "id": point.id,
        "scenario": scenario_to_dict(point.scenario),
        "source": point.scenario.source,
        "files": _bundle(point.scenario, {} if cache is None else cache),
        "logs": logs,
    }


def _local_file(entry: Mapping[str, Any]) -> str:
    """Where a bundled file is on this worker: its own path if identical, else a local copy."""
    p = Path(entry["path"])
    if not entry["data"] or (p.is_file() and _file_sha(p) == entry["sha256"]):
        return str(p)
    root = Path(tempfile.gettempdir()) / "ct-pin-sweep-files" / entry["sha256"][:16]
    target = root / p.name
    if not target.is_file():
        for rel, blob in entry["meshes"].items():
            mp = root / rel
            mp.parent.mkdir(parents=True, exist_ok=True)
            _write_bytes(mp, blob)
        _write_bytes(target, entry["data"])
    return str(target)


def _write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def task_scenario(task: Mapping[str, Any]) -> Scenario:
    """The scenario of a task, with its files found or materialised locally."""
    d = copy.deepcopy(task["scenario"])
    files = task.get("files", {})
    if "urdf" in files:
        d["urdf"] = _local_file(files["urdf"])
    if "rules" in files:
        d["controller"]["fuzzy"]["rules"] = _local_file(files["rules"])
    return scenario_from_dict(d, task.get("source", "<sweep>"))


def run_point(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep point (the Dask task). Never raises for a failing run.

    Args:
        task: ``id``, ``scenario`` (plain mapping), ``source``, ``files`` (see :func:`_bundle`)
            and ``logs`` (return the full log too).

    Returns:
        ``id``, ``worker`` and either ``summary`` (plus ``log`` when asked) or ``error``.
    """
    from ct_pin.sim.run import run

    out: dict[str, Any] = {"id": task["id"], "worker": _worker_name()}
    try:
        sc = task_scenario(task)
        res = run(sc, out_dir=None, progress=False)
    except Exception as exc:  # every failure becomes a row, never a lost sweep
        out["error"] = f"{type(exc).__name__}: {exc}"
        return out
    out["summary"] = res.summary
    if task.get("logs"):
        out["log"] = res.log
    return out


def warm_up(task: Mapping[str, Any]) -> float:
    """Build the per-process caches (FL surface, numba kernels) with a 10 ms run of a point.

    Returns:
        The wall time it took (s); errors are ignored (the real run reports them).
    """
    from ct_pin.sim.run import run

    t0 = time.perf_counter()
    with contextlib.suppress(Exception):
        sc = task_scenario(task)
        run(replace_field(sc, "duration", 10.0 / sc.rates.control_hz), out_dir=None)
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------- results table
def table_columns(spec: SweepSpec) -> list[str]:
    """The header of ``results.csv``."""
    return [
        "id",
        "index",
        "status",
        "success",
        *spec.columns,
        *SUMMARY_COLUMNS,
        "worker",
        "session",
        "finished_at",
        "summary",
    ]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, str):
        return " ".join(v.splitlines())
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, int):
        return str(v)
    return _canon(v)


def is_success(status: str, final_error: float | None, max_final_error_m: float) -> bool:
    """The success definition: the run completed and ended within the threshold of the goal."""
    return status == "completed" and final_error is not None and final_error < max_final_error_m


class ResultsTable:
    """``results.csv``: one line per finished run, appended atomically line by line.

    Every line is written with one ``write`` call and flushed and fsynced before the next run is
    recorded, so an interruption loses at most the line being written; a partial last line
    (no newline) is cut off when the table is opened again.

    Args:
        path: the CSV file.
        columns: the header; an existing file must have the same one.
    """

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = path
        self.columns = columns
        self._fh: io.TextIOWrapper | None = None
        if path.exists():
            data = path.read_bytes()
            if data and not data.endswith(b"\n"):
                cut = data.rfind(b"\n") + 1
                with open(path, "r+b") as fh:
                    fh.truncate(cut)
            with open(path, newline="") as fh:
                header = next(csv.reader(fh), None)
            if header is not None and header != columns:
                raise CtPinError(
                    f"{path}: its columns belong to another sweep ({', '.join(header[4:8])}, ...); "
                    "use another --out"
                )
            if header is None:
                path.unlink()
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            self._write_line(columns, fresh=True)

    def _write_line(self, values: Sequence[str], fresh: bool = False) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        if self._fh is None:
            self._fh = open(self.path, "w" if fresh else "a", newline="")
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row (missing columns are empty)."""
        self._write_line([_cell(row.get(c)) for c in self.columns])

    def close(self) -> None:
        """Close the file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None


_FLOAT_COLS = set(SUMMARY_COLUMNS)


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Read ``results.csv`` back with types (numbers, booleans, the summary as a mapping).

    A partial last line (an interrupted write) is ignored.
    """
    p = Path(path)
    if not p.is_file():
        return []
    text = p.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = []
    for r in csv.DictReader(io.StringIO(text)):
        row: dict[str, Any] = {}
        for k, v in r.items():
            if k is None:
                continue
            if k in _FLOAT_COLS:
                row[k] = float(v) if v else None
            elif k in ("index", "session"):
                row[k] = int(v) if v else None
            elif k == "success":
                row[k] = v == "true"
            elif k == "summary":
                row[k] = json.loads(v) if v else None
            elif k in ("id", "status", "worker", "finished_at"):
                row[k] = v
            else:
                try:
                    row[k] = json.loads(v)
                except ValueError:
                    row[k] = v
        rows.append(row)
    return rows


def _row(
    point: Point,
    out: Mapping[str, Any],
    spec: SweepSpec,
    session: int,
) -> dict[str, Any]:
    row: dict[str, Any] = {"id": point.id, "index": point.index, **point.values}
    if "error" in out:
        row["status"] = f"error: {out['error']}"
        row["success"] = False
    else:
        s = out["summary"]
        row["status"] = s["exit_status"]
        for c in SUMMARY_COLUMNS:
            row[c] = s.get(c)
        row["success"] = is_success(
            s["exit_status"], s.get("final_position_error_m"), spec.max_final_error_m
        )
        row["summary"] = s
    row["worker"] = out.get("worker", "")
    row["session"] = session
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    return row


# ---------------------------------------------------------------------------- running
@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    """One sweep process per output folder at a time."""
    out.mkdir(parents=True, exist_ok=True)
    fh = open(out / ".lock", "w")
    try:
        try:
            import fcntl

            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # pragma: no cover - not POSIX
            pass
        except OSError:
            raise CtPinError(f"{out}: another sweep is writing into this folder") from None
        yield
    finally:
        fh.close()


def default_out_dir(spec: SweepSpec, root: str | Path = "runs/sweeps") -> Path:
    """``runs/sweeps/<name>/``: fixed, so that rerunning the same command resumes."""
    return Path(root) / spec.name


def _git_head() -> str | None:
    import subprocess

    try:
        r = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None


def _manifest(spec: SweepSpec, points: list[Point], old: dict[str, Any] | None) -> dict[str, Any]:
    return {
        "name": spec.name,
        "spec": str(Path(spec.source).resolve()) if spec.source != "<dict>" else spec.source,
        "spec_content": spec.raw,
        "base_scenario": str(Path(spec.base.source).resolve()) if spec.base.source else "",
        "n_points": len(points),
        "columns": spec.columns,
        "success": (
            f"exit_status == completed and final_position_error_m < {spec.max_final_error_m} m"
        ),
        "created": (old or {}).get("created", time.strftime("%Y-%m-%dT%H:%M:%S")),
        "sessions": list((old or {}).get("sessions", [])),
        "points": [{"index": p.index, "id": p.id, "values": p.values} for p in points],
    }


def _read_manifest(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _write_log_dir(run_dir: Path, sc: Scenario, out: Mapping[str, Any]) -> None:
    write_yaml(run_dir / "config.yaml", scenario_to_dict(sc))
    if "log" in out:
        write_npz(run_dir / "log.npz", out["log"])
    if "summary" in out:
        write_json(run_dir / "summary.json", out["summary"])


def _start_client(workers: int | None, scheduler: str | None) -> tuple[Any, Any, str]:
    """A Dask client: on ``scheduler``, or on a new local cluster of ``workers`` processes."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - a dependency
        raise CtPinError(f"ct-pin sweep needs dask.distributed: {exc}") from None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise CtPinError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=120)
        except TimeoutError:
            client.close()
            raise CtPinError(
                f"no Dask worker joined the scheduler at {scheduler} in 120 s"
            ) from None
        return client, None, f"scheduler {scheduler}"
    n = workers or available_cores()
    import logging

    import dask

    # The workers' background wake-ups (statistical profiler every 10 ms, monitors every
    # 0.5 s) take the GIL from the simulation thread: ~10 % per run, measured. Without a
    # dashboard nobody reads them. The nanny hands this config to the worker processes.
    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # no dashboard; the scheduler's small HTTP server (health, metrics) on a free port
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        )
    client = Client(cluster)
    # Ctrl-C reaches the whole process group: let the client stop the workers cleanly instead.
    with contextlib.suppress(Exception):
        client.run(_ignore_sigint)
    return client, cluster, f"local cluster of {n} workers"


def _ignore_sigint() -> None:
    """Run on local workers: leave SIGINT (Ctrl-C) to the client that owns them."""
    import signal

    with contextlib.suppress(ValueError):  # not the main thread: nothing to do
        signal.signal(signal.SIGINT, signal.SIG_IGN)


LOCAL_WORKER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "5s",
}
"""Dask settings of the local cluster's workers (see :func:`_start_client`)."""


def available_cores() -> int:
    """The CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _close(client: Any, cluster: Any) -> None:
    with contextlib.suppress(Exception):
        client.close(timeout=10)
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close(timeout=20)


def _total_threads(client: Any) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # the scheduler went away: the next result will say so
        return 1


def run_sweep(
    path_or_spec: str | Path | SweepSpec,
    out_dir: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    logs: bool | None = None,
    max_runs: int | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    warm: bool = True,
    report: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Run (or resume) a sweep and write its table, manifest and report.

    Args:
        path_or_spec: a sweep YAML file or a loaded :class:`SweepSpec`.
        out_dir: the output folder (default ``runs/sweeps/<name>/``); an existing one resumes.
        workers: local cluster size (default: the cores available); ignored with ``scheduler``.
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``).
        logs: bring full logs back into ``runs/<id>/`` (default: the sweep file's ``logs``).
        max_runs: run at most this many of the remaining points in this session.
        retry_errors: run again the points whose row is an error.
        progress: show a progress bar.
        warm: build every worker's caches (FL surface, numba) before submitting.
        report: write ``report.md`` and the plots at the end.
        on_result: called with each new row as it is recorded (tests, live monitoring). An
            exception from it stops the sweep like Ctrl-C (and is raised again).

    Returns:
        The results table path (``results.csv``).

    Raises:
        ConfigError: an invalid sweep file.
        CtPinError: the output folder belongs to another sweep or is in use, no scheduler.
        KeyboardInterrupt: after cancelling the pending runs, closing the cluster and keeping
            every finished row.
    """
    spec = path_or_spec if isinstance(path_or_spec, SweepSpec) else load_sweep(path_or_spec)
    out = Path(out_dir) if out_dir is not None else default_out_dir(spec)
    want_logs = spec.logs if logs is None else logs
    with _lock(out):
        points = expand(spec, out)
        table_path = out / "results.csv"
        table = ResultsTable(table_path, table_columns(spec))
        previous = read_results(table_path)
        last: dict[str, dict[str, Any]] = {}
        for r in previous:
            last[r["id"]] = r
        done = {
            pid
            for pid, r in last.items()
            if not (retry_errors and str(r.get("status", "")).startswith("error"))
        }
        todo = [p for p in points if p.id not in done]
        if max_runs is not None:
            todo = todo[: max(0, max_runs)]
        manifest_path = out / "sweep.json"
        manifest = _manifest(spec, points, _read_manifest(manifest_path))
        session = len(manifest["sessions"]) + 1
        sess: dict[str, Any] = {
            "session": session,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "code": _git_head(),
            "to_run": len(todo),
            "ran": 0,
            "errors": 0,
            "status": "running",
        }
        manifest["sessions"].append(sess)
        write_json(manifest_path, manifest)
        n_done = sum(1 for p in points if p.id in done)
        try:
            if todo:
                _execute(
                    spec,
                    todo,
                    out,
                    table,
                    session,
                    sess,
                    workers,
                    scheduler,
                    want_logs,
                    progress,
                    warm,
                    n_done,
                    len(points),
                    on_result,
                )
            sess["status"] = "completed"
        except BaseException:
            sess["status"] = "interrupted"
            raise
        finally:
            table.close()
            sess["ended"] = time.strftime("%Y-%m-%dT%H:%M:%S")
            write_json(manifest_path, manifest)
            if report:
                try:
                    write_report(spec, out, points)
                except Exception as exc:  # a report failure must not lose the sweep
                    print(f"warning: sweep report failed: {exc}", file=sys.stderr)
    return table_path


def _execute(
    spec: SweepSpec,
    todo: list[Point],
    out: Path,
    table: ResultsTable,
    session: int,
    sess: dict[str, Any],
    workers: int | None,
    scheduler: str | None,
    logs: bool,
    progress: bool,
    warm: bool,
    n_done: int,
    n_total: int,
    on_result: Callable[[dict[str, Any]], None] | None,
) -> None:
    """Submit ``todo`` in a bounded window, record results as they finish."""
    from distributed import as_completed
    from tqdm import tqdm

    cache: dict[str, Any] = {}

    def task(p: Point) -> dict[str, Any]:
        return make_task(p, logs, cache)

    t_start = time.perf_counter()
    client, cluster, where = _start_client(workers, scheduler)
    sess["backend"] = where
    token = uuid.uuid4().hex[:8]
    futures: dict[str, tuple[Any, Point]] = {}
    bar = None
    try:
        sess["startup_s"] = round(time.perf_counter() - t_start, 3)
        if warm:
            t0 = time.perf_counter()
            first = task(todo[0])
            client.gather(
                [
                    client.submit(
                        warm_up,
                        first,
                        workers=[addr],
                        allow_other_workers=False,
                        pure=False,
                        key=f"ct-pin-warm-up-{k}-{token}",
                    )
                    for k, addr in enumerate(client.nthreads())
                ]
            )
            sess["warm_up_s"] = round(time.perf_counter() - t0, 3)
        t_submit = time.perf_counter()
        queue = iter(todo)
        ac = as_completed()

        def submit_next() -> bool:
            p = next(queue, None)
            if p is None:
                return False
            f = client.submit(run_point, task(p), key=f"ct-pin-{p.id}-{token}", pure=False)
            futures[f.key] = (f, p)
            ac.add(f)
            return True

        def window() -> int:
            return max(4, 2 * _total_threads(client))

        w = window()
        while len(futures) < w and submit_next():
            pass
        bar = tqdm(
            total=n_total,
            initial=n_done,
            desc=f"sweep {spec.name}",
            unit="run",
            disable=not progress,
            mininterval=0.5,
            dynamic_ncols=True,
        )
        ok = 0
        for fut in ac:
            f, p = futures.pop(fut.key)
            try:
                res = f.result()
            except Exception as exc:  # a worker died, the task was lost, ...
                res = {"id": p.id, "error": f"{type(exc).__name__}: {exc}"}
            row = _row(p, res, spec, session)
            table.append(row)
            if logs:
                _write_log_dir(out / "runs" / p.id, p.scenario, res)
            sess["ran"] += 1
            if "error" in res:
                sess["errors"] += 1
            ok += bool(row["success"])
            bar.update(1)
            bar.set_postfix(ok=ok, errors=sess["errors"], refresh=False)
            elapsed = time.perf_counter() - t_submit
            sess["sweep_s"] = round(elapsed, 3)
            sess["runs_per_minute"] = round(60.0 * sess["ran"] / elapsed, 2) if elapsed else None
            if on_result is not None:
                on_result(row)
            w = window()
            while len(futures) < w and submit_next():
                pass
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        if bar is not None:
            bar.close()
        _close(client, cluster)


# ---------------------------------------------------------------------------- report
def _group_of(row: Mapping[str, Any], point: Point, group_by: Sequence[str]) -> str:
    parts: list[str] = []
    for g in group_by:
        if g == "allocator":
            parts.append(point.scenario.allocator.type)
        elif g == "controller":
            parts.append(point.scenario.controller.type)
        else:
            parts.append(_label(point.values.get(g)))
    return " / ".join(parts)


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, str):
        return v
    return _canon(v)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


@dataclass
class _Axis:
    """A report axis: a grid axis or a random variable, with the column that labels it."""

    name: str
    column: str
    values: list[Any]
    numeric: bool
    binned: bool
    edges: np.ndarray | None = None
    members: tuple[str, ...] = ()
    grid: bool = True

    def value(self, values: Mapping[str, Any]) -> Any:
        """A point's value on this axis (a list for a linked group)."""
        if len(self.members) > 1:
            return [values[c] for c in self.members]
        return values[self.column]

    def key_of(self, values: Mapping[str, Any]) -> Any:
        """The table row / map cell a point falls in."""
        v = self.value(values)
        if not self.binned:
            return _canon(v)
        assert self.edges is not None
        i = int(np.clip(np.searchsorted(self.edges, v, side="right") - 1, 0, len(self.edges) - 2))
        return i

    def keys(self) -> list[Any]:
        if self.binned:
            assert self.edges is not None
            return list(range(len(self.edges) - 1))
        return sorted({_canon(v) for v in self.values}, key=self._order)

    def _first(self, k: str) -> Any:
        v = json.loads(k)
        return v[0] if len(self.members) > 1 else v

    def _order(self, k: str) -> Any:
        v = self._first(k)
        return (0, v, k) if _is_num(v) else (1, 0, k)

    def label(self, k: Any) -> str:
        if self.binned:
            assert self.edges is not None
            return f"[{self.edges[k]:.4g}, {self.edges[k + 1]:.4g})"
        v = json.loads(k)
        return ", ".join(_label(x) for x in v) if len(self.members) > 1 else _label(v)

    def coord(self, k: Any) -> float:
        if self.binned:
            assert self.edges is not None
            return float(0.5 * (self.edges[k] + self.edges[k + 1]))
        return float(self._first(k))


def _report_axes(spec: SweepSpec, points: list[Point]) -> list[_Axis]:
    alias = {"allocator": "allocator.type", "controller": "controller.type"}
    skip = set(spec.group_by) | {alias[g] for g in spec.group_by if g in alias}
    axes: list[_Axis] = []
    grid_names = {ax.name for ax in spec.grid}
    cols: list[tuple[str, tuple[str, ...]]] = [
        (ax.name, tuple(v.name for v in ax.variables)) for ax in spec.grid
    ]
    cols += [(r.variable.name, (r.variable.name,)) for r in spec.random]
    for name, members in cols:
        col = members[0]
        if col in skip or name in skip or col == "seed":  # seeds are replicates, not an axis
            continue
        firsts = [p.values[col] for p in points]
        vals = [[p.values[c] for c in members] if len(members) > 1 else p.values[col]
                for p in points]  # fmt: skip
        distinct = {_canon(v) for v in vals}
        if len(distinct) < 2:
            continue
        numeric = all(_is_num(v) for v in firsts)
        binned = numeric and len(members) == 1 and len(distinct) > 12
        edges = None
        if binned:
            lo, hi = float(min(firsts)), float(max(firsts))
            edges = np.linspace(lo, hi, 6)
            edges[-1] = np.nextafter(hi, np.inf)
        elif len(distinct) > 12:
            continue
        label = name if name == col else f"{name} ({', '.join(members)})"
        axes.append(
            _Axis(label, col, vals, numeric, binned, edges, members, grid=name in grid_names)
        )
    return axes


def _stats(rows: Sequence[Mapping[str, Any]], max_err: float) -> dict[str, Any]:
    n = len(rows)
    succ = [r for r in rows if is_success(r["status"], r.get("final_position_error_m"), max_err)]
    settle = np.array([r["settle_time_s"] for r in succ if r.get("settle_time_s") is not None])
    errors = sum(1 for r in rows if str(r["status"]).startswith("error"))
    diverged = sum(1 for r in rows if str(r["status"]).startswith("diverged"))
    return {
        "n": n,
        "success": len(succ),
        "rate": len(succ) / n if n else float("nan"),
        "settle_median": float(np.median(settle)) if settle.size else None,
        "settle_p90": float(np.percentile(settle, 90)) if settle.size else None,
        "errors": errors,
        "diverged": diverged,
    }


def _fmt_s(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def write_report(spec: SweepSpec, out_dir: str | Path, points: list[Point] | None = None) -> Path:
    """Write ``report.md`` and ``plots/*.png`` from ``results.csv`` (the latest row per point).

    Returns:
        The report path.
    """
    out = Path(out_dir)
    pts = points if points is not None else expand(spec, out, write_urdfs=False)
    by_id = {p.id: p for p in pts}
    latest: dict[str, dict[str, Any]] = {}
    for r in read_results(out / "results.csv"):
        if r["id"] in by_id:
            latest[r["id"]] = r
    rows = [latest[p.id] for p in pts if p.id in latest]
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_group_of(r, by_id[r["id"]], spec.group_by), []).append(r)
    gnames = list(groups)
    me = spec.max_final_error_m
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        *([spec.description.strip(), ""] if spec.description.strip() else []),
        f"Base scenario: `{spec.base.source}`. Points: {len(pts)}, finished: {len(rows)}"
        + (
            f" ({len(pts) - len(rows)} still to run: rerun the sweep to resume)."
            if len(rows) < len(pts)
            else "."
        ),
        "",
        f"**Success** = the run completed (no divergence, no error) and its final position error "
        f"is below {me * 100:.3g} cm. Settle time: last time the error exceeded 5 cm, over the "
        "successful runs.",
        "",
        f"## Per {' / '.join(spec.group_by)}",
        "",
        "| group | runs | successes | rate | settle median [s] | settle p90 [s] | diverged "
        "| errors |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for g in gnames:
        s = _stats(groups[g], me)
        lines.append(
            f"| `{g}` | {s['n']} | {s['success']} | {s['rate']:.0%} | {_fmt_s(s['settle_median'])}"
            f" | {_fmt_s(s['settle_p90'])} | {s['diverged']} | {s['errors']} |"
        )
    lines.append("")
    axes = _report_axes(spec, pts)
    for ax in axes:
        lines += [
            f"## Against `{ax.name}`" + (" (binned)" if ax.binned else ""),
            "",
            "| value | "
            + " | ".join(f"`{g}` success | `{g}` settle med / p90 [s]" for g in gnames)
            + " |",
            "|---" * (1 + 2 * len(gnames)) + "|",
        ]
        for k in ax.keys():
            cells = []
            for g in gnames:
                sub = [r for r in groups[g] if ax.key_of(by_id[r["id"]].values) == k]
                s = _stats(sub, me)
                cells.append(f"{s['success']}/{s['n']}" if s["n"] else "-")
                cells.append(f"{_fmt_s(s['settle_median'])} / {_fmt_s(s['settle_p90'])}")
            lines.append(f"| {ax.label(k)} | " + " | ".join(cells) + " |")
        lines.append("")
    errs: dict[str, int] = {}
    for r in rows:
        if str(r["status"]).startswith("error"):
            errs[r["status"]] = errs.get(r["status"], 0) + 1
    if errs:
        lines += ["## Failed runs", ""]
        lines += [f"- {n} x `{msg}`" for msg, n in sorted(errs.items(), key=lambda kv: -kv[1])]
        lines.append("")
    plots = _plots(spec, out, pts, by_id, groups, axes)
    if plots:
        lines += ["## Plots", ""] + [f"![{p.stem}](plots/{p.name})" for p in plots] + [""]
    report = out / "report.md"
    write_text(report, "\n".join(lines))
    return report


def _plots(
    spec: SweepSpec,
    out: Path,
    pts: list[Point],
    by_id: dict[str, Point],
    groups: dict[str, list[dict[str, Any]]],
    axes: list[_Axis],
) -> list[Path]:
    if not groups:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pdir = out / "plots"
    pdir.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    me = spec.max_final_error_m
    for ax in axes:
        if not ax.numeric:
            continue
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
        for g, rows in groups.items():
            xs, rate, med = [], [], []
            for k in ax.keys():
                sub = [r for r in rows if ax.key_of(by_id[r["id"]].values) == k]
                if not sub:
                    continue
                s = _stats(sub, me)
                xs.append(ax.coord(k))
                rate.append(s["rate"])
                med.append(np.nan if s["settle_median"] is None else s["settle_median"])
            a1.plot(xs, rate, "o-", label=g)
            a2.plot(xs, med, "o-", label=g)
        a1.set_ylabel("success rate")
        a1.set_ylim(-0.05, 1.05)
        a2.set_ylabel("settle time, median of successes [s]")
        for a in (a1, a2):
            a.set_xlabel(ax.name)
            a.grid(alpha=0.3)
        a1.legend()
        fig.suptitle(f"{spec.name}: against {ax.name}")
        fig.tight_layout()
        f = pdir / f"vs_{_slug(ax.column)}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    num = [a for a in axes if a.numeric and not a.binned and a.grid]
    if len(num) >= 2:
        files.append(_success_map(spec, pdir, by_id, groups, num[0], num[1]))
    return files


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_")


def _edges(c: np.ndarray) -> np.ndarray:
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _success_map(
    spec: SweepSpec,
    pdir: Path,
    by_id: dict[str, Point],
    groups: dict[str, list[dict[str, Any]]],
    ax_x: _Axis,
    ax_y: _Axis,
) -> Path:
    """A grid image per group, side by side: success rate over the two axes (others pooled).

    Each cell is labelled with the median settle time of its successes (x: none succeeded).
    """
    import matplotlib.pyplot as plt

    kx, ky = ax_x.keys(), ax_y.keys()
    cx = np.array([ax_x.coord(k) for k in kx])
    cy = np.array([ax_y.coord(k) for k in ky])
    ng = len(groups)
    fig, axs = plt.subplots(
        1, ng, figsize=(4.6 * ng + 0.8, 4.4), squeeze=False, layout="constrained"
    )
    outline = (
        _shape_outline(spec)
        if {ax_x.column, ax_y.column} == {"shape.cg[0]", "shape.cg[1]"}
        else None
    )
    me = spec.max_final_error_m
    im = None
    pooled = any(len(rows) > len(kx) * len(ky) for rows in groups.values())
    for a, (g, rows) in zip(axs[0], groups.items(), strict=True):
        rate = np.full((len(ky), len(kx)), np.nan)
        text: dict[tuple[int, int], str] = {}
        for i, yk in enumerate(ky):
            for j, xk in enumerate(kx):
                sub = [
                    r
                    for r in rows
                    if ax_x.key_of(by_id[r["id"]].values) == xk
                    and ax_y.key_of(by_id[r["id"]].values) == yk
                ]
                if not sub:
                    continue
                s = _stats(sub, me)
                rate[i, j] = s["rate"]
                text[(i, j)] = "x" if not s["success"] else _fmt_s(s["settle_median"])
        im = a.pcolormesh(
            _edges(cx), _edges(cy), rate, cmap="RdYlGn", vmin=0, vmax=1, shading="flat"
        )
        for (i, j), t in text.items():
            a.text(cx[j], cy[i], t, ha="center", va="center", fontsize=7)
        if outline is not None:
            verts, mounts = outline
            loop = np.vstack([verts, verts[:1]])
            a.plot(loop[:, 0], loop[:, 1], "k-", lw=1.2)
            a.plot(mounts[:, 0], mounts[:, 1], "ks", ms=6, mfc="none", label="drone mounts")
            a.plot([0], [0], "k+", ms=9, label="geometric centre")
            a.set_aspect("equal")
        n_ok = int(np.nansum(rate == 1.0))
        cells = int(np.sum(~np.isnan(rate)))
        a.set_title(f"{g}: {n_ok} of {cells} cells " + ("all succeed" if pooled else "succeed"))
        a.set_xlabel(_axis_label(ax_x))
        if a is axs[0][0]:
            a.set_ylabel(_axis_label(ax_y))
    if im is not None:
        fig.colorbar(im, ax=list(axs[0]), label="success rate", shrink=0.9)
    fig.suptitle(f"{spec.name}: success map (cell text: median settle time [s], x: failed)")
    f = pdir / "success_map.png"
    fig.savefig(f, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return f


def _axis_label(ax: _Axis) -> str:
    m = re.fullmatch(r"shape\.cg\[([012])\]", ax.column)
    if m:
        return f"CG offset {'xyz'[int(m.group(1))]} from the geometric centre [m] ({ax.column})"
    return ax.name


def _shape_outline(spec: SweepSpec) -> tuple[np.ndarray, np.ndarray] | None:
    """The base payload's outline and mounts in the payload frame B (xy), for the CG map."""
    if spec.shape is None:
        return None
    from ct_pin.model.shapes import build_assembly, polygon_area_centroid, shape_from_dict

    try:
        asm = build_assembly(shape_from_dict(spec.shape, spec.source))
    except Exception:
        return None
    verts = np.asarray(asm.plate.vertices, dtype=float)
    _, c = polygon_area_centroid(verts)
    mounts = np.asarray(asm.mounts, dtype=float)[:, :2]
    return verts - c, mounts


# ---------------------------------------------------------------------------- command line
def cmd_sweep(args: argparse.Namespace) -> int:
    """The ``sweep`` subcommand."""
    spec = load_sweep(args.sweep)
    out = Path(args.out) if args.out else default_out_dir(spec)
    if args.scheduler and args.workers:
        raise CtPinError("--workers sizes the local cluster; with --scheduler the cluster is yours")
    if args.workers is not None and args.workers < 1:
        raise CtPinError(f"--workers must be at least 1, got {args.workers}")
    if args.dry_run:
        points = expand(spec, out, write_urdfs=False)
        done = {r["id"] for r in read_results(out / "results.csv")}
        todo = sum(1 for p in points if p.id not in done)
        print(
            f"{spec.name}: {len(points)} points ({', '.join(spec.columns)}); "
            f"{len(points) - todo} finished in {out}, {todo} to run"
        )
        return 0
    if args.report_only:
        print(write_report(spec, out))
        return 0
    try:
        table = run_sweep(
            spec,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            logs=True if args.logs else None,
            max_runs=args.max_runs,
            retry_errors=args.retry_errors,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        print(
            f"sweep interrupted: finished runs are in {out / 'results.csv'}; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        raise
    print((out / "report.md").read_text() if (out / "report.md").is_file() else "")
    print(f"results: {table} (report.md, plots/, sweep.json in {out}/)")
    return 0


def register(sub: Any) -> None:
    """Add ``sweep`` to the ``ct-pin`` subcommands."""
    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep / Monte Carlo study on Dask (docs/sweeps.md)",
        description="Run a sweep file's points on a Dask cluster, append every finished run to "
        "OUT/results.csv and write OUT/report.md. Rerunning resumes where it stopped.",
    )
    p.add_argument("sweep", help="sweep YAML (e.g. configs/sweeps/cg_offset_map.yaml)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:8786) instead of a local cluster",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help=f"local cluster size (default: the cores available, {available_cores()})",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/sweeps/<name>/)")
    p.add_argument("--logs", action="store_true", help="keep every run's full log in OUT/runs/")
    p.add_argument(
        "--max-runs", type=int, metavar="K", help="run at most K of the remaining points now"
    )
    p.add_argument(
        "--retry-errors", action="store_true", help="run again the points whose row is an error"
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="validate, count the points and the finished ones, run nothing",
    )
    p.add_argument(
        "--report-only", action="store_true", help="rewrite report.md and plots from results.csv"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
