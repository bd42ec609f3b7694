"""Static hover feasibility (ct_pin.model.feasibility): the LP against closed forms, an
independent QP bisection, the allocators' own static model, and physically equal geometries."""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest

from ct_pin.config.scenario import load_scenario
from ct_pin.control.allocation import (
    HEADROOM_SHARE_BELOW,
    HOVER_ROOM_SHARE,
    AllocationLimits,
    hover_margin_below,
    limits_holding_hover,
    make_allocator,
)
from ct_pin.model.feasibility import (
    HoverFeasibility,
    gravity_wrench_at_cg,
    hover_feasibility,
    hover_max_min_thrust,
    rotor_wrench_matrix_at_cg,
)
from ct_pin.model.geometry import AssemblyGeometry, DroneGeometry
from ct_pin.sim.run import allocator_hover_demand, feasibility_report
from ct_pin.spatial import rotation_zxy
from tests.conftest import CONFIGS

G = 9.81
ARM = 0.12
PLUS = np.array([[ARM, 0, 0], [0, ARM, 0], [-ARM, 0, 0], [0, -ARM, 0]], dtype=float)
SPINS = np.array([-1.0, 1.0, -1.0, 1.0])
UP = np.tile([0.0, 0.0, 1.0], (4, 1))


def drone(
    i: int,
    p_body: np.ndarray,
    mass: float = 1.0,
    R_body_sensor: np.ndarray | None = None,
    rotors: np.ndarray = PLUS,
    axes: np.ndarray = UP,
    p_com: np.ndarray | None = None,
) -> DroneGeometry:
    return DroneGeometry(
        name=f"drone_{i + 1}",
        mass=mass,
        p_body_sensor=np.asarray(p_body, dtype=float),
        R_body_sensor=np.eye(3) if R_body_sensor is None else R_body_sensor,
        p_sensor_com=np.zeros(3) if p_com is None else p_com,
        inertia_sensor_com=np.diag([0.01, 0.01, 0.02]),
        p_sensor_rotors=rotors,
        axis_sensor_rotors=axes,
        rotor_spin=SPINS,
    )


def rectangle(
    half_x: float, half_y: float, payload_mass: float, cg: tuple[float, ...]
) -> AssemblyGeometry:
    mounts = np.array([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]]) * [half_x, half_y, 0]
    return AssemblyGeometry(
        payload_mass=payload_mass,
        p_body_cg=np.array(cg, dtype=float),
        payload_inertia_cg=np.diag([0.01, 0.01, 0.02]),
        drones=tuple(drone(i, m) for i, m in enumerate(mounts)),
        gravity=G,
    )


def random_geometry(rng: np.random.Generator, n: int, planar: bool = False) -> AssemblyGeometry:
    """n drones on a jittered circle, random yaws, masses and CoM offsets, CG near the centre.

    ``planar``: mounts in one plane and CoMs straight below or above them (no lateral offset).
    """
    ang = np.sort(rng.uniform(0, 2 * np.pi, n)) + np.linspace(0, 0.5, n)
    r = rng.uniform(0.3, 0.7, n)
    lateral = 0.0 if planar else 1.0
    drones = tuple(
        drone(
            i,
            np.array(
                [r[i] * np.cos(ang[i]), r[i] * np.sin(ang[i]), lateral * rng.uniform(-0.02, 0.02)]
            ),
            mass=float(rng.uniform(0.6, 1.4)),
            R_body_sensor=rotation_zxy(float(rng.uniform(-np.pi, np.pi)), 0.0, 0.0),
            p_com=np.array([*(lateral * rng.uniform(-0.01, 0.01, 2)), rng.uniform(-0.05, 0.05)]),
        )
        for i in range(n)
    )
    return AssemblyGeometry(
        payload_mass=float(rng.uniform(0.2, 2.0)),
        p_body_cg=np.array([*rng.uniform(-0.08, 0.08, 2), 0.0]),
        payload_inertia_cg=np.eye(3) * 0.05,
        drones=drones,
        gravity=G,
    )


