"""Scenario validation: every error names the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from ct_pin.config.scenario import (
    load_scenario,
    replace_field,
    scenario_from_dict,
    scenario_to_dict,
)
from ct_pin.errors import ConfigError, CtPinError
from tests.conftest import CONFIGS


def test_shipped_configs_load() -> None:
    for p in sorted(CONFIGS.glob("*.yaml")):
        sc = load_scenario(p)
        assert sc.urdf_path.exists(), p


def test_paper_config_has_exactly_the_papers_gains() -> None:
    g = load_scenario(CONFIGS / "paper_triangle.yaml").controller.gains
    assert g.kp == (0.05, 0.1, 0.1) and g.kd == (6.0, 6.0, 0.9)
    assert g.kp_eta == (0.1, 0.1, 0.01) and g.kd_eta == (0.001, 0.001, 0.001)
    assert g.kpz == 4.0
    assert g.K == (0.1, 0.1, 0.1, 0.004, 0.008, 0.001)
    assert g.Omega == (0.1, 0.1, 0.1, 0.01, 0.01, 0.01)
    assert g.Psi == (0.01,) * 6


@pytest.mark.parametrize(
    ("data", "field", "words"),
    [
        ({"controler": {}}, "controler", "valid keys"),
        ({"rates": {"control_hz": 300}}, "rates.control_hz", "whole number"),
        ({"rotors": {"thrust_min": 5, "thrust_max": 4}}, "rotors.thrust_max", "greater than"),
        ({"duration": -1}, "duration", "> 0"),
        ({"duration": "long"}, "duration", "number"),
        ({"goal": {"position": [1, 2]}}, "goal.position", "3 numbers"),
        ({"goal": {"position": [100, 0, 0]}}, "goal", "workspace"),
        ({"controller": {"type": "pid"}}, "controller.type", "'fuzzy'"),
        ({"controller": {"gains": {"kp": [0.1, -1, 0.1]}}}, "controller.gains.kp", "> 0"),
        ({"sensors": {"delay_steps": 3}}, "sensors.delay_steps", "0 or 1"),
        (
            {"allocator": {"type": "qp", "solver": "no_such_solver"}},
            "allocator.solver",
            "also valid: structured",
        ),
    ],
)
def test_bad_values_name_file_and_field(data: dict, field: str, words: str) -> None:
    with pytest.raises(ConfigError) as e:
        scenario_from_dict(data, "bad.yaml")
    msg = str(e.value)
    assert msg.startswith("bad.yaml: ")
    assert field in msg
    assert words in msg
    assert isinstance(e.value, ValueError) and isinstance(e.value, CtPinError)


def test_structured_qp_solver_is_accepted() -> None:
    sc = scenario_from_dict({"allocator": {"type": "qp", "solver": "structured"}}, "s.yaml")
    assert sc.allocator.solver == "structured"


def test_yaml_syntax_error_gives_line(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("name: x\nduration: [1, 2\nseed: 3\n")
    with pytest.raises(ConfigError, match=r"s\.yaml: line \d+: YAML syntax error"):
        load_scenario(p)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_round_trip_and_replace() -> None:
    sc = load_scenario(CONFIGS / "paper_triangle_tuned.yaml")
    again = scenario_from_dict(scenario_to_dict(sc), sc.source)
    assert again.urdf_path.resolve() == sc.urdf_path.resolve()
    assert again.controller == sc.controller and again.rates == sc.rates and again.goal == sc.goal
    short = replace_field(sc, "duration", 2.0)
    assert short.duration == 2.0 and short.controller == sc.controller
    with pytest.raises(ConfigError, match="no such field"):
        replace_field(sc, "controller.nope", 1)


def test_docs_config_md_is_current() -> None:
    from ct_pin.config.scenario import config_reference_markdown

    doc = (CONFIGS.parent / "docs" / "config.md").read_text()
    hint = "regenerate: python -m ct_pin.config > docs/config.md"
    assert doc == config_reference_markdown(), hint


# ---------------------------------------------------------------------------- base: and --set
def _yaml(p: Path, text: str) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def test_base_and_set_follow_one_merge_rule(tmp_path: Path) -> None:
    _yaml(
        tmp_path / "base.yaml",
        "urdf: " + str(CONFIGS.parent / "urdf" / "paper_triangle.urdf") + "\n"
        "controller: {type: linear, thrust_law: feedforward, gains: {kpz: 3.0}}\n"
        "faults: [{kind: drone_lost, drone: 2}, {kind: sensor_dropout, at: 1}]\n",
    )
    child = _yaml(
        tmp_path / "child.yaml",
        "base: base.yaml\ncontroller: {type: fuzzy, gains: {kp: [0.2, 0.2, 0.2]}}\n"
        "faults: [{kind: rotor_stuck}]\n",
    )
    sc = load_scenario(child)
    # a mapping merges field by field (deep), a list replaces
    assert sc.controller.type == "fuzzy" and sc.controller.thrust_law == "feedforward"
    assert sc.controller.gains.kp == (0.2, 0.2, 0.2) and sc.controller.gains.kpz == 3.0
    assert [f.kind for f in sc.faults] == ["rotor_stuck"]
    # --set follows the same rule: `controller={type: linear}` keeps the other controller fields
    lin = replace_field(sc, "controller", {"type": "linear", "gains": {"kpz": 5}})
    assert lin.controller.type == "linear" and lin.controller.thrust_law == "feedforward"
    assert lin.controller.gains.kp == (0.2, 0.2, 0.2) and lin.controller.gains.kpz == 5.0
    assert replace_field(sc, "faults", []).faults == ()
    assert replace_field(sc, "controller.gains.kp[1]", 0.5).controller.gains.kp == (0.2, 0.5, 0.2)
    assert replace_field(sc, "faults[0].at", "1e1").faults[0].at == 10.0
    with pytest.raises(ConfigError) as e:
        replace_field(sc, "controller", {"type": "pid"})
    assert e.value.field == "controller.type" and "'fuzzy' or 'linear'" in str(e.value)
    with pytest.raises(ConfigError, match="not a vector"):
        replace_field(sc, "duration[0]", 1)


def test_relative_urdf_of_a_base_is_relative_to_the_base(tmp_path: Path) -> None:
    urdf = (CONFIGS.parent / "urdf" / "paper_triangle.urdf").read_text()
    _yaml(tmp_path / "common" / "robots" / "a.urdf", urdf)
    _yaml(tmp_path / "common" / "base.yaml", "urdf: robots/a.urdf\n")
    child = _yaml(tmp_path / "studies" / "child.yaml", "base: ../common/base.yaml\nduration: 2\n")
    assert load_scenario(child).urdf_path == tmp_path / "common" / "robots" / "a.urdf"
    # the child's own relative urdf is relative to the child
    _yaml(tmp_path / "studies" / "b.urdf", urdf)
    own = _yaml(tmp_path / "studies" / "own.yaml", "base: ../common/base.yaml\nurdf: b.urdf\n")
    assert load_scenario(own).urdf_path.resolve() == tmp_path / "studies" / "b.urdf"


def test_relative_rules_of_a_base_are_relative_to_the_base(tmp_path: Path) -> None:
    from ct_pin.control.fuzzy import load_rule_base, paper_rule_base

    table = (CONFIGS / "fuzzy" / "paper_table1.yaml").read_text()
    _yaml(tmp_path / "common" / "fuzzy" / "t.yaml", table)
    _yaml(
        tmp_path / "common" / "base.yaml",
        f"urdf: {CONFIGS.parent / 'urdf' / 'paper_triangle.urdf'}\n"
        "controller: {fuzzy: {rules: fuzzy/t.yaml}}\n",
    )
    child = _yaml(tmp_path / "studies" / "child.yaml", "base: ../common/base.yaml\n")
    rules = load_scenario(child).controller.fuzzy.rules
    assert Path(rules) == tmp_path / "common" / "fuzzy" / "t.yaml"
    assert load_rule_base(rules) == paper_rule_base()
    # `paper` is a name, not a path; a child's own relative rules are relative to the child
    paper = _yaml(
        tmp_path / "studies" / "paper.yaml",
        "base: ../common/base.yaml\ncontroller: {fuzzy: {rules: paper}}\n",
    )
    assert load_scenario(paper).controller.fuzzy.rules == "paper"
    mine = _yaml(
        tmp_path / "studies" / "mine.yaml",
        "base: ../common/base.yaml\ncontroller: {fuzzy: {rules: t.yaml}}\n",
    )
    assert load_scenario(mine).controller.fuzzy.rules == "t.yaml"  # next to mine.yaml
