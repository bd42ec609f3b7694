"""Tests of ct_pin.control.fuzzy: exact Mamdani inference, the surface, the YAML rule base."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ct_pin.control.fuzzy import (
    LABELS,
    FuzzyRuleBase,
    FuzzySurface,
    MembershipFunction,
    load_rule_base,
    mamdani_exact,
    paper_rule_base,
    rule_base_from_dict,
    rule_base_to_dict,
)
from ct_pin.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
PAPER_YAML = REPO / "configs" / "fuzzy" / "paper_table1.yaml"

# Measured max |surface - exact| of the 401x401 surface: 2.9e-3 at the cell centres, 2.2e-3 on
# 2e5 uniform random points. The bound leaves a little room over the cell-centre figure.
SURFACE_TOL = 3.5e-3
SKFUZZY_TOL = 1e-9  # measured: below 3e-14
# scikit-fuzzy 0.5.0 calls np.maximum with a positional out argument (deprecated in numpy 2.4).
SKFUZZY_WARNINGS = pytest.mark.filterwarnings("ignore::DeprecationWarning:skfuzzy")


def idx(label: str) -> int:
    return LABELS.index(label)


def odd_table() -> tuple[tuple[str, ...], ...]:
    """A rule table with T[-r][-c] = -T[r][c]: output label index clip(r + c - 2, 0, 4)."""
    return tuple(tuple(LABELS[min(max(r + c - 2, 0), 4)] for c in range(5)) for r in range(5))


def with_rules(rb: FuzzyRuleBase, rules: tuple[tuple[str, ...], ...]) -> FuzzyRuleBase:
    return FuzzyRuleBase(
        input_universe=rb.input_universe,
        output_universe=rb.output_universe,
        input_mfs=rb.input_mfs,
        output_mfs=rb.output_mfs,
        rules=rules,
        output_resolution=rb.output_resolution,
    )


@pytest.fixture(scope="module")
def rb() -> FuzzyRuleBase:
    return paper_rule_base()


@pytest.fixture(scope="module")
def surface(rb: FuzzyRuleBase) -> FuzzySurface:
    return FuzzySurface(rb, n_grid=401)


# ----------------------------------------------------------------------------------------
# scikit-fuzzy as the oracle
# ----------------------------------------------------------------------------------------


def skfuzzy_reference(
    rb: FuzzyRuleBase, u_force: np.ndarray, u_torque: np.ndarray, n_input_grid: int = 401
) -> np.ndarray:
    """scikit-fuzzy's ControlSystemSimulation on the same MFs, rules and output grid."""
    fuzz = pytest.importorskip("skfuzzy")
    ctrl = pytest.importorskip("skfuzzy.control")
    lo, hi = rb.input_universe
    force = ctrl.Antecedent(np.linspace(lo, hi, n_input_grid), "u_f")
    torque = ctrl.Antecedent(np.linspace(lo, hi, n_input_grid), "u_tau")
    out = ctrl.Consequent(rb.output_grid, "out", defuzzify_method="centroid")
    for var, mfs in ((force, rb.input_mfs), (torque, rb.input_mfs), (out, rb.output_mfs)):
        for mf in mfs:
            shape = fuzz.trimf if mf.kind == "trimf" else fuzz.trapmf
            var[mf.label] = shape(var.universe, list(mf.params))
    rules = [
        ctrl.Rule(torque[LABELS[r]] & force[LABELS[c]], out[rb.rules[r][c]])
        for r in range(5)
        for c in range(5)
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
    # Saturate as mamdani_exact does; skfuzzy would clip too, but we do not rely on it.
    sim.input["u_f"] = np.clip(np.asarray(u_force, dtype=float), lo, hi)
    sim.input["u_tau"] = np.clip(np.asarray(u_torque, dtype=float), lo, hi)
    sim.compute()
    return np.asarray(sim.output["out"], dtype=float)


@SKFUZZY_WARNINGS
def test_exact_matches_skfuzzy_on_paper_table(rb: FuzzyRuleBase) -> None:
    # 21x21 nodes on [-1, 1] (corners, 0, +-0.5 included) plus points outside the universe
    # on both sides, plus generic points that cut every MF at an arbitrary level.
    axis = np.concatenate([[-1.6, -1.05], np.linspace(-1.0, 1.0, 21), [1.05, 1.6]])
    uf, ut = (a.ravel() for a in np.meshgrid(axis, axis))
    rand = np.random.default_rng(20240601).uniform(-1.2, 1.2, size=(120, 2))
    uf, ut = np.concatenate([uf, rand[:, 0]]), np.concatenate([ut, rand[:, 1]])
    ref = skfuzzy_reference(rb, uf, ut)
    got = mamdani_exact(rb, uf, ut)
    assert got.shape == uf.shape
    np.testing.assert_allclose(got, ref, rtol=0, atol=SKFUZZY_TOL)


@SKFUZZY_WARNINGS
def test_exact_matches_skfuzzy_with_off_grid_breakpoints() -> None:
    # Irregular MFs whose breakpoints fall between the points of a coarse output grid, and a
    # random table: the refined-grid centroid must still be reproduced, not just the paper's.
    rng = np.random.default_rng(7)
    out_mfs = (
        MembershipFunction("NL", "trapmf", (-1.2, -1.1, -0.83, -0.31)),
        MembershipFunction("NM", "trimf", (-0.9, -0.41, 0.07)),
        MembershipFunction("Z", "trimf", (-0.33, 0.02, 0.29)),
        MembershipFunction("PM", "trapmf", (-0.05, 0.33, 0.4, 0.93)),
        MembershipFunction("PL", "trimf", (0.37, 1.0, 1.0)),
    )
    table = tuple(tuple(LABELS[int(k)] for k in rng.integers(0, 5, size=5)) for _ in range(5))
    for resolution in (37, 100):
        rb = FuzzyRuleBase(
            input_mfs=paper_rule_base().input_mfs,
            output_mfs=out_mfs,
            rules=table,
            output_resolution=resolution,
        )
        u = rng.uniform(-1.1, 1.1, size=(150, 2))
        ref = skfuzzy_reference(rb, u[:, 0], u[:, 1])
        np.testing.assert_allclose(
            mamdani_exact(rb, u[:, 0], u[:, 1]), ref, rtol=0, atol=SKFUZZY_TOL
        )


# ----------------------------------------------------------------------------------------
# Exact inference: shapes, saturation, structural properties
# ----------------------------------------------------------------------------------------


def test_exact_broadcasts_and_saturates(rb: FuzzyRuleBase) -> None:
    assert mamdani_exact(rb, 0.3, -0.2).shape == ()
    grid = mamdani_exact(rb, np.linspace(-1, 1, 4)[None, :], np.linspace(-1, 1, 3)[:, None])
    assert grid.shape == (3, 4)
    assert mamdani_exact(rb, [5.0, -np.inf], [-7.0, 2.0]).tolist() == (
        mamdani_exact(rb, [1.0, -1.0], [-1.0, 1.0]).tolist()
    )
    nan = mamdani_exact(rb, [np.nan, 0.2], [0.1, 0.1])
    assert np.isnan(nan[0]) and np.isfinite(nan[1])


def test_exact_in_a_batch_equals_each_input_alone(rb: FuzzyRuleBase) -> None:
    """A batch computes each distinct set of cut levels once and maps it back: every element
    equals the same input evaluated alone, to the bit, saturated and repeated inputs included
    (a wrong mapping would hand one input another's output)."""
    rng = np.random.default_rng(7)
    u_force = np.concatenate([rng.uniform(-1.3, 1.3, 150), [1.0, 2.0, -1.0, 0.0, 0.0]])
    u_torque = np.concatenate([rng.uniform(-1.3, 1.3, 150), [1.0, 1.5, -3.0, 0.0, 0.0]])
    batch = mamdani_exact(rb, u_force, u_torque)
    alone = [float(mamdani_exact(rb, f, t)) for f, t in zip(u_force, u_torque, strict=True)]
    assert batch.tolist() == alone


def test_single_rule_outputs_are_set_centroids(rb: FuzzyRuleBase) -> None:
    # At the MF peaks exactly one rule fires with strength 1: the output is the centroid of
    # the consequent's set on the output universe (triangle: its peak; shoulder: 1 - 1/6).
    assert abs(float(mamdani_exact(rb, 0.0, 0.0))) < 1e-12
    assert float(mamdani_exact(rb, 0.5, 0.0)) == pytest.approx(0.5, abs=1e-12)  # Z, PM -> PM
    assert float(mamdani_exact(rb, 0.5, 1.0)) == pytest.approx(5 / 6, abs=1e-12)  # PL, PM -> PL
    assert float(mamdani_exact(rb, -0.5, -1.0)) == pytest.approx(-0.5, abs=1e-12)  # NL, NM -> NM


def test_output_inside_output_universe(rb: FuzzyRuleBase) -> None:
    g = np.linspace(-1.3, 1.3, 131)
    out = mamdani_exact(rb, g[None, :], g[:, None])
    lo, hi = rb.output_universe
    assert np.all(np.isfinite(out))
    assert out.min() >= lo and out.max() <= hi


def test_column_force_zero_is_increasing_in_torque(rb: FuzzyRuleBase) -> None:
    # Column Z of Table 1 is NL NM Z PM PL: the output rises strictly with the torque demand.
    assert [row[idx("Z")] for row in rb.rules] == list(LABELS)
    torque = np.linspace(-1, 1, 801)
    out = mamdani_exact(rb, 0.0, torque)
    assert np.all(np.diff(out) > 0)


def test_row_torque_zero_is_monotone_with_a_dead_zone(rb: FuzzyRuleBase) -> None:
    # Row Z of Table 1 is NM Z Z PM PL: non-decreasing, and force NM maps to Z like force Z,
    # so the output is exactly 0 for force demands in [-0.5, 0] (the paper's dead zone).
    assert rb.rules[idx("Z")] == ("NM", "Z", "Z", "PM", "PL")
    force = np.linspace(-1, 1, 801)
    out = mamdani_exact(rb, force, 0.0)
    assert np.all(np.diff(out) >= -1e-12)
    dead = (force >= -0.5) & (force <= 0.0)
    assert np.all(np.abs(out[dead]) < 1e-12)
    assert np.all(out[force > 0.0] > 0.0)
    assert np.all(out[force < -0.5] < 0.0)


def test_monotone_table_lines_give_monotone_output(rb: FuzzyRuleBase) -> None:
    # Derived from the table: along each node line (input fixed at an MF peak) whose labels are
    # non-decreasing, the output is non-decreasing. Lines that repeat a shoulder label (PL PL PL)
    # are left out: with max aggregation a shoulder clipped lower has its centroid further in,
    # so the output dips between two nodes with the same label (about 5e-4 here).
    peaks = dict(zip(LABELS, (-1.0, -0.5, 0.0, 0.5, 1.0), strict=True))
    sweep = np.linspace(-1, 1, 401)
    checked = 0
    for k, label in enumerate(LABELS):
        row = [idx(lab) for lab in rb.rules[k]]
        col = [idx(rb.rules[r][k]) for r in range(5)]
        for labels, out in (
            (row, mamdani_exact(rb, sweep, peaks[label])),  # torque fixed, force sweeps
            (col, mamdani_exact(rb, peaks[label], sweep)),  # force fixed, torque sweeps
        ):
            monotone = labels == sorted(labels)
            shoulder_repeat = labels.count(0) > 1 or labels.count(4) > 1
            if monotone and not shoulder_repeat:
                assert np.all(np.diff(out) >= -1e-12), (label, labels)
                checked += 1
    assert checked == 7  # rows NM, Z, PM and columns NL, NM, Z, PM


def test_row_torque_nl_is_not_monotone_as_printed(rb: FuzzyRuleBase) -> None:
    # Table 1 row NL reads NL NM NL NM Z: force NM gives NM but force Z gives NL again.
    assert rb.rules[idx("NL")] == ("NL", "NM", "NL", "NM", "Z")
    assert float(mamdani_exact(rb, -0.5, -1.0)) > float(mamdani_exact(rb, 0.0, -1.0)) + 0.3


def test_odd_table_gives_odd_output(rb: FuzzyRuleBase) -> None:
    sym = with_rules(rb, odd_table())
    g = np.concatenate([np.linspace(-1.2, 1.2, 49), np.random.default_rng(3).uniform(-1, 1, 40)])
    a, b = np.meshgrid(g, g)
    np.testing.assert_allclose(mamdani_exact(sym, -a, -b), -mamdani_exact(sym, a, b), atol=1e-12)


def test_paper_table_is_not_odd_symmetric(rb: FuzzyRuleBase) -> None:
    # Regression guard: Table 1 stays as printed, not symmetrised (docs/design.md section 4.5).
    assert rb.rules == (
        ("NL", "NM", "NL", "NM", "Z"),
        ("NM", "NM", "NM", "Z", "PM"),
        ("NM", "Z", "Z", "PM", "PL"),
        ("Z", "Z", "PM", "PM", "PL"),
        ("Z", "PM", "PL", "PL", "PL"),
    )
    g = np.linspace(-1, 1, 41)
    a, b = np.meshgrid(g, g)
    asym = np.abs(mamdani_exact(rb, a, b) + mamdani_exact(rb, -a, -b))
    assert asym.max() > 0.4
    # The dead zone: force -0.5 gives 0 where force +0.5 gives +0.5.
    assert float(mamdani_exact(rb, -0.5, 0.0)) == pytest.approx(0.0, abs=1e-12)
    assert float(mamdani_exact(rb, 0.5, 0.0)) == pytest.approx(0.5, abs=1e-12)


# ----------------------------------------------------------------------------------------
# Precomputed surface
# ----------------------------------------------------------------------------------------


def test_surface_equals_exact_at_nodes(surface: FuzzySurface, rb: FuzzyRuleBase) -> None:
    nodes = surface.nodes
    assert nodes[0] == -1.0 and nodes[-1] == 1.0 and nodes.size == 401
    at_nodes = surface(nodes[None, :], nodes[:, None])
    np.testing.assert_allclose(at_nodes, surface.values, rtol=0, atol=1e-12)
    pick = np.random.default_rng(11).integers(0, nodes.size, size=(50, 2))
    exact = mamdani_exact(rb, nodes[pick[:, 0]], nodes[pick[:, 1]])
    np.testing.assert_allclose(surface.values[pick[:, 1], pick[:, 0]], exact, rtol=0, atol=1e-15)


def test_surface_within_tolerance_of_exact(surface: FuzzySurface, rb: FuzzyRuleBase) -> None:
    u = np.random.default_rng(12345).uniform(-1.0, 1.0, size=(20000, 2))
    err = np.abs(surface(u[:, 0], u[:, 1]) - mamdani_exact(rb, u[:, 0], u[:, 1]))
    assert err.max() <= SURFACE_TOL
    assert 0.0 < surface.max_abs_error <= SURFACE_TOL
    assert surface.max_abs_error == surface.measure_error()


def test_surface_error_shrinks_with_the_grid(rb: FuzzyRuleBase) -> None:
    coarse = FuzzySurface(rb, n_grid=51).measure_error()
    fine = FuzzySurface(rb, n_grid=201).measure_error()
    assert fine < coarse / 2


def test_surface_paths_agree(surface: FuzzySurface) -> None:
    rng = np.random.default_rng(5)
    u = rng.uniform(-1.5, 1.5, size=(40, 2))
    vector = surface(u[:, 0], u[:, 1])  # vectorised path (more than 8 points)
    small = np.concatenate([surface(u[i : i + 3, 0], u[i : i + 3, 1]) for i in range(0, 39, 3)])
    scalar = np.array([surface.evaluate_scalar(float(a), float(b)) for a, b in u])
    assert np.array_equal(vector[:39], small)
    assert np.array_equal(vector, scalar)
    assert surface(0.25, -0.75).shape == ()
    assert float(surface(np.float64(0.25), -0.75)) == surface.evaluate_scalar(0.25, -0.75)
    assert surface(u[:6, 0].reshape(2, 3), u[:6, 1].reshape(2, 3)).shape == (2, 3)
    assert surface(u[:, 0], 0.0).shape == (40,)


def test_surface_saturates_and_propagates_nan(surface: FuzzySurface) -> None:
    assert surface.evaluate_scalar(3.0, -9.0) == surface.evaluate_scalar(1.0, -1.0)
    assert float(surface(-np.inf, np.inf)) == surface.evaluate_scalar(-1.0, 1.0)
    assert np.isnan(surface.evaluate_scalar(np.nan, 0.0))
    out = surface(np.array([np.nan] + [0.1] * 9), np.zeros(10))
    assert np.isnan(out[0]) and np.all(np.isfinite(out[1:]))


# ----------------------------------------------------------------------------------------
# Property test
# ----------------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-3.0, 3.0, allow_nan=False), st.floats(-3.0, 3.0, allow_nan=False)),
        min_size=1,
        max_size=12,
    )
)
def test_property_finite_bounded_and_close(
    surface: FuzzySurface, rb: FuzzyRuleBase, pairs: list[tuple[float, float]]
) -> None:
    u = np.array(pairs)
    exact = mamdani_exact(rb, u[:, 0], u[:, 1])
    approx = surface(u[:, 0], u[:, 1])
    lo, hi = rb.output_universe
    assert np.all(np.isfinite(exact)) and np.all(np.isfinite(approx))
    assert np.all((exact >= lo) & (exact <= hi))
    assert np.all((approx >= lo) & (approx <= hi))
    assert np.all(np.abs(approx - exact) <= SURFACE_TOL)