def test_symmetric_square_needs_an_equal_share_per_rotor() -> None:
    geo = rectangle(0.3, 0.3, 0.8, (0.0, 0.0, 0.0))
    weight = (0.8 + 4 * 1.0) * G
    f = hover_feasibility(geo, 0.0, 8.0, drag_coefficient=0.016)
    assert f.feasible
    assert f.total_weight == pytest.approx(weight, rel=1e-12)
    assert f.min_max_thrust == pytest.approx(weight / 16, rel=1e-9)
    assert f.max_min_thrust == pytest.approx(weight / 16, rel=1e-9)
    assert f.headroom_above == pytest.approx((8.0 - weight / 16) / 8.0, rel=1e-9)
    assert f.headroom_below == pytest.approx(weight / 16 / 8.0, rel=1e-9)
    np.testing.assert_allclose(f.thrusts_min_max, weight / 16, rtol=1e-9)


@pytest.mark.parametrize("cg_x", [0.05, 0.1, -0.15])
def test_offset_cg_on_a_rectangle_is_the_lever_balance(cg_x: float) -> None:
    """Rotor axes vertical, no drag: the weight's moment about y is all the LP must add.

    With rotor x positions symmetric about the centre and x_max = a + L the largest, any split
    with max t <= s has deficits d = s - t >= 0 with sum d = 16 s - W and
    sum d x = -W x_G >= -x_max sum d, so s >= W (1 + |x_G| / x_max) / 16, attained by lowering
    only the two outermost rotors on the light side; the max-min mirrors it.
    """
    a, m_o, m_d = 0.4, 1.0, 1.0
    geo = rectangle(a, 0.25, m_o, (cg_x, 0.0, 0.0))
    weight = (m_o + 4 * m_d) * G
    x_g = m_o * cg_x / (m_o + 4 * m_d)  # the assembly's CG, drones on their mounts
    x_max = a + ARM
    assert weight * abs(x_g) / x_max / 2 < weight / 16  # the closed form's premise
    f = hover_feasibility(geo, 0.0, 8.0, drag_coefficient=0.0)
    assert f.min_max_thrust == pytest.approx(weight / 16 * (1 + abs(x_g) / x_max), rel=1e-9)
    assert f.max_min_thrust == pytest.approx(weight / 16 * (1 - abs(x_g) / x_max), rel=1e-9)
    # the split balances the weight: total thrust and the lever about the centre
    t = f.thrusts_min_max.ravel()
    x = np.concatenate([d.p_body_sensor[0] + PLUS[:, 0] for d in geo.drones])
    assert t.sum() == pytest.approx(weight, rel=1e-9)
    assert t @ x == pytest.approx(weight * x_g, rel=1e-7, abs=1e-9)


def test_an_infeasible_hover_is_reported_infeasible() -> None:
    geo = rectangle(0.3, 0.3, 0.8, (0.0, 0.0, 0.0))
    weight = (0.8 + 4.0) * G
    # rotors too weak: 5 % short of an equal share
    weak = hover_feasibility(geo, 0.0, 0.95 * weight / 16, drag_coefficient=0.016)
    assert not weak.feasible
    assert weak.headroom_above == pytest.approx(1 - 1 / 0.95, rel=1e-9) and weak.headroom_above < 0
    assert weak.max_min_thrust < weak.thrust_min  # the other LP agrees
    # lower bound too high: every rotor must give at least 5 % more than an equal share
    floor = hover_feasibility(geo, 1.05 * weight / 16, 8.0, drag_coefficient=0.016)
    assert not floor.feasible and floor.headroom_below < 0
    # CG far outside the mounts: no thrusts >= 0 hold it level, at any thrust limit
    far = rectangle(0.3, 0.3, 3.0, (2.0, 0.0, 0.0))
    out = hover_feasibility(far, 0.0, 1e6, drag_coefficient=0.016)
    assert not out.feasible and out.min_max_thrust == math.inf
    assert out.to_dict()["min_max_thrust_N"] is None and "infeasible" in out.describe()
    # a dead drone on the far side of an offset CG
    geo = rectangle(0.3, 0.3, 2.0, (0.2, 0.0, 0.0))
    healthy = hover_feasibility(geo, 0.0, 8.0, 0.016)
    eff = np.ones((4, 4))
    eff[0] = eff[3] = 0.0  # both +x drones lost: the CG lies beyond the remaining mounts
    lost = hover_feasibility(geo, 0.0, 8.0, 0.016, eff)
    assert healthy.feasible and not lost.feasible


