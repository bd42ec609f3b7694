"""Drones that differ: per-drone rotor limits (``rotors.per_drone``) in every consumer.

The yardsticks are independent of the code under test: the feasibility LP against a linprog
formulated here from the geometry alone, the QP's thrusts against each drone's own box (and the
structured solver against OSQP), flights against their drones' own bounds, and a scenario whose
per-drone entries repeat the shared limits against the same scenario without them (bit for bit).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from ct_pin.api import run
from ct_pin.config.scenario import load_scenario, replace_field, scenario_from_dict
from ct_pin.control.allocation import (
    BOUND_TOL,
    AllocationLimits,
    QpAllocator,
    WeightedPinvAllocator,
    make_allocator,
)
from ct_pin.errors import AllocationError, ConfigError
from ct_pin.model.feasibility import hover_feasibility
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.plant.dynamics import Plant, RotorParams
from ct_pin.sim.run import build
from tests.conftest import CONFIGS, PAPER_URDF
from tests.test_feasibility import random_geometry, rectangle

DRAG = 0.016
WEAK = CONFIGS / "allocation" / "weak_drone.yaml"


# ----------------------------------------------------------------------------- oracles
def balance_rows(geo: AssemblyGeometry, drag: float) -> tuple[np.ndarray, np.ndarray]:
    """``(H, b)`` with ``H t = b`` the level-hover balance about the CG, from the geometry alone.

    Rotor k of drone i at ``p_i + R_i r_k`` pushes ``t R_i a_k`` and twists ``-spin c t R_i a_k``;
    the payload's and the drones' weights act at the CG and at each drone's CoM.
    """
    n, g, cg = geo.n, geo.gravity, geo.p_body_cg
    H = np.zeros((6, 4 * n))
    b = np.zeros(6)
    b[2] = geo.total_mass * g
    for i, d in enumerate(geo.drones):
        R = d.R_body_sensor
        for k in range(4):
            f = R @ d.axis_sensor_rotors[k]
            lever = d.p_body_sensor + R @ d.p_sensor_rotors[k] - cg
            H[:3, 4 * i + k] = f
            H[3:, 4 * i + k] = np.cross(lever, f) - d.rotor_spin[k] * drag * f
        com = d.p_body_sensor + R @ d.p_sensor_com - cg
        b[3:] -= np.cross(com, [0.0, 0.0, -d.mass * g])
    return H, b


def common_headroom(geo: AssemblyGeometry, lo: np.ndarray, hi: np.ndarray) -> float | None:
    """The largest d with ``lo_k <= t_k <= hi_k - d`` for a balancing t (None: no such t)."""
    H, b = balance_rows(geo, DRAG)
    m = lo.size
    A_ub = np.hstack([np.eye(m), np.ones((m, 1))])  # t_k + d <= hi_k
    res = linprog(
        np.r_[np.zeros(m), -1.0], A_ub=A_ub, b_ub=hi, A_eq=np.hstack([H, np.zeros((6, 1))]),
        b_eq=b, bounds=[*[(x, None) for x in lo], (None, None)], method="highs",
    )  # fmt: skip
    return float(res.x[-1]) if res.status == 0 else None


def weakest_possible(geo: AssemblyGeometry, drone: int, others_max: float) -> float:
    """The least possible largest rotor thrust of one drone (N), the others in [0, others_max]."""
    H, b = balance_rows(geo, DRAG)
    m = 4 * geo.n
    rows = np.zeros((4, m + 1))  # t_k - s <= 0 for the drone's rotors
    for k in range(4):
        rows[k, 4 * drone + k], rows[k, -1] = 1.0, -1.0
    bounds = [(0.0, others_max)] * m + [(None, None)]
    for k in range(4):
        bounds[4 * drone + k] = (0.0, None)
    res = linprog(
        np.r_[np.zeros(m), 1.0], A_ub=rows, b_ub=np.zeros(4),
        A_eq=np.hstack([H, np.zeros((6, 1))]), b_eq=b, bounds=bounds, method="highs",
    )  # fmt: skip
    assert res.status == 0
    return float(res.x[-1])


# ----------------------------------------------------------------------------- the LP
@pytest.mark.parametrize("seed", range(6))
def test_lp_headroom_matches_an_independent_linprog(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geo = random_geometry(rng, int(rng.integers(3, 6)))
    hover_share = geo.total_mass * geo.gravity / (4 * geo.n)
    hi_d = rng.uniform(1.0, 3.0, geo.n) * hover_share
    lo_d = rng.uniform(0.0, 0.5, geo.n) * hover_share
    f = hover_feasibility(geo, lo_d, hi_d, DRAG)
    d = common_headroom(geo, np.repeat(lo_d, 4), np.repeat(hi_d, 4))
    assert f.feasible == (d is not None and d >= -1e-9)
    if d is not None:
        assert f.thrust_max - f.min_max_thrust == pytest.approx(d, abs=1e-7 * f.thrust_max)
        # the reported split balances and respects every rotor's own box less the headroom
        H, b = balance_rows(geo, DRAG)
        t = f.thrusts_min_max.ravel()
        np.testing.assert_allclose(H @ t, b, atol=1e-6)
        assert np.all(t >= np.repeat(lo_d, 4) - 1e-7)
        assert np.all(t <= np.repeat(hi_d, 4) - d + 1e-6)
    assert f.drone_thrust_max == tuple(hi_d)


def test_one_drones_bound_flips_feasibility_at_its_threshold() -> None:
    others = 20.0
    for seed in range(20):  # an assembly whose drone 1 must carry some of the load
        geo = random_geometry(np.random.default_rng(seed), 3)
        need = weakest_possible(geo, 0, others)
        if need > 0.1:
            break
    else:  # pragma: no cover
        pytest.skip("no assembly that loads drone 1")
    for factor, feasible in ((1.0 + 1e-3, True), (1.0 - 1e-3, False)):
        hi = (factor * need, others, others)
        assert hover_feasibility(geo, 0.0, hi, DRAG).feasible is feasible


def test_shared_bounds_as_arrays_give_the_scalar_verdict() -> None:
    geo = random_geometry(np.random.default_rng(7), 4)
    scalar = hover_feasibility(geo, 0.5, 6.0, DRAG)
    arrays = hover_feasibility(geo, (0.5,) * 4, np.full((4, 4), 6.0), DRAG)
    assert scalar.to_dict() == arrays.to_dict()
    np.testing.assert_array_equal(scalar.thrusts_min_max, arrays.thrusts_min_max)


# ----------------------------------------------------------------------------- allocators
def weak_case(seed: int) -> tuple[AssemblyGeometry, AllocationLimits, int]:
    """A random assembly whose heaviest-loaded drone (weighted_pinv at hover) gets a bound
    between the LP's need and what weighted_pinv asks of it."""
    rng = np.random.default_rng(seed)
    for _ in range(50):
        geo = random_geometry(rng, int(rng.integers(3, 6)))
        base = AllocationLimits(0.0, 1e3, drag_coefficient=DRAG, torque_weight=100.0)
        up = np.array([0.0, 0.0, geo.payload_mass * geo.gravity, 0, 0, 0])
        t = WeightedPinvAllocator(geo, base).allocate(np.eye(3), up).rotor_thrusts
        weak = int(np.argmax(t.max(axis=1)))
        need = weakest_possible(geo, weak, 3.0 * t.max())
        if need < 0.9 * t[weak].max():
            hi = [3.0 * float(t.max())] * geo.n
            hi[weak] = 0.5 * (need + float(t[weak].max()))
            lim = AllocationLimits(
                0.0, 3.0 * float(t.max()), drag_coefficient=DRAG, torque_weight=100.0,
                margin=0.0, drone_thrust_max=tuple(hi), solver="osqp",
            )  # fmt: skip
            return geo, lim, weak
    pytest.skip("no assembly with a weak-drone case found")  # pragma: no cover


