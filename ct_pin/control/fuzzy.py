"""Two-input Mamdani fuzzy inference for the FL force-torque feedback controller.

The paper's FL FT-FC (section 5.4, Table 1) maps a normalised force demand ``u_f`` and a
normalised torque demand ``u_tau`` to a normalised desired tilt angle. This module holds the
rule base as data (:class:`FuzzyRuleBase`, loaded from YAML by :func:`load_rule_base`), an
exact vectorised inference (:func:`mamdani_exact`) that reproduces scikit-fuzzy's
``ControlSystemSimulation`` with centroid defuzzification, and a precomputed bilinear control
surface (:class:`FuzzySurface`) for the control loop. Everything works on normalised
universes; the controller scales its physical demands in and the tilt angle out.

Pure numpy; the only I/O is :func:`load_rule_base`. See ``docs/fuzzy.md``.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import numpy.typing as npt

from ct_pin.errors import ConfigError
from ct_pin.jit import njit

__all__ = [
    "LABELS",
    "MF_KINDS",
    "PAPER_TABLE1",
    "FuzzyRuleBase",
    "FuzzySurface",
    "MembershipFunction",
    "load_rule_base",
    "mamdani_exact",
    "paper_rule_base",
    "rule_base_from_dict",
    "rule_base_to_dict",
]

LABELS: tuple[str, ...] = ("NL", "NM", "Z", "PM", "PL")
"""Linguistic labels, most negative first: negative large, negative medium, zero, ..."""

MF_KINDS: tuple[str, ...] = ("trimf", "trapmf")
"""Membership-function shapes, named as in scikit-fuzzy."""

_N_PARAMS = {"trimf": 3, "trapmf": 4}
_MIN_RESOLUTION = 11
_CHUNK = 1024  # samples per block in mamdani_exact (bounds the memory of the work arrays)

FloatArray = npt.NDArray[np.float64]


def _trimf(x: FloatArray, a: float, b: float, c: float) -> FloatArray:
    """Evaluate a triangle exactly as ``skfuzzy.trimf`` does (same operations, same values)."""
    y = np.zeros_like(x)
    if a != b:
        m = (a < x) & (x < b)
        y[m] = (x[m] - a) / float(b - a)
    if b != c:
        m = (b < x) & (x < c)
        y[m] = (c - x[m]) / float(c - b)
    y[x == b] = 1.0
    return y


def _trapmf(x: FloatArray, a: float, b: float, c: float, d: float) -> FloatArray:
    """Evaluate a trapezoid exactly as ``skfuzzy.trapmf`` does (same operations, same values)."""
    y = np.ones_like(x)
    m = x <= b
    y[m] = _trimf(x[m], a, b, b)
    m = x >= c
    y[m] = _trimf(x[m], c, c, d)
    y[(x < a) | (x > d)] = 0.0
    return y


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.floating | np.integer) and not isinstance(
        value, bool | np.bool_
    )


@dataclass(frozen=True)
class MembershipFunction:
    """A triangular or trapezoidal membership function on a normalised universe.

    Attributes:
        label: linguistic label, one of :data:`LABELS` when used in a :class:`FuzzyRuleBase`.
        kind: ``"trimf"`` (params ``a <= b <= c``: feet ``a, c``, peak ``b``) or ``"trapmf"``
            (params ``a <= b <= c <= d``: feet ``a, d``, top ``[b, c]``), as scikit-fuzzy's
            ``trimf`` / ``trapmf``. A shoulder is a trapezoid whose top reaches past the
            universe edge, e.g. ``trapmf(-1.5, -1.5, -1, -0.5)`` on ``[-1, 1]``.
        params: the breakpoints, normalised units, stored as a tuple of floats.

    Raises:
        ConfigError: unknown kind, wrong number of params, non-finite or unordered params.
    """

    label: str
    kind: Literal["trimf", "trapmf"]
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label:
            raise ConfigError(f"must be a non-empty string, got {self.label!r}", field="label")
        if self.kind not in _N_PARAMS:
            raise ConfigError(
                f"unknown kind {self.kind!r}; valid kinds: {', '.join(MF_KINDS)}", field="kind"
            )
        n = _N_PARAMS[self.kind]
        order = "a <= b <= c" if n == 3 else "a <= b <= c <= d"
        raw = self.params
        if (
            isinstance(raw, str | bytes)
            or not isinstance(raw, Sequence | np.ndarray)
            or len(raw) != n
            or not all(_is_number(p) for p in raw)
        ):
            raise ConfigError(
                f"{self.kind} needs a list of exactly {n} numbers ({order}), got {raw!r}",
                field="params",
            )
        params = tuple(float(p) for p in raw)
        if not all(math.isfinite(p) for p in params):
            raise ConfigError(f"must be finite numbers, got {list(params)!r}", field="params")
        if any(p > q for p, q in itertools.pairwise(params)):
            raise ConfigError(
                f"{self.kind} params must be ordered {order}, got {list(params)!r}", field="params"
            )
        object.__setattr__(self, "params", params)

    def __call__(self, x: npt.ArrayLike) -> FloatArray:
        """Membership degree of ``x``.

        Args:
            x: points of the universe, any shape, normalised units.

        Returns:
            Degrees in ``[0, 1]``, same shape as ``x`` (float64).
        """
        xa = np.asarray(x, dtype=np.float64)
        flat = xa.reshape(-1)
        if self.kind == "trimf":
            y = _trimf(flat, *self.params)
        else:
            y = _trapmf(flat, *self.params)
        return y.reshape(xa.shape)


def _critical_points(mfs: Sequence[MembershipFunction], lo: float, hi: float) -> FloatArray:
    """Breakpoints inside ``[lo, hi]``, the ends, and the midpoints between consecutive ones.

    Every MF is linear between consecutive breakpoints, so a property of ``max_k mf_k`` that
    holds at these points (positivity) holds on the whole interval.
    """
    knots = {lo, hi}
    for mf in mfs:
        knots.update(p for p in mf.params if lo <= p <= hi)
    k = np.array(sorted(knots))
    return np.concatenate([k, 0.5 * (k[:-1] + k[1:])])


def _uncovered_point(mfs: Sequence[MembershipFunction], lo: float, hi: float) -> float | None:
    """Find a point of ``[lo, hi]`` where every MF is zero (None if the MFs cover it)."""
    pts = _critical_points(mfs, lo, hi)
    total = np.max(np.stack([mf(pts) for mf in mfs]), axis=0)
    bad = pts[total <= 0.0]
    return float(bad.min()) if bad.size else None


def _universe(value: object, field: str) -> tuple[float, float]:
    if (
        isinstance(value, str | bytes)
        or not isinstance(value, Sequence | np.ndarray)
        or len(value) != 2
        or not all(_is_number(v) for v in value)
    ):
        raise ConfigError(f"must be a pair of numbers [lo, hi], got {value!r}", field=field)
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"must be finite with lo < hi, got [{lo!r}, {hi!r}]", field=field)
    return lo, hi


@dataclass(frozen=True, kw_only=True)
class FuzzyRuleBase:
    """Two-input, one-output Mamdani rule base on normalised universes.

    The two inputs share one universe and one set of five membership functions; the table
    layout is the paper's Table 1: ``rules[row][col]`` is the output label for torque input
    label ``LABELS[row]`` and force input label ``LABELS[col]``.

    Attributes:
        input_universe: ``(lo, hi)`` of both inputs, normalised; inputs are clipped to it.
        output_universe: ``(lo, hi)`` of the output, normalised.
        input_mfs: five MFs labelled :data:`LABELS`, in that order, covering the input universe.
        output_mfs: five MFs labelled :data:`LABELS`, in that order, covering the output
            universe.
        rules: 5x5 table of output labels, rows = torque label, columns = force label.
        output_resolution: number of points of the discretised output universe
            (``np.linspace(lo, hi, output_resolution)``), at least 11.

    Raises:
        ConfigError: on any invalid field; ``field`` names it as the YAML loader spells it
            (``rules[1][3]``, ``input_mfs.NM``).
    """

    input_universe: tuple[float, float] = (-1.0, 1.0)
    output_universe: tuple[float, float] = (-1.0, 1.0)
    input_mfs: tuple[MembershipFunction, ...]
    output_mfs: tuple[MembershipFunction, ...]
    rules: tuple[tuple[str, ...], ...]
    output_resolution: int = 2001

    def __post_init__(self) -> None:
        for name in ("input_universe", "output_universe"):
            object.__setattr__(self, name, _universe(getattr(self, name), name))
        res = self.output_resolution
        if not isinstance(res, int | np.integer) or isinstance(res, bool) or res < _MIN_RESOLUTION:
            raise ConfigError(
                f"must be an integer >= {_MIN_RESOLUTION}, got {res!r}", field="output_resolution"
            )
        object.__setattr__(self, "output_resolution", int(res))
        for name in ("input_mfs", "output_mfs"):
            mfs = tuple(getattr(self, name))
            if not all(isinstance(mf, MembershipFunction) for mf in mfs):
                raise ConfigError("entries must be MembershipFunction objects", field=name)
            labels = tuple(mf.label for mf in mfs)
            if labels != LABELS:
                raise ConfigError(
                    f"must hold exactly the labels {', '.join(LABELS)} in this order, "
                    f"got {', '.join(labels) or 'none'}",
                    field=name,
                )
            object.__setattr__(self, name, mfs)
            lo, hi = self.input_universe if name == "input_mfs" else self.output_universe
            gap = _uncovered_point(mfs, lo, hi)
            if gap is not None:
                raise ConfigError(
                    f"the membership functions must cover the universe [{lo}, {hi}]; "
                    f"all are zero at {gap}",
                    field=name,
                )
            # Inputs: the analytic MF; output: its samples, which are what inference uses.
            where = "universe" if name == "input_mfs" else "output grid"
            for mf in mfs:
                pts = _critical_points([mf], lo, hi) if name == "input_mfs" else self.output_grid
                if not np.any(mf(pts) > 0.0):
                    raise ConfigError(
                        f"{mf.kind}{list(mf.params)} is zero on the whole {where} [{lo}, {hi}]",
                        field=f"{name}.{mf.label}",
                    )
        object.__setattr__(self, "rules", _check_table(self.rules))

    @property
    def output_grid(self) -> FloatArray:
        """Discretised output universe, shape ``(output_resolution,)``."""
        lo, hi = self.output_universe
        return np.linspace(lo, hi, self.output_resolution)


def _check_table(rules: object) -> tuple[tuple[str, ...], ...]:
    """Validate the 5x5 label table and return it as a tuple of tuples."""
    n = len(LABELS)
    expected = (
        f"a {n}x{n} table: {n} rows (torque labels {', '.join(LABELS)}), each a list of "
        f"{n} output labels (one per force label, same order)"
    )
    if isinstance(rules, str | bytes) or not isinstance(rules, Sequence):
        raise ConfigError(f"must be {expected}, got {type(rules).__name__}", field="rules")
    rows = list(rules)
    for r, row in enumerate(rows):
        if isinstance(row, str | bytes) or not isinstance(row, Sequence):
            raise ConfigError(
                f"each row must be a list of {n} labels, got {row!r}", field=f"rules[{r}]"
            )
    lengths = [len(row) for row in rows]
    if len(rows) != n or any(length != n for length in lengths):
        if len(set(lengths)) <= 1:
            found = f"{len(rows)}x{lengths[0] if lengths else 0}"
        else:
            found = f"{len(rows)} rows of lengths {lengths}"
        raise ConfigError(f"must be {expected}; found {found}", field="rules")
    for r, row in enumerate(rows):
        for c, label in enumerate(row):
            if label not in LABELS:
                raise ConfigError(
                    f"unknown label {label!r}; valid labels: {', '.join(LABELS)}",
                    field=f"rules[{r}][{c}]",
                )
    return tuple(tuple(str(label) for label in row) for row in rows)


# ----------------------------------------------------------------------------------------
# Paper rule base, YAML loading and dumping
# ----------------------------------------------------------------------------------------

_PAPER_MF_PARAMS: tuple[tuple[str, Literal["trimf", "trapmf"], tuple[float, ...]], ...] = (
    ("NL", "trapmf", (-1.5, -1.5, -1.0, -0.5)),
    ("NM", "trimf", (-1.0, -0.5, 0.0)),
    ("Z", "trimf", (-0.5, 0.0, 0.5)),
    ("PM", "trimf", (0.0, 0.5, 1.0)),
    ("PL", "trapmf", (0.5, 1.0, 1.5, 1.5)),
)

PAPER_TABLE1: tuple[tuple[str, ...], ...] = (
    # u_f:  NL    NM    Z     PM    PL        u_tau:
    ("NL", "NM", "NL", "NM", "Z"),  # NL
    ("NM", "NM", "NM", "Z", "PM"),  # NM
    ("NM", "Z", "Z", "PM", "PL"),  # Z
    ("Z", "Z", "PM", "PM", "PL"),  # PM
    ("Z", "PM", "PL", "PL", "PL"),  # PL
)
"""Table 1 of the paper exactly as printed (rows = torque label, columns = force label).

