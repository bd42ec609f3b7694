"""The QP's plan against what the drones fly: thrust law, derived margins, the named cases.

Issue: a QP allocation inside its box lost to clipping, and qp with the paper thrust law ran
away. The causes (docs/allocation.md, "Thrust law" and "Margin") and what fixes them:

- the ``paper`` law gives every drone ``m_o / n`` of the weight whatever the allocation: an
  allocator that plans unequal vertical shares is refused with it, at load, in one line;
- a fixed 0.5 N margin ate a plate's hover headroom: the derived margins leave the plan room;
- the named cases of ``configs/allocation/`` fly as the README says.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from ct_pin.config.scenario import (
    ControllerConfig,
    load_scenario,
    replace_field,
    thrust_law_conflict,
)
from ct_pin.control.allocation import (
    HEADROOM_SHARE_ABOVE,
    HEADROOM_SHARE_BELOW,
    HOVER_ROOM_SHARE,
    AllocationLimits,
    QpAllocator,
    build_allocation_qp,
    derived_margin,
    hover_margin_below,
    limits_holding_hover,
)
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import paper_rule_base
from ct_pin.control.reference import Reference
from ct_pin.errors import ConfigError
from ct_pin.experiments.loading import load_with_overrides
from ct_pin.model.feasibility import hover_feasibility
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.shapes import write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import object_state
from ct_pin.sim.run import build, run
from tests import stage_calls as calls
from tests.conftest import CONFIGS

TUNED = CONFIGS / "paper_triangle_tuned.yaml"
CASES = CONFIGS / "allocation"
ROOT = CONFIGS.parent


# ------------------------------------------------------------------------ thrust law
@pytest.mark.parametrize("allocator", ["weighted_pinv", "qp"])
def test_the_paper_law_with_an_unequal_share_allocator_is_refused_in_one_line(
    allocator: str, tmp_path: Path
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"base: {TUNED}\nallocator: {{type: {allocator}}}\n")
    with pytest.raises(ConfigError) as err:
        load_scenario(bad)
    message = str(err.value)
    assert "\n" not in message
    assert str(bad) in message and "controller.thrust_law" in message
    assert "feedforward" in message
    # the same scenario built in Python is refused when the run is built
    sc = replace_field(load_scenario(TUNED), "allocator.type", allocator)
    with pytest.raises(ConfigError, match=r"controller\.thrust_law"):
        build(sc)


def test_overrides_that_fix_the_thrust_law_are_applied_before_the_check() -> None:
    sc = load_with_overrides(TUNED, "qp", ["controller.thrust_law=feedforward"])
    assert thrust_law_conflict(sc) is None
    # compare flies such an allocator with the feedforward law instead of refusing
    adapted = load_with_overrides(TUNED, "qp", [], adapt_thrust_law=True)
    assert adapted.controller.thrust_law == "feedforward"
    kept = load_with_overrides(TUNED, "pinv", [], adapt_thrust_law=True)
    assert kept.controller.thrust_law == "paper"


# ------------------------------------------------------------------------ margins
def test_derived_margin_is_the_allowance_capped_by_a_share_of_the_headroom() -> None:
    rng = np.random.default_rng(3)
    for allowance, up, down in rng.uniform(-1.0, 4.0, size=(200, 3)):
        above, below = derived_margin(allowance, up, down)
        assert above == pytest.approx(max(0.0, min(allowance, HEADROOM_SHARE_ABOVE * up)))
        assert below == pytest.approx(max(0.0, min(allowance, HEADROOM_SHARE_BELOW * down)))
        # the plan keeps part of each headroom: the margin box still holds the hover
        assert above <= max(0.0, up) and below <= max(0.0, down)


@pytest.mark.parametrize("fl_inputs", ["demand", "feedback"])
def test_the_feedback_allowance_bounds_what_the_attitude_loop_adds(
    paper_model: AssemblyModel, fl_inputs: str
) -> None:
    """At zero attitude error and rate, drone_step's rotor thrusts differ from the plan's (the
    collective's equal split, and with ``fl_inputs: feedback`` the mixer's share of the planned
    torques, which pass 1:1) by at most the allowance. With ``demand`` the planned torques go
    through the FL, whose corner (largest output on both axes) reaches the allowance exactly."""
    cfg = dataclasses.replace(ControllerConfig(), thrust_law="feedforward", fl_inputs=fl_inputs)
    c = DroneControllers(paper_model.geometry, cfg, paper_rule_base(), 0.0, 1e3, 0.016)
    allowance = c.feedback_thrust_allowance()
    st = object_state(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), 0.0)
    ref = Reference(*(np.zeros(3),) * 5, np.zeros(6), np.zeros(3))
    n = paper_model.n
    worst = 0.0
    corners = list(itertools.product([-3.0, 3.0], repeat=4))  # beyond +-1: the FL saturates
    rng = np.random.default_rng(0)
    demands = [np.array(x) for x in corners] + list(rng.uniform(-3, 3, size=(200, 4)))
    for d in demands:
        F = np.zeros((n, 6))
        F[:, 2] = 40.0  # no rotor reaches 0 N: the planned torques pass unclipped
        # FL inputs [pitch force, roll force, pitch torque, roll torque] = u[0, 1, 4, 3] scaled
        F[:, 0], F[:, 1] = d[0] / c.fl_scale[0], d[1] / c.fl_scale[1]
        F[:, 4], F[:, 3] = d[2] / c.fl_scale[2], d[3] / c.fl_scale[3]
        out = calls.step(c, st, ref, F, F, np.zeros((n, 6)), 1e-3)
        plan = np.zeros((n, 4))  # [collective; planned torques in sensor axes] (level: R = I)
        plan[:, 0] = out["collective"]
        if fl_inputs == "feedback":
            roll_pitch = np.concatenate([F[:, 3:5], np.zeros((n, 1))], axis=1)  # body axes
            plan[:, 1:] = np.einsum("nji,nj->ni", c.R_body_sensor, roll_pitch)
        spread = np.abs(out["thrust"] - np.einsum("nij,nj->ni", c.mixers, plan)).max()
        assert spread <= allowance * (1 + 1e-9)
        worst = max(worst, spread)
    if fl_inputs == "demand":
        assert worst == pytest.approx(allowance, rel=1e-6)


# ------------------------------------------------------------------------ named cases
def _fly(config: Path, allocator: str) -> dict:
    sc = load_scenario(config)
    return run(replace_field(sc, "allocator.type", allocator)).summary


def test_upper_bound_case_qp_does_no_worse_than_clipping() -> None:
    """configs/allocation/upper_bound.yaml: qp within 2 cm at 30 s, no worse than clipped
    weighted_pinv, and with far fewer saturated steps (its plan is what flies)."""
    qp = _fly(CASES / "upper_bound.yaml", "qp")
    clipped = _fly(CASES / "upper_bound.yaml", "weighted_pinv")
    assert qp["exit_status"] == "completed"
    assert qp["final_position_error_m"] < 0.02
    assert qp["final_position_error_m"] <= clipped["final_position_error_m"]
    assert clipped["saturated_fraction"] > 0.9  # a rotor at its bound all along
    assert qp["saturated_fraction"] < 0.5 * clipped["saturated_fraction"]


def test_lower_bound_case_qp_flies_where_clipping_tips_over() -> None:
    """configs/allocation/lower_bound.yaml: clipped weighted_pinv diverges; qp flies to 2 cm
    and its rotors stay inside [thrust_min, thrust_max] without clipping in 99 % of steps."""
    qp = _fly(CASES / "lower_bound.yaml", "qp")
    clipped = _fly(CASES / "lower_bound.yaml", "weighted_pinv")
    assert clipped["exit_status"].startswith("diverged")
    assert qp["exit_status"] == "completed"
    assert qp["final_position_error_m"] < 0.02
    assert qp["saturated_fraction"] < 0.01


# ------------------------------------------------------------------------ box holding hover
def _plate(tmp_path: Path, mass_kg: float, cg_m: tuple[float, float]) -> AssemblyGeometry:
    """rectangle_4's plate (urdf/shapes/rectangle_4.yaml) with another mass and CG."""
    shape = yaml.safe_load((ROOT / "urdf" / "shapes" / "rectangle_4.yaml").read_text())
    shape.update(mass=mass_kg, cg=[cg_m[0], cg_m[1], 0.0])
    urdf = tmp_path / "plate.urdf"
    write_shape(shape, urdf)
    return AssemblyModel(urdf).geometry


