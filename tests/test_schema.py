"""The one YAML schema mechanism (ct_pin/config/schema.py) behind scenarios, sweeps, shapes and
rule bases: random trees never escape as anything but a CtPinError, and every kind of file names
the file, the dotted field path and what would be valid.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ct_pin.config import schema
from ct_pin.config.scenario import (
    Scenario,
    load_scenario,
    replace_field,
    scenario_from_dict,
    scenario_to_dict,
)
from ct_pin.config.schema import Length, Range
from ct_pin.control.fuzzy import LABELS, load_rule_base, paper_rule_base, rule_base_to_dict
from ct_pin.errors import ConfigError, CtPinError
from ct_pin.model.shapes import SHAPE_KEYS, ShapeError, load_shape
from tests.conftest import CONFIGS


# ---------------------------------------------------------------------------- random trees
def _field_names(cls: type) -> set[str]:
    """Every field name of a format and the formats it nests."""
    out: set[str] = set()
    hints = typing.get_type_hints(cls)
    for name in schema.keys(cls):
        out.add(name)
        for tp in (hints[name], *typing.get_args(hints[name])):
            if dataclasses.is_dataclass(tp):
                out |= _field_names(typing.cast(type, tp))
    return out


def _paths(cls: type, prefix: str = "") -> list[str]:
    out = []
    hints = typing.get_type_hints(cls)
    for name in schema.keys(cls):
        p = f"{prefix}.{name}" if prefix else name
        out.append(p)
        tp = hints[name]
        args = typing.get_args(tp)
        if dataclasses.is_dataclass(tp):
            out += _paths(typing.cast(type, tp), p)
        elif args and dataclasses.is_dataclass(args[0]):
            out += _paths(typing.cast(type, args[0]), f"{p}[0]")
        elif typing.get_origin(tp) is tuple:
            out += [f"{p}[0]", f"{p}[2]", f"{p}[5]"]
    return out


NAMES = sorted(_field_names(Scenario))
PATHS = _paths(Scenario)
CHOICES = ["fuzzy", "linear", "qp", "pinv", "weighted_pinv", "rk4", "euler", "staged", "paper"]
CHOICES += ["drone_lost", "sensor_bias", "lambda", "exact", "structured", "daqp", "nope"]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-100, max_value=100),
    st.sampled_from(["1e3", "-2.5e-1", ".inf", "nan", "1_000", "1_", "0x10", "", " 3 "]),
    st.from_regex(r"[-+]?[0-9_.eE]{1,6}", fullmatch=True),
    st.sampled_from(CHOICES),
    st.text(max_size=6),
)
keys = st.one_of(st.sampled_from(NAMES), st.text(max_size=6), st.integers(0, 3), st.none())
trees = st.recursive(
    scalars,
    lambda kids: st.one_of(
        st.lists(kids, max_size=7),
        st.dictionaries(keys, kids, max_size=4),
    ),
    max_leaves=25,
)
top_level = st.one_of(
    st.dictionaries(st.sampled_from(schema.keys(Scenario)), trees, max_size=5),
    st.dictionaries(keys, trees, max_size=4),
    trees,
)
set_paths = st.one_of(
    st.sampled_from(PATHS),
    st.sampled_from(PATHS),
    st.text(max_size=12),
    st.sampled_from(["", ".", "a..b", "kp[", "x[-1]", "goal.position[99999999999999999999]"]),
)
set_values = st.one_of(
    st.sampled_from(["1e3", "5", "0.5", "-1", "[1, 2, 3]", "[]", "{type: linear}", "true", "qp"]),
    scalars.map(yaml.safe_dump),
    trees.map(yaml.safe_dump),
    st.text(max_size=10),
)
BASE = scenario_from_dict({}, "<dict>")


def _same_modulo_paths(a: Scenario, b: Scenario) -> bool:
    def strip(sc: Scenario) -> Scenario:
        fz = dataclasses.replace(sc.controller.fuzzy, rules="")
        return dataclasses.replace(
            sc, urdf="", controller=dataclasses.replace(sc.controller, fuzzy=fz)
        )

    return strip(a) == strip(b)


def _check(sc: Scenario) -> None:
    assert isinstance(sc, Scenario)
    again = scenario_from_dict(scenario_to_dict(sc), sc.source)  # a valid scenario round-trips
    assert _same_modulo_paths(again, sc)  # path fields are saved absolute (scenario_to_dict)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=top_level, overrides=st.lists(st.tuples(set_paths, set_values), max_size=3))
def test_random_trees_give_a_scenario_or_a_ct_pin_error(
    data: Any, overrides: list[tuple[str, str]]
) -> None:
    try:
        sc = scenario_from_dict(data, "random.yaml")
    except CtPinError:
        sc = BASE
    else:
        _check(sc)
    for key, text in overrides:  # as ``ct-pin run --set key=text`` does
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            continue  # the command line reports this as a CtPinError
        try:
            sc = replace_field(sc, key, value)
        except CtPinError:
            continue
        _check(sc)


# ---------------------------------------------------------------------------- the mechanism
@dataclasses.dataclass(frozen=True)
class _Inner:
    """Test format."""

    mode: Literal["a", "b"] = "a"
    gain: Annotated[float, Range(gt=0)] = 1.0


@dataclasses.dataclass(frozen=True)
class _Outer:
    """Test format."""

    count: int
    items: tuple[_Inner, ...] = ()
    pair: tuple[float, float] = (0.0, 1.0)
    tags: Annotated[tuple[str, ...], Length(1, 2)] = ("x",)
    table: dict[str, int] = dataclasses.field(default_factory=dict)
    either: Literal["auto"] | tuple[float, ...] = "auto"

    def __post_init__(self) -> None:
        if self.pair[0] > self.pair[1]:
            raise schema.InvalidError("pair", "must be ordered low, high")


@pytest.mark.parametrize(
    ("data", "field", "words"),
    [
        ({}, "count", "missing required key; required keys here: count"),
        ({"count": 1, "itmes": []}, "itmes", "did you mean items?"),
        ({"count": True}, "count", "must be an integer, got True"),
        ({"count": 1.5}, "count", "must be an integer"),
        ({"count": 1, "items": [{}, {"mode": "c"}]}, "items[1].mode", "'a' or 'b', got 'c'"),
        ({"count": 1, "items": [{"gain": 0}]}, "items[0].gain", "must be a number > 0, got 0"),
        ({"count": 1, "items": [{"gain": float("nan")}]}, "items[0].gain", "finite"),
        ({"count": 1, "pair": [2, 1]}, "pair", "must be ordered"),
        ({"count": 1, "pair": [1]}, "pair", "a list of 2 numbers"),
        ({"count": 1, "tags": []}, "tags", "with 1 or 2 elements"),
        ({"count": 1, "table": {"k": "v"}}, "table.k", "an integer"),
        ({"count": 1, "either": "manual"}, "either", "'auto' or a list of numbers"),
        ({"count": 1, "either": [1, "x"]}, "either[1]", "a number"),
        ([], None, "the top level must be a mapping with keys count, items"),
    ],
)
def test_build_names_field_and_what_is_valid(data: Any, field: str | None, words: str) -> None:
    with pytest.raises(ConfigError) as e:
        schema.build(_Outer, data, "f.yaml")
    assert e.value.path == "f.yaml" and e.value.field == field
    assert words in e.value.detail


def test_numbers_yaml_reads_as_text_are_numbers() -> None:
    out = schema.build(_Outer, yaml.safe_load("count: 1e3\npair: [1e-3, 2]\n"), "f.yaml")
    assert out.count == 1000 and out.pair == (0.001, 2.0)
    assert isinstance(out.pair[1], float)


def test_merge_and_assign_follow_one_rule() -> None:
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 1}
    assert schema.merge(base, {"a": {"y": [3]}}) == {"a": {"x": 1, "y": [3]}, "b": 1}
    assert schema.merge(base, {"a": 5}) == {"a": 5, "b": 1}
    d = {"count": 1, "items": [{"mode": "a", "gain": 2.0}], "pair": [0.0, 1.0]}
    d = schema.assign(_Outer, d, "items[0]", {"mode": "b"}, "f.yaml")
    assert d["items"] == [{"mode": "b", "gain": 2.0}]
    d = schema.assign(_Outer, d, "pair[1]", 7, "f.yaml")
    assert schema.build(_Outer, d, "f.yaml").pair == (0.0, 7.0)
    with pytest.raises(ConfigError, match="index out of range: items has 1 elements"):
        schema.assign(_Outer, d, "items[3].mode", "a", "f.yaml")


# ---------------------------------------------------------------------------- every file kind
def test_scenario_file_error_names_file_field_and_choices(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("controller:\n  gains:\n    kp: [0.1, 0.1, -1]\nduration: 1e3\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert str(e.value) == f"{p}: controller.gains.kp[2]: must be a number > 0, got -1"
    p.write_text("duration: 1e3\nfaults: [{kind: drone_lost}, {kind: rotor_lost}]\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert e.value.field == "faults[1].kind"
    assert "one of 'rotor_effectiveness', 'rotor_stuck', 'drone_lost'," in str(e.value)
    assert str(e.value).endswith("got 'rotor_lost'")
    p.write_text("duration: 1e3\n")
    assert load_scenario(p).duration == 1000.0


def test_shape_file_error_names_file_field_and_choices(tmp_path: Path) -> None:
    p = tmp_path / "plate.yaml"
    p.write_text("preset: rectangle\nsize: [0.6, 0.4]\nmass: 1e0\nmounts: corners\n")
    with pytest.raises(ShapeError) as e:
        load_shape(p)
    assert e.value.path == str(p) and e.value.field == "mounts"
    assert "'vertices' or 'boundary' or a list of lists of numbers" in str(e.value)
    p.write_text("preset: rectangle\nsize: [0.6, 0.4]\nmass: 1e0\nvertices: [[0, 0], [1]]\n")
    with pytest.raises(ShapeError) as e:
        load_shape(p)
    assert e.value.field == "vertices[1]" and "a list of 2 numbers" in str(e.value)
    p.write_text("preset: rectangle\nsize: [0.6, 0.4]\nmass: 1e0\n")
    assert load_shape(p).mass == 1.0


def test_shape_keys_are_the_shape_format() -> None:
    from ct_pin.model.shapes import _ShapeFile

    assert tuple(SHAPE_KEYS) == schema.keys(_ShapeFile)


def test_rule_base_file_error_names_file_field_and_choices(tmp_path: Path) -> None:
    from ct_pin.control.fuzzy import _Label

    assert typing.get_args(_Label) == LABELS
    data = rule_base_to_dict(paper_rule_base())
    data["output_resolution"] = "2e3"
    data["input_mfs"]["NM"]["kind"] = "gauss"
    p = tmp_path / "rules.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_rule_base(p)
    assert e.value.path == str(p) and e.value.field == "input_mfs.NM.kind"
    assert "'trimf' or 'trapmf', got 'gauss'" in str(e.value)
    data["input_mfs"]["NM"]["kind"] = "trimf"
    p.write_text(yaml.safe_dump(data))
    assert load_rule_base(p).output_resolution == 2000


def test_sweep_file_error_names_file_field_and_choices(tmp_path: Path) -> None:
    pytest.importorskip("dask")
    from ct_pin.experiments.sweep import load_sweep

    tuned = Path(__file__).parent.parent / "configs" / "paper_triangle_tuned.yaml"
    p = tmp_path / "s.yaml"
    head = f"base: {tuned}\nsuccess: {{max_final_error_m: 5e-2}}\n"
    p.write_text(head + "grid:\n  noise:\n    seed: [1, 2]\n    duration: {linspace: [1, 2]}\n")
    with pytest.raises(ConfigError) as e:
        load_sweep(p)
    assert e.value.path == str(p) and e.value.field == "grid.noise.duration.linspace"
    assert "must be [low, high, count] (count an integer >= 1), got [1, 2]" in str(e.value)
    p.write_text(head + "random: {samples: 2, vars: {seed: {binomial: [3, 1]}}}\n")
    with pytest.raises(ConfigError) as e:
        load_sweep(p)
    assert e.value.field == "random.vars.seed.binomial"
    assert "uniform, loguniform, normal, integers, choice" in str(e.value)
    p.write_text(head + "grid: {controller.gains.kpp: [1]}\n")
    with pytest.raises(ConfigError) as e:
        load_sweep(p)
    assert e.value.field == "grid.controller.gains.kpp" and "did you mean kp?" in str(e.value)
    p.write_text(head + "grid: {duration: {linspace: [1, 2, 1e1]}}\n")
    spec = load_sweep(p)
    assert spec.max_final_error_m == 0.05 and spec.n_points == 10


# ---------------------------------------------------------------------------- the whole loader
NASTY_TEXT = st.sampled_from(
    [
        "duration: " + "[" * 3000 + "]" * 3000,
        "{" * 2000,
        "controller: " + "{a: " * 400 + "1" + "}" * 400,
        "\x00\x01",
        ": : :",
        "base: base.yaml\nbase: base.yaml\n",
        "duration: *nope\n",
        "a: &x [*x]\n",
        "!!python/object/apply:os.system [echo]\n",
        "duration: 1e3\nseed: '7'\n",
        "\ufeffduration: 2\n",
        "- 1\n- 2\n",
    ]
)
SET_ITEMS = st.one_of(
    st.tuples(set_paths, set_values).map(lambda kv: f"{kv[0]}={kv[1]}"),
    st.sampled_from(
        [
            "duration",
            "=",
            "=5",
            "goal=" + "[" * 3000,
            "controller={type: linear}",
            "seed=-1",
            "controller.fuzzy.rules=../nope.yaml",
            "urdf=5",
            "name=../../x",
            "faults=[{}]",
        ]
    ),
    st.text(max_size=20),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    child=st.one_of(top_level.map(yaml.safe_dump), NASTY_TEXT, st.text(max_size=40)),
    base=st.one_of(st.none(), top_level.map(yaml.safe_dump), NASTY_TEXT),
    allocator=st.sampled_from([None, "qp", "weighted_pinv", "magic", "mod:Cls", ""]),
    items=st.lists(SET_ITEMS, max_size=4),
)
def test_random_files_bases_and_set_strings_give_a_scenario_or_a_ct_pin_error(
    child: str, base: str | None, allocator: str | None, items: list[str]
) -> None:
    """As ``ct-pin run FILE --allocator A --set ...`` loads: a YAML file (text, not a tree: it
    may not even parse), perhaps built on a ``base:`` file, then ``--set`` strings."""
    import tempfile

    from ct_pin.experiments.loading import load_with_overrides

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        path = folder / "child.yaml"
        if base is not None:
            (folder / "base.yaml").write_text(base, encoding="utf-8")
            child = "base: base.yaml\n" + child if not child.startswith("base:") else child
        path.write_text(child, encoding="utf-8")
        try:
            sc = load_with_overrides(path, allocator, items)
        except CtPinError:
            return
        assert isinstance(sc, Scenario)
        again = scenario_from_dict(scenario_to_dict(sc), sc.source)  # it saves and reloads
        assert _same_modulo_paths(again, sc)


def test_set_and_base_follow_one_merge_rule_and_base_paths_mean_the_base_folder(
    tmp_path: Path,
) -> None:
    """Verified, not redone (the schema work): ``--set controller={type: linear}`` keeps the
    other controller fields as ``base:`` does; a base file's relative ``rules:`` is its own."""
    from ct_pin.experiments.loading import load_with_overrides

    lib = tmp_path / "lib"
    lib.mkdir()
    rules = (Path(__file__).parent.parent / "configs" / "fuzzy" / "paper_table1.yaml").read_text()
    (lib / "rules.yaml").write_text(rules)
    (lib / "base.yaml").write_text(
        "controller: {thrust_law: feedforward, fuzzy: {rules: rules.yaml, grid: 101}}\n"
    )
    child = tmp_path / "child.yaml"
    child.write_text("base: lib/base.yaml\ncontroller: {type: linear}\n")
    via_base = load_scenario(child)
    via_set = load_with_overrides(lib / "base.yaml", None, ["controller={type: linear}"])
    for sc in (via_base, via_set):
        c = sc.controller
        assert (c.type, c.thrust_law, c.fuzzy.grid) == ("linear", "feedforward", 101)
        assert (
            Path(sc.controller.fuzzy.rules).resolve() == (lib / "rules.yaml").resolve()
            or (Path(sc.source).parent / sc.controller.fuzzy.rules).resolve()
            == (lib / "rules.yaml").resolve()
        )