def test_min_max_agrees_with_an_independent_qp_bisection() -> None:
    """Bisection on the thrust limit s, each step a daqp feasibility QP of the same balance."""
    from qpsolvers import solve_qp

    rng = np.random.default_rng(7)
    for n in (3, 4, 5):
        geo = random_geometry(rng, n)
        H = rotor_wrench_matrix_at_cg(geo, 0.016)
        b = -gravity_wrench_at_cg(geo)
        f = hover_feasibility(geo, 0.5, 20.0, 0.016)

        def holds(s: float, H: np.ndarray = H, b: np.ndarray = b) -> bool:
            k = H.shape[1]
            x = solve_qp(
                np.eye(k), np.zeros(k), A=H, b=b, lb=np.full(k, 0.5), ub=np.full(k, s),
                solver="daqp",
            )  # fmt: skip
            return x is not None and bool(np.abs(H @ x - b).max() < 1e-8)

        lo, hi = 0.5, 20.0
        assert holds(hi)
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if holds(mid) else (mid, hi)
        assert f.feasible
        assert f.min_max_thrust == pytest.approx(hi, abs=1e-6)
        # and the LP's own split balances the weight within its bounds
        t = f.thrusts_min_max.ravel()
        np.testing.assert_allclose(H @ t, b, atol=1e-8)
        assert t.min() >= 0.5 - 1e-9 and t.max() <= f.min_max_thrust + 1e-9


def test_the_balance_is_the_allocators_static_model() -> None:
    """The allocators' implied thrusts at hover (their own A_i, C_i) balance the LP's weight
    with the LP's rotor wrenches, and no allocator beats the LP's min-max.

    Planar mounts: the pseudo-inverses then ask no lateral contact force at hover, which a
    level quadrotor cannot make (their least-squares thrusts would drop it).
    """
    rng = np.random.default_rng(3)
    for n in (3, 4):
        geo = random_geometry(rng, n, planar=True)
        H = rotor_wrench_matrix_at_cg(geo, 0.016)
        w = gravity_wrench_at_cg(geo)
        f = hover_feasibility(geo, 0.0, 20.0, 0.016)
        F_o = np.array([0.0, 0.0, geo.payload_mass * G, 0.0, 0.0, 0.0])
        for name in ("pinv", "weighted_pinv"):
            limits = AllocationLimits(0.0, 20.0, torque_weight=100.0, drag_coefficient=0.016)
            t = make_allocator(name, geo, limits).allocate(np.eye(3), F_o).rotor_thrusts
            np.testing.assert_allclose(H @ t.ravel(), -w, atol=1e-9)
            assert t.max() >= f.min_max_thrust - 1e-9
            assert t.min() <= f.max_min_thrust + 1e-9


def test_rotated_mounts_give_the_same_answer() -> None:
    """A drone described through a yawed, or upside-down, sensor frame with the same rotors in
    the payload frame is the same assembly: the LP must not change."""
    geo = rectangle(0.35, 0.25, 1.2, (0.07, -0.04, 0.0))
    ref = hover_feasibility(geo, 0.0, 8.0, 0.016)
    rotated = []
    for i, d in enumerate(geo.drones):
        R = (
            rotation_zxy(0.7 * (i + 1), 0.0, 0.0)
            if i % 2
            else np.diag([1.0, -1.0, -1.0])  # sensor z down: 180 deg about x
        )
        # the same rotors in B: p_S = R^T p_B and a_S = R^T a_B, as rows (p_B rows) @ R
        rotated.append(drone(i, d.p_body_sensor, d.mass, R, rotors=PLUS @ R, axes=UP @ R))
    # the thrust axes are the same in B, so the same spins (about those axes) keep the drag
    geo2 = AssemblyGeometry(geo.payload_mass, geo.p_body_cg, geo.payload_inertia_cg, tuple(rotated))
    np.testing.assert_allclose(
        rotor_wrench_matrix_at_cg(geo2, 0.016), rotor_wrench_matrix_at_cg(geo, 0.016), atol=1e-12
    )
    got = hover_feasibility(geo2, 0.0, 8.0, 0.016)
    assert got.min_max_thrust == pytest.approx(ref.min_max_thrust, rel=1e-9)
    assert got.max_min_thrust == pytest.approx(ref.max_min_thrust, rel=1e-9)