@pytest.mark.parametrize("seed", range(4))
def test_qp_keeps_each_drone_in_its_own_box_and_solvers_agree(seed: int) -> None:
    geo, lim, weak = weak_case(seed)
    bounds = lim.rotor_bounds(geo.n)
    tol = BOUND_TOL * lim.thrust_range
    up = np.array([0.0, 0.0, geo.payload_mass * geo.gravity, 0, 0, 0])
    rng = np.random.default_rng(100 + seed)
    osqp = QpAllocator(geo, lim)
    structured = QpAllocator(geo, dataclasses.replace(lim, solver="structured"))
    for _ in range(5):
        wrench = up + rng.normal(0.0, [0.3, 0.3, 0.3, 0.02, 0.02, 0.01])
        a, b = osqp.allocate(np.eye(3), wrench), structured.allocate(np.eye(3), wrench)
        for res in (a, b):
            assert res.status in ("ok", "best_effort")
            assert np.all(res.rotor_thrusts <= bounds[1] + tol)
            assert np.all(res.rotor_thrusts >= bounds[0] - tol)
        assert a.status == b.status
        np.testing.assert_allclose(a.rotor_thrusts, b.rotor_thrusts, atol=1e-4)
        np.testing.assert_allclose(a.wrenches_world, b.wrenches_world, atol=1e-4)
    # the unbounded allocators ask more of the weak drone than it has, and say so
    for name in ("pinv", "weighted_pinv"):
        res = make_allocator(name, geo, lim).allocate(np.eye(3), up)
        assert res.rotor_thrusts[weak].max() > bounds[1, weak, 0]
        assert res.status == "saturated"
        assert np.any(res.active_bounds[weak] == 1)


