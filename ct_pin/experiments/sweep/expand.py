"""Sweep points: a spec expanded into runnable scenarios, each with a stable identity.

Points are identified by a hash of the base scenario (:func:`scenario_identity`), the base shape
and their variable values, so a rerun finds the points it already ran. Random variables draw
from their own seeded streams; shape variables generate one URDF per distinct shape.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ct_pin.config.scenario import (
    Scenario,
    replace_field,
    scenario_to_dict,
)
from ct_pin.errors import ConfigError
from ct_pin.experiments.sweep.spec import (
    RandomVar,
    SweepSpec,
    Variable,
    _apply_scenario,
    _err,
    _with_index,
)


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
        # the content identifies the rule file, not its (absolute, checkout-dependent) path
        fuzzy = out.get("controller", {}).get("fuzzy", {})
        fuzzy.pop("rules", None)
        if "controller" in out and "fuzzy" in out["controller"] and not fuzzy:
            del out["controller"]["fuzzy"]
        if "controller" in out and not out["controller"]:
            del out["controller"]
        out["rules_sha256"] = _file_sha(_rules_path(sc))
    return out


def _rules_path(sc: Scenario) -> Path:
    p = Path(sc.controller.fuzzy.rules)
    if not p.is_absolute() and sc.source:
        p = Path(sc.source).parent / p
    return p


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
