"""Tests of ct_pin.control.allocation: pseudo-inverse, weighted pseudo-inverse and QP allocation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ct_pin.control.allocation import (
    ALLOCATORS,
    BOUND_TOL,
    STATUSES,
    AllocationLimits,
    AllocationResult,
    Allocator,
    PinvAllocator,
    QpAllocator,
    WeightedPinvAllocator,
    available_qp_solvers,
    build_allocation_qp,
    make_allocator,
)
from ct_pin.errors import AllocationError
from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
from ct_pin.model.grasp import grasp_matrix, weighted_pseudo_inverse
from ct_pin.model.mixer import rotor_wrench_matrix
from ct_pin.spatial import rotation_zxy

G = 9.81
ARM = 0.12
ROTORS = np.array([[ARM, 0, 0], [0, ARM, 0], [-ARM, 0, 0], [0, -ARM, 0]], dtype=float)
SPINS = np.array([-1.0, 1.0, -1.0, 1.0])
DRAG = 0.016


# ----------------------------------------------------------------------------- geometries
def make_drone(
    name: str,
    p_body: np.ndarray,
    mass: float = 1.0,
    yaw: float = 0.0,
    p_com: np.ndarray | None = None,
) -> DroneGeometry:
    c, s = np.cos(yaw), np.sin(yaw)
    return DroneGeometry(
        name=name,
        mass=mass,
        p_body_sensor=np.asarray(p_body, dtype=float),
        R_body_sensor=np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
        p_sensor_com=np.zeros(3) if p_com is None else np.asarray(p_com, dtype=float),
        inertia_sensor_com=np.diag([0.01, 0.01, 0.02]),
        p_sensor_rotors=ROTORS,
        axis_sensor_rotors=np.tile([0.0, 0.0, 1.0], (4, 1)),
        rotor_spin=SPINS,
    )


def assembly(
    mounts: np.ndarray, cg: np.ndarray, payload_mass: float, **drone_kw: object
) -> AssemblyGeometry:
    mounts = np.asarray(mounts, dtype=float)
    if mounts.shape[1] == 2:
        mounts = np.hstack([mounts, np.zeros((len(mounts), 1))])
    drones = tuple(
        make_drone(f"drone_{i + 1}", p, **drone_kw)  # type: ignore[arg-type]
        for i, p in enumerate(mounts)
    )
    return AssemblyGeometry(
        payload_mass=payload_mass,
        p_body_cg=np.asarray(cg, dtype=float),
        payload_inertia_cg=np.diag([0.01, 0.01, 0.02]),
        drones=drones,
        gravity=G,
    )


def triangle_mounts() -> np.ndarray:
    """The paper's triangle (sides 0.54, 0.41, 0.35 m), centroid at the origin."""
    a, b, c = 0.54, 0.41, 0.35
    x = (a * a + c * c - b * b) / (2 * a)
    p = np.array([[0.0, 0.0], [a, 0.0], [x, np.sqrt(c * c - x * x)]])
    return p - p.mean(axis=0)


def paper_triangle(payload_mass: float = 0.2, cg: tuple[float, ...] = (0.08, 0.07, 0.0)):
    return assembly(triangle_mounts(), np.array(cg), payload_mass)


def square(half: float = 0.3, payload_mass: float = 0.4) -> AssemblyGeometry:
    m = half * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
    return assembly(m, np.zeros(3), payload_mass)


def random_geometry(rng: np.random.Generator, n: int) -> AssemblyGeometry:
    """n drones on a jittered circle (never collinear), random yaws, CoM offsets and CG."""
    while True:
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(0.3, 0.8, n)
        mounts = np.column_stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(-0.02, 0.02, n)])
        if np.linalg.matrix_rank(mounts[1:, :2] - mounts[0, :2], tol=0.05) == 2:
            break
    drones = tuple(
        make_drone(
            f"drone_{i + 1}",
            mounts[i],
            mass=float(rng.uniform(0.6, 1.4)),
            yaw=float(rng.uniform(-np.pi, np.pi)),
            p_com=np.array([0.0, 0.0, float(rng.uniform(-0.05, 0.05))]),
        )
        for i in range(n)
    )
    return AssemblyGeometry(
        payload_mass=float(rng.uniform(0.2, 2.0)),
        p_body_cg=np.array([*rng.uniform(-0.1, 0.1, 2), 0.0]),
        payload_inertia_cg=np.eye(3) * 0.05,
        drones=drones,
        gravity=G,
    )


def random_rotation(rng: np.random.Generator, max_tilt: float = np.pi) -> np.ndarray:
    psi = rng.uniform(-np.pi, np.pi)
    phi, theta = rng.uniform(-max_tilt, max_tilt, 2)
    return rotation_zxy(psi, phi, theta)


def hover_limit(geometry: AssemblyGeometry, factor: float) -> float:
    """A per-rotor thrust_max ``factor`` times the mean hover thrust."""
    return factor * geometry.total_mass * G / (4 * geometry.n)


# ----------------------------------------------------------------------------- oracles
def world_grasp(geometry: AssemblyGeometry, R: np.ndarray) -> np.ndarray:
    return grasp_matrix(geometry.d_body_cg_mounts @ R.T)


