"""Reference trajectories (ct_pin/control/trajectory.py, docs/trajectories.md): continuity,
boundary conditions, closed forms, an independent spline, the compiled evaluator against numpy,
the scenario section, and a tuned flight within the documented tracking bound."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from numpy.polynomial import polynomial as P  # noqa: N812 - numpy's own idiom
from scipy.interpolate import make_interp_spline

from ct_pin.config.scenario import load_scenario, replace_field
from ct_pin.control.trajectory import (
    COEFFICIENTS,
    KINDS,
    PEAK,
    Limits,
    Trajectory,
    Waypoint,
    plan,
    rest_to_rest_duration,
    solve_run,
)
from ct_pin.errors import ConfigError
from ct_pin.sim.layout import Flag, Seg
from ct_pin.sim.loop import Simulation
from ct_pin.sim.run import run
from tests.conftest import CONFIGS, ROOT
from tests.oracles.stages import trajectory_numpy

LIMITS = Limits(max_speed=0.4, max_acceleration=0.3, max_yaw_rate=0.5)
START = (0.1, -0.2, 0.0)
#: Stops (dwell), pass-throughs, yaw changes, a given duration, a zero-length move with a dwell.
WAYPOINTS = (
    Waypoint((0.1, -0.2, 0.0), dwell=0.5),  # a hold at the start
    Waypoint((0.1, -0.2, 1.0), yaw=0.3, dwell=1.0),
    Waypoint((0.8, 0.0, 1.2)),
    Waypoint((1.0, 0.7, 1.0), yaw=-0.2, duration=2.5),
    Waypoint((0.2, 1.0, 0.8), dwell=0.7),
    Waypoint((0.0, 0.0, 1.0), yaw=0.1),
)


def _plans() -> list[Trajectory]:
    return [plan(kind, START, 0.0, WAYPOINTS, LIMITS) for kind in KINDS]


def _derivative(tr: Trajectory, t: float, order: int) -> np.ndarray:
    """d^order/dt^order of [x, y, z, yaw] at t, on the piece holding t (numpy)."""
    i = max(int(np.searchsorted(tr.pieces[:, 0], t, side="right")) - 1, 0)
    tau = float(np.clip(t - tr.pieces[i, 0], 0.0, tr.pieces[i, 1]))
    coef = tr.pieces[i, 2:].reshape(4, -1)
    return np.array([P.polyval(tau, P.polyder(c, order)) for c in coef])


@pytest.mark.parametrize("tr", _plans(), ids=KINDS)
def test_continuous_in_position_velocity_acceleration_at_every_break(tr: Trajectory) -> None:
    """Just before and just after every break: position, velocity, acceleration (and, for
    min-snap, jerk) agree to the change a 1e-7 s step can make."""
    h = 1e-7
    orders = 4 if tr.kind == "min_snap" else 3
    assert len(tr.breaks) > 8
    for b in tr.breaks[1:]:
        for order in range(orders):
            before, after = _derivative(tr, b - h, order), _derivative(tr, b + h, order)
            # a derivative moves by at most (next derivative's bound) * h across 2h
            np.testing.assert_allclose(before, after, rtol=0, atol=1e-5, err_msg=f"{b} {order}")
        r0, v0, a0, psi0 = tr.at(b - h)
        r1, v1, a1, psi1 = tr.at(b + h)
        for x, y in ((r0, r1), (v0, v1), (a0, a1), (psi0, psi1)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-5)


@pytest.mark.parametrize("tr", _plans(), ids=KINDS)
def test_waypoints_are_reached_and_stops_are_at_rest(tr: Trajectory) -> None:
    """The reference starts at rest at the start, passes every waypoint at a break, is at rest
    at every stop (velocity, acceleration and, min-snap, jerk zero) and holds the last one."""
    at_rest = 4 if tr.kind == "min_snap" else 3
    np.testing.assert_allclose(_derivative(tr, -1.0, 0), [*START, 0.0], atol=1e-12)
    for order in range(1, at_rest):
        np.testing.assert_allclose(_derivative(tr, 0.0, order), 0.0, atol=1e-12)
    points = [np.array([*w.position, w.yaw]) for w in WAYPOINTS]
    values = [_derivative(tr, b, 0) for b in tr.breaks]
    at = [min(range(len(values)), key=lambda i: np.abs(values[i] - p).max()) for p in points]
    for p, i in zip(points, at, strict=True):
        np.testing.assert_allclose(values[i], p, atol=1e-9)
    assert at == sorted(at), "the waypoints are visited in order"
    for w, i in zip(WAYPOINTS, at, strict=True):
        if w.dwell > 0 or w is WAYPOINTS[-1]:
            for order in range(1, at_rest):
                np.testing.assert_allclose(_derivative(tr, tr.breaks[i], order), 0.0, atol=1e-9)
            if w.dwell > 0:  # the hold lasts the dwell
                assert tr.pieces[i, 1] == pytest.approx(w.dwell)
    r, v, a, psi = tr.at(tr.end_time + 100.0)
    np.testing.assert_array_equal(r, WAYPOINTS[-1].position)
    assert psi == WAYPOINTS[-1].yaw
    np.testing.assert_array_equal(np.r_[v, a], 0.0)


@pytest.mark.parametrize(
    ("kind", "profile"),
    [
        ("min_jerk", [0, 0, 0, 10, -15, 6]),
        ("min_snap", [0, 0, 0, 0, 35, -84, 70, -20]),
    ],
)
def test_single_rest_to_rest_move_is_the_closed_form(kind: str, profile: list[float]) -> None:
    """One move from rest to rest in T: ``p0 + (p1 - p0) s(t / T)`` with the closed-form
    profile (min-jerk ``10 u^3 - 15 u^4 + 6 u^5``), its velocity and acceleration."""
    p0, p1, T = np.array([0.3, -1.0, 2.0]), np.array([1.5, 0.5, 1.0]), 3.7
    tr = plan(kind, p0, 0.2, [Waypoint(tuple(p1), yaw=-0.4, duration=T)], LIMITS)
    for t in np.linspace(0.0, T, 41):
        u = t / T
        s = P.polyval(u, profile)
        ds = P.polyval(u, P.polyder(profile)) / T
        dds = P.polyval(u, P.polyder(profile, 2)) / T**2
        r, v, a, psi = tr.at(t)
        np.testing.assert_allclose(r, p0 + (p1 - p0) * s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(v, (p1 - p0) * ds, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a, (p1 - p0) * dds, rtol=0, atol=1e-11)
        assert psi == pytest.approx(0.2 + (-0.6) * s, abs=1e-12)
    # the profile's peaks are PEAK's constants, and a derived duration meets the limits
    u = np.linspace(0, 1, 200001)
    c_v, c_a = PEAK[kind]
    assert np.abs(P.polyval(u, P.polyder(profile))).max() == pytest.approx(c_v, rel=1e-9)
    assert np.abs(P.polyval(u, P.polyder(profile, 2))).max() == pytest.approx(c_a, rel=1e-8)
    D = float(np.linalg.norm(p1 - p0))
    T_d = rest_to_rest_duration(kind, D, 0.0, LIMITS)
    derived = plan(kind, p0, 0.0, [Waypoint(tuple(p1))], LIMITS)
    assert derived.end_time == pytest.approx(T_d)
    _, v, a, _ = derived.sample(np.linspace(0, T_d, 20001))
    peak_v, peak_a = np.linalg.norm(v, axis=1).max(), np.linalg.norm(a, axis=1).max()
    assert max(peak_v / LIMITS.max_speed, peak_a / LIMITS.max_acceleration) == pytest.approx(1.0)


@pytest.mark.parametrize("kind", KINDS)
def test_a_run_through_waypoints_is_scipys_interpolating_spline(kind: str) -> None:
    """Between two stops the min-jerk (min-snap) reference is the interpolating spline of
    degree 5 (7) with the rest conditions at its ends: scipy's B-spline, built independently."""
    rng = np.random.default_rng(5)
    knots = rng.normal(size=(6, 4))
    T = rng.uniform(0.5, 3.0, 5)
    coef = solve_run(kind, knots, T)
    degree = COEFFICIENTS[kind] - 1
    rest = [(r, np.zeros(4)) for r in range(1, (degree + 1) // 2)]
    t_knots = np.r_[0.0, np.cumsum(T)]
    spline = make_interp_spline(t_knots, knots, k=degree, bc_type=(rest, rest))
    for i in range(len(T)):
        tau = np.linspace(0.0, T[i], 17)
        for order in range(3):
            ours = np.stack([P.polyval(tau, P.polyder(coef[i, k], order)) for k in range(4)], 1)
            np.testing.assert_allclose(ours, spline(t_knots[i] + tau, order), atol=1e-8)


def test_derived_runs_respect_the_limits() -> None:
    """Every duration derived: the runs through pass-through waypoints, stretched where their
    peaks exceed a rest-to-rest move's, stay within the speed, acceleration and yaw-rate limits,
    and some limit is reached (the stretch is no larger than needed)."""
    derived = [Waypoint(w.position, w.yaw, w.dwell) for w in WAYPOINTS]
    for kind in KINDS:
        tr = plan(kind, START, 0.0, derived, LIMITS)
        t = np.linspace(0.0, tr.end_time, 80001)
        _, v, a, _ = tr.sample(t)
        yaw_rate = np.array([_derivative(tr, ti, 1)[3] for ti in t[::20]])
        ratios = (
            np.linalg.norm(v, axis=1).max() / LIMITS.max_speed,
            np.linalg.norm(a, axis=1).max() / LIMITS.max_acceleration,
            np.abs(yaw_rate).max() / LIMITS.max_yaw_rate,
        )
        assert max(ratios) <= 1 + 1e-3 and max(ratios) > 0.99
        given = plan(kind, START, 0.0, WAYPOINTS, LIMITS)  # a given duration is kept
        i = int(np.argmin(np.abs(given.pieces[:, 1] - 2.5)))
        assert given.pieces[i, 1] == 2.5


def test_compiled_evaluator_equals_numpy() -> None:
    rng = np.random.default_rng(2)
    for tr in _plans():
        times = np.r_[rng.uniform(-1.0, tr.end_time + 1.0, 300), tr.breaks, tr.end_time]
        for t in times:
            r, v, a, psi = tr.at(float(t))
            r2, v2, a2, psi2 = trajectory_numpy(tr.pieces, float(t))
            np.testing.assert_allclose(np.r_[r, v, a, psi], np.r_[r2, v2, a2, psi2], atol=1e-12)


# ---------------------------------------------------------------------------- the scenario
SQUARE = CONFIGS / "trajectory_square.yaml"


def test_scenario_section_is_validated_at_load() -> None:
    sc = load_scenario(SQUARE)
    assert sc.trajectory.waypoints[-1].position == sc.goal.position
    with pytest.raises(ConfigError, match=r"trajectory_square.yaml: goal: must equal the last"):
        replace_field(sc, "goal.position", [1.0, 1.0, 1.0])
    with pytest.raises(ConfigError, match=r"waypoints\[1\].position: .* outside the workspace"):
        replace_field(sc, "trajectory.waypoints[1].position", [0.0, 99.0, 1.0])
    with pytest.raises(ConfigError, match=r"trajectory.kind: must be 'min_jerk' or 'min_snap'"):
        replace_field(sc, "trajectory.kind", "spline")
    with pytest.raises(ConfigError, match=r"waypoints\[0\].dwell: must be a number >= 0"):
        replace_field(sc, "trajectory.waypoints[0].dwell", -1.0)
    with pytest.raises(ConfigError, match=r"trajectory.max_speed: must be a number > 0"):
        replace_field(sc, "trajectory.max_speed", 0.0)


def test_a_fixed_goal_keeps_the_goal_and_zero_desired_velocity() -> None:
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 0.2)
    sim = Simulation(sc)
    assert sim.trajectory is None and sim.flags[Flag.TRAJECTORY] == 0
    assert sim.views[Seg.TRAJ].size == 0
    log = run(sc).log
    np.testing.assert_array_equal(log["desired_position"], np.broadcast_to(log["goal"], (11, 3)))
    assert not log["desired_velocity"].any() and not log["desired_acceleration"].any()
    assert (log["desired_yaw"] == sc.goal.yaw).all()


def _documented_bound() -> tuple[float, float]:
    """The bound docs/trajectories.md states: ``**Bound**: max ... m, RMS ... m``."""
    text = (ROOT / "docs" / "trajectories.md").read_text()
    m = re.search(r"\*\*Bound\*\*: max ([\d.]+) m, RMS ([\d.]+) m", text)
    assert m, "docs/trajectories.md states the tracking bound"
    return float(m.group(1)), float(m.group(2))


def test_a_tuned_flight_tracks_the_square_within_the_documented_bound() -> None:
    """configs/trajectory_square.yaml: the logged reference is the planned trajectory at the
    logged times, the tracking error stays within the bound of docs/trajectories.md, and the
    payload ends at the goal (the last waypoint)."""
    sc = load_scenario(SQUARE)
    res = run(sc)
    log, summary = res.log, res.summary
    assert summary["exit_status"] == "completed"
    tr = Simulation(sc).trajectory
    assert tr is not None and tr.end_time < sc.duration
    r, v, _, psi = tr.sample(log["t"])
    np.testing.assert_allclose(log["desired_position"], r, atol=1e-9)
    np.testing.assert_allclose(log["desired_velocity"], v, atol=1e-9)
    np.testing.assert_allclose(log["desired_yaw"], psi, atol=1e-12)
    err = np.linalg.norm(log["position"] - r, axis=1)
    bound_max, bound_rms = _documented_bound()
    assert summary["tracking_error_m"]["max"] == pytest.approx(err.max())
    assert summary["tracking_error_m"]["rms"] == pytest.approx(math.sqrt(np.mean(err**2)))
    assert err.max() < bound_max and math.sqrt(np.mean(err**2)) < bound_rms
    assert summary["final_position_error_m"] < 0.01
