"""The named cases of ``configs/allocation/`` fly as their headers (and the README) say.

- ``both_bounds``: both rotor bounds bind; the qp plans on both and flies, clipping tips over;
- ``rotor_lost``: a rotor lost at t = 8 s, the allocator informed: the qp re-plans and flies,
  the uninformed, clipped weighted pseudo-inverse flies off;
- ``drone_lost_four``: one drone of four lost; statically four can (three cannot), and the qp
  completes within 5 cm (the case's controller and allocator settings: the config's header);
- ``mixed_drones``: drones of different mass and arm; the qp plans within the bounds and ends
  no worse than clipping.

Horizons are as short as the property allows (a 30 s run takes a few seconds once compiled).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.model.feasibility import hover_feasibility
from ct_pin.model.shapes import load_shape, write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim.run import build, run
from tests.conftest import CONFIGS

CASES = CONFIGS / "allocation"
ROOT = CONFIGS.parent
TILT_LIMIT_RAD = math.radians(15.0)


def _fly(config: Path, allocator: str, duration: float | None = None) -> dict[str, Any]:
    sc = replace_field(load_scenario(config), "allocator.type", allocator)
    if duration is not None:
        sc = replace_field(sc, "duration", duration)
    return dict(run(sc).summary)


def _flies(summary: dict[str, Any], within_m: float) -> bool:
    return (
        summary["exit_status"] == "completed"
        and summary["final_position_error_m"] < within_m
        and summary["max_tilt_rad"] < TILT_LIMIT_RAD
    )


# ------------------------------------------------------------------------ both bounds
def test_both_bounds_case_plans_on_both_bounds_at_hover() -> None:
    """At level hover the run's own qp has rotors on its upper and on its lower bound, inside
    the physical box, while the static LP says the box holds the hover. Its margin box (each
    side derived on its own) is slightly too tight to hold it exactly: the plan is at most
    best effort, short by a small fraction of the weight."""
    sc = load_scenario(CASES / "both_bounds.yaml")
    sim = build(sc)
    geo = AssemblyModel(sc.urdf_path).geometry
    hover = hover_feasibility(
        geo, sc.rotors.thrust_min, sc.rotors.thrust_max, sc.rotors.drag_coefficient
    )
    assert hover.feasible
    weight = geo.payload_mass * geo.gravity
    res = sim.allocator.allocate(np.eye(3), np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0]))
    assert res.status in ("ok", "best_effort")
    assert np.linalg.norm(res.unallocated_world) < 0.01 * weight
    assert (res.active_bounds > 0).any() and (res.active_bounds < 0).any()
    lo = sc.rotors.thrust_min
    hi = sc.rotors.thrust_max
    assert np.all(res.rotor_thrusts >= lo - 1e-9) and np.all(res.rotor_thrusts <= hi + 1e-9)


def test_both_bounds_case_qp_flies_where_clipping_tips_over() -> None:
    qp = _fly(CASES / "both_bounds.yaml", "qp", duration=20.0)
    assert _flies(qp, 0.02)
    clipped = _fly(CASES / "both_bounds.yaml", "weighted_pinv", duration=5.0)
    assert clipped["exit_status"].startswith("diverged")


# ------------------------------------------------------------------------ rotor lost
def test_rotor_lost_case_informed_qp_flies_where_clipping_flies_off() -> None:
    qp = _fly(CASES / "rotor_lost.yaml", "qp")
    assert _flies(qp, 0.02)
    assert qp["fault_events"]  # the fault did happen
    clipped = _fly(CASES / "rotor_lost.yaml", "weighted_pinv", duration=15.0)
    assert clipped["exit_status"].startswith("diverged")
    assert clipped["duration_s"] > 8.0  # it flew until the fault


# ------------------------------------------------------------------------ drone lost
def test_four_drones_can_hold_hover_without_one_and_three_cannot() -> None:
    """The static half of drone_lost_four: with the lost drone's rotors dead, the rectangle's
    other three still hold level hover inside the box; the paper triangle's two cannot, for
    whichever drone is lost."""
    sc = load_scenario(CASES / "drone_lost_four.yaml")
    (fault,) = sc.faults
    rect = AssemblyModel(sc.urdf_path).geometry
    eff = np.ones((rect.n, 4))
    eff[fault.drone - 1] = 0.0
    bounds = (sc.rotors.thrust_min, sc.rotors.thrust_max, sc.rotors.drag_coefficient)
    assert hover_feasibility(rect, *bounds, eff).feasible
    tri = AssemblyModel(ROOT / "urdf" / "paper_triangle.urdf").geometry
    for lost in range(tri.n):
        eff = np.ones((tri.n, 4))
        eff[lost] = 0.0
        assert not hover_feasibility(tri, *bounds, eff).feasible


def test_drone_lost_four_case_qp_completes_within_5_cm() -> None:
    qp = _fly(CASES / "drone_lost_four.yaml", "qp")
    assert qp["fault_events"]  # the drone was lost and the allocator told
    assert _flies(qp, 0.05)


# ------------------------------------------------------------------------ mixed drones
def test_mixed_drones_shape_regenerates_and_mixes_drones(tmp_path: Path) -> None:
    shape = load_shape(ROOT / "urdf" / "shapes" / "mixed_4.yaml")
    write_shape(shape, tmp_path / "mixed_4.urdf")
    shipped = ROOT / "urdf" / "mixed_4.urdf"
    assert (tmp_path / "mixed_4.urdf").read_bytes() == shipped.read_bytes()
    geo = AssemblyModel(shipped).geometry
    masses = {d.mass for d in geo.drones}
    assert len(masses) == 2


def test_mixed_drones_case_qp_plans_within_bounds_and_ends_no_worse() -> None:
    """At hover the weighted pseudo-inverse asks the heavy drones' rotors more than the box,
    though the LP holds the hover inside it; the qp flies to 2 cm, no worse than the clipped
    weighted_pinv, with far fewer clipped steps."""
    qp = _fly(CASES / "mixed_drones.yaml", "qp")
    clipped = _fly(CASES / "mixed_drones.yaml", "weighted_pinv")
    feas = qp["feasibility"]
    assert feas["hover"]["feasible"]
    assert not feas["allocators_at_hover"]["weighted_pinv"]["within_box"]
    assert _flies(qp, 0.02)
    assert qp["final_position_error_m"] <= clipped["final_position_error_m"]
    assert clipped["saturated_fraction"] > 0.9
    assert qp["saturated_fraction"] < 0.5 * clipped["saturated_fraction"]


# ------------------------------------------------------------------------ saturation
def test_keep_collective_holds_the_lift_that_per_rotor_clipping_loses(tmp_path: Path) -> None:
    """docs/controller.md, "Saturation": the rectangle with a 2.1 kg payload, CG 0.185 m toward
    drone 3, rotors [0, 5] N (hover feasible with headroom). With every rotor clipped on its
    own the drones' attitude torques pin rotors at the top and the payload stalls; shrinking the
    torques instead keeps each drone's collective, and the payload climbs toward its goal.
    Flown with the weighted pseudo-inverse's plan: the qp's own box now leaves that plan room
    above the hover (``limits_holding_hover``), and its clipped drones climb too."""
    shape = {
        **yaml.safe_load((ROOT / "urdf" / "shapes" / "rectangle_4.yaml").read_text()),
        "mass": 2.1,
        "cg": [0.185 * 0.3 / math.hypot(0.3, 0.2), 0.185 * 0.2 / math.hypot(0.3, 0.2), 0.0],
    }
    urdf = tmp_path / "heavy.urdf"
    write_shape(shape, urdf)
    sc = load_scenario(CONFIGS / "rectangle_4.yaml", check=False)
    for field, value in (
        ("urdf", str(urdf)), ("allocator.type", "weighted_pinv"), ("duration", 4.0),
        ("controller.thrust_law", "feedforward"), ("rotors.thrust_min", 0.0),
        ("rotors.thrust_max", 5.0),
        ("controller.fuzzy.rules", str(CONFIGS / "fuzzy" / "odd_symmetric.yaml")),
    ):  # fmt: skip
        sc = replace_field(sc, field, value)
    assert (
        hover_feasibility(
            AssemblyModel(urdf).geometry, 0.0, 5.0, sc.rotors.drag_coefficient
        ).headroom_above
        > 0.05
    )
    z = {}
    for mode in ("clip", "keep_collective"):
        res = run(replace_field(sc, "controller.saturation", mode))
        assert res.summary["exit_status"] == "completed", (mode, res.summary["exit_status"])
        z[mode] = np.asarray(res.log["position"])[:, 2]
    # clipped: the lift is short and the payload stalls (within 0.1 m of its start after 4 s,
    # measured 0.05 m); kept: it climbs more than half way to its goal 1 m up (0.81 m)
    assert z["clip"][-1] < 0.1 and z["keep_collective"][-1] > 0.5
    assert z["keep_collective"].min() > -0.05