def test_the_qp_box_holds_a_binding_hover_with_room_above(tmp_path: Path) -> None:
    """A heavy payload 0.23 m off centre toward drone 3 (the allocation envelope's rectangle,
    1.8 kg, rotors [0, 5] N, contact torques within the FL's 0.28 N m): with the margins
    derived side by side (the drones' allowance is far above either headroom) the box holds
    the level hover with almost no room, and the run's first demand (a 4 % climb and 1.08 N
    toward the goal on each axis) is out of reach for the hard QP (daqp: infeasible); the
    QP's own box (margin below capped) holds it exactly, and holds a hover split that keeps
    ``HOVER_ROOM_SHARE`` of the room to the box's top free."""
    qpsolvers = pytest.importorskip("qpsolvers")
    geo = _plate(tmp_path, 1.8, (0.2318 * 0.3 / 0.3606, 0.2318 * 0.2 / 0.3606))
    hi, drag, allowance = 5.0, 0.016, 6.5  # allowance: the envelope's gain-scaled drones (N)
    hover = hover_feasibility(geo, 0.0, hi, drag)
    above, below = derived_margin(
        allowance, hi - hover.min_max_thrust, hover.max_min_thrust, shared_bounds=True
    )
    assert hover.feasible and 0.0 < above < allowance and 0.0 < below < allowance
    derived = AllocationLimits(0.0, hi, margin=above, margin_below=below, torque_max=0.28)
    weight = geo.payload_mass * geo.gravity
    wrench = np.array([1.08, 1.08, 1.04 * weight, 0.0, 0.0, 0.0])

    def hard_qp_holds(limits: AllocationLimits) -> bool:
        problem = build_allocation_qp(geo, limits, np.eye(3), wrench, with_slack=False)
        return bool(qpsolvers.solve_problem(problem, solver="daqp").found)

    assert not hard_qp_holds(derived)
    qp = QpAllocator(geo, derived)
    capped = qp.limits.lower_margin
    assert 0.0 < capped < below and qp.limits.margin == above
    assert hard_qp_holds(qp.limits)
    res = qp.allocate(np.eye(3), wrench)
    assert res.status == "ok"
    assert res.rotor_thrusts.min() >= capped - 1e-6
    assert res.rotor_thrusts.max() <= hi - above + 1e-6
    # a hover split that keeps that share of the room free lies above the capped margin
    room = hi - hover.min_max_thrust - above
    split = hover_feasibility(geo, 0.0, hi - above - HOVER_ROOM_SHARE * room, drag)
    assert split.feasible and split.max_min_thrust * HEADROOM_SHARE_BELOW >= capped - 1e-9


def test_a_box_that_holds_its_hover_keeps_its_margins(tmp_path: Path) -> None:
    """A light, centred payload: the cap lies above the margin below, which stands; above a
    physical rotor minimum there is no cap."""
    geo = _plate(tmp_path, 0.5, (0.0, 0.0))
    limits = AllocationLimits(0.0, 5.0, margin=0.5, margin_below=0.5)
    cap = hover_margin_below(geo, limits)
    assert cap is not None and cap > 0.5
    assert hover_margin_below(geo, dataclasses.replace(limits, thrust_min=0.5)) is None
    assert limits_holding_hover(geo, limits) is limits
    assert QpAllocator(geo, limits).limits == limits
