"""Tests of ct_pin.control.qp_structured: the compiled structured allocation QP solver.

Oracles: daqp (through qpsolvers, tight tolerances) on the QP that build_allocation_qp builds,
and a KKT certificate computed independently of both solvers (bounded least squares for the
multipliers of the rows the solution meets with equality).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import qpsolvers
from scipy.optimize import lsq_linear

from ct_pin.control import qp_structured as qp_kernel
from ct_pin.control.allocation import (
    BOUND_TOL,
    STRUCTURED,
    AllocationLimits,
    AllocationResult,
    QpAllocator,
    WeightedPinvAllocator,
    _AllocationModel,
    available_qp_solvers,
    build_allocation_qp,
)
from ct_pin.errors import AllocationError
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.shapes import polygon_plate_shape, write_shape
from ct_pin.model.urdf import AssemblyModel
from ct_pin.spatial import rotation_zxy
from tests.test_allocation import hover_limit, paper_triangle, random_geometry, random_rotation

pytestmark = pytest.mark.skipif(not qp_kernel.AVAILABLE, reason="needs numba")

G = 9.81
DAQP_TIGHT = {"primal_tol": 1e-12, "dual_tol": 1e-14}
REL = 1e-8  # agreement with daqp, relative to the size of the solution


# ----------------------------------------------------------------------------- geometries
_GEOMETRIES: dict[tuple[int, bool], AssemblyGeometry] = {}


def polygon(n: int, heavy: bool, folder: Path) -> AssemblyGeometry:
    """The benchmarks' regular n-gon plate (``urdf_gen.polygon_plate_shape``): heavy = 0.6 kg
    of payload per drone with the CG 60 % of the way to drone 1."""
    key = (n, heavy)
    if key not in _GEOMETRIES:
        shape = polygon_plate_shape(n, heavy)
        urdf = write_shape(shape, folder / f"{shape['name']}.urdf")
        _GEOMETRIES[key] = AssemblyModel(urdf).geometry
    return _GEOMETRIES[key]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("qp_kernel")


def heavy_limits(**kw: object) -> AllocationLimits:
    """The bench's heavy configuration: thrust_max 6 N, margin 0.5 N, torque box, weights."""
    base: dict[str, object] = {
        "thrust_min": 0.0,
        "thrust_max": 6.0,
        "margin": 0.5,
        "drag_coefficient": 0.016,
        "torque_max": 0.5,
        "torque_weight": 100.0,
        "solver": STRUCTURED,
    }
    base.update(kw)
    return AllocationLimits(**base)  # type: ignore[arg-type]