It is not odd-symmetric (e.g. row Z maps force NM to Z but force PM to PM); see ``docs/design.md``
section 4.5. Do not symmetrise it.
"""


@functools.cache
def paper_rule_base() -> FuzzyRuleBase:
    """Return the paper's rule base: Table 1 with five evenly spaced MFs on ``[-1, 1]``.

    Inputs and output use the same MFs: triangles NM, Z, PM peaking at -0.5, 0, 0.5 with feet
    at the neighbouring peaks, and shoulders NL, PL that are 1 at the universe edges and fall
    to 0 at -0.5 / 0.5. Output grid: 2001 points. The same data ships as
    ``configs/fuzzy/paper_table1.yaml`` (a test keeps the two equal); this function builds it
    in code so that it also works from an installed wheel.

    Returns:
        The validated rule base (cached; it is immutable).
    """
    mfs = tuple(MembershipFunction(label, kind, params) for label, kind, params in _PAPER_MF_PARAMS)
    return FuzzyRuleBase(
        input_universe=(-1.0, 1.0),
        output_universe=(-1.0, 1.0),
        input_mfs=mfs,
        output_mfs=mfs,
        rules=PAPER_TABLE1,
        output_resolution=2001,
    )


def rule_base_to_dict(rb: FuzzyRuleBase) -> dict[str, Any]:
    """Plain-data form of a rule base, the inverse of :func:`rule_base_from_dict`.

    Args:
        rb: the rule base.

    Returns:
        A dict of lists, floats, ints and strings that ``yaml.safe_dump`` can write and
        :func:`load_rule_base` reads back to an equal rule base.
    """

    def mfs(group: tuple[MembershipFunction, ...]) -> dict[str, Any]:
        return {mf.label: {"kind": mf.kind, "params": list(mf.params)} for mf in group}

    return {
        "input_universe": list(rb.input_universe),
        "output_universe": list(rb.output_universe),
        "input_mfs": mfs(rb.input_mfs),
        "output_mfs": mfs(rb.output_mfs),
        "rules": [list(row) for row in rb.rules],
        "output_resolution": rb.output_resolution,
    }


_Label = Literal["NL", "NM", "Z", "PM", "PL"]  # LABELS, as a type


@dataclass(frozen=True)
class _MfFile:
    """One membership function as the YAML writes it: ``{kind: trimf, params: [a, b, c]}``."""

    kind: Literal["trimf", "trapmf"]
    params: tuple[float, ...]


@dataclass(frozen=True)
class _MfGroupFile:
    """``input_mfs`` / ``output_mfs``: one membership function per label, all required."""

    NL: _MfFile
    NM: _MfFile
    Z: _MfFile
    PM: _MfFile
    PL: _MfFile


@dataclass(frozen=True, kw_only=True)
class _RuleBaseFile:
    """The rule-base YAML format (``docs/fuzzy.md``), checked by :mod:`ct_pin.config.schema`."""

    input_universe: tuple[float, float] = (-1.0, 1.0)
    output_universe: tuple[float, float] = (-1.0, 1.0)
    input_mfs: _MfGroupFile
    output_mfs: _MfGroupFile
    rules: tuple[tuple[_Label, ...], ...]
    output_resolution: int = 2001


def rule_base_from_dict(
    data: object, *, path: str | None = None, field_prefix: str = ""
) -> FuzzyRuleBase:
    """Build and validate a rule base from plain data (the YAML format of ``docs/fuzzy.md``).

    Args:
        data: a mapping with keys ``input_mfs``, ``output_mfs``, ``rules`` (required) and
            ``input_universe``, ``output_universe``, ``output_resolution`` (optional).
        path: file the data came from, for error messages.
        field_prefix: dotted prefix for field names in errors when the rule base is embedded
            in a larger config (``"controller.fuzzy"``).

    Returns:
        The validated rule base.

    Raises:
        ConfigError: unknown or missing keys, wrong types, unknown labels, a table that is not
            5x5, MFs that do not cover the universe, ...; the message names the field and what
            would be valid.
    """
    from ct_pin.config import schema

    f: _RuleBaseFile = schema.build(_RuleBaseFile, data, path, field_prefix)

    def mfs(group: str) -> tuple[MembershipFunction, ...]:
        out = []
        for label in LABELS:
            spec: _MfFile = getattr(getattr(f, group), label)
            with schema.located(path, schema.join(field_prefix, f"{group}.{label}")):
                out.append(MembershipFunction(label, spec.kind, spec.params))
        return tuple(out)

    input_mfs, output_mfs = mfs("input_mfs"), mfs("output_mfs")
    with schema.located(path, field_prefix):
        return FuzzyRuleBase(
            input_universe=f.input_universe,
            output_universe=f.output_universe,
            input_mfs=input_mfs,
            output_mfs=output_mfs,
            rules=f.rules,
            output_resolution=f.output_resolution,
        )


def load_rule_base(path: str | Path) -> FuzzyRuleBase:
    """Read a rule base from a YAML file.

    Args:
        path: YAML file in the format of ``configs/fuzzy/paper_table1.yaml``.

    Returns:
        The validated rule base.

    Raises:
        ConfigError: the file cannot be read, is not valid YAML, or does not describe a valid
            rule base (see :func:`rule_base_from_dict`). The message names the file.
    """
    from ct_pin.io import read_yaml

    return rule_base_from_dict(read_yaml(path), path=str(path))


# ----------------------------------------------------------------------------------------
# Exact inference
# ----------------------------------------------------------------------------------------


class _Compiled:
    """Per-rule-base arrays for :func:`mamdani_exact` (built once, cached).

    scikit-fuzzy samples each output MF on the output grid, clips it at the term's cut level
    (the max firing strength of the rules that conclude it), takes the max over terms, adds to
    the grid the points where each sampled MF crosses its cut level, and integrates the
    piecewise-linear interpolant of the aggregate on that refined grid (centroid). That
    integral equals the trapezoid sum over a much smaller set of refined-grid points: the
    points where the aggregate has a kink (the grid points around MF breakpoints and the cut
    points), plus both ends of every grid cell that holds a kink which is not itself a
    refined-grid point (where two sloped MFs cross, or where one MF crosses another term's cut
    level). Between consecutive points of that set the interpolant is linear, so the small
    sum is exact. This class precomputes what does not depend on the inputs.
    """

    def __init__(self, rb: FuzzyRuleBase) -> None:
        self.in_lo, self.in_hi = rb.input_universe
        self.input_mfs = rb.input_mfs
        grid = rb.output_grid
        self.grid = grid
        self.lo = float(grid[0])
        n_pts = grid.size
        n_terms = len(LABELS)
        samples = np.stack([mf(grid) for mf in rb.output_mfs], axis=1)  # (M, T)
        self.columns = [np.ascontiguousarray(samples[:, k]) for k in range(n_terms)]
        self.slopes = np.diff(samples, axis=0) / np.diff(grid)[:, None]  # (M-1, T)
        flat = [LABELS.index(lab) for row in rb.rules for lab in row]
        self.rule_cols = [
            np.array([r for r, k in enumerate(flat) if k == term], dtype=np.intp)
            for term in range(n_terms)
        ]
        self.used = [term for term in range(n_terms) if self.rule_cols[term].size]
        # Monotone halves of each sampled MF, for the level crossings (searchsorted).
        self.rise: list[FloatArray] = []
        self.fall_rev: list[FloatArray] = []
        self.i_last: list[int] = []
        self.ymax: list[float] = []
        for term in range(n_terms):
            y = samples[:, term]
            i_first = int(np.argmax(y))
            i_last = n_pts - 1 - int(np.argmax(y[::-1]))
            rise, fall_rev = y[: i_first + 1], y[i_last:][::-1]
            if np.any(np.diff(rise) < 0) or np.any(np.diff(fall_rev) < 0):  # pragma: no cover
                raise RuntimeError("internal error: a sampled trimf/trapmf is not unimodal")
            self.rise.append(rise)
            self.fall_rev.append(fall_rev)
            self.i_last.append(i_last)
            self.ymax.append(float(y[i_first]))
        # Grid points where the aggregate can kink whatever the inputs.
        fixed = {0, n_pts - 1}
        for term in self.used:
            for p in rb.output_mfs[term].params:
                if grid[0] <= p <= grid[-1]:
                    i = int(np.searchsorted(grid, p))
                    fixed.update(j for j in (i - 1, i, i + 1) if 0 <= j < n_pts)
        positive = samples > 0.0
        cell_pos = positive[:-1] | positive[1:]  # (M-1, T): MF positive somewhere in cell
        # partners[j]: used terms k != j whose MFs overlap j's in some grid cell.
        self.partners: list[list[int]] = [[] for _ in range(n_terms)]
        for j in self.used:
            for k in self.used:
                if k != j and np.any(cell_pos[:, j] & cell_pos[:, k]):
                    self.partners[j].append(k)
                    if j < k:
                        sign = np.sign(samples[:, j] - samples[:, k])
                        cells = np.flatnonzero(sign[:-1] != sign[1:])
                        fixed.update(cells.tolist())
                        fixed.update((cells + 1).tolist())
        fixed_idx = np.array(sorted(fixed), dtype=np.intp)
        self.fixed = grid[fixed_idx]  # (F,), starts with grid[0]
        self.fixed_mf = samples[fixed_idx]  # (F, T)

    def cuts(self, u_force: FloatArray, u_torque: FloatArray) -> FloatArray:
        """Cut level of each output term, shape ``(N, T)``: max firing of its rules.

        Args:
            u_force: clipped force inputs, shape ``(N,)``.
            u_torque: clipped torque inputs, shape ``(N,)``.
        """
        mu_f = np.stack([mf(u_force) for mf in self.input_mfs], axis=1)  # (N, 5)
        mu_t = np.stack([mf(u_torque) for mf in self.input_mfs], axis=1)
        n_lab = len(LABELS)
        fire = np.minimum(mu_t[:, :, None], mu_f[:, None, :]).reshape(-1, n_lab * n_lab)
        cuts = np.zeros((u_force.size, n_lab))
        for term in self.used:
            cuts[:, term] = fire[:, self.rule_cols[term]].max(axis=1)
        return cuts

    def crossings(
        self, term: int, levels: FloatArray
    ) -> tuple[tuple[npt.NDArray[np.intp], npt.NDArray[np.bool_]], ...]:
        """Grid cells where sampled MF ``term`` crosses ``levels`` (rising, falling side).

        Same predicate as ``skfuzzy``'s ``_interp_universe_fast``: the cells where
        ``mf >= level`` changes. Levels of 0 (and above the MF's max) give no crossing.

        Returns:
            ``((cell_rise, valid_rise), (cell_fall, valid_fall))``, each array the shape of
            ``levels``; invalid cells hold an arbitrary in-range index.
        """
        n_pts = self.grid.size
        ok = (levels > 0.0) & (levels <= self.ymax[term])
        first = np.searchsorted(self.rise[term], levels, side="left")
        valid_r = ok & (first > 0)
        cell_r = np.minimum(np.maximum(first - 1, 0), n_pts - 2)
        count = self.fall_rev[term].size - np.searchsorted(self.fall_rev[term], levels, side="left")
        last = self.i_last[term] + count - 1
        valid_f = ok & (last < n_pts - 1)
        cell_f = np.minimum(np.maximum(last, 0), n_pts - 2)
        return (cell_r, valid_r), (cell_f, valid_f)

    def cut_point(self, term: int, cell: npt.NDArray[np.intp], level: FloatArray) -> FloatArray:
        """Where sampled MF ``term`` equals ``level`` inside ``cell`` (skfuzzy's formula)."""
        g, y = self.grid, self.columns[term]
        dy = y[cell + 1] - y[cell]
        dy = np.where(dy == 0.0, 1.0, dy)
        return g[cell] + (level - y[cell]) * (g[cell + 1] - g[cell]) / dy

    def centroid(self, cuts: FloatArray) -> FloatArray:
        """Centroid of the aggregated output set for each row of ``cuts`` (N, T)."""
        n = cuts.shape[0]
        g = self.grid
        used = self.used

        def aggregate(at: Any) -> FloatArray:
            # max over used terms of min(cut, mf), mf given by at(term) -> (N, k) values.
            out = np.minimum(at(used[0]), cuts[:, used[0], None])
            for term in used[1:]:
                np.maximum(out, np.minimum(at(term), cuts[:, term, None]), out=out)
            return out

        # 1. Fixed kink points: MF values are known.
        fixed_val = aggregate(lambda term: self.fixed_mf[None, :, term])  # (N, F)
        lo_val = fixed_val[:, :1]  # the value at grid[0], given to unused placeholders
        # 2. Cut points (on the refined grid) and 3. both ends of the cells where an MF
        #    crosses another term's cut level (a kink between refined-grid points).
        cut_pos, cut_cell, cell_idx = [], [], []
        for term in used:
            c = cuts[:, term]
            for cell, valid in self.crossings(term, c):
                cut_pos.append(np.where(valid, self.cut_point(term, cell, c), np.nan))
                cut_cell.append(cell)
            ks = self.partners[term]
            if ks:
                for cell, valid in self.crossings(term, cuts[:, ks]):
                    cell_idx.append(np.where(valid, cell, -1))
                    cell_idx.append(np.where(valid, cell + 1, -1))
        pos = np.stack(cut_pos, axis=1)  # (N, C)
        cells = np.stack(cut_cell, axis=1)
        offset = pos - g[cells]
        cut_val = aggregate(
            lambda term: self.columns[term][cells] + self.slopes[cells, term] * offset
        )
        parts_pos = [np.broadcast_to(self.fixed, (n, self.fixed.size)), pos]
        parts_val = [fixed_val, cut_val]
        if cell_idx:
            idx = np.concatenate(cell_idx, axis=1)  # (N, E) grid indices, -1 = none
            missing = idx < 0
            idx[missing] = 0
            parts_pos.append(np.where(missing, np.nan, g[idx]))
            parts_val.append(aggregate(lambda term: self.columns[term][idx]))
        pts = np.concatenate(parts_pos, axis=1)  # (N, K)
        vals = np.concatenate(parts_val, axis=1)
        absent = np.isnan(pts)
        pts[absent] = self.lo  # zero-width segments at grid[0], with the value there
        vals = np.where(absent, lo_val, vals)
        order = np.argsort(pts, axis=1)
        pts = np.take_along_axis(pts, order, axis=1)
        vals = np.take_along_axis(vals, order, axis=1)
        x1, x2 = pts[:, :-1], pts[:, 1:]
        y1, y2 = vals[:, :-1], vals[:, 1:]
        dx = x2 - x1
        area = 0.5 * np.sum(dx * (y1 + y2), axis=1)
        moment = np.sum(dx * (x1 * (2.0 * y1 + y2) + x2 * (y1 + 2.0 * y2)), axis=1) / 6.0
        safe = np.where(area > 0.0, area, 1.0)
        return np.where(area > 0.0, moment / safe, 0.0)


@functools.lru_cache(maxsize=16)
def _compiled(rb: FuzzyRuleBase) -> _Compiled:
    return _Compiled(rb)


def mamdani_exact(rb: FuzzyRuleBase, u_force: npt.ArrayLike, u_torque: npt.ArrayLike) -> FloatArray:
    """Mamdani inference, reproducing scikit-fuzzy's ``ControlSystemSimulation`` to round-off.

    Inputs are clipped to the input universe; AND is min, implication is min (each output set
    clipped at its rule's firing strength), aggregation is max, defuzzification is centroid on
    the output grid refined as scikit-fuzzy refines it (the points where each output set meets
    its cut level are added). Input memberships are the analytic MFs, which equal
    scikit-fuzzy's interpolated ones whenever its antecedent grid contains the MF breakpoints.
    Measured agreement with scikit-fuzzy 0.5.0: a few 1e-14. Vectorised over the inputs (in
    blocks), each distinct set of cut levels once: a 401 x 401 surface of Table 1 in about
    0.7 s (1.4 s before, evaluating all 160 801 samples); about 0.5 ms for one scalar call.

    Args:
        rb: the rule base.
        u_force: normalised force demand(s), any shape broadcastable with ``u_torque``.
        u_torque: normalised torque demand(s).

    Returns:
        Normalised output (desired tilt) in the output universe, float64 array of the
        broadcast shape (0-d for scalar inputs). NaN where an input is NaN; 0 where no rule
        fires (impossible for a valid rule base, whose MFs cover the universe).
    """
    uf, ut = np.broadcast_arrays(
        np.asarray(u_force, dtype=np.float64), np.asarray(u_torque, dtype=np.float64)
    )
    shape = uf.shape
    comp = _compiled(rb)
    uf = np.clip(uf.reshape(-1), comp.in_lo, comp.in_hi)
    ut = np.clip(ut.reshape(-1), comp.in_lo, comp.in_hi)
    nan = np.isnan(uf) | np.isnan(ut)
    if nan.any():
        uf, ut = np.where(nan, comp.in_lo, uf), np.where(nan, comp.in_lo, ut)
    # The output depends on the inputs only through the output terms' cut levels, and many
    # inputs share them (where an input's MFs are flat: a 401 x 401 surface of Table 1 has
    # 41 497 distinct rows of 160 801): each distinct row's centroid is computed once. Each
    # row's arithmetic is its own, so the result is the same to the bit.
    if uf.size == 0:
        return np.empty(shape)
    all_cuts = np.concatenate(
        [comp.cuts(uf[k : k + _CHUNK], ut[k : k + _CHUNK]) for k in range(0, uf.size, _CHUNK)]
    )
    order = np.lexsort(all_cuts.T)  # equal rows next to one another (np.unique's is slower)
    ordered = all_cuts[order]
    first = np.ones(len(ordered), dtype=bool)  # the first of each run of equal rows
    first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    cuts = ordered[first]
    inverse = np.empty(len(ordered), dtype=np.intp)
    inverse[order] = np.cumsum(first) - 1
    unique = np.empty(cuts.shape[0])
    for start in range(0, cuts.shape[0], _CHUNK):
        sl = slice(start, start + _CHUNK)
        unique[sl] = comp.centroid(cuts[sl])
    out = unique[inverse]
    out[nan] = np.nan
    return out.reshape(shape)


# ----------------------------------------------------------------------------------------
# Precomputed surface
# ----------------------------------------------------------------------------------------


def _surface_cache_file(rb: FuzzyRuleBase, n_grid: int) -> Path | None:
    """Where the surface of ``rb`` at ``n_grid`` is kept between processes (None: nowhere).

    ``CT_PIN_CACHE_DIR`` (default ``$XDG_CACHE_HOME/ct-pin`` or ``~/.cache/ct-pin``; an empty
    value turns the cache off). The key hashes the rule base, the grid and this module's own
    source, so an edit to the inference never reads a stale surface.
    """
    root = os.environ.get("CT_PIN_CACHE_DIR")
    if root is None:
        root = str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ct-pin")
    if not root:
        return None
    key = hashlib.sha256()
    key.update(json.dumps(rule_base_to_dict(rb), sort_keys=True).encode())
    key.update(f"grid={n_grid}".encode())
    key.update(Path(__file__).read_bytes())
    return Path(root) / "fl-surfaces" / f"{key.hexdigest()[:32]}.npy"


def _cached_surface(rb: FuzzyRuleBase, n_grid: int) -> FloatArray | None:
    """The surface from the cache, or None (absent, unreadable, or of the wrong shape)."""
    try:
        path = _surface_cache_file(rb, n_grid)
        if path is None or not path.is_file():
            return None
        values = np.load(path)
    except (OSError, ValueError):
        return None
    if values.shape != (n_grid, n_grid) or values.dtype != np.float64:
        return None
    return cast(FloatArray, values)


def _store_surface(rb: FuzzyRuleBase, n_grid: int, values: FloatArray) -> None:
    """Keep a surface for later processes, atomically (an unwritable cache is skipped)."""
    try:
        path = _surface_cache_file(rb, n_grid)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.save(fh, values)
        os.replace(tmp, path)
    except OSError:
        return


class FuzzySurface:
    """Precomputed control surface on a regular grid of the normalised inputs, bilinear lookup.

    The surface is :func:`mamdani_exact` sampled on ``n_grid x n_grid`` nodes spanning the
    input universe in both inputs; between nodes it is interpolated bilinearly, with the four
    coefficients of every cell precomputed. Inputs are clipped to the universe. It equals the
    exact inference at the nodes (to round-off) and is within :attr:`max_abs_error` of it
    elsewhere (about 3e-3 at 401x401: the surface has creases that cut across cells).

    Args:
        rb: the rule base.
        n_grid: nodes per input axis, at least 2.

    Attributes:
        rule_base: the rule base the surface was built from.
        n_grid: nodes per axis.
        nodes: node coordinates, shape ``(n_grid,)``, shared by both inputs.
        values: exact output at the nodes, shape ``(n_grid, n_grid)``, indexed
            ``[torque node, force node]`` (read-only).
    """

    _SMALL = 8

    def __init__(self, rb: FuzzyRuleBase, n_grid: int = 401) -> None:
        if not isinstance(n_grid, int | np.integer) or isinstance(n_grid, bool) or n_grid < 2:
            raise ConfigError(f"must be an integer >= 2, got {n_grid!r}", field="n_grid")
        self.rule_base = rb
        self.n_grid = int(n_grid)
        lo, hi = rb.input_universe
        self.nodes = np.linspace(lo, hi, self.n_grid)
        values = _cached_surface(rb, self.n_grid)
        if values is None:
            values = mamdani_exact(rb, self.nodes[None, :], self.nodes[:, None])
            _store_surface(rb, self.n_grid, values)
        values.setflags(write=False)
        self.values = values
        self._lo, self._hi = lo, hi
        self._inv_h = (self.n_grid - 1) / (hi - lo)

    def evaluate_scalar(self, u_force: float, u_torque: float) -> float:
        """Surface at one input pair, as a Python float (:func:`surface_lookup`).

        Args:
            u_force: normalised force demand.
            u_torque: normalised torque demand.

        Returns:
            Normalised output; NaN if an input is NaN.
        """
        return float(
            surface_lookup(
                self.values, self._lo, self._hi, self._inv_h, float(u_force), float(u_torque)
            )
        )

    def __call__(self, u_force: npt.ArrayLike, u_torque: npt.ArrayLike) -> FloatArray:
        """Surface at input pairs (inputs clipped to the universe; :func:`surface_lookup`).

        Args:
            u_force: normalised force demand(s), any shape broadcastable with ``u_torque``.
            u_torque: normalised torque demand(s).

        Returns:
            Normalised output, float64 array of the broadcast shape (0-d for scalars);
            NaN where an input is NaN.
        """
        uf, ut = np.broadcast_arrays(
            np.asarray(u_force, dtype=np.float64), np.asarray(u_torque, dtype=np.float64)
        )
        out = np.empty(uf.shape)
        _lookup_many(
            self.values, self._lo, self._hi, self._inv_h, np.ascontiguousarray(uf).ravel(),
            np.ascontiguousarray(ut).ravel(), out.reshape(-1),
        )  # fmt: skip
        return out

    def measure_error(self, n_check: int | None = None) -> float:
        """Largest ``|surface - mamdani_exact|`` over a check grid of cell centres.

        Args:
            n_check: the check points are the centres of an ``n_check x n_check`` partition of
                the input universe. The default ``n_grid - 1`` gives the centres of the build
                grid's cells (offset by half a cell from every node).

        Returns:
            The measured maximum absolute error (normalised output units).
        """
        n = self.n_grid - 1 if n_check is None else int(n_check)
        if n < 1:
            raise ConfigError(f"must be an integer >= 1, got {n_check!r}", field="n_check")
        lo, hi = self._lo, self._hi
        centres = lo + (np.arange(n) + 0.5) * ((hi - lo) / n)
        uf, ut = np.meshgrid(centres, centres)
        exact = mamdani_exact(self.rule_base, uf, ut)
        return float(np.max(np.abs(self(uf, ut) - exact)))

    @functools.cached_property
    def max_abs_error(self) -> float:
        """``measure_error()`` at the build grid's cell centres, computed on first access."""
        return self.measure_error()


@njit(cache=True, fastmath=False)
def surface_lookup(
    values: np.ndarray, lo: float, hi: float, inv_h: float, x: float, y: float
) -> float:
    """Bilinear lookup of ``values[torque_index, force_index]`` at (force x, torque y).

    ``lo``, ``hi``: the input universe; ``inv_h``: 1 / the grid step. Inputs are clipped to the
    universe; NaN in, NaN out. The FL surface is looked up only here, in the loop and outside.
    """
    if x != x or y != y:  # NaN
        return math.nan
    last = values.shape[0] - 2
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    if y < lo:
        y = lo
    elif y > hi:
        y = hi
    s = (x - lo) * inv_h
    t = (y - lo) * inv_h
    i = int(s)
    if i > last:
        i = last
    j = int(t)
    if j > last:
        j = last
    s -= i
    t -= j
    v00 = values[j, i]
    v01 = values[j, i + 1]
    v10 = values[j + 1, i]
    v11 = values[j + 1, i + 1]
    return v00 + s * (v01 - v00) + t * ((v10 - v00) + s * (v11 - v10 - v01 + v00))


@njit(cache=True, fastmath=False)
def _lookup_many(
    values: np.ndarray,
    lo: float,
    hi: float,
    inv_h: float,
    x: np.ndarray,
    y: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`surface_lookup` at every pair ``(x[k], y[k])`` (flat arrays)."""
    for k in range(x.shape[0]):
        out[k] = surface_lookup(values, lo, hi, inv_h, x[k], y[k])
