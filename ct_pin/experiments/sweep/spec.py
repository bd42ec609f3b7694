"""Sweep files: the validated :class:`SweepSpec` and its parts, parsed from YAML.

A sweep file (``docs/sweeps.md``) names a base scenario and the fields to vary: a grid over lists
of values (optionally with linked fields that vary together) and/or random samples drawn from
distributions with a seed. Scenario fields vary by dotted path through
:func:`~ct_pin.config.scenario.replace_field`, so any field the scenario has
(now or later) can be swept.
Geometry lives in the URDF: a ``shape:`` section (the :mod:`ct_pin.model.shapes` YAML format) with
variables ``shape.<key>`` / ``shape.<key>[i]`` generates one URDF per distinct shape into the
sweep's output folder.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np

from ct_pin.config import schema
from ct_pin.config.scenario import Scenario, load_scenario, replace_field, scenario_to_dict
from ct_pin.config.schema import InvalidError, Length, Pattern, Range, Text
from ct_pin.errors import ConfigError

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


# ---------------------------------------------------------------------------- the file format
_Name = Annotated[str, Pattern(r"[A-Za-z0-9_.-]+", "(letters, digits, _ . -)")]
_Span = Annotated[
    tuple[float, float, Annotated[int, Range(ge=1)]],
    Text("[low, high, count] (count an integer >= 1)"),
]


@dataclass(frozen=True)
class _Generated:
    """Grid values from a generator: ``{linspace: [lo, hi, n]}`` or ``{geomspace: [lo, hi, n]}``."""

    linspace: _Span | None = None
    geomspace: _Span | None = None

    def __post_init__(self) -> None:
        if (self.linspace is None) == (self.geomspace is None):
            raise InvalidError(None, "give exactly one of linspace, geomspace")
        if self.geomspace is not None and min(self.geomspace[:2]) <= 0:
            raise InvalidError("geomspace", "geomspace needs low and high > 0")

    def values(self) -> list[float]:
        if self.linspace is not None:
            lo, hi, n = self.linspace
            arr = np.linspace(lo, hi, n)
        else:
            assert self.geomspace is not None
            lo, hi, n = self.geomspace
            arr = np.geomspace(lo, hi, n)
        return [_clean_float(float(x)) for x in arr]


_GridValues = Annotated[tuple[Any, ...], Length(1)] | _Generated
_Pair = Annotated[tuple[float, float], Text("[low, high]")]


@dataclass(frozen=True)
class _Distribution:
    """One of :data:`DISTRIBUTIONS` with its parameters."""

    uniform: _Pair | None = None
    loguniform: Annotated[tuple[float, float], Text("[low, high] (both > 0)")] | None = None
    normal: Annotated[tuple[float, float], Text("[mean, std]")] | None = None
    integers: Annotated[tuple[int, int], Text("[low, high] (integers, both included)")] | None = (
        None
    )
    choice: Annotated[tuple[Any, ...], Length(1)] | None = None

    def __post_init__(self) -> None:
        given = [k for k in DISTRIBUTIONS if getattr(self, k) is not None]
        if len(given) != 1:
            valid = "; ".join(f"{k}: {v}" for k, v in DISTRIBUTIONS.items())
            raise InvalidError(None, f"must be one distribution: {{{valid}}}")
        dist, p = given[0], getattr(self, given[0])
        if dist == "normal" and p[1] < 0:
            raise InvalidError(dist, f"std must be >= 0, got {p[1]}")
        if dist in ("uniform", "loguniform", "integers") and p[0] > p[1]:
            raise InvalidError(dist, f"low must not exceed high, got {list(p)}")
        if dist == "loguniform" and p[0] <= 0:
            raise InvalidError(dist, "loguniform needs low > 0")

    @property
    def dist(self) -> str:
        return next(k for k in DISTRIBUTIONS if getattr(self, k) is not None)


@dataclass(frozen=True)
class _RandomFile:
    """The ``random:`` section."""

    samples: Annotated[int, Range(ge=1)]
    seed: Annotated[int, Range(ge=0)] = 0
    vars: dict[str, _Distribution] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.vars:
            raise InvalidError(
                "vars", "needs at least one variable: {variable: {uniform: [lo, hi]}}"
            )


@dataclass(frozen=True)
class _SuccessFile:
    """The ``success:`` section."""

    max_final_error_m: Annotated[float, Range(gt=0)] = DEFAULT_MAX_FINAL_ERROR_M


@dataclass(frozen=True)
class _ReportFile:
    """The ``report:`` section."""

    group_by: str | tuple[str, ...] = ("allocator",)


_Shape = Annotated[
    str | dict[str, Any], Text("a path to a shape YAML or a shape mapping (docs/shapes.md)")
]


@dataclass(frozen=True, kw_only=True)
class _SweepFile:
    """The sweep YAML format (:data:`SPEC_KEYS`), checked by :mod:`ct_pin.config.schema`."""

    name: _Name | None = None
    description: str = ""
    base: Annotated[str, Length(1)]
    set: dict[str, Any] | None = None
    shape: _Shape | None = None
    grid: dict[str, Any] | None = None
    random: _RandomFile | None = None
    success: _SuccessFile | None = None
    report: _ReportFile | None = None
    logs: bool = False


# ---------------------------------------------------------------------------- parsing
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


def _clean_float(x: float) -> float:
    """Round away the last-bit noise of ``linspace`` (0.30000000000000004 -> 0.3, 1e-17 -> 0)."""
    return float(f"{round(x, 12):.12g}") + 0.0  # + 0.0 turns -0.0 into 0.0


def _grid_values(value: Any, source: str, where: str) -> list[Any]:
    """The list of values of one grid variable (a list, linspace or geomspace)."""
    vals = schema.convert(value, _GridValues, source, where)
    return vals.values() if isinstance(vals, _Generated) else list(vals)


def _parse_grid(grid: dict[str, Any] | None, source: str) -> tuple[Axis, ...]:
    axes: list[Axis] = []
    for key, value in (grid or {}).items():
        where = f"grid.{key}"
        if isinstance(value, Mapping) and value and not set(value) <= set(GENERATORS):
            if not key:
                raise _err("a linked group needs a name", source, where)
            group = schema.convert(value, dict[str, Any], source, where)
            vars_ = [_parse_variable(vname, source, where) for vname in group]
            lists = [_grid_values(v, source, f"{where}.{n}") for n, v in group.items()]
            if len({len(v) for v in lists}) != 1:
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


def _parse_random(data: _RandomFile | None, source: str) -> tuple[int, int, tuple[RandomVar, ...]]:
    if data is None:
        return 0, 0, ()
    out = []
    for name, d in data.vars.items():
        var = _parse_variable(name, source, "random.vars")
        out.append(RandomVar(var, d.dist, tuple(getattr(d, d.dist))))
    return data.samples, data.seed, tuple(out)


def _load_yaml(path: Path, source: str, fieldname: str | None) -> Any:
    """Read a YAML file; an error is attributed to ``source`` (and ``fieldname``) when given."""
    from ct_pin.io import read_yaml

    if source == str(path):
        return read_yaml(path)
    try:
        return read_yaml(path)
    except ConfigError as exc:
        raise _err(f"{path}: {exc.detail}", source, fieldname) from None


def _parse_shape(data: str | dict[str, Any] | None, source: str, base_dir: Path) -> Any:
    if data is None:
        return None
    if isinstance(data, str):
        data = {"from": data}
    shape: dict[str, Any] = {}
    if "from" in data:
        ref = schema.convert(data["from"], str, source, "shape.from")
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
    return shape


def _check_field(base: dict[str, Any], var: Variable, source: str, where: str) -> None:
    """A scenario variable names a field of the scenario (values are checked point by point)."""
    try:
        schema.assign(Scenario, base, var.name, None, source)
    except ConfigError as exc:
        raise _err(exc.detail, source, f"{where}.{var.name}") from None


def sweep_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> SweepSpec:
    """Build and validate a :class:`SweepSpec` from a mapping (a sweep YAML file's content).

    Relative paths (``base``, ``shape``) are resolved against ``source``'s folder (the current
    directory for ``<dict>``).

    Raises:
        ConfigError: naming ``source``, the field and what would be valid. Errors inside the
            base scenario file name that file.
    """
    f: _SweepFile = schema.build(_SweepFile, data, source)
    base_dir = Path(source).parent if source != "<dict>" else Path.cwd()
    default_name = Path(source).stem if source != "<dict>" else "sweep"
    name = schema.convert(default_name if f.name is None else f.name, _Name, source, "name")
    base_path = Path(f.base) if Path(f.base).is_absolute() else base_dir / f.base
    if not base_path.is_file():
        raise _err(f"scenario file not found: {base_path}", source, "base")
    base = load_scenario(base_path)
    for key, value in (f.set or {}).items():
        var = _parse_variable(key, source, "set")
        if var.target == "shape":
            raise _err("set shape keys in the shape: section", source, f"set.{key}")
        try:
            base = _apply_scenario(base, var, value)
        except ConfigError as exc:
            raise _err(exc.detail, source, f"set.{key}") from None
    shape = _parse_shape(f.shape, source, base_dir)
    grid = _parse_grid(f.grid, source)
    samples, seed, rvars = _parse_random(f.random, source)
    if not grid and not rvars:
        raise _err("nothing to vary: give grid and/or random", source)
    base_dict = scenario_to_dict(base)
    for ax in grid:
        for v in ax.variables:
            if v.target == "scenario":
                _check_field(
                    base_dict, v, source, "grid" if ax.name == v.name else f"grid.{ax.name}"
                )
    for rv in rvars:
        if rv.variable.target == "scenario":
            _check_field(base_dict, rv.variable, source, "random.vars")
    names = [v.name for ax in grid for v in ax.variables] + [r.variable.name for r in rvars]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _err("varied more than once", source, dup[0])
    if "sample" in names:
        raise _err("'sample' is reserved (the random sample index)", source, "sample")
    for n in names:
        if n.startswith("shape.") and shape is None:
            raise _err("a shape variable needs a shape: section (the base shape)", source, n)
    success = f.success or _SuccessFile()
    gb = (f.report or _ReportFile()).group_by
    group_by = (gb,) if isinstance(gb, str) else gb
    for g in group_by:
        if g not in ("allocator", "controller") and g not in names:
            raise _err(
                f"{g!r} is neither allocator, controller nor a swept variable ({', '.join(names)})",
                source,
                "report.group_by",
            )
    return SweepSpec(
        name=name,
        source=source,
        description=f.description,
        base=base,
        shape=shape,
        grid=grid,
        samples=samples,
        seed=seed,
        random=rvars,
        max_final_error_m=success.max_final_error_m,
        group_by=group_by,
        logs=f.logs,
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


# ---------------------------------------------------------------------------- setting fields
def _with_index(current: Any, index: int, value: Any, name: str) -> list[Any]:
    if not isinstance(current, list | tuple):
        raise ConfigError(f"is not a vector (value {current!r}); drop the [{index}]", None, name)
    if index >= len(current):
        raise ConfigError(f"index out of range: the field has {len(current)} elements", None, name)
    new = list(current)
    new[index] = value
    return new


def _apply_scenario(sc: Scenario, var: Variable, value: Any) -> Scenario:
    return replace_field(sc, var.name, value)  # the name is the field path: kp, kp[2]