def test_heavy_offset_report() -> None:
    """The shipped heavy payload: hover is feasible; pinv's split leaves the box, weighted_pinv's
    does not, and neither asks less of its busiest rotor than the LP."""
    from ct_pin.model.urdf import AssemblyModel

    sc = load_scenario(CONFIGS / "heavy_offset.yaml")
    am = AssemblyModel(sc.urdf_path)
    rep = feasibility_report(sc, am)
    hover = rep["hover"]
    assert hover["feasible"] and hover["min_max_thrust_N"] < sc.rotors.thrust_max
    demand = rep["allocators_at_hover"]
    assert not demand["pinv"]["within_box"] and demand["weighted_pinv"]["within_box"]
    for d in demand.values():
        assert d["max_thrust_N"] >= hover["min_max_thrust_N"] - 1e-9
        assert d["min_thrust_N"] <= hover["max_min_thrust_N"] + 1e-9
    pinv = allocator_hover_demand(sc, am.geometry, "pinv")
    assert pinv["below_box_N"] == pytest.approx(sc.rotors.thrust_min - pinv["min_thrust_N"])


def test_a_repeated_question_is_answered_from_the_geometrys_cache() -> None:
    """The same geometry asked the same hover twice gets the first answer back (the QP's margin
    and its cap ask it at every belief); any other question (bounds, drag, health, payload) is
    solved afresh and equals the answer of a geometry that was never asked before."""
    geo = rectangle(0.4, 0.25, 1.0, (0.1, 0.0, 0.0))
    first = hover_feasibility(geo, 0.0, 8.0, 0.016)
    assert hover_feasibility(geo, 0.0, 8.0, 0.016) is first
    assert not first.thrusts_min_max.flags.writeable  # shared: nobody may change it
    health = np.ones((4, 4))
    health[2, 1] = 0.5
    for args, kwargs in (
        ((0.0, 6.0, 0.016), {}),
        ((0.5, 8.0, 0.016), {}),
        ((0.0, 8.0, 0.0), {}),
        ((0.0, 8.0, 0.016, health), {}),
        ((0.0, 8.0, 0.016), {"payload_mass": 1.5}),
        ((0.0, 8.0, 0.016), {"p_body_cg": [0.0, 0.1, 0.0]}),
    ):
        got = hover_feasibility(geo, *args, **kwargs)
        fresh = hover_feasibility(rectangle(0.4, 0.25, 1.0, (0.1, 0.0, 0.0)), *args, **kwargs)

        def answer(f: HoverFeasibility) -> tuple[float, ...]:
            return (f.min_max_thrust, f.max_min_thrust, f.headroom_above, f.headroom_below)

        assert answer(got) == answer(fresh), (args, kwargs)
        assert answer(got) != answer(first), (args, kwargs)  # a stale answer would be caught


def _fresh(geo: AssemblyGeometry) -> AssemblyGeometry:
    """The same assembly with an empty cache: the LPs are solved again."""
    return dataclasses.replace(geo, _cache={})


def test_the_max_min_lp_alone_is_hover_feasibilitys_to_the_bit() -> None:
    """``hover_max_min_thrust`` solves only the max-min LP: the number of the full answer to the
    bit, on random assemblies with shared and per-drone bounds and weakened rotors; ``-inf``
    where no thrusts below the bound balance the weight; the full answer's if it was asked."""
    rng = np.random.default_rng(11)
    for n in (3, 4, 6):
        geo = random_geometry(rng, n)
        share = geo.total_mass * G / (4 * n)
        health = rng.uniform(0.5, 1.0, (n, 4))
        for args in (
            (0.0, 2.5 * share, 0.016),
            (0.3 * share, 2.0 * share, 0.0),
            (0.0, 3.0 * share, 0.016, health),
            (rng.uniform(0.0, 0.4, n) * share, rng.uniform(1.5, 3.0, n) * share, 0.016),
            (0.0, 0.95 * share, 0.016),  # too weak: no thrusts below the bound lift it
        ):
            alone = hover_max_min_thrust(_fresh(geo), *args)
            full = hover_feasibility(_fresh(geo), *args)
            assert alone == full.max_min_thrust, (n, args)
            assert (alone >= full.thrust_min) == full.feasible
        assert alone == -math.inf
    far = rectangle(0.3, 0.3, 3.0, (2.0, 0.0, 0.0))  # the CG beyond the mounts: t < 0 needed
    assert hover_max_min_thrust(far, 0.0, 1e6, 0.016) < 0.0
    geo = rectangle(0.4, 0.25, 1.0, (0.1, 0.0, 0.0))
    full = hover_feasibility(geo, 0.0, 8.0, 0.016)
    assert hover_max_min_thrust(geo, 0.0, 8.0, 0.016) == full.max_min_thrust
    with pytest.raises(ValueError, match="effectiveness"):
        hover_max_min_thrust(geo, 0.0, 8.0, 0.016, np.full((4, 4), 1.5))