# ----------------------------------------------------------------------------------------
# Rule base as data
# ----------------------------------------------------------------------------------------


def test_shipped_yaml_equals_paper_rule_base(rb: FuzzyRuleBase) -> None:
    assert load_rule_base(PAPER_YAML) == rb
    assert load_rule_base(str(PAPER_YAML)) == rb


def test_dict_round_trip(tmp_path: Path, rb: FuzzyRuleBase) -> None:
    data = rule_base_to_dict(rb)
    assert rule_base_from_dict(data) == rb
    path = tmp_path / "resolved.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    assert load_rule_base(path) == rb
    sym = with_rules(rb, odd_table())
    assert rule_base_from_dict(rule_base_to_dict(sym)) == sym


def test_optional_keys_take_defaults(rb: FuzzyRuleBase) -> None:
    data = rule_base_to_dict(rb)
    for key in ("input_universe", "output_universe", "output_resolution"):
        del data[key]
    assert rule_base_from_dict(data) == rb


def write_variant(tmp_path: Path, edit: Callable[[dict[str, Any]], object]) -> Path:
    """Write the paper YAML after applying edit(data) to its parsed dict."""
    data = yaml.safe_load(PAPER_YAML.read_text(encoding="utf-8"))
    edit(data)
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def load_error(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_rule_base(path)
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert path.name in message
    return message


def test_table_of_wrong_shape(tmp_path: Path) -> None:
    msg = load_error(write_variant(tmp_path, lambda d: d["rules"].pop()))
    assert "rules" in msg and "5x5" in msg and "4x5" in msg


def test_ragged_table(tmp_path: Path) -> None:
    msg = load_error(write_variant(tmp_path, lambda d: d["rules"][2].pop()))
    assert "rules" in msg and "5x5" in msg and "[5, 5, 4, 5, 5]" in msg


def test_unknown_label_in_table(tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["rules"][1][3] = "PX"

    msg = load_error(write_variant(tmp_path, edit))
    assert "rules[1][3]" in msg and "'PX'" in msg
    assert all(label in msg for label in LABELS)


def test_unknown_key(tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["defuzzify"] = "bisector"

    msg = load_error(write_variant(tmp_path, edit))
    assert "defuzzify" in msg and "valid keys" in msg and "output_resolution" in msg


def test_unknown_label_in_membership_functions(tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["input_mfs"]["ZE"] = d["input_mfs"].pop("Z")

    msg = load_error(write_variant(tmp_path, edit))
    assert "input_mfs.ZE" in msg and all(label in msg for label in LABELS)


def test_bad_membership_function(tmp_path: Path) -> None:
    def unordered(d: dict[str, Any]) -> None:
        d["output_mfs"]["NM"]["params"] = [-0.5, -1.0, 0.0]

    msg = load_error(write_variant(tmp_path, unordered))
    assert "output_mfs.NM.params" in msg and "a <= b <= c" in msg

    def bad_kind(d: dict[str, Any]) -> None:
        d["input_mfs"]["PM"]["kind"] = "gaussmf"

    msg = load_error(write_variant(tmp_path, bad_kind))
    assert "input_mfs.PM.kind" in msg and "trimf" in msg and "trapmf" in msg


def test_membership_functions_must_cover_the_universe(tmp_path: Path) -> None:
    def gap(d: dict[str, Any]) -> None:
        d["input_mfs"]["Z"]["params"] = [-0.5, 0.0, 0.1]
        d["input_mfs"]["PM"]["params"] = [0.2, 0.5, 1.0]  # nothing covers [0.1, 0.2]

    msg = load_error(write_variant(tmp_path, gap))
    assert "input_mfs" in msg and "cover" in msg and "0.1" in msg


def test_bad_resolution(tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["output_resolution"] = 5

    msg = load_error(write_variant(tmp_path, edit))
    assert "output_resolution" in msg and ">= 11" in msg


def test_malformed_yaml(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("rules: [[NL, NM\ninput_mfs: {NL: ]\n", encoding="utf-8")
    msg = load_error(path)
    assert "YAML syntax error" in msg and "line" in msg and "broken.yaml" in msg


def test_missing_file(tmp_path: Path) -> None:
    msg = load_error(tmp_path / "no_such_table.yaml")
    assert "file not found" in msg and "no_such_table.yaml" in msg


def test_top_level_must_be_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- NL\n- NM\n", encoding="utf-8")
    msg = load_error(path)
    assert "mapping" in msg and "rules" in msg


def test_embedded_field_prefix(rb: FuzzyRuleBase) -> None:
    data = rule_base_to_dict(rb)
    data["rules"][0][0] = "big"
    with pytest.raises(ConfigError) as info:
        rule_base_from_dict(data, path="scenario.yaml", field_prefix="controller.fuzzy")
    assert info.value.path == "scenario.yaml"
    assert info.value.field == "controller.fuzzy.rules[0][0]"


def test_dataclass_validation(rb: FuzzyRuleBase) -> None:
    with pytest.raises(ConfigError, match="labels NL, NM, Z, PM, PL in this order"):
        FuzzyRuleBase(input_mfs=rb.input_mfs[::-1], output_mfs=rb.output_mfs, rules=rb.rules)
    with pytest.raises(ConfigError, match="lo < hi"):
        FuzzyRuleBase(
            input_universe=(1.0, -1.0),
            input_mfs=rb.input_mfs,
            output_mfs=rb.output_mfs,
            rules=rb.rules,
        )
    with pytest.raises(ConfigError, match="exactly 4 numbers"):
        MembershipFunction("NL", "trapmf", (-1.0, -0.5, 0.0))
    with pytest.raises(ConfigError, match="finite"):
        MembershipFunction("NL", "trimf", (-1.0, float("nan"), 0.0))
    mf = MembershipFunction("Z", "trimf", (-0.5, 0, 0.5))
    assert mf.params == (-0.5, 0.0, 0.5)
    np.testing.assert_allclose(mf(np.array([-0.5, -0.25, 0.0, 0.3, 0.6])), [0, 0.5, 1, 0.4, 0])


def test_surface_cache_between_processes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A surface built once is read back from CT_PIN_CACHE_DIR, equal to the built one; a
    corrupt file is rebuilt; an empty CT_PIN_CACHE_DIR turns the cache off."""
    from ct_pin.control import fuzzy as fz

    rb = fz.paper_rule_base()
    monkeypatch.setenv("CT_PIN_CACHE_DIR", str(tmp_path))
    built = fz.FuzzySurface(rb, n_grid=21)
    files = list((tmp_path / "fl-surfaces").glob("*.npy"))
    assert len(files) == 1

    def no_inference(*args: object, **kwargs: object) -> None:
        raise AssertionError("recomputed although cached")

    with monkeypatch.context() as m:
        m.setattr(fz, "mamdani_exact", no_inference)
        again = fz.FuzzySurface(rb, n_grid=21)
    np.testing.assert_array_equal(again.values, built.values)
    files[0].write_bytes(b"not a numpy file")
    np.testing.assert_array_equal(fz.FuzzySurface(rb, n_grid=21).values, built.values)
    other = fz.FuzzySurface(rb, n_grid=23)  # another grid: another entry
    assert other.values.shape == (23, 23)
    assert len(list((tmp_path / "fl-surfaces").glob("*.npy"))) == 2
    monkeypatch.setenv("CT_PIN_CACHE_DIR", "")
    assert fz._surface_cache_file(rb, 21) is None