def object_wrench(geometry: AssemblyGeometry, R: np.ndarray, result: AllocationResult):
    return world_grasp(geometry, R) @ result.wrenches_world.ravel()


def implied_thrusts(geometry: AssemblyGeometry, R: np.ndarray, wrenches_world: np.ndarray):
    """Static rotor thrusts computed independently, drone by drone, from world wrenches."""
    out = []
    for drone, F in zip(geometry.drones, wrenches_world, strict=True):
        R_ws = R @ drone.R_body_sensor
        f_s, tau_s = R_ws.T @ F[:3], R_ws.T @ F[3:]
        up_s = R_ws.T @ np.array([0.0, 0.0, 1.0])
        weight = drone.mass * G * up_s
        rotor = np.concatenate([f_s + weight, tau_s + np.cross(drone.p_sensor_com, weight)])
        out.append(np.linalg.pinv(rotor_wrench_matrix(drone, DRAG)) @ rotor)
    return np.array(out)


def assert_bounds(
    result: AllocationResult, limits: AllocationLimits, eff: np.ndarray | None = None
) -> None:
    """Thrusts inside the margin box, to the tolerance the allocator accepts from a solver.

    ``limits``: the box the allocator planned with (a :class:`QpAllocator`'s ``limits``, whose
    margin below may be capped so that the box holds the hover: ``limits_holding_hover``).
    """
    tol = BOUND_TOL * (limits.thrust_max - limits.thrust_min)
    e = np.ones_like(result.rotor_thrusts) if eff is None else eff
    t = result.rotor_thrusts
    assert np.all(t >= e * (limits.thrust_min + limits.lower_margin) - tol), t
    assert np.all(t <= e * (limits.thrust_max - limits.margin) + tol), t


def limits(**kw: object) -> AllocationLimits:
    # osqp by default here: these tests reach into its persistent solvers; the structured
    # solver is checked against daqp in tests/test_qp_kernel.py
    base: dict[str, object] = {
        "thrust_min": 0.0, "thrust_max": 6.0, "drag_coefficient": DRAG, "solver": "osqp",
    }  # fmt: skip
    base.update(kw)
    return AllocationLimits(**base)  # type: ignore[arg-type]