@pytest.mark.parametrize("per_drone", [False, True])
def test_the_qps_cap_below_is_the_max_min_of_the_full_hover_answer(per_drone: bool) -> None:
    """``hover_margin_below`` solves one LP under the lowered top instead of two: the cap it
    gives is the one the full answer under that top gives (its min-max side feasible, as the
    cap's premise says), to the bit, where it binds (a heavy payload far off centre)."""
    geo = rectangle(0.3, 0.2, 1.8, (0.19, 0.13, 0.0))
    hi = (5.0, 4.6, 5.0, 5.4) if per_drone else None
    limits = AllocationLimits(
        0.0, 5.0, margin=0.28, margin_below=2.43, drag_coefficient=0.016, drone_thrust_max=hi
    )
    bounds = limits.rotor_bounds(geo.n)
    hover = hover_feasibility(_fresh(geo), bounds[0], bounds[1], 0.016)
    room = hover.thrust_max - hover.min_max_thrust - limits.margin
    assert hover.feasible and room > 0.0
    top = bounds[1] - limits.margin - HOVER_ROOM_SHARE * room
    held = hover_feasibility(_fresh(geo), bounds[0], top, 0.016)
    assert held.feasible
    cap = hover_margin_below(geo, limits)
    assert cap == max(0.0, HEADROOM_SHARE_BELOW * (held.max_min_thrust - held.thrust_min))
    assert cap is not None and 0.0 < cap < limits.lower_margin  # it binds
    assert limits_holding_hover(geo, limits).lower_margin == cap


# ------------------------------------------------------------- the LPs against scipy's linprog
def linprog_oracle(
    geo: AssemblyGeometry, lo: np.ndarray, hi: np.ndarray, drag: float, e: np.ndarray
) -> tuple[float, float]:
    """Both LPs of the module docstring as ``scipy.optimize.linprog`` solves them, written here:
    ``(min_max_thrust, max_min_thrust)``, ``inf`` / ``-inf`` where one is infeasible.

    ``lo``, ``hi``, ``e`` per rotor (4n,); the largest common headroom ``d`` from each rotor's
    own bound, reported against the extreme bounds (``max hi - d``, ``min lo + d``).
    """
    from scipy.optimize import linprog

    m = lo.size
    H = rotor_wrench_matrix_at_cg(geo, drag)
    A_eq, b_eq = np.hstack([H, np.zeros((6, 1))]), -gravity_wrench_at_cg(geo)
    A_ub = np.hstack([np.eye(m), e[:, None]])  # t_k + e_k d <= e_k hi_k
    up = linprog(
        np.r_[np.zeros(m), -1.0], A_ub=A_ub, b_ub=e * hi, A_eq=A_eq, b_eq=b_eq,
        bounds=[*[(ek * x, None) for ek, x in zip(e, lo, strict=True)], (None, None)],
        method="highs",
    )  # fmt: skip
    A_ub = np.hstack([-np.eye(m), e[:, None]])  # e_k d - t_k <= -e_k lo_k
    down = linprog(
        np.r_[np.zeros(m), -1.0], A_ub=A_ub, b_ub=-e * lo, A_eq=A_eq, b_eq=b_eq,
        bounds=[*[(None, ek * x) for ek, x in zip(e, hi, strict=True)], (None, None)],
        method="highs",
    )  # fmt: skip
    assert up.status in (0, 2) and down.status in (0, 2)  # optimal or infeasible
    return (
        float(hi.max() - up.x[-1]) if up.status == 0 else math.inf,
        float(lo.min() + down.x[-1]) if down.status == 0 else -math.inf,
    )


Case = tuple[str, AssemblyGeometry, np.ndarray, np.ndarray, np.ndarray | None]


