"""The odd-symmetric rule base ``configs/fuzzy/odd_symmetric.yaml`` (docs/fuzzy.md).

- Its table is odd, ``T[4 - r][4 - c] = -T[r][c]``, and so is the surface the drones fly:
  ``FL(-x, -y) = -FL(x, y)``, looked up through ``ct_pin.control.fuzzy.surface_lookup`` on the
  compiled surface, as the loop does.
- Its positive-force half (columns Z, PM, PL) is Table 1's, and for ``u_f >= 0`` its output
  equals the paper table's.
- A short flight: the paper triangle with its CG centred, ``configs/paper_triangle_tuned.yaml``,
  converges with the symmetric table and limit-cycles with Table 1 (its one-sided dead zone).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.control.fuzzy import (
    LABELS,
    FuzzyRuleBase,
    FuzzySurface,
    load_rule_base,
    mamdani_exact,
    paper_rule_base,
    surface_lookup,
)
from ct_pin.model.shapes import write_shape
from ct_pin.sim.loop import load_rules
from ct_pin.sim.run import run
from tests.conftest import CONFIGS

SYMMETRIC_YAML = CONFIGS / "fuzzy" / "odd_symmetric.yaml"
#: As a scenario in configs/ names it (relative to the scenario file's folder).
SYMMETRIC_FROM_CONFIGS = "fuzzy/odd_symmetric.yaml"
POSITIVE_FORCE_COLUMNS = (2, 3, 4)  # Z, PM, PL
FLY_ERROR_M = 0.02  # "converges": ends within 2 cm of the goal
FLIGHT_S = 20.0


def negate(label: str) -> str:
    return LABELS[4 - LABELS.index(label)]


@pytest.fixture(scope="module")
def sym() -> FuzzyRuleBase:
    return load_rule_base(SYMMETRIC_YAML)


@pytest.fixture(scope="module")
def sym_surface(sym: FuzzyRuleBase) -> FuzzySurface:
    return FuzzySurface(sym)


def lookup(surface: FuzzySurface, x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The compiled surface at (force x, torque y), through the loop's scalar lookup."""
    lo, hi = surface.rule_base.input_universe
    inv_h = (surface.n_grid - 1) / (hi - lo)
    values = surface.values
    f = np.vectorize(lambda a, b: surface_lookup(values, lo, hi, inv_h, float(a), float(b)))
    return np.asarray(f(x, y), dtype=np.float64)