def qp_objective(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    return 0.5 * float(x @ problem.P @ x)


# ----------------------------------------------------------------------------- pinv identities
GEOMETRIES = {
    "triangle": lambda: paper_triangle(),
    "square": lambda: square(),
    "random5": lambda: random_geometry(np.random.default_rng(5), 5),
}


@pytest.mark.parametrize("name", GEOMETRIES)
@pytest.mark.parametrize("cls", [PinvAllocator, WeightedPinvAllocator])
def test_pinv_is_a_right_inverse(name: str, cls: type[Allocator]) -> None:
    geometry = GEOMETRIES[name]()
    alloc = cls(geometry, limits(torque_weight=50.0, force_weight=2.0))
    rng = np.random.default_rng(1)
    for _ in range(5):
        R = random_rotation(rng)
        # W W^+ = I: allocate each unit wrench, map back through the world grasp matrix
        WWp = np.column_stack([object_wrench(geometry, R, alloc.allocate(R, e)) for e in np.eye(6)])
        np.testing.assert_allclose(WWp, np.eye(6), atol=1e-12)
        F_o = rng.normal(0, 10, 6)
        res = alloc.allocate(R, F_o)
        np.testing.assert_allclose(object_wrench(geometry, R, res), F_o, atol=1e-11)
        np.testing.assert_allclose(res.unallocated_world, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", GEOMETRIES)
def test_pinv_rotation_invariant(name: str) -> None:
    """Allocating in the body frame and rotating equals the paper's world-frame pinv."""
    geometry = GEOMETRIES[name]()
    lim = limits(torque_weight=30.0)
    pinv, wpinv = PinvAllocator(geometry, lim), WeightedPinvAllocator(geometry, lim)
    weights = np.tile([1.0, 1, 1, 30, 30, 30], geometry.n)
    rng = np.random.default_rng(2)
    for _ in range(5):
        R = random_rotation(rng)
        F_o = rng.normal(0, 5, 6)
        W = world_grasp(geometry, R)
        np.testing.assert_allclose(
            pinv.allocate(R, F_o).wrenches_world.ravel(), np.linalg.pinv(W) @ F_o, atol=1e-10
        )
        np.testing.assert_allclose(
            wpinv.allocate(R, F_o).wrenches_world.ravel(),
            weighted_pseudo_inverse(W, weights) @ F_o,
            atol=1e-10,
        )


def test_rotor_thrusts_match_independent_statics() -> None:
    geometry = random_geometry(np.random.default_rng(3), 4)  # yawed sensors, CoM offsets
    rng = np.random.default_rng(4)
    for cls in (PinvAllocator, QpAllocator):
        alloc = cls(geometry, limits(thrust_max=hover_limit(geometry, 3.0)))
        for _ in range(3):
            R = random_rotation(rng, 0.4)
            F_o = np.array([0, 0, geometry.payload_mass * G, 0, 0, 0]) + rng.normal(0, 0.5, 6)
            res = alloc.allocate(R, F_o)
            np.testing.assert_allclose(
                res.rotor_thrusts, implied_thrusts(geometry, R, res.wrenches_world), atol=1e-9
            )


@pytest.mark.parametrize("tilt", [0.0, 0.3])
def test_symmetric_square_weight_compensation_gives_equal_thrusts(tilt: float) -> None:
    geometry = square()
    R = rotation_zxy(0.4, tilt, -0.5 * tilt)
    F_o = np.array([0, 0, geometry.payload_mass * G, 0, 0, 0])  # world up, about the CG
    hover = (geometry.payload_mass / 4 + 1.0) * G * np.cos(tilt) * np.cos(0.5 * tilt) / 4
    for cls in (PinvAllocator, WeightedPinvAllocator, QpAllocator):
        res = cls(geometry, limits()).allocate(R, F_o)
        np.testing.assert_allclose(res.rotor_thrusts, hover, rtol=1e-7)
        assert res.status == "ok"


def test_two_drone_bar_splits_weight_by_lever_arms() -> None:
    """Torques weighted heavily: the vertical force splits like a lever, f1 a = f2 b."""
    a, b = 0.2, 0.5  # CG-to-mount distances along the bar (m)
    geometry = assembly(np.array([[-a, 0.0], [b, 0.0]]), np.zeros(3), 1.0)
    alloc = WeightedPinvAllocator(geometry, limits(torque_weight=1e8))
    F_z = 30.0
    res = alloc.allocate(np.eye(3), np.array([0, 0, F_z, 0, 0, 0]))
    f = res.wrenches_world
    np.testing.assert_allclose(f[:, 2], [F_z * b / (a + b), F_z * a / (a + b)], rtol=1e-6)
    np.testing.assert_allclose(f[:, 3:], 0.0, atol=1e-6)
    np.testing.assert_allclose(f[:, :2], 0.0, atol=1e-9)
    # the unit-weight pinv instead puts part of the CG moment into contact torques
    res_pinv = PinvAllocator(geometry, limits()).allocate(np.eye(3), np.array([0, 0, F_z, 0, 0, 0]))
    assert np.abs(res_pinv.wrenches_world[:, 4]).max() > 0.1


def test_triangle_torque_free_split_is_barycentric() -> None:
    """Three mounts, torques weighted heavily: vertical forces are the CG's barycentric
    coordinates times the load (statics of a tripod)."""
    geometry = paper_triangle(payload_mass=1.0)
    p = triangle_mounts()
    bary = np.linalg.solve(np.vstack([p.T, np.ones(3)]), [0.08, 0.07, 1.0])
    assert np.all(bary > 0)  # the CG lies inside the plate
    alloc = WeightedPinvAllocator(geometry, limits(torque_weight=1e8))
    res = alloc.allocate(np.eye(3), np.array([0, 0, G, 0, 0, 0]))
    np.testing.assert_allclose(res.wrenches_world[:, 2], G * bary, atol=1e-5)
    np.testing.assert_allclose(res.wrenches_world[:, 3:], 0.0, atol=1e-6)


def test_bar_grasp_has_full_rank_but_force_only_grasp_does_not() -> None:
    """Each W_i is invertible, so a bar's W has rank 6; without contact torques it has rank 5
    (no torque about the bar), which QpAllocator(torque_max=0) refuses."""
    geometry = assembly(np.array([[-0.3, 0.0], [0.3, 0.0]]), np.zeros(3), 0.5)
    W = grasp_matrix(geometry.d_body_cg_mounts)
    assert np.linalg.matrix_rank(W) == 6
    assert np.linalg.matrix_rank(W[:, [0, 1, 2, 6, 7, 8]]) == 5
    PinvAllocator(geometry, limits())  # fine
    with pytest.raises(AllocationError, match=r"rank 5 < 6.*one line"):
        QpAllocator(geometry, limits(torque_max=0.0))
    QpAllocator(paper_triangle(), limits(torque_max=0.0))  # non-collinear: fine


# ----------------------------------------------------------------------------- QP
@pytest.mark.parametrize("name", GEOMETRIES)
@pytest.mark.parametrize("torque_weight", [1.0, 40.0])
def test_qp_equals_weighted_pinv_when_no_bound_is_active(name: str, torque_weight: float) -> None:
    geometry = GEOMETRIES[name]()
    # a wide box (reversible rotors) keeps every bound inactive for the unit-weight pinv too
    lim = limits(thrust_min=-50.0, thrust_max=50.0, torque_weight=torque_weight)
    qp = QpAllocator(geometry, lim)
    ref = (PinvAllocator if torque_weight == 1.0 else WeightedPinvAllocator)(geometry, lim)
    rng = np.random.default_rng(6)
    for _ in range(10):
        R = random_rotation(rng, 0.3)
        F_o = np.array([0, 0, geometry.payload_mass * G, 0, 0, 0]) + rng.normal(0, 0.3, 6)
        r_ref = ref.allocate(R, F_o)
        assert r_ref.status == "ok" and not r_ref.active_bounds.any()
        r_qp = qp.allocate(R, F_o)
        assert r_qp.status == "ok" and r_qp.feasible, r_qp.detail
        assert not r_qp.active_bounds.any()
        np.testing.assert_allclose(r_qp.wrenches_world, r_ref.wrenches_world, atol=1e-6)
        np.testing.assert_allclose(r_qp.rotor_thrusts, r_ref.rotor_thrusts, atol=1e-6)
        assert np.linalg.norm(r_qp.unallocated_world) < 1e-6 * np.linalg.norm(F_o)


def heavy_offset() -> tuple[AssemblyGeometry, AllocationLimits, np.ndarray]:
    """1.5 kg payload with its CG 80 % of the way from the centroid to drone 3."""
    cg = 0.8 * np.append(triangle_mounts()[2], 0.0)
    geometry = paper_triangle(payload_mass=1.5, cg=tuple(cg))
    F_o = np.array([0, 0, 1.5 * G, 0, 0, 0])
    return geometry, limits(thrust_min=0.0, thrust_max=6.0, margin=0.2), F_o


def test_heavy_offset_pinv_saturates_qp_respects_bounds() -> None:
    geometry, lim, F_o = heavy_offset()
    rng = np.random.default_rng(7)
    for R in [np.eye(3), *(random_rotation(rng, 0.2) for _ in range(5))]:
        r_pinv = PinvAllocator(geometry, lim).allocate(R, F_o)
        t = r_pinv.rotor_thrusts
        assert t.max() > lim.thrust_max or t.min() < lim.thrust_min
        assert r_pinv.status == "saturated" and not r_pinv.feasible
        assert r_pinv.active_bounds.any()
        qp = QpAllocator(geometry, lim)
        r_qp = qp.allocate(R, F_o)
        assert r_qp.status == "ok", r_qp.detail
        assert_bounds(r_qp, qp.limits)
        # exact, not merely close: a slack-only QP would leave ~1e-5 here
        np.testing.assert_allclose(object_wrench(geometry, R, r_qp), F_o, atol=1e-9)
        # active_bounds reports exactly the rotors sitting on the margin box
        t = r_qp.rotor_thrusts
        at_hi = np.isclose(t, lim.thrust_max - lim.margin, atol=1e-6)
        at_lo = np.isclose(t, lim.thrust_min + lim.margin, atol=1e-6)
        np.testing.assert_array_equal(r_qp.active_bounds, at_hi.astype(int) - at_lo.astype(int))
        assert r_qp.active_bounds.any()


def test_slack_alone_would_bias_a_feasible_allocation() -> None:
    """Why QpAllocator solves the hard-equality QP first: with bounds active, the slack QP's
    optimum leaves (I + s G_active)^-1 F_o unallocated even though W F = F_o is reachable."""
    geometry, lim, F_o = heavy_offset()
    R = rotation_zxy(0.2, 0.05, -0.1)
    n6 = 6 * geometry.n
    soft = build_allocation_qp(geometry, lim, R, F_o)
    hard = build_allocation_qp(geometry, lim, R, F_o, with_slack=False)
    assert soft.P.shape == (n6 + 6, n6 + 6) and hard.P.shape == (n6, n6)
    assert np.count_nonzero(soft.P - np.diag(np.diag(soft.P))) == 0  # diagonal
    np.testing.assert_array_equal(soft.A[:, n6:], np.eye(6))
    x_soft = qpsolvers.solve_problem(soft, solver="daqp").x
    x_hard = qpsolvers.solve_problem(hard, solver="daqp").x
    W_B = hard.A
    bias = np.linalg.norm(hard.b - W_B @ x_soft[:n6])
    assert 1e-8 < bias < 1e-3 * np.linalg.norm(F_o)
    assert np.linalg.norm(hard.b - W_B @ x_hard) < 1e-10
    res = QpAllocator(geometry, lim).allocate(R, F_o)
    np.testing.assert_allclose((res.wrenches_world.reshape(-1, 3) @ R).ravel(), x_hard, atol=1e-8)


def test_active_bounds_agree_with_daqp_duals() -> None:
    geometry, lim, F_o = heavy_offset()
    R = rotation_zxy(0.2, 0.05, -0.1)
    problem = build_allocation_qp(geometry, lim, R, F_o, with_slack=False)
    sol = qpsolvers.solve_problem(problem, solver="daqp")
    assert sol.found
    m = 4 * geometry.n
    z_up, z_low = sol.z[:m], sol.z[m:]  # G = [A_blk; -A_blk]
    from_duals = (z_up > 1e-9).astype(int) - (z_low > 1e-9).astype(int)
    res = QpAllocator(geometry, lim).allocate(R, F_o)
    np.testing.assert_array_equal(res.active_bounds.ravel(), from_duals)


def test_infeasible_demand_is_best_effort_with_the_leftover_reported() -> None:
    geometry = square()
    lim = limits(margin=0.3)
    hi = lim.thrust_max - lim.margin
    reachable = 16 * hi - 4 * 1.0 * G  # all rotors at the top of the box, minus drone weights
    F_o = np.array([0, 0, 2 * reachable, 0, 0, 0])
    qp = QpAllocator(geometry, lim)
    res = qp.allocate(np.eye(3), F_o)
    assert res.status == "best_effort" and not res.feasible
    assert np.all(np.isfinite(res.wrenches_world))
    assert_bounds(res, qp.limits)
    np.testing.assert_array_equal(res.active_bounds, 1)
    allocated = object_wrench(geometry, np.eye(3), res)
    np.testing.assert_allclose(allocated + res.unallocated_world, F_o, atol=1e-9)
    np.testing.assert_allclose(allocated, [0, 0, reachable, 0, 0, 0], atol=1e-5)
    np.testing.assert_allclose(res.unallocated_world, [0, 0, reachable, 0, 0, 0], atol=1e-5)


SOLVER_TOL = {"osqp": 1e-5, "daqp": 1e-8}  # W F (N, N m); objective relative


@pytest.mark.parametrize("solver", available_qp_solvers())
def test_every_installed_solver_agrees_on_wrench_and_objective(solver: str) -> None:
    """Each backend solves the QP the allocator solved (hard equality when feasible, slack
    when not) to the same W F and objective; F itself may differ along W's null space."""
    assert {"osqp", "daqp"} <= set(available_qp_solvers())
    tol = SOLVER_TOL.get(solver, 1e-4)
    geometry, _, F_o = heavy_offset()
    lim = limits(thrust_max=6.0, margin=0.2, torque_max=0.6, solver=solver)
    rng = np.random.default_rng(8)
    osqp_kw = {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "max_iter": 50000}
    kwargs = osqp_kw if solver == "osqp" else {}
    cases = [(np.eye(3), F_o)] + [
        (random_rotation(rng, 0.2), F_o + rng.normal(0, 1.0, 6)) for _ in range(3)
    ]
    cases.append((np.eye(3), np.array([0, 0, 80.0, 0, 0, 0])))  # infeasible: best effort
    qp_ref = QpAllocator(geometry, limits(thrust_max=6.0, margin=0.2, torque_max=0.6))
    qp_solver = QpAllocator(geometry, lim)
    n6 = 6 * geometry.n
    statuses = set()
    for R, wrench in cases:
        ref = qp_ref.allocate(R, wrench)
        statuses.add(ref.status)
        F_ref = (ref.wrenches_world.reshape(-1, 3) @ R).ravel()
        e_ref = (ref.unallocated_world.reshape(2, 3) @ R).ravel()
        feasible = ref.status == "ok"
        problem = build_allocation_qp(geometry, lim, R, wrench, with_slack=not feasible)
        x_ref = F_ref if feasible else np.concatenate([F_ref, e_ref])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(problem, solver=solver, **kwargs)
                hard = build_allocation_qp(geometry, lim, R, wrench, with_slack=False)
                hard_found = qpsolvers.solve_problem(hard, solver=solver, **kwargs).found
        except Exception as exc:  # pragma: no cover - depends on installed backends
            pytest.skip(f"{solver} cannot solve this QP: {type(exc).__name__}: {exc}")
        if not sol.found:  # pragma: no cover
            pytest.skip(f"{solver} found no solution of the allocation QP")
        assert hard_found == feasible
        W_B = problem.A[:, :n6]
        np.testing.assert_allclose(W_B @ sol.x[:n6], W_B @ F_ref, atol=tol)
        obj, obj_ref = qp_objective(problem, sol.x), qp_objective(problem, x_ref)
        # the reference is OSQP (polished): objective agreement to 1e-6 relative at best
        assert abs(obj - obj_ref) <= max(tol, 1e-6) * max(1.0, abs(obj_ref)), (obj, obj_ref)
        # and the allocator driving this backend agrees too
        res = qp_solver.allocate(R, wrench)
        assert res.status == ref.status, res.detail
        np.testing.assert_allclose(
            object_wrench(geometry, R, res), object_wrench(geometry, R, ref), atol=tol
        )
        assert_bounds(res, qp_solver.limits)
        assert np.all(np.abs(res.wrenches_world.reshape(-1, 3)[1::2] @ R) <= 0.6 + 1e-5)
    assert statuses == {"ok", "best_effort"}


def test_torque_and_lateral_bounds_hold() -> None:
    geometry, _, F_o = heavy_offset()
    lim = limits(margin=0.2, torque_max=0.4, lateral_force_max=0.5)
    rng = np.random.default_rng(9)
    alloc = QpAllocator(geometry, lim)
    for _ in range(5):
        R = random_rotation(rng, 0.3)
        wrench = F_o + np.array([*rng.normal(0, 1.0, 3), *rng.normal(0, 0.3, 3)])
        res = alloc.allocate(R, wrench)
        assert res.status in ("ok", "best_effort"), res.detail
        F_body = (res.wrenches_world.reshape(-1, 3) @ R).reshape(-1, 6)
        assert np.all(np.abs(F_body[:, 3:]) <= 0.4 + 1e-6)
        assert np.all(np.abs(F_body[:, :2]) <= 0.5 + 1e-6)
        assert_bounds(res, alloc.limits)
        r_pinv = PinvAllocator(geometry, lim).allocate(R, wrench)
        assert r_pinv.status == "saturated"


def test_drone_health_zero_rotor_gets_zero_thrust() -> None:
    geometry = paper_triangle()
    lim = limits(margin=0.2)
    eff = np.ones((3, 4))
    eff[1, 2] = 0.0
    eff[0, 0] = 0.5
    qp = QpAllocator(geometry, lim)
    qp.set_drone_health(eff)
    np.testing.assert_array_equal(qp.effectiveness, eff)
    R = rotation_zxy(0.3, 0.1, -0.05)
    F_o = np.array([0.5, -0.3, 0.2 * G, 0.05, 0.0, 0.02])
    res = qp.allocate(R, F_o)
    assert res.status == "ok", res.detail
    assert abs(res.rotor_thrusts[1, 2]) < 1e-6
    assert res.active_bounds[1, 2] == -1
    assert res.rotor_thrusts[0, 0] <= 0.5 * (lim.thrust_max - lim.margin) + 1e-6
    assert_bounds(res, qp.limits, eff)
    np.testing.assert_allclose(object_wrench(geometry, R, res), F_o, atol=1e-6)
    # the fresh problem carries the same bounds
    problem = build_allocation_qp(geometry, lim, R, F_o, effectiveness=eff)
    sol = qpsolvers.solve_problem(problem, solver="daqp")
    np.testing.assert_allclose(
        sol.x[:18], (res.wrenches_world.reshape(-1, 3) @ R).ravel(), atol=1e-6
    )
    # pinv only records the health: its dead rotor still "needs" thrust -> saturated
    pinv = PinvAllocator(geometry, lim)
    pinv.set_drone_health(eff)
    r_pinv = pinv.allocate(R, F_o)
    assert r_pinv.status == "saturated" and r_pinv.active_bounds[1, 2] == 1
    # back to healthy: the QP equals the pseudo-inverse again
    qp.set_drone_health(np.ones((3, 4)))
    np.testing.assert_allclose(
        qp.allocate(R, F_o).wrenches_world,
        PinvAllocator(geometry, lim).allocate(R, F_o).wrenches_world,
        atol=1e-6,
    )


@pytest.mark.parametrize(
    "eff", [np.ones((3, 3)), np.full((3, 4), 1.5), np.full((3, 4), -0.1), np.full((3, 4), np.nan)]
)
def test_bad_drone_health_rejected(eff: np.ndarray) -> None:
    with pytest.raises(AllocationError, match=r"\(3, 4\).*\[0, 1\]"):
        QpAllocator(paper_triangle(), limits()).set_drone_health(eff)


def test_solver_trouble_returns_finite_weighted_pinv_fallback(monkeypatch) -> None:
    geometry = paper_triangle()
    lim = limits(torque_weight=20.0)
    qp = QpAllocator(geometry, lim)
    R = rotation_zxy(0.1, 0.2, 0.0)
    F_o = np.array([0.1, 0.2, 2.0, 0.0, 0.1, 0.0])
    expected = WeightedPinvAllocator(geometry, lim).allocate(R, F_o).wrenches_world

    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("numerical trouble")

    monkeypatch.setattr(qp._hard._solver, "solve", boom)  # type: ignore[union-attr]
    for soft in qp._soft:
        monkeypatch.setattr(soft._solver, "solve", boom)
    res = qp.allocate(R, F_o)
    assert res.status == "solver_failed" and not res.feasible
    assert "numerical trouble" in res.detail
    np.testing.assert_allclose(res.wrenches_world, expected, atol=1e-12)
    monkeypatch.undo()

    res = qp.allocate(R, np.full(6, np.nan))
    assert res.status == "solver_failed"
    assert all(np.all(np.isfinite(a)) for a in (res.wrenches_world, res.rotor_thrusts))

    # contradictory bounds: two rotors dead, the other two must idle at >= 1 N, and the
    # contact torque budget is too small for that imbalance. No exception, finite output.
    qp2 = QpAllocator(geometry, limits(thrust_min=1.0, torque_max=1e-3))
    eff = np.ones((3, 4))
    eff[0, :2] = 0.0
    qp2.set_drone_health(eff)
    res = qp2.allocate(np.eye(3), np.array([0, 0, 0.2 * G, 0, 0, 0]))
    assert res.status == "solver_failed", res.status
    assert np.all(np.isfinite(res.wrenches_world))


# ----------------------------------------------------------------------------- errors
def test_make_allocator() -> None:
    geometry = paper_triangle()
    assert set(ALLOCATORS) == {"pinv", "weighted_pinv", "qp"}
    for name, cls in ALLOCATORS.items():
        alloc = make_allocator(name, geometry, limits())
        assert isinstance(alloc, cls) and alloc.name == name
        assert alloc.allocate(np.eye(3), np.zeros(6)).status in STATUSES
    with pytest.raises(AllocationError, match=r"'lsq'.*\['pinv', 'qp', 'weighted_pinv'\]"):
        make_allocator("lsq", geometry, limits())


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"thrust_min": 5.0, "thrust_max": 4.0}, "thrust_max"),
        ({"thrust_max": -1.0}, "thrust_max"),
        ({"thrust_max": float("nan")}, "thrust_max"),
        ({"margin": 3.0}, "margin"),
        ({"margin": -0.1}, "margin"),
        ({"drag_coefficient": -0.01}, "drag_coefficient"),
        ({"torque_max": -1.0}, "torque_max"),
        ({"lateral_force_max": float("inf")}, "lateral_force_max"),
        ({"force_weight": 0.0}, "force_weight"),
        ({"torque_weight": -2.0}, "torque_weight"),
        ({"slack_weight": 0.0}, "slack_weight"),
        ({"solver": ""}, "solver"),
    ],
)
def test_bad_limits_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(AllocationError, match=rf"AllocationLimits\.{field} must"):
        limits(**kwargs)