def hover_wrench(geometry: AssemblyGeometry, R: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """World-frame demand holding the payload (what the object controller asks near hover)."""
    return np.array([0.0, 0.0, scale * geometry.payload_mass * G, 0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- oracles
def body_problem(
    geometry: AssemblyGeometry,
    lim: AllocationLimits,
    R: np.ndarray,
    wrench: np.ndarray,
    eff: np.ndarray | None,
    with_slack: bool,
) -> qpsolvers.Problem:
    return build_allocation_qp(geometry, lim, R, wrench, effectiveness=eff, with_slack=with_slack)


def daqp(problem: qpsolvers.Problem) -> np.ndarray | None:
    """daqp's solution at tight tolerances (at its defaults if it cannot meet them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = qpsolvers.solve_problem(problem, solver="daqp", **DAQP_TIGHT)
        if not sol.found:
            sol = qpsolvers.solve_problem(problem, solver="daqp")
    return np.asarray(sol.x) if sol.found else None


def objective(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    return 0.5 * float(x @ problem.P @ x)


def kkt_residual(problem: qpsolvers.Problem, x: np.ndarray, n6: int) -> dict[str, float]:
    """KKT conditions of ``min 1/2 x'Px s.t. Gx <= h, Ax = b, lb <= x <= ub`` at x.

    Primal feasibility from the data; for stationarity ``P x = A'nu - G'z - (multipliers of
    the simple bounds)`` the multipliers of the rows x meets with equality (complementary
    slackness: the others are zero) come from a bounded least-squares fit (signs fixed by the
    side they are active on). Returns the residuals, relative to the size of the terms.
    """
    P, A, b, Gm, h = problem.P, problem.A, problem.b, problem.G, problem.h
    nv = x.size
    scale = max(1.0, float(np.abs(P @ x).max()))
    tol = 1e-9 * max(1.0, float(np.abs(h).max()))
    cols: list[np.ndarray] = [A.T]
    lo_b: list[float] = [-np.inf] * A.shape[0]
    hi_b: list[float] = [np.inf] * A.shape[0]
    slack_g = h - Gm @ x  # >= 0
    for k in np.flatnonzero(slack_g <= tol):  # G x <= h active: P x + G' z = ..., z >= 0
        cols.append(-Gm[k][:, None])
        lo_b.append(0.0)
        hi_b.append(np.inf)
    viol_box = 0.0
    if problem.lb is not None:
        for j in range(nv):
            lbj, ubj = problem.lb[j], problem.ub[j]
            if np.isfinite(lbj):
                viol_box = max(viol_box, lbj - x[j], x[j] - ubj)
                e = np.zeros((nv, 1))
                e[j] = 1.0
                if x[j] <= lbj + tol:
                    cols.append(e)
                    lo_b.append(0.0)
                    hi_b.append(np.inf)
                elif x[j] >= ubj - tol:
                    cols.append(-e)
                    lo_b.append(0.0)
                    hi_b.append(np.inf)
    K = np.hstack(cols)
    fit = lsq_linear(K, P @ x, bounds=(lo_b, hi_b), method="bvls", tol=1e-14)
    return {
        "equality": float(np.abs(A @ x - b).max()) / max(1.0, float(np.abs(b).max())),
        "inequality": float(max(0.0, -slack_g.min(), viol_box)),
        "stationarity": float(np.abs(K @ fit.x - P @ x).max()) / scale,
    }


def assert_kkt(problem: qpsolvers.Problem, x: np.ndarray, n6: int) -> None:
    r = kkt_residual(problem, x, n6)
    assert r["equality"] < 1e-9, r
    assert r["inequality"] < 1e-9, r
    assert r["stationarity"] < 1e-8, r


def assert_matches(
    problem: qpsolvers.Problem, x: np.ndarray, x_ref: np.ndarray, n6: int, rel: float = REL
) -> None:
    """Same solution (P is positive definite: it is unique), W F and objective as daqp's."""
    size = max(1.0, float(np.abs(x_ref).max()))
    np.testing.assert_allclose(x, x_ref, atol=rel * size, rtol=0)
    W = problem.A[:, :n6]
    np.testing.assert_allclose(W @ x[:n6], W @ x_ref[:n6], atol=rel * size, rtol=0)
    obj, obj_ref = objective(problem, x), objective(problem, x_ref)
    assert abs(obj - obj_ref) <= rel * max(1.0, abs(obj_ref)), (obj, obj_ref)


# ----------------------------------------------------------------------------- one stage
def stage_solvers(geometry: AssemblyGeometry, lim: AllocationLimits) -> tuple[object, ...]:
    """(model, hard StructuredQp, soft StructuredQp) for the l/u of QpAllocator."""
    m = _AllocationModel(geometry, lim)
    args = (m.A3, geometry.d_body_cg_mounts, m.weights, m.box_index, m.box_bound, m.slack_penalty)
    return m, qp_kernel.StructuredQp(*args, False), qp_kernel.StructuredQp(*args, True)


def bounds(
    m: _AllocationModel,
    lim: AllocationLimits,
    R: np.ndarray,
    wrench: np.ndarray,
    eff: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``QpAllocator``'s row bounds ``[b (6); thrusts (4n); boxes]`` for one call."""
    lo, hi = m.thrust_box(np.ones((m.n, 4)) if eff is None else eff, lim.margin)
    wb = (np.reshape(wrench, (2, 3)) @ R).ravel()
    off = m.C @ R[2]
    lower = np.concatenate([wb, lo - off, -m.box_bound])
    upper = np.concatenate([wb, hi - off, m.box_bound])
    return lower, upper


@pytest.mark.parametrize("seed", [0, 1])
def test_no_active_bound_is_the_weighted_pinv(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geometry = random_geometry(rng, 5)
    lim = heavy_limits(thrust_min=-50.0, thrust_max=50.0, torque_max=None, torque_weight=30.0)
    m, hard, _ = stage_solvers(geometry, lim)
    for _ in range(5):
        R = random_rotation(rng, 0.3)
        wrench = hover_wrench(geometry, R) + rng.normal(0, 1.0, 6)
        lower, upper = bounds(m, lim, R, wrench)
        x, status = hard.solve(lower, upper)  # type: ignore[attr-defined]
        assert x is not None, status
        assert hard.last_steps == 0  # type: ignore[attr-defined]
        np.testing.assert_allclose(x, m.wpinv @ lower[:6], atol=1e-12 * max(1, np.abs(x).max()))


@pytest.mark.parametrize("n", [3, 12, 48, 96])
def test_active_thrust_and_torque_bounds_match_daqp(n: int, folder: Path) -> None:
    geometry = polygon(n, True, folder)
    lim = heavy_limits()
    m, hard, _ = stage_solvers(geometry, lim)
    rng = np.random.default_rng(n)
    n6 = 6 * n
    active_rows = 0
    for _ in range(3 if n < 96 else 2):
        R = rotation_zxy(rng.uniform(-np.pi, np.pi), *rng.uniform(-0.15, 0.15, 2))
        wrench = hover_wrench(geometry, R) + rng.normal(0, [0.5, 0.5, 0.5, 0.2, 0.2, 0.2])
        problem = body_problem(geometry, lim, R, wrench, None, with_slack=False)
        x_ref = daqp(problem)
        assert x_ref is not None
        x, status = hard.solve(*bounds(m, lim, R, wrench))  # type: ignore[attr-defined]
        assert x is not None, status
        assert_matches(problem, x, x_ref, n6)
        assert_kkt(problem, x, n6)
        t = m.A_blk @ x + m.C @ R[2]
        lo, hi = lim.thrust_min + lim.margin, lim.thrust_max - lim.margin
        active_rows += int(np.sum(np.isclose(t, lo, atol=1e-9) | np.isclose(t, hi, atol=1e-9)))
        active_rows += int(np.sum(np.isclose(np.abs(x.reshape(n, 6)[:, 3:]), 0.5, atol=1e-12)))
    assert active_rows >= n  # many active bounds, not the trivial case


def test_torque_and_lateral_boxes_match_daqp() -> None:
    rng = np.random.default_rng(3)
    geometry = random_geometry(rng, 6)
    lim = heavy_limits(thrust_max=hover_limit(geometry, 2.0), margin=0.05, torque_max=0.2,
                       lateral_force_max=0.4, torque_weight=1.0)  # fmt: skip
    m, hard, _ = stage_solvers(geometry, lim)
    boxes_active = 0
    for _ in range(6):
        R = random_rotation(rng, 0.3)
        wrench = hover_wrench(geometry, R) + rng.normal(0, [1.5, 1.5, 1, 0.3, 0.3, 0.3])
        problem = body_problem(geometry, lim, R, wrench, None, with_slack=False)
        x_ref = daqp(problem)
        x, status = hard.solve(*bounds(m, lim, R, wrench))  # type: ignore[attr-defined]
        assert (x is None) == (x_ref is None), status
        if x is None:
            continue
        assert_matches(problem, x, x_ref, 36)
        assert_kkt(problem, x, 36)
        boxes_active += int(np.sum(np.isclose(np.abs(x[m.box_index]), m.box_bound, atol=1e-12)))
    assert boxes_active > 0


@pytest.mark.parametrize("n", [3, 12, 48])
def test_infeasible_hard_stage_fails_and_soft_stage_matches_daqp(n: int, folder: Path) -> None:
    geometry = polygon(n, True, folder)
    lim = heavy_limits()
    m, hard, soft = stage_solvers(geometry, lim)
    n6 = 6 * n
    for tilt in (0.0, 0.1):
        R = rotation_zxy(0.3, tilt, -0.5 * tilt)
        wrench = hover_wrench(geometry, R, scale=1.6) + np.array([0.5, -0.3, 0, 0.1, 0, 0.05])
        lower, upper = bounds(m, lim, R, wrench)
        assert daqp(body_problem(geometry, lim, R, wrench, None, False)) is None
        x, status = hard.solve(lower, upper)  # type: ignore[attr-defined]
        assert x is None and "infeasible" in status, status
        problem = body_problem(geometry, lim, R, wrench, None, with_slack=True)
        x_ref = daqp(problem)
        assert x_ref is not None
        x, status = soft.solve(lower, upper)  # type: ignore[attr-defined]
        assert x is not None, status
        assert np.linalg.norm(x[n6:]) > 1.0  # a real shortfall, not round-off
        assert_matches(problem, x, x_ref, n6)
        assert_kkt(problem, x, n6)


def test_dead_rotors_match_daqp() -> None:
    geometry = paper_triangle(payload_mass=0.6)
    lim = heavy_limits(thrust_max=8.0, margin=0.2)
    eff = np.ones((3, 4))
    eff[0, 1] = 0.0  # dead
    eff[2, 3] = 0.0
    eff[1, 0] = 0.4
    m, hard, soft = stage_solvers(geometry, lim)
    alloc = QpAllocator(geometry, lim)
    alloc.set_drone_health(eff)
    ref = QpAllocator(geometry, dataclasses.replace(lim, solver="daqp"))
    ref.set_drone_health(eff)
    rng = np.random.default_rng(4)
    feasibility = []
    for scale in (1.0, 1.0, 1.0, 12.0):
        R = random_rotation(rng, 0.2)
        wrench = hover_wrench(geometry, R, scale) + rng.normal(0, 0.3, 6)
        lower, upper = bounds(m, lim, R, wrench, eff)
        feasible = daqp(body_problem(geometry, lim, R, wrench, eff, with_slack=False)) is not None
        feasibility.append(feasible)
        problem = body_problem(geometry, lim, R, wrench, eff, with_slack=not feasible)
        x_ref = daqp(problem)
        x, status = (hard if feasible else soft).solve(lower, upper)  # type: ignore[attr-defined]
        assert x is not None and x_ref is not None, status
        assert_matches(problem, x, x_ref, 18)
        assert_kkt(problem, x, 18)
        res, res_ref = alloc.allocate(R, wrench), ref.allocate(R, wrench)
        assert res.status == res_ref.status == ("ok" if feasible else "best_effort")
        assert abs(res.rotor_thrusts[0, 1]) < 1e-9 and abs(res.rotor_thrusts[2, 3]) < 1e-9
        assert res.active_bounds[0, 1] == -1 and res.active_bounds[2, 3] == -1
        np.testing.assert_array_equal(res.active_bounds, res_ref.active_bounds)
    assert feasibility == [True, True, True, False]


def test_restart_from_a_solution_takes_no_step(folder: Path) -> None:
    geometry = polygon(3, True, folder)
    lim = heavy_limits()
    m, hard, _ = stage_solvers(geometry, lim)
    R = rotation_zxy(0.2, 0.05, -0.1)
    lower, upper = bounds(m, lim, R, hover_wrench(geometry, R))
    x, _ = hard.solve(lower, upper)  # type: ignore[attr-defined]
    assert x is not None and hard.last_steps > 0  # type: ignore[attr-defined]
    cold = qp_kernel.StructuredQp(m.A3, geometry.d_body_cg_mounts, m.weights, m.box_index,
                                  m.box_bound, m.slack_penalty, False)  # fmt: skip
    cold.solve(lower, upper)  # its working sets now match x's active rows
    cold.restart_from(x)
    x2, _ = cold.solve(lower, upper)
    assert x2 is not None and cold.last_steps == 0
    np.testing.assert_allclose(x2, x, atol=1e-12)


def test_unequal_simple_bounds_rejected() -> None:
    A3 = np.zeros((2, 4, 6))
    A3[:, :, :4] = np.eye(4)
    with pytest.raises(ValueError, match="same number of simple bounds"):
        qp_kernel.make_kernel_data(A3, np.zeros((8, 3)), np.zeros((2, 3)), np.ones(12),
                                   np.array([3]), np.array([1.0]), 1.0, 0.0, 0.0)  # fmt: skip


# ----------------------------------------------------------------------------- QpAllocator
def assert_same_result(res: AllocationResult, ref: AllocationResult, rel: float = REL) -> None:
    assert res.status == ref.status, (res.detail, ref.detail)
    assert res.feasible == ref.feasible
    size = max(1.0, float(np.abs(ref.wrenches_world).max()))
    np.testing.assert_allclose(res.wrenches_world, ref.wrenches_world, atol=rel * size, rtol=0)
    np.testing.assert_allclose(res.unallocated_world, ref.unallocated_world, atol=rel * size)
    np.testing.assert_allclose(res.rotor_thrusts, ref.rotor_thrusts, atol=rel * size, rtol=0)
    np.testing.assert_array_equal(res.active_bounds, ref.active_bounds)
    assert res.active_bounds.dtype == ref.active_bounds.dtype == np.int8
    assert (res.detail == "") == (ref.detail == "")


@pytest.mark.parametrize("n", [3, 12])
def test_allocator_agrees_with_daqp_along_a_rotating_attitude(n: int, folder: Path) -> None:
    """A sequence of calls (warm starts carry over) crossing into and out of unreachable
    demands: same status, wrenches and active bounds as the daqp allocator in every call."""
    geometry = polygon(n, True, folder)
    lim = heavy_limits()
    alloc = QpAllocator(geometry, lim)
    ref = QpAllocator(geometry, dataclasses.replace(lim, solver="daqp"))
    statuses = []
    steps = []
    for k in range(240):
        t = 0.004 * k
        R = rotation_zxy(0.5 * t, 0.15 * math.sin(3 * t), 0.1 * math.cos(2 * t))
        scale = 1.0 + 0.7 * max(0.0, math.sin(2.5 * t)) ** 2  # unreachable for a while
        wrench = hover_wrench(geometry, R, scale) + np.array([0.3 * math.sin(t), 0, 0, 0, 0, 0])
        res, res_ref = alloc.allocate(R, wrench), ref.allocate(R, wrench)
        assert_same_result(res, res_ref)
        statuses.append(res.status)
        steps.append(int(alloc._kernel_info[0] + alloc._kernel_info[2]))
    assert {"ok", "best_effort"} <= set(statuses)
    assert np.median(steps) <= 1  # warm start: most calls re-solve the previous active set


def test_sustained_unreachable_demand_reuses_the_infeasibility_certificate(folder: Path) -> None:
    """While the demand stays out of reach the hard stage is proved infeasible by the previous
    call's Farkas certificate (0 GI steps); results still equal daqp's, and the first
    reachable demand is solved (the certificate no longer holds)."""
    geometry = polygon(12, True, folder)
    lim = heavy_limits()
    alloc = QpAllocator(geometry, lim)
    ref = QpAllocator(geometry, dataclasses.replace(lim, solver="daqp"))
    hard_steps = []
    for k in range(30):
        R = rotation_zxy(0.01 * k, 0.02, -0.01)
        scale = 1.5 if k < 25 else 1.0
        res, res_ref = (
            alloc.allocate(R, hover_wrench(geometry, R, scale)),
            ref.allocate(R, hover_wrench(geometry, R, scale)),
        )
        assert_same_result(res, res_ref)
        assert res.status == ("best_effort" if k < 25 else "ok")
        hard_steps.append(int(alloc._kernel_info[0]))
    assert hard_steps[0] > 0 and hard_steps[1:25] == [0] * 24


@pytest.mark.parametrize("seed", range(4))
def test_allocator_agrees_with_daqp_on_random_geometries(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(3, 9))
    geometry = random_geometry(rng, n)
    lim = heavy_limits(thrust_max=hover_limit(geometry, rng.uniform(1.3, 2.5)), margin=0.05,
                       torque_max=[None, 0.3][seed % 2], lateral_force_max=[None, 1.0][seed // 2],
                       torque_weight=[1.0, 100.0][seed % 2])  # fmt: skip
    alloc = QpAllocator(geometry, lim)
    ref = QpAllocator(geometry, dataclasses.replace(lim, solver="daqp"))
    R = random_rotation(rng, 0.3)
    for _ in range(25):
        wrench = hover_wrench(geometry, R) + rng.uniform(0, 3) * rng.normal(0, [3, 3, 3, 1, 1, 1])
        assert_same_result(alloc.allocate(R, wrench), ref.allocate(R, wrench), rel=1e-7)
        R = R @ rotation_zxy(0.02, 0.01, -0.01)


def test_allocator_failure_paths() -> None:
    geometry = paper_triangle()
    lim = heavy_limits(thrust_max=6.0, margin=0.0, torque_weight=20.0, torque_max=None)
    qp = QpAllocator(geometry, lim)
    R = rotation_zxy(0.1, 0.2, 0.0)
    # non-finite input: no exception, finite weighted pseudo-inverse of a zero demand
    res = qp.allocate(R, np.full(6, np.nan))
    assert res.status == "solver_failed" and res.detail == "non-finite input"
    assert all(np.all(np.isfinite(a)) for a in (res.wrenches_world, res.rotor_thrusts))
    # contradictory bounds (two rotors dead, the others idle >= 1 N, tiny torque budget)
    qp2 = QpAllocator(geometry, heavy_limits(thrust_min=1.0, torque_max=1e-3, margin=0.0))
    eff = np.ones((3, 4))
    eff[0, :2] = 0.0
    qp2.set_drone_health(eff)
    wrench = np.array([0, 0, 0.2 * G, 0, 0, 0])
    res = qp2.allocate(np.eye(3), wrench)
    ref = QpAllocator(geometry, heavy_limits(thrust_min=1.0, torque_max=1e-3, margin=0.0,
                                             solver="daqp"))  # fmt: skip
    ref.set_drone_health(eff)
    assert res.status == ref.allocate(np.eye(3), wrench).status == "solver_failed"
    assert "infeasible" in res.detail
    fallback = WeightedPinvAllocator(geometry, heavy_limits(thrust_min=1.0, torque_max=1e-3))
    np.testing.assert_allclose(
        res.wrenches_world, fallback.allocate(np.eye(3), wrench).wrenches_world, atol=1e-12
    )
    # and the next feasible call works again (warm starts forgotten, not poisoned)
    qp2.set_drone_health(np.ones((3, 4)))
    assert qp2.allocate(np.eye(3), wrench).status == "ok"
    # wrong shapes are refused before the compiled code sees them
    with pytest.raises(ValueError, match=r"\(3, 3\).*\(6,\)"):
        qp2.allocate(np.eye(3), np.zeros(3))


def test_solver_name_is_validated() -> None:
    assert STRUCTURED not in available_qp_solvers()  # ct-pin's own, not a qpsolvers backend
    with pytest.raises(AllocationError) as info:
        QpAllocator(paper_triangle(), heavy_limits(solver="no_such_solver"))
    assert repr(STRUCTURED) in str(info.value)
    assert "pip install ct-pin[solvers]" in str(info.value)


def test_bound_tolerance_is_the_allocators() -> None:
    geometry = paper_triangle()
    lim = heavy_limits()
    kernel = QpAllocator(geometry, lim)._kernel
    assert kernel is not None
    assert kernel.params[0, qp_kernel.P_BOUND_TOL] == BOUND_TOL * (lim.thrust_max - lim.thrust_min)


_SPECIALISATIONS_PROBE = r"""
import json, sys
import numpy as np
from ct_pin.control import qp_structured as Q
from ct_pin.control.allocation import QpAllocator
from tests.test_allocation import paper_triangle
from tests.test_qp_kernel import heavy_limits

kd = QpAllocator(paper_triangle(), heavy_limits())._kernel
scr = kd.scratch
i, k = 0, np.int64(1)
# the inner functions the way _stage and _solve6 call them (each compiles its callees)
Q._rebuild(kd.rows[i], kd.drone[i], kd.ws_f[i], kd.ws_b[i], kd.ws_i[i, 2:8], k, scr[12:18], scr)
Q._drop(kd.rows[i], kd.drone[i], kd.ws_f[i], kd.ws_b[i], kd.ws_i[i], k, scr[12:18], scr)
Q._solve6(kd.params[7:13], scr[36], scr[45])
print(json.dumps({name: len(f.signatures) for name, f in vars(Q).items()
                  if hasattr(f, "signatures") and f.signatures}))
"""


def test_each_inner_function_compiles_once(tmp_path: Path) -> None:
    """A counter that starts at a constant (``k = 0``) is typed ``Literal[int](0)`` in numba's
    first pass, and every callee it reaches is compiled a second time for that literal (seven
    extra specialisations, about 3 CPU s of a cold compile; qp_structured's docstring). On an
    empty cache, compiling ``_rebuild``, ``_drop`` and ``_solve6`` (and what they call) makes
    exactly one specialisation of each function. This one compiles (a few seconds)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "CT_PIN_"))}
    env.update({"CT_PIN_CACHE_DIR": str(tmp_path), "CT_PIN_JIT": "quick"})
    root = Path(__file__).resolve().parent.parent
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", _SPECIALISATIONS_PROBE],
        env=env, capture_output=True, text=True, check=True, cwd=root,
    )  # fmt: skip
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    assert {"_rebuild", "_drop", "_solve6", "_chol_append", "_gamma", "_forward"} <= set(counts)
    assert all(c == 1 for c in counts.values()), counts