def probe_points() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The MF peaks and breakpoints, points past the universe, and random points."""
    g = np.concatenate([np.linspace(-1.2, 1.2, 25), np.random.default_rng(7).uniform(-1, 1, 30)])
    a, b = np.meshgrid(g, g)
    return a.ravel(), b.ravel()


# ------------------------------------------------------------------ the table
def test_table_is_odd(sym: FuzzyRuleBase) -> None:
    for r in range(5):
        for c in range(5):
            assert sym.rules[4 - r][4 - c] == negate(sym.rules[r][c]), (r, c)


def test_positive_force_half_is_table_1(sym: FuzzyRuleBase) -> None:
    paper = paper_rule_base()
    for r in range(5):
        for c in POSITIVE_FORCE_COLUMNS:
            assert sym.rules[r][c] == paper.rules[r][c], (r, c)
    assert sym.input_mfs == paper.input_mfs
    assert sym.output_mfs == paper.output_mfs
    assert sym.input_universe == paper.input_universe
    assert sym.output_universe == paper.output_universe
    assert sym.output_resolution == paper.output_resolution
    # Column Z is its own mirror image, so Table 1's column Z had to be odd already.
    col_z = [paper.rules[r][2] for r in range(5)]
    assert col_z == [negate(lab) for lab in reversed(col_z)]


def test_negative_half_is_the_mirror_of_the_positive_half(sym: FuzzyRuleBase) -> None:
    paper = paper_rule_base()
    for r in range(5):
        for c in (0, 1):
            assert sym.rules[r][c] == negate(paper.rules[4 - r][4 - c]), (r, c)


# ------------------------------------------------------------------ the surface
def test_compiled_surface_is_odd(sym_surface: FuzzySurface) -> None:
    x, y = probe_points()
    fl = lookup(sym_surface, x, y)
    assert np.all(np.isfinite(fl))
    np.testing.assert_allclose(lookup(sym_surface, -x, -y), -fl, rtol=0, atol=1e-12)
    assert np.abs(fl).max() > 0.5  # not trivially odd
    # The node values themselves: values[-j, -i] = -values[j, i].
    v = sym_surface.values
    np.testing.assert_allclose(v[::-1, ::-1], -v, rtol=0, atol=1e-12)


def test_exact_inference_is_odd(sym: FuzzyRuleBase) -> None:
    x, y = probe_points()
    np.testing.assert_allclose(mamdani_exact(sym, -x, -y), -mamdani_exact(sym, x, y), atol=1e-12)


def test_equals_table_1_for_non_negative_force(sym_surface: FuzzySurface) -> None:
    # For u_f >= 0 the force MFs NL and NM are zero, so only the shared columns fire.
    paper_surface = FuzzySurface(paper_rule_base())
    x, y = probe_points()
    keep = x >= 0.0
    np.testing.assert_allclose(
        lookup(sym_surface, x[keep], y[keep]), lookup(paper_surface, x[keep], y[keep]),
        rtol=0, atol=1e-12,
    )  # fmt: skip
    # ... and not for u_f < 0: the dead zone of Table 1's row Z is gone.
    assert lookup(paper_surface, -0.5, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert lookup(sym_surface, -0.5, 0.0) == pytest.approx(-lookup(sym_surface, 0.5, 0.0))
    assert float(lookup(sym_surface, -0.25, 0.0)) < -0.1


def test_row_torque_zero_has_no_dead_zone(sym_surface: FuzzySurface) -> None:
    x = np.linspace(-1.0, 1.0, 81)
    row = lookup(sym_surface, x, np.zeros_like(x))
    assert np.all(np.diff(row) > 0.0)  # strictly increasing: no flat part anywhere


# ------------------------------------------------------------------ a flight, CG centred
def centred_triangle(tmp_path: Path) -> Scenario:
    """The tuned preset on the paper's triangle plate (0.2 kg) with its CG at B."""
    urdf = tmp_path / "triangle_centred.urdf"
    write_shape(
        {
            "preset": "triangle",
            "sides": [0.54, 0.41, 0.35],
            "thickness": 0.01,
            "mass": 0.2,
            "cg": [0.0, 0.0, 0.0],
            "drone": {"type": "hector"},
        },
        urdf,
    )
    sc = load_scenario(CONFIGS / "paper_triangle_tuned.yaml")
    return replace_field(replace_field(sc, "urdf", str(urdf)), "duration", FLIGHT_S)


def test_scenario_path_resolves_to_the_symmetric_file(tmp_path: Path, sym: FuzzyRuleBase) -> None:
    sc = replace_field(centred_triangle(tmp_path), "controller.fuzzy.rules", SYMMETRIC_FROM_CONFIGS)
    assert load_rules(sc) == sym


def test_centred_cg_converges_with_the_symmetric_table_only(tmp_path: Path) -> None:
    sc = centred_triangle(tmp_path)
    assert sc.controller.fuzzy.rules == "paper"
    paper = run(sc)
    sym = run(replace_field(sc, "controller.fuzzy.rules", SYMMETRIC_FROM_CONFIGS))
    for r in (paper, sym):
        assert r.summary["exit_status"] == "completed"
    e_paper = paper.summary["final_position_error_m"]
    e_sym = sym.summary["final_position_error_m"]
    assert e_sym < FLY_ERROR_M < e_paper

    # Not a matter of where a limit cycle happens to be at the end: over the last quarter of
    # the flight the horizontal error stays small with the symmetric table only.
    def late_horizontal(log: dict[str, npt.NDArray[np.float64]]) -> float:
        t, p = np.asarray(log["t"]), np.asarray(log["position"])
        late = t >= 0.75 * FLIGHT_S
        return float(np.max(np.linalg.norm(p[late, :2] - np.asarray(sc.goal.position[:2]), axis=1)))

    assert late_horizontal(sym.log) < FLY_ERROR_M < late_horizontal(paper.log)