def lp_cases() -> list[Case]:
    """Assemblies of 3 to 12 drones with shared, per-drone and per-rotor bounds, weakened and
    dead rotors, and infeasible ones (too weak, a floor too high, a lost side)."""
    rng = np.random.default_rng(2027)
    cases: list[Case] = []
    for n in (3, 4, 6, 12):
        geo = random_geometry(rng, n)
        share = geo.total_mass * G / (4 * n)
        weak = rng.uniform(0.4, 1.0, (n, 4))
        weak[0, 1] = 0.0  # a dead rotor
        zero = np.zeros(n)
        lo_d, hi_d = rng.uniform(0, 0.5, n) * share, rng.uniform(1.2, 3, n) * share
        cases += [
            (f"n{n} shared", geo, zero, np.full(n, 2.5 * share), None),
            (f"n{n} floor", geo, np.full(n, 0.4 * share), np.full(n, 2.0 * share), None),
            (f"n{n} per drone", geo, lo_d, hi_d, None),
            (f"n{n} per rotor", geo, np.zeros((n, 4)), rng.uniform(1.5, 3, (n, 4)) * share, None),
            (f"n{n} weakened", geo, zero, np.full(n, 4.0 * share), weak),
            (f"n{n} too weak", geo, zero, np.full(n, 0.97 * share), None),
            (f"n{n} floor too high", geo, np.full(n, 1.03 * share), np.full(n, 3.0 * share), None),
        ]  # fmt: skip
    lost = np.ones((4, 4))
    lost[0] = lost[3] = 0.0  # both +x drones of an offset CG: the rest cannot hold it
    offset, far = rectangle(0.3, 0.3, 2.0, (0.2, 0.0, 0.0)), rectangle(0.3, 0.3, 3.0, (2.0, 0, 0))
    cases += [
        ("side lost", offset, np.zeros(4), np.full(4, 8.0), lost),
        ("CG far out", far, np.zeros(4), np.full(4, 1e6), None),
    ]
    return cases


@pytest.mark.parametrize("case", lp_cases(), ids=lambda c: c[0])
def test_the_lps_are_scipys_linprog_of_the_same_problem(case: Case) -> None:
    """HiGHS through highspy against scipy's linprog (its own HiGHS) on the same LPs: the same
    optima to 1e-12, the same verdict, infeasible LPs found; the min-max split balances the
    weight inside every rotor's box less the headroom (where the LP is degenerate another
    solver may pick another such split)."""
    _, geo, lo, hi, health = case
    f = hover_feasibility(geo, lo, hi, 0.016, health)
    lo4 = np.broadcast_to(lo.reshape(geo.n, -1), (geo.n, 4)).ravel()
    hi4 = np.broadcast_to(hi.reshape(geo.n, -1), (geo.n, 4)).ravel()
    e = np.ones(4 * geo.n) if health is None else health.ravel()
    min_max, max_min = linprog_oracle(geo, lo4, hi4, 0.016, e)
    scale = f.thrust_max
    if math.isinf(min_max):
        assert f.min_max_thrust == min_max
    else:
        assert f.min_max_thrust == pytest.approx(min_max, rel=1e-12, abs=1e-12 * scale)
    if math.isinf(max_min):
        assert f.max_min_thrust == max_min
    else:
        assert f.max_min_thrust == pytest.approx(max_min, rel=1e-12, abs=1e-12 * scale)
    assert f.feasible == (min_max <= f.thrust_max + 1e-7 * scale)
    assert f.feasible == (max_min >= f.thrust_min - 1e-7 * scale)  # the two verdicts agree
    assert hover_max_min_thrust(_fresh(geo), lo, hi, 0.016, health) == f.max_min_thrust
    if math.isinf(f.min_max_thrust):
        assert np.isnan(f.thrusts_min_max).all()
        return
    t = f.thrusts_min_max.ravel()
    H = rotor_wrench_matrix_at_cg(geo, 0.016)
    np.testing.assert_allclose(H @ t, -gravity_wrench_at_cg(geo), atol=1e-9 * scale)
    d = f.thrust_max - f.min_max_thrust  # the common headroom
    assert np.all(t >= e * lo4 - 1e-9 * scale)
    assert np.all(t <= e * (hi4 - d) + 1e-9 * scale)


def test_an_answer_does_not_depend_on_what_was_solved_before() -> None:
    """One HiGHS instance per thread solves every LP: the same questions asked in the opposite
    order, or in another thread, get the same answers to the bit."""
    cases = lp_cases()

    def answers(order: list[int]) -> dict[int, tuple[float, float, bytes]]:
        out = {}
        for i in order:
            _, geo, lo, hi, health = cases[i]
            f = hover_feasibility(_fresh(geo), lo, hi, 0.016, health)
            out[i] = (f.min_max_thrust, f.max_min_thrust, f.thrusts_min_max.tobytes())
        return out

    forward = answers(list(range(len(cases))))
    assert answers(list(reversed(range(len(cases))))) == forward
    other: dict[int, tuple[float, float, bytes]] = {}
    thread = threading.Thread(target=lambda: other.update(answers(list(range(len(cases))))))
    thread.start()
    thread.join()
    assert other == forward
