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
    hint = "regenerate: python -m ct_pin.config.scenario > docs/config.md"
    assert doc == config_reference_markdown(), hint