def test_limits_refuse_bounds_of_the_wrong_count_and_order() -> None:
    geo = rectangle(0.3, 0.3, 0.5, (0.0, 0.0, 0.0))
    with pytest.raises(AllocationError, match="one bound per drone"):
        QpAllocator(geo, AllocationLimits(0.0, 8.0, drone_thrust_max=(8.0, 6.0, 8.0)))
    with pytest.raises(AllocationError, match="drone 2's thrust_max"):
        AllocationLimits(1.0, 8.0, drone_thrust_max=(8.0, 0.5))
    with pytest.raises(AllocationError, match="margin"):
        AllocationLimits(0.0, 8.0, margin=1.5, drone_thrust_max=(8.0, 2.0))


def test_plant_clips_each_drone_to_its_own_bounds(paper_model: object) -> None:
    p = Plant(paper_model, RotorParams(0.0, 8.0, drone_thrust_max=(8.0, 3.0, 8.0)), 1e-3)  # type: ignore[arg-type]
    p.apply_command(np.full((3, 4), 5.0))
    np.testing.assert_array_equal(p.actual_thrusts, [[5.0] * 4, [3.0] * 4, [5.0] * 4])


# ----------------------------------------------------------------------------- flights
def short(sc_path: Path, seconds: float, **fields: object) -> dict[str, object]:
    sc = replace_field(load_scenario(sc_path), "duration", seconds)
    for k, v in fields.items():
        sc = replace_field(sc, k, v)
    r = run(sc)
    return {"summary": r.summary, "log": r.log}


def test_weak_drone_flight_stays_in_its_own_bounds() -> None:
    sc = load_scenario(WEAK)
    weak_max = sc.rotors.per_drone["drone_2"].thrust_max
    assert weak_max is not None and weak_max < sc.rotors.thrust_max
    qp = short(WEAK, 1.5)
    s, log = qp["summary"], qp["log"]
    assert s["exit_status"] == "completed"  # type: ignore[index]
    tol = BOUND_TOL * weak_max
    assert s["max_bound_violation_N"] <= tol  # type: ignore[index,operator]
    assert log["thrust"][:, 1].max() <= weak_max  # type: ignore[index]
    assert s["rotor_thrust_limits_per_drone_N"][1] == [0.0, weak_max]  # type: ignore[index]
    pinv = short(WEAK, 0.5, **{"allocator.type": "pinv"})
    assert pinv["summary"]["max_bound_violation_N"] > tol  # type: ignore[index,operator]