def test_margin_error_gives_valid_range() -> None:
    with pytest.raises(AllocationError, match=r"\[0, 3\) N"):
        limits(margin=3.0)


def test_unknown_solver_lists_installed_ones() -> None:
    with pytest.raises(AllocationError) as info:
        QpAllocator(paper_triangle(), limits(solver="no_such_solver"))
    msg = str(info.value)
    assert "'no_such_solver'" in msg and "pip install ct-pin[solvers]" in msg
    assert "qpsolvers[no_such_solver]" in msg
    for name in qpsolvers.available_solvers:
        assert name in msg
    # the pinv allocators ignore the solver
    PinvAllocator(paper_triangle(), limits(solver="no_such_solver"))


# ----------------------------------------------------------------------------- hypothesis
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 8),
    factor=st.floats(1.3, 4.0),
    torque_max=st.one_of(st.none(), st.floats(0.3, 3.0)),
    lateral=st.one_of(st.none(), st.floats(0.5, 3.0)),
    scale=st.floats(0.0, 3.0),
)
# CI's counterexample: the QP's box held the hover with its margin below capped (0.044 N of
# 0.05 N), and this test checked the requested box
@example(seed=483722, n=4, factor=1.3, torque_max=None, lateral=None, scale=0.0)
def test_random_geometries_finite_and_bounded(
    seed: int, n: int, factor: float, torque_max: float | None, lateral: float | None, scale: float
) -> None:
    rng = np.random.default_rng(seed)
    geometry = random_geometry(rng, n)
    lim = limits(
        thrust_max=hover_limit(geometry, factor),
        margin=0.05,
        torque_max=torque_max,
        lateral_force_max=lateral,
    )
    pinv, qp = PinvAllocator(geometry, lim), QpAllocator(geometry, lim)
    # the box the QP plans with: the requested one, its margin below lowered at most
    assert qp.limits.margin == lim.margin and qp.limits.lower_margin <= lim.lower_margin
    for _ in range(3):
        R = random_rotation(rng, 0.5)
        F_o = np.array([0, 0, geometry.payload_mass * G, 0, 0, 0])
        F_o = F_o + scale * rng.normal(0, [3, 3, 3, 1, 1, 1])
        r_pinv = pinv.allocate(R, F_o)
        assert np.all(np.isfinite(r_pinv.wrenches_world)) and np.all(
            np.isfinite(r_pinv.rotor_thrusts)
        )
        res = qp.allocate(R, F_o)
        for arr in (res.wrenches_world, res.unallocated_world, res.rotor_thrusts):
            assert np.all(np.isfinite(arr))
        assert res.status in ("ok", "best_effort"), res.detail
        assert_bounds(res, qp.limits)
        F_body = (res.wrenches_world.reshape(-1, 3) @ R).reshape(-1, 6)
        if torque_max is not None:
            assert np.all(np.abs(F_body[:, 3:]) <= torque_max * (1 + 1e-12))
        if lateral is not None:
            assert np.all(np.abs(F_body[:, :2]) <= lateral * (1 + 1e-12))
        np.testing.assert_allclose(
            object_wrench(geometry, R, res) + res.unallocated_world, F_o, atol=1e-8
        )
        if res.status == "ok":
            assert np.linalg.norm(res.unallocated_world) <= 1e-6 * max(1, np.linalg.norm(F_o))


