"""Reference trajectories through waypoints: minimum-jerk or minimum-snap piecewise polynomials.

The desired trajectory ``r_o^d(t), rdot_o^d(t), rddot_o^d(t)`` and yaw ``psi_o^d(t)`` that
eq. 14-17 take (``docs/trajectories.md``). A trajectory starts at rest at the payload's initial
position and yaw and visits waypoints in order. A waypoint with a dwell is a *stop*: the
reference arrives at rest (zero velocity, acceleration and, for min-snap, jerk), holds still for
the dwell, and leaves at rest. A waypoint without a dwell is passed through. The last waypoint
is always a stop, and the reference holds it to the end of the run.

Between two stops (a *run* of moves) the reference is the interpolating spline that minimises
``integral |d^3 r / dt^3|^2 dt`` (``min_jerk``: piecewise quintic, C4 at the pass-through
waypoints) or ``integral |d^4 r / dt^4|^2 dt`` (``min_snap``: piecewise 7th order, C6),
with the stops' rest conditions at both ends, solved per axis (x, y, z, yaw) as one linear
system (:func:`solve_run`). Across a stop every derivative up to the acceleration (min-jerk) or
jerk (min-snap) is zero on both sides, so the whole reference is continuous in position,
velocity and acceleration.

A move's duration is given (``duration``) or derived from speed and acceleration limits
(:func:`rest_to_rest_duration`); a run whose durations are all derived is then stretched
uniformly in time until its sampled peaks respect the limits (:func:`plan`).

The run loop evaluates the trajectory every control step, compiled (:func:`trajectory_at`),
from a coefficient array of *pieces*, one row per polynomial piece (a move or a dwell, and a
final hold), ``[t_start, duration, c[axis, j] for 4 axes x 8 coefficients]``: on a piece,
``x_axis(t) = sum_j c[axis, j] tau^j`` with ``tau = clip(t - t_start, 0, duration)`` in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ct_pin.config.scenario import TrajectoryConfig
from ct_pin.jit import njit
from ct_pin.spatial import FloatArray

#: The trajectory kinds: minimum jerk (quintic pieces) and minimum snap (7th-order pieces).
KINDS = ("min_jerk", "min_snap")
#: Polynomial coefficients per kind (a piece stores :data:`N_COEF`, zero-padded).
COEFFICIENTS = {"min_jerk": 6, "min_snap": 8}
N_AXES = 4  #: x, y, z (m, world) and yaw (rad)
N_COEF = 8  #: coefficients stored per axis and piece
PIECE = 2 + N_AXES * N_COEF  #: floats per piece: t_start, duration, coefficients

#: Peak speed and peak acceleration of a rest-to-rest move of length D in time T, as
#: ``PEAK[kind] = (c_v, c_a)``: ``v_max = c_v D / T``, ``a_max = c_a D / T^2``.
#: min-jerk ``s = 10 u^3 - 15 u^4 + 6 u^5``: ``s'(1/2) = 15/8``, ``s''((3 -+ sqrt 3)/6) =
#: 10/sqrt(3)``; min-snap ``s = 35 u^4 - 84 u^5 + 70 u^6 - 20 u^7``: ``s'(1/2) = 35/16``,
#: ``s''((5 -+ sqrt 5)/10) = 84 sqrt(5)/25``.
PEAK = {
    "min_jerk": (15.0 / 8.0, 10.0 / math.sqrt(3.0)),
    "min_snap": (35.0 / 16.0, 84.0 * math.sqrt(5.0) / 25.0),
}

#: Samples per piece when a derived run's peaks are checked against the limits.
_SAMPLES = 64


@dataclass(frozen=True)
class Waypoint:
    """A waypoint in the planner's terms.

    Attributes:
        position: world (m), shape (3,).
        yaw: desired yaw there (rad).
        dwell: hold time at the waypoint (s); 0: pass through (the last one always stops).
        duration: time of the move from the previous point (s); 0: derived from the limits.
    """

    position: tuple[float, float, float]
    yaw: float = 0.0
    dwell: float = 0.0
    duration: float = 0.0


@dataclass(frozen=True)
class Limits:
    """The limits a derived duration respects (each > 0).

    Attributes:
        max_speed: m/s; max_acceleration: m/s^2; max_yaw_rate: rad/s.
    """

    max_speed: float
    max_acceleration: float
    max_yaw_rate: float


class Trajectory:
    """A planned trajectory: its pieces and a Python-side evaluator (the loop's is compiled).

    Args:
        kind: ``min_jerk`` or ``min_snap``.
        pieces: the coefficient array (p, :data:`PIECE`), see the module docstring.

    Attributes:
        end_time: when the reference reaches the last waypoint and holds it (s).
    """

    def __init__(self, kind: str, pieces: FloatArray) -> None:
        self.kind = kind
        self.pieces = np.ascontiguousarray(pieces, dtype=np.float64)
        self.end_time = float(self.pieces[-1, 0])

    @property
    def breaks(self) -> FloatArray:
        """Start times of the pieces (s), shape (p,)."""
        return np.asarray(self.pieces[:, 0].copy())

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray, float]:
        """``(r_d, rdot_d, rddot_d, psi_d)`` at time t (m, m/s, m/s^2 world; rad)."""
        r, v, a = np.zeros(3), np.zeros(3), np.zeros(3)
        psi = trajectory_at(self.pieces, float(t), r, v, a)
        return r, v, a, psi

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:meth:`at` at each time of ``t`` (T,): arrays (T, 3), (T, 3), (T, 3), (T,)."""
        ts = np.asarray(t, dtype=np.float64).ravel()
        r, v, a = np.zeros((ts.size, 3)), np.zeros((ts.size, 3)), np.zeros((ts.size, 3))
        psi = np.zeros(ts.size)
        for i, ti in enumerate(ts):
            psi[i] = trajectory_at(self.pieces, float(ti), r[i], v[i], a[i])
        return r, v, a, psi


def rest_to_rest_duration(kind: str, distance: float, yaw_change: float, limits: Limits) -> float:
    """The shortest time of a rest-to-rest move within the limits (s).

    ``T = max(c_v D / v_max, sqrt(c_a D / a_max), c_v |dpsi| / yaw_rate_max)`` with the
    kind's profile constants :data:`PEAK`: the move's peak speed, acceleration and yaw rate
    then equal the limits that decide it.

    Args:
        kind: ``min_jerk`` or ``min_snap``.
        distance: straight-line length D of the move (m).
        yaw_change: |dpsi| (rad).
        limits: the limits.
    """
    c_v, c_a = PEAK[kind]
    return max(
        c_v * distance / limits.max_speed,
        math.sqrt(c_a * distance / limits.max_acceleration),
        c_v * abs(yaw_change) / limits.max_yaw_rate,
    )


def solve_run(kind: str, knots: FloatArray, durations: FloatArray) -> FloatArray:
    """The min-jerk / min-snap spline through ``knots``, at rest at both ends.

    With c coefficients per piece (6 or 8), the unknowns are c per piece and axis, in the
    normalised time ``s = tau / T_i`` of piece i. The conditions: each piece starts and ends on
    its knots (2 per piece); derivatives 1 .. c/2 - 1 vanish at both ends (rest); derivatives
    1 .. c - 2 are continuous at each interior knot (the optimality conditions of the
    variational problem when the interior derivatives are free). ``2M + (c - 2) + (c - 2)(M - 1)
    = cM`` equations for cM unknowns.

    Args:
        kind: ``min_jerk`` or ``min_snap``.
        knots: the points (M + 1, axes), the first and last are the stops.
        durations: piece durations (M,) (s), each > 0.

    Returns:
        Coefficients (M, axes, c) in physical local time tau (s): ``x = sum_j c_j tau^j``.
    """
    c = COEFFICIENTS[kind]
    M = len(durations)
    q = np.asarray(knots, dtype=np.float64)
    T = np.asarray(durations, dtype=np.float64)
    n = c * M
    A = np.zeros((n, n))
    b = np.zeros((n, q.shape[1]))
    j = np.arange(c)

    def row(r: int, s: float) -> FloatArray:
        """d^r/ds^r of [1, s, s^2, ...] at s."""
        fall = np.array([math.prod(range(k - r + 1, k + 1)) if k >= r else 0 for k in j])
        powers = np.where(j >= r, float(s) ** np.maximum(j - r, 0), 0.0)
        return fall * powers

    e = 0
    for i in range(M):  # positions at both ends of each piece
        A[e, c * i : c * i + c] = row(0, 0.0)
        b[e] = q[i]
        A[e + 1, c * i : c * i + c] = row(0, 1.0)
        b[e + 1] = q[i + 1]
        e += 2
    for r in range(1, c // 2):  # rest at the first and last knot
        A[e, 0:c] = row(r, 0.0)
        A[e + 1, c * (M - 1) : c * M] = row(r, 1.0)
        e += 2
    for i in range(M - 1):  # continuity at interior knots, in physical time
        for r in range(1, c - 1):
            scale = min(T[i], T[i + 1]) ** r  # keeps the rows of order one
            A[e, c * i : c * i + c] = row(r, 1.0) * scale / T[i] ** r
            A[e, c * (i + 1) : c * (i + 1) + c] = -row(r, 0.0) * scale / T[i + 1] ** r
            e += 1
    a = np.linalg.solve(A, b).reshape(M, c, q.shape[1])  # (piece, coefficient, axis)
    return np.transpose(a, (0, 2, 1)) / T[:, None, None] ** j[None, None, :]


def _piece(t0: float, duration: float, coef: FloatArray) -> FloatArray:
    """One row of the pieces array from coefficients (axes, <= N_COEF)."""
    row = np.zeros(PIECE)
    row[0], row[1] = t0, duration
    c = np.zeros((N_AXES, N_COEF))
    c[:, : coef.shape[1]] = coef
    row[2:] = c.ravel()
    return row


def _hold(t0: float, duration: float, point: FloatArray) -> FloatArray:
    return _piece(t0, duration, np.asarray(point, dtype=np.float64).reshape(N_AXES, 1))


def _peaks(coef: FloatArray, durations: FloatArray) -> tuple[float, float, float]:
    """Sampled peak speed (m/s), acceleration (m/s^2) and yaw rate (rad/s) of a run."""
    v_pk = a_pk = w_pk = 0.0
    for cf, T in zip(coef, durations, strict=True):
        tau = np.linspace(0.0, T, _SAMPLES + 1)
        vel = np.stack([np.polyval(np.polyder(cf[k][::-1]), tau) for k in range(N_AXES)])
        acc = np.stack([np.polyval(np.polyder(cf[k][::-1], 2), tau) for k in range(N_AXES)])
        v_pk = max(v_pk, float(np.linalg.norm(vel[:3], axis=0).max()))
        a_pk = max(a_pk, float(np.linalg.norm(acc[:3], axis=0).max()))
        w_pk = max(w_pk, float(np.abs(vel[3]).max()))
    return v_pk, a_pk, w_pk


def plan(
    kind: str,
    start_position: Sequence[float],
    start_yaw: float,
    waypoints: Sequence[Waypoint],
    limits: Limits,
) -> Trajectory:
    """Plan the trajectory from the start (at rest) through the waypoints (module docstring).

    Durations: a waypoint's ``duration`` when it is > 0, else :func:`rest_to_rest_duration`
    of its move. A move of zero length and no duration is dropped (its waypoint's dwell
    still holds). A run of moves between two stops whose durations are all derived is then
    stretched in time by ``max(1, v_peak / v_max, sqrt(a_peak / a_max), w_peak / w_max)``
    (peaks sampled): through pass-through waypoints its peaks may exceed a rest-to-rest
    move's. A run with a given duration is kept as given.

    Args:
        kind: ``min_jerk`` or ``min_snap``.
        start_position: the payload's initial position, world (m), (3,).
        start_yaw: its initial yaw (rad).
        waypoints: at least one.
        limits: for derived durations.

    Raises:
        ValueError: an unknown kind or no waypoints.
    """
    if kind not in KINDS:
        raise ValueError(f"trajectory kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if not waypoints:
        raise ValueError("a trajectory needs at least one waypoint")
    here = np.array([*start_position, start_yaw], dtype=np.float64)
    rows: list[FloatArray] = []
    t = 0.0
    run_knots: list[FloatArray] = [here]
    run_T: list[float] = []
    run_derived = True

    def close_run() -> None:
        nonlocal t, run_knots, run_T, run_derived
        if run_T:
            knots, T = np.array(run_knots), np.array(run_T)
            coef = solve_run(kind, knots, T)
            if run_derived:
                v_pk, a_pk, w_pk = _peaks(coef, T)
                stretch = max(
                    v_pk / limits.max_speed,
                    math.sqrt(a_pk / limits.max_acceleration),
                    w_pk / limits.max_yaw_rate,
                )
                if stretch > 1.0 + 1e-9:  # the exact uniform time scaling of the optimum
                    T = T * stretch
                    coef = solve_run(kind, knots, T)
            for cf, Ti in zip(coef, T, strict=True):
                rows.append(_piece(t, float(Ti), cf))
                t += float(Ti)
        run_knots, run_T, run_derived = [run_knots[-1]], [], True

    for k, w in enumerate(waypoints):
        point = np.array([*w.position, w.yaw], dtype=np.float64)
        step = point - run_knots[-1]
        T = w.duration or rest_to_rest_duration(
            kind, float(np.linalg.norm(step[:3])), float(step[3]), limits
        )
        if T > 0.0:
            run_knots.append(point)
            run_T.append(T)
            run_derived = run_derived and not w.duration
        last = k == len(waypoints) - 1
        if w.dwell > 0.0 or last:
            close_run()
            if w.dwell > 0.0 and not last:
                rows.append(_hold(t, w.dwell, run_knots[-1]))
                t += w.dwell
    rows.append(_hold(t, 0.0, run_knots[-1]))  # the end: hold the last waypoint
    return Trajectory(kind, np.array(rows))


@njit(cache=True, fastmath=False)
def trajectory_at(
    pieces: np.ndarray,  # (p, PIECE) [t_start, duration, c[4 axes, 8]] per piece
    t: float,  # time (s)
    r_d: np.ndarray,  # (3,) out: desired position, world (m)
    rdot_d: np.ndarray,  # (3,) out: desired velocity, world (m/s)
    rddot_d: np.ndarray,  # (3,) out: desired acceleration, world (m/s^2)
) -> float:
    """Evaluate the trajectory at t; returns the desired yaw (rad).

    The piece is the last one that starts at or before t (the first before the start), found
    by bisection; its local time is clipped to the piece, so the start holds before t = 0 and
    the final hold piece (duration 0, a constant) holds after the end.
    """
    p = pieces.shape[0]
    lo, hi = 0, p - 1
    while lo < hi:  # the largest i with pieces[i, 0] <= t (0 if none)
        mid = (lo + hi + 1) // 2
        if pieces[mid, 0] <= t:
            lo = mid
        else:
            hi = mid - 1
    row = pieces[lo]
    tau = min(max(t - row[0], 0.0), row[1])
    psi = 0.0
    for k in range(4):
        base = 2 + 8 * k
        x = row[base + 7]
        v = 7.0 * row[base + 7]
        a = 42.0 * row[base + 7]
        for j in range(6, -1, -1):  # Horner, for the value and its two derivatives
            x = x * tau + row[base + j]
            if j >= 1:
                v = v * tau + j * row[base + j]
            if j >= 2:
                a = a * tau + j * (j - 1) * row[base + j]
        if k < 3:
            r_d[k], rdot_d[k], rddot_d[k] = x, v, a
        else:
            psi = x
    return psi


def from_config(
    cfg: TrajectoryConfig, start_position: Sequence[float], start_yaw: float
) -> Trajectory | None:
    """The scenario's trajectory (``trajectory:``) from the initial state, or None (no waypoints).

    Args:
        cfg: the scenario's ``trajectory`` section.
        start_position: ``initial_state.position``, world (m).
        start_yaw: ``initial_state.euler_zxy[2]`` (rad).
    """
    if not cfg.waypoints:
        return None
    return plan(
        cfg.kind,
        start_position,
        start_yaw,
        [Waypoint(w.position, w.yaw, w.dwell, w.duration) for w in cfg.waypoints],
        Limits(cfg.max_speed, cfg.max_acceleration, cfg.max_yaw_rate),
    )