def _same_logs(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k


@pytest.mark.parametrize("allocator", ["qp", "pinv"])
def test_per_drone_entries_equal_to_the_shared_limits_change_nothing(allocator: str) -> None:
    base = short(CONFIGS / "heavy_offset.yaml", 1.0, **{"allocator.type": allocator,
                 "controller.thrust_law": "feedforward"})  # fmt: skip
    same = short(
        CONFIGS / "heavy_offset.yaml", 1.0,
        **{"allocator.type": allocator, "controller.thrust_law": "feedforward",
           "rotors": {"per_drone": {"drone_2": {"thrust_max": 8.0, "thrust_min": 0.0}}}},
    )  # fmt: skip
    _same_logs(base["log"], same["log"])  # type: ignore[arg-type]
    # every drone given the same own limit flies as that limit shared
    lower = short(CONFIGS / "heavy_offset.yaml", 1.0, **{"allocator.type": allocator,
                  "controller.thrust_law": "feedforward", "rotors.thrust_max": 7.0})  # fmt: skip
    each = {f"drone_{i}": {"thrust_max": 7.0} for i in (1, 2, 3)}
    own = short(
        CONFIGS / "heavy_offset.yaml", 1.0,
        **{"allocator.type": allocator, "controller.thrust_law": "feedforward",
           "rotors": {"per_drone": each}},
    )  # fmt: skip
    _same_logs(lower["log"], own["log"])  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("rotors", "field", "words"),
    [
        ({"per_drone": {"drone_x": {"thrust_max": 6.0}}}, "rotors.per_drone.drone_x", "drone_1"),
        ({"per_drone": {"drone_2": {"thrust_max": -1.0}}}, "rotors.per_drone.drone_2.thrust_max",
         ">= 0"),
        ({"thrust_min": 1.0, "per_drone": {"drone_2": {"thrust_max": 1.0}}},
         "rotors.per_drone.drone_2.thrust_max", "greater than its thrust_min"),
        ({"per_drone": {"drone_2": {"thrust_min": 9.0}}}, "rotors.per_drone.drone_2.thrust_min",
         "greater than its thrust_min"),
        ({"per_drone": {"drone_2": {"thrust_maxx": 6.0}}},
         "rotors.per_drone.drone_2.thrust_maxx", "did you mean thrust_max"),
    ],
)  # fmt: skip
def test_bad_per_drone_limits_name_the_file_and_field(
    rotors: dict[str, object], field: str, words: str
) -> None:
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"rotors": rotors}, "bad.yaml")
    assert e.value.path == "bad.yaml" and e.value.field == field, str(e.value)
    assert words in str(e.value)


def test_a_drone_the_urdf_lacks_is_refused_with_its_drones() -> None:
    sc = scenario_from_dict(
        {"urdf": str(PAPER_URDF), "rotors": {"per_drone": {"drone_7": {"thrust_max": 6.0}}}},
        "bad.yaml",
    )
    with pytest.raises(ConfigError) as e:
        build(sc)
    assert e.value.path == "bad.yaml" and e.value.field == "rotors.per_drone.drone_7"
    assert "drone_1, drone_2, drone_3" in str(e.value)


def test_margin_and_stuck_rotor_checks_use_the_drones_own_limits() -> None:
    weak = {"per_drone": {"drone_2": {"thrust_max": 1.0}}}
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"rotors": weak, "allocator": {"margin": 0.6}}, "bad.yaml")
    assert e.value.field == "allocator.margin" and "drone_2" in str(e.value)
    fault = {"kind": "rotor_stuck", "drone": 2, "thrust": 2.0}
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"rotors": weak, "faults": [fault]}, "bad.yaml")
    assert e.value.field == "faults[0].thrust" and "drone_2" in str(e.value)
    fault["drone"] = 1
    scenario_from_dict({"rotors": weak, "faults": [fault]}, "bad.yaml")  # drone 1 has 8 N