@pytest.mark.parametrize("config", ["rectangle_4.yaml", "rectangle_canted_20.yaml"])
def test_a_model_moved_to_another_payload_equals_one_built_for_it(config: str) -> None:
    """``_AllocationModel.for_payload`` (estimation's feedback recomputes only the payload's
    part) gives every array a model constructed for the moved payload has, to 1e-12: level
    and tilted mounts (the shift), a CG moved 3 cm and a heavier payload."""
    import dataclasses

    from ct_pin.config.scenario import load_scenario
    from ct_pin.control.allocation import _AllocationModel
    from ct_pin.sim.loop import Simulation
    from tests.conftest import CONFIGS

    sim = Simulation(load_scenario(CONFIGS / config))
    geo, limits = sim.geometry, sim.allocator.limits
    cg = geo.p_body_cg + np.array([0.03, -0.02, 0.0])
    moved = dataclasses.replace(geo, payload_mass=geo.payload_mass * 1.2, p_body_cg=cg, _cache={})
    ours = _AllocationModel(geo, limits).for_payload(moved)
    fresh = _AllocationModel(moved, limits)
    assert ours.geometry is moved
    for name in ("W", "weights", "pinv", "wpinv", "A3", "A_blk", "C", "T_pinv", "T_wpinv",
                 "shift_pinv", "shift_wpinv", "box_index", "box_bound", "rotor_min",
                 "rotor_max"):  # fmt: skip
        a, b = getattr(ours, name), getattr(fresh, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max(initial=0)),
                                   err_msg=name)  # fmt: skip
    assert ours.slack_penalty == pytest.approx(fresh.slack_penalty, rel=1e-12)
    if config == "rectangle_canted_20.yaml":
        assert np.abs(fresh.shift_wpinv).max() > 0.0  # the tilted case is exercised