def test_overrides_are_validated_together_so_their_order_does_not_matter() -> None:
    """``--allocator qp`` on a scenario with ``per_drone_belief`` is invalid alone and valid
    with ``--set estimation.per_drone_belief=false``: the overrides are set, then the
    scenario is checked once, whichever comes first; one bad value still names its field,
    and the same result comes from replacing the fields one at a time in a valid order."""
    from ct_pin.config.scenario import load_scenario, replace_field, replace_fields
    from ct_pin.experiments.loading import load_with_overrides

    path = CONFIGS / "estimation" / "both_wrong.yaml"
    sets = ["estimation.per_drone_belief=true", "estimation.per_drone_belief=false"]
    sc = load_with_overrides(path, "qp", sets)
    assert sc.allocator.type == "qp" and not sc.estimation.per_drone_belief
    with pytest.raises(ConfigError, match="per_drone_belief"):
        load_with_overrides(path, "qp", sets[:1])
    with pytest.raises(ConfigError, match="duration"):
        load_with_overrides(path, "qp", [*sets, "duration=-1"])
    one_by_one = replace_field(load_scenario(path), "allocator.type", "qp")
    together = replace_fields(load_scenario(path), [("estimation.feed_back", True),
                                                    ("allocator.type", "qp")])  # fmt: skip
    assert scenario_to_dict(together) == scenario_to_dict(one_by_one)