@pytest.mark.parametrize("config", ["rectangle_4.yaml", "rectangle_canted_20.yaml"])
def test_a_compiled_qp_told_a_belief_holds_the_arrays_of_one_built_for_it(config: str) -> None:
    """A structured QP told a moved belief with its limits kept rewrites its kernel's arrays in
    place (``KernelData.set_payload``, no new allocator): after two moves, the second told to
    the model of the first, every model array equals that of a QP constructed for the last
    belief with the same limits, to 1e-12, level and tilted mounts; the solver's state from
    before (warm start, stored solution) is forgotten."""
    import dataclasses

    from ct_pin.config.scenario import load_scenario, replace_fields
    from ct_pin.sim.loop import Simulation
    from tests.conftest import CONFIGS

    sc = replace_fields(
        load_scenario(CONFIGS / config),
        [
            ("allocator.type", "qp"),
            ("allocator.solver", "structured"),
            ("controller.thrust_law", "feedforward"),
        ],
    )
    sim = Simulation(sc)
    al = sim.allocator
    assert isinstance(al, QpAllocator) and al._kernel is not None
    kernel, geo = al._kernel, sim.geometry
    al.allocate(np.eye(3), np.r_[0.0, 0.0, geo.total_mass * geo.gravity, 0.0, 0.0, 0.0])
    assert kernel.ws_f.any()  # a solve's state to forget
    for shift in ([0.03, -0.02, 0.0], [-0.01, 0.04, 0.002]):
        moved = dataclasses.replace(
            geo, payload_mass=geo.payload_mass * 1.1, p_body_cg=geo.p_body_cg + shift, _cache={}
        )
        al.set_believed_payload(moved)
    assert al._kernel is kernel and al.geometry is moved  # the arrays a step holds, rewritten
    fresh = QpAllocator(moved, al.limits, hover_capped=True)
    assert fresh._kernel is not None
    names = ("rows", "limits", "drone", "params")
    for name, ours, theirs in zip(names, kernel.model, fresh._kernel.model, strict=True):
        tol = 1e-12 * max(1.0, np.abs(theirs).max())
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=tol, err_msg=name)
    assert not kernel.ws_f.any() and not kernel.ws_i.any() and not kernel.scratch.any()
    if config == "rectangle_canted_20.yaml":
        assert kernel.params[0, 5] == 1.0  # the tilted mounts' shift is in use


@pytest.mark.parametrize("n", [1, 3, 7])
def test_the_grasp_gram_and_the_moved_pseudo_inverse_match_their_definitions(n: int) -> None:
    """``grasp_gram`` (the blocks in closed form) equals ``W M^-1 W^T`` built from
    ``grasp_matrix``, as plain Python and compiled; ``shifted_pseudo_inverse`` equals the
    weighted pseudo-inverse recomputed about the moved CG, and ``slack_penalty_of`` is the slack
    weight over the smallest eigenvalue of that matrix, to round-off."""
    from numba import njit

    from ct_pin.control.allocation import slack_penalty_of
    from ct_pin.model.grasp import grasp_gram, shifted_pseudo_inverse

    rng = np.random.default_rng(n)
    d = rng.normal(scale=0.4, size=(n, 3))
    w = rng.uniform(0.2, 5.0, size=(n, 6))
    W = grasp_matrix(d)
    expected = (W / w.ravel()) @ W.T
    compiled = njit(lambda d, w, G: grasp_gram(d, w, G))
    for gram in (grasp_gram, compiled):
        G = np.empty((6, 6))
        gram(d, w, G)
        np.testing.assert_allclose(G, expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    shift = rng.normal(scale=0.1, size=3)
    K = weighted_pseudo_inverse(W, w.ravel())
    moved = weighted_pseudo_inverse(grasp_matrix(d - shift), w.ravel())
    np.testing.assert_allclose(shifted_pseudo_inverse(K, shift), moved, rtol=0, atol=1e-12)
    lam = np.linalg.eigvalsh(expected)[0]
    assert slack_penalty_of(d, w, 7.0) == pytest.approx(7.0 / lam, rel=1e-12)
