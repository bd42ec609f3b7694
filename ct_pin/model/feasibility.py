"""Static hover feasibility: can the rotors hold the assembly level within their thrust bounds?

The yardstick for every allocator (``docs/allocation.md``, "Feasibility"). An allocator can
only do as well as the best split of the weight over all 4n rotors; this module computes that
split as a linear program over the 4n rotor thrusts, with no allocator in between.

At level hover (``R_world_body = I``; the balance does not depend on yaw) the rotor wrenches,
moved to the payload CG in payload axes B, must cancel the weight of the whole assembly
(payload at its CG, each drone at its own CoM)::

    H t = -w_gravity,        H = [H_1 ... H_n] (6 x 4n),  t = [t_1; ...; t_n] (N)
    H_i = [[R_BS, 0], [hat(p_i - r_G) R_BS, R_BS]] B_i     (rotor thrusts -> wrench at the CG)

``B_i`` is the drone's rotor wrench matrix in its sensor frame S
(:func:`ct_pin.model.mixer.rotor_wrench_matrix`: thrust along each rotor axis, arm moment,
drag torque ``-spin c t`` about the axis), ``R_BS`` its mount rotation and ``p_i`` its mount
point, so a tilted or yawed mount is handled exactly. Rotor k of drone i produces thrusts in
``e_ik [thrust_min, thrust_max]`` (``e`` its effectiveness, 1 healthy, 0 dead).

Two LPs (HiGHS, through ``highspy``) answer the question:

- the smallest possible largest thrust ``min_t max_k t_k / e_k`` with ``t_k >= e_k thrust_min``
  (the thrust limit the rotors would need); hover is feasible iff it is <= ``thrust_max``;
- the largest possible smallest thrust ``max_t min_k t_k / e_k`` with ``t_k <= e_k thrust_max``
  (the lower limit the rotors could tolerate); feasible iff it is >= ``thrust_min``.

The two verdicts agree by construction (each is "the box ``e [thrust_min, thrust_max]`` holds
a balancing t"); the headrooms say by how much, as fractions of ``thrust_max``.

Drones that differ (``rotors.per_drone``): rotor k has its own bounds ``[lo_k, hi_k]``. The LPs
then ask for the largest common headroom ``d`` every rotor keeps from its own bound, ``t_k <=
e_k (hi_k - d)`` (and ``t_k >= e_k (lo_k + d)`` below), reported against the reference bounds
``thrust_max = max hi_k`` and ``thrust_min = min lo_k``: ``min_max_thrust = thrust_max - d``,
``max_min_thrust = thrust_min + d``. With one bound for every rotor these are the LPs above,
term for term; the verdict is again "the box ``e [lo, hi]`` holds a balancing t", and the
headroom in newtons is the one margin the QP can keep on every rotor (the tightest decides).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.mixer import rotor_thrust_bounds, rotor_wrench_matrix
from ct_pin.spatial import FloatArray, skew

if TYPE_CHECKING:  # imported where an LP is solved (the QP's limits, a run's report)
    import highspy

__all__ = [
    "HoverFeasibility",
    "gravity_wrench_at_cg",
    "hover_feasibility",
    "hover_max_min_thrust",
    "rotor_wrench_matrix_at_cg",
]

#: Relative tolerance of the verdict: the LPs are solved to about 1e-9 N, so a minimal largest
#: thrust within this fraction of ``thrust_max`` of it counts as feasible.
FEASIBILITY_TOL = 1e-7


@dataclass(frozen=True)
class HoverFeasibility:
    """Whether level hover can be held within the rotor bounds, and with how much headroom.

    Attributes:
        feasible: some rotor thrusts in ``e [thrust_min, thrust_max]`` hold the assembly level
            with zero net wrench.
        min_max_thrust: the smallest possible largest rotor thrust (N; per unit effectiveness
            when a rotor is weakened), lower bounds respected; ``inf`` if no thrusts above
            ``thrust_min`` balance the weight (the CG lies outside what the rotors can hold).
        max_min_thrust: the largest possible smallest rotor thrust (N, per unit effectiveness),
            upper bounds respected; ``-inf`` if no thrusts below ``thrust_max`` balance it.
        thrust_min: the lower rotor bound (N); with drones that differ the lowest of them (the
            reference of ``max_min_thrust``, module docstring).
        thrust_max: the upper rotor bound (N); with drones that differ the highest of them.
        headroom_above: ``(thrust_max - min_max_thrust) / thrust_max``: the fraction of the
            upper limit left over at the best split (negative: infeasible).
        headroom_below: ``(max_min_thrust - thrust_min) / thrust_max``: how far the best split
            stays above the lower limit, as a fraction of the upper limit (negative:
            infeasible).
        thrusts_min_max: the rotor thrusts (N) of the min-max split, shape (n, 4); NaN when
            there is none.
        total_weight: the weight of payload and drones (N).
        drone_thrust_min: each drone's lower rotor bound (N), drone 1 first, when the drones'
            bounds differ; None when every rotor shares ``thrust_min`` and ``thrust_max``.
        drone_thrust_max: each drone's upper rotor bound (N), likewise.
    """

    feasible: bool
    min_max_thrust: float
    max_min_thrust: float
    thrust_min: float
    thrust_max: float
    headroom_above: float
    headroom_below: float
    thrusts_min_max: FloatArray
    total_weight: float
    drone_thrust_min: tuple[float, ...] | None = None
    drone_thrust_max: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The verdict as JSON-ready data (``summary.json: feasibility.hover``).

        Infinite values (no balancing thrusts at all) become None.
        """

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "feasible": self.feasible,
            "min_max_thrust_N": num(self.min_max_thrust),
            "max_min_thrust_N": num(self.max_min_thrust),
            "thrust_min_N": self.thrust_min,
            "thrust_max_N": self.thrust_max,
            "headroom_above": num(self.headroom_above),
            "headroom_below": num(self.headroom_below),
            "total_weight_N": self.total_weight,
            **(
                {
                    "drone_thrust_min_N": list(self.drone_thrust_min),
                    "drone_thrust_max_N": list(self.drone_thrust_max),
                }
                if self.drone_thrust_min is not None and self.drone_thrust_max is not None
                else {}
            ),
        }

    def describe(self) -> str:
        """One line: the verdict and its numbers."""
        if not math.isfinite(self.min_max_thrust):
            return (
                "static hover: infeasible: no rotor thrusts >= "
                f"{self.thrust_min:g} N balance the {self.total_weight:.3g} N weight about the CG"
            )
        verdict = "feasible" if self.feasible else "infeasible"
        if self.drone_thrust_max is not None:
            above = self.thrust_max - self.min_max_thrust
            below = self.max_min_thrust - self.thrust_min
            return (
                f"static hover: {verdict}: every rotor can keep {above:.3f} N below its own "
                f"drone's thrust_max (headroom {self.headroom_above:.1%} of {self.thrust_max:g} "
                f"N) and {below:.3f} N above its thrust_min (headroom {self.headroom_below:.1%})"
            )
        return (
            f"static hover: {verdict}: smallest possible largest rotor thrust "
            f"{self.min_max_thrust:.3f} N of {self.thrust_max:g} N (headroom "
            f"{self.headroom_above:.1%}), largest possible smallest {self.max_min_thrust:.3f} N "
            f"above {self.thrust_min:g} N (headroom {self.headroom_below:.1%})"
        )


def _with_payload(
    geometry: AssemblyGeometry, payload_mass: float | None, p_body_cg: npt.ArrayLike | None
) -> tuple[float, FloatArray]:
    mass = geometry.payload_mass if payload_mass is None else float(payload_mass)
    cg = geometry.p_body_cg if p_body_cg is None else np.asarray(p_body_cg, dtype=np.float64)
    if not (math.isfinite(mass) and mass >= 0.0) or cg.shape != (3,):
        raise ValueError(f"payload mass must be >= 0 and CG a 3-vector, got {mass!r}, {cg!r}")
    return mass, cg


def rotor_wrench_matrix_at_cg(
    geometry: AssemblyGeometry, drag_coefficient: float, p_body_cg: npt.ArrayLike | None = None
) -> FloatArray:
    """Map from all rotor thrusts to their wrench about the payload CG, payload axes B.

    Args:
        geometry: the assembly (mounts, mount rotations, rotor layouts).
        drag_coefficient: rotor drag torque per unit thrust (m).
        p_body_cg: the CG in B (m), shape (3,); None: the geometry's.

    Returns:
        H, shape (6, 4n): ``wrench_body_at_cg = H @ t`` with ``t`` drone by drone, rotor 1-4.
    """
    cg = geometry.p_body_cg if p_body_cg is None else np.asarray(p_body_cg, dtype=np.float64)
    H = np.zeros((6, 4 * geometry.n))
    for i, drone in enumerate(geometry.drones):
        B = rotor_wrench_matrix(drone, drag_coefficient)  # at the sensor origin, S axes
        R = drone.R_body_sensor
        f_body = R @ B[:3]
        H[:3, 4 * i : 4 * i + 4] = f_body
        H[3:, 4 * i : 4 * i + 4] = R @ B[3:] + skew(drone.p_body_sensor - cg) @ f_body
    return H


def gravity_wrench_at_cg(
    geometry: AssemblyGeometry,
    payload_mass: float | None = None,
    p_body_cg: npt.ArrayLike | None = None,
) -> FloatArray:
    """The weight of payload and drones as one wrench about the payload CG, level (B = W axes).

    Args:
        geometry: the assembly (drone masses and CoMs).
        payload_mass: m_o (kg); None: the geometry's.
        p_body_cg: the payload CG in B (m); None: the geometry's.

    Returns:
        ``[f; tau]`` (N, N m), shape (6,): the payload's weight acts at the CG (no moment),
        each drone's at its CoM ``p_i + R_BS c_i``.
    """
    mass, cg = _with_payload(geometry, payload_mass, p_body_cg)
    g = geometry.gravity
    w = np.zeros(6)
    w[2] = -mass * g
    for drone in geometry.drones:
        down = np.array([0.0, 0.0, -drone.mass * g])
        p_com = drone.p_body_sensor + drone.R_body_sensor @ drone.p_sensor_com
        w[2] += down[2]
        w[3:] += np.cross(p_com - cg, down)
    return w


#: Each thread's HiGHS instance, made once: a new one for each LP cost half as much again
#: (0.55 against 0.36 ms an LP). ``passModel`` replaces the model and drops the last basis and
#: solution, so no answer depends on what the instance solved before.
_THREAD_HIGHS = threading.local()


def _highs() -> highspy.Highs:
    """This thread's HiGHS instance: silent, otherwise HiGHS's defaults.

    The defaults are what ``scipy.optimize.linprog(method="highs")`` ran, which this replaced:
    the same optima and splits to the bit on every configuration. Without presolve an LP
    solves 0.1-0.2 ms sooner, but its optima move by 1e-15 and it picks another of the equally
    good splits where there are many (``thrusts_min_max``).
    """
    h: highspy.Highs | None = getattr(_THREAD_HIGHS, "highs", None)
    if h is None:
        import highspy

        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        _THREAD_HIGHS.highs = h
    return h


def _solve_lp(
    cost: FloatArray,
    A: FloatArray,
    row_lower: FloatArray,
    row_upper: FloatArray,
    col_lower: FloatArray,
    col_upper: FloatArray,
) -> FloatArray | None:
    """``min cost x  s.t.  row_lower <= A x <= row_upper,  col_lower <= x <= col_upper``.

    HiGHS through ``highspy``, the model passed as arrays: ``A`` dense, its nonzeros handed
    over column by column (``scipy.optimize.linprog`` spent about 1.3 ms an LP checking and
    converting the same arrays, HiGHS 0.2 ms solving). Infinite bounds are ``+-inf``.

    Returns:
        The optimal x, or None when HiGHS finds no optimum: these LPs are bounded whenever
        they are feasible, so that is an infeasible one.
    """
    import highspy

    m, nv = A.shape
    cols, rows = np.nonzero(A.T)  # column-major order: exact zeros are no entries
    h = _highs()
    status = h.passModel(
        nv, m, cols.size, int(highspy.MatrixFormat.kColwise), int(highspy.ObjSense.kMinimize), 0.0,
        cost, col_lower, col_upper, row_lower, row_upper,
        np.searchsorted(cols, np.arange(nv)).astype(np.int32), rows.astype(np.int32),
        A.T[cols, rows], np.zeros(nv, dtype=np.int32),  # every column continuous
    )  # fmt: skip
    if status == highspy.HighsStatus.kError:  # never solve the last model in its place
        raise RuntimeError(f"HiGHS refused the hover LP ({m} x {nv})")
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.array(h.getSolution().col_value, dtype=np.float64)


@dataclass(frozen=True)
class _HoverQuestion:
    """One hover question, checked: what both LPs (module docstring) are built from.

    Vectors run over the 4n rotors, drone by drone.
    """

    bounds: FloatArray  # (2, n, 4): each rotor's own [lo; hi] (N)
    lo: FloatArray  # (4n,) each rotor's lower bound (N)
    hi: FloatArray  # (4n,) each rotor's upper bound (N)
    e: FloatArray  # (4n,) each rotor's effectiveness
    mass: float  # the payload mass (kg)
    cg: FloatArray  # the payload CG in B (m)
    thrust_min: float  # the reference bounds the results are reported against (N)
    thrust_max: float
    key: str  # the question's numbers, for the geometry's cache


def _hover_question(
    geometry: AssemblyGeometry,
    thrust_min: float | npt.ArrayLike,
    thrust_max: float | npt.ArrayLike,
    drag_coefficient: float,
    effectiveness: npt.ArrayLike | None,
    payload_mass: float | None,
    p_body_cg: npt.ArrayLike | None,
) -> _HoverQuestion:
    """The arguments of :func:`hover_feasibility`, checked (it raises what this raises)."""
    n4 = 4 * geometry.n
    bounds = rotor_thrust_bounds(thrust_min, thrust_max, geometry.n)
    lo, hi = bounds[0].ravel(), bounds[1].ravel()
    # the reference bounds the results are reported against (the bounds, when shared)
    t_min, t_max = float(lo.min()), float(hi.max())
    if not t_max > 0:
        raise ValueError(f"rotor bounds must be finite, thrust_max > 0, got {t_max!r}")
    e = (
        np.ones(n4)
        if effectiveness is None
        else np.asarray(effectiveness, dtype=np.float64).reshape(-1)
    )
    if e.shape != (n4,) or not np.all((e >= 0.0) & (e <= 1.0)):
        raise ValueError(f"effectiveness must be ({geometry.n}, 4) values in [0, 1], got {e!r}")
    mass, cg = _with_payload(geometry, payload_mass, p_body_cg)
    key = (
        f"{id(geometry.drones)}:"
        + b"".join(
            np.ascontiguousarray(x, dtype=np.float64).tobytes()
            for x in (lo, hi, e, cg, [mass, drag_coefficient, geometry.gravity])
        ).hex()
    )
    return _HoverQuestion(bounds, lo, hi, e, mass, cg, t_min, t_max, key)


def _balance(
    geometry: AssemblyGeometry, q: _HoverQuestion, drag_coefficient: float
) -> tuple[FloatArray, FloatArray]:
    """``A_eq x = b_eq`` over ``x = [t (4n); s]``: the rotors cancel the weight (``H t = -w``).

    Kept in the geometry's cache: the QP's margin and its cap ask the same payload under other
    bounds, and building it (0.3-0.5 ms in a flight) cost as much as solving an LP.
    """
    key = f"hover-balance:{id(geometry.drones)}:" + (
        np.array([*q.cg, q.mass, drag_coefficient, geometry.gravity]).tobytes().hex()
    )
    cached: tuple[FloatArray, FloatArray] | None = geometry._cache.get(key)
    if cached is not None:
        return cached
    H = rotor_wrench_matrix_at_cg(geometry, drag_coefficient, q.cg)
    w = gravity_wrench_at_cg(geometry, q.mass, q.cg)
    A_eq, b_eq = np.hstack([H, np.zeros((6, 1))]), -w
    A_eq.flags.writeable = b_eq.flags.writeable = False  # shared by the cache's askers
    geometry._cache[key] = (A_eq, b_eq)
    return A_eq, b_eq


def _min_max_lp(q: _HoverQuestion, A_eq: FloatArray, b_eq: FloatArray) -> FloatArray | None:
    """The min-max LP at its optimum ``x = [t; s]``, None if infeasible (module docstring).

    ``min s  s.t.  t_k - e_k s <= e_k (hi_k - thrust_max),  t_k >= e_k lo_k``.
    """
    n4 = q.e.size
    cost = np.zeros(n4 + 1)
    cost[-1] = 1.0
    return _solve_lp(
        cost,
        np.vstack([np.hstack([np.eye(n4), -q.e[:, None]]), A_eq]),
        np.r_[np.full(n4, -np.inf), b_eq],
        np.r_[q.e * (q.hi - q.thrust_max), b_eq],
        np.r_[q.e * q.lo, -np.inf],
        np.full(n4 + 1, np.inf),
    )


def _max_min_lp(q: _HoverQuestion, A_eq: FloatArray, b_eq: FloatArray) -> FloatArray | None:
    """The max-min LP at its optimum ``x = [t; s]``, None if infeasible (module docstring).

    ``max s  s.t.  e_k s - t_k <= e_k (thrust_min - lo_k),  t_k <= e_k hi_k``.
    """
    n4 = q.e.size
    cost = np.zeros(n4 + 1)
    cost[-1] = -1.0
    return _solve_lp(
        cost,
        np.vstack([np.hstack([-np.eye(n4), q.e[:, None]]), A_eq]),
        np.r_[np.full(n4, -np.inf), b_eq],
        np.r_[q.e * (q.thrust_min - q.lo), b_eq],
        np.full(n4 + 1, -np.inf),
        np.r_[q.e * q.hi, np.inf],
    )


def hover_feasibility(
    geometry: AssemblyGeometry,
    thrust_min: float | npt.ArrayLike,
    thrust_max: float | npt.ArrayLike,
    drag_coefficient: float,
    effectiveness: npt.ArrayLike | None = None,
    *,
    payload_mass: float | None = None,
    p_body_cg: npt.ArrayLike | None = None,
) -> HoverFeasibility:
    """Can level hover be held with every rotor thrust in ``e [thrust_min, thrust_max]``?

    See the module docstring for the LPs.

    Args:
        geometry: the assembly (drones, rotor layouts, mounts, masses).
        thrust_min: lowest thrust of a healthy rotor (N): one number, one per drone (n,) or
            one per rotor (n, 4) (:func:`~ct_pin.model.mixer.rotor_thrust_bounds`).
        thrust_max: highest thrust of a healthy rotor (N), > thrust_min and > 0; likewise.
        drag_coefficient: rotor drag torque per unit thrust (m).
        effectiveness: per rotor in [0, 1], shape (n, 4); None: all healthy.
        payload_mass: the payload mass (kg); None: the geometry's.
        p_body_cg: the payload CG in B (m), shape (3,); None: the geometry's.

    Returns:
        The verdict, the min-max and max-min thrusts and the headrooms.

    Raises:
        ValueError: bounds not ordered, or effectiveness of the wrong shape or outside [0, 1].
    """
    q = _hover_question(
        geometry, thrust_min, thrust_max, drag_coefficient, effectiveness, payload_mass, p_body_cg
    )
    # The geometry is immutable: the same question asked of it again (the QP's margin and its
    # cap ask the same hover, at each feedback of a belief) is answered from its cache.
    key = "hover:" + q.key
    cached: HoverFeasibility | None = geometry._cache.get(key)
    if cached is not None:
        return cached
    A_eq, b_eq = _balance(geometry, q, drag_coefficient)
    x_up = _min_max_lp(q, A_eq, b_eq)
    x_down = _max_min_lp(q, A_eq, b_eq)
    min_max = float(x_up[-1]) if x_up is not None else math.inf
    max_min = float(x_down[-1]) if x_down is not None else -math.inf
    t_min, t_max = q.thrust_min, q.thrust_max
    tol = FEASIBILITY_TOL * t_max
    result = HoverFeasibility(
        feasible=bool(min_max <= t_max + tol),
        min_max_thrust=min_max,
        max_min_thrust=max_min,
        thrust_min=t_min,
        thrust_max=t_max,
        headroom_above=(t_max - min_max) / t_max,
        headroom_below=(max_min - t_min) / t_max,
        thrusts_min_max=(
            x_up[:-1].reshape(geometry.n, 4)
            if x_up is not None
            else np.full((geometry.n, 4), np.nan)
        ),
        total_weight=float(b_eq[2]),
        **_differing(q.bounds),
    )
    result.thrusts_min_max.flags.writeable = False  # shared by the cache's askers
    geometry._cache[key] = result
    return result


def hover_max_min_thrust(
    geometry: AssemblyGeometry,
    thrust_min: float | npt.ArrayLike,
    thrust_max: float | npt.ArrayLike,
    drag_coefficient: float,
    effectiveness: npt.ArrayLike | None = None,
    *,
    payload_mass: float | None = None,
    p_body_cg: npt.ArrayLike | None = None,
) -> float:
    """:func:`hover_feasibility`'s ``max_min_thrust`` alone: one LP instead of two.

    For a caller that knows the box holds a hover (so needs no verdict) and asks only how
    high the lowest thrust can stay: the QP's cap on its margin below
    (:func:`~ct_pin.control.allocation.hover_margin_below`). The same LP as
    :func:`hover_feasibility`'s, so the same number to the bit; the arguments and errors are
    its too.

    Returns:
        The largest possible smallest rotor thrust (N, per unit effectiveness; module
        docstring), ``-inf`` if no thrusts below ``thrust_max`` balance the weight; reported
        against ``thrust_min``, the lowest rotor bound.
    """
    q = _hover_question(
        geometry, thrust_min, thrust_max, drag_coefficient, effectiveness, payload_mass, p_body_cg
    )
    full: HoverFeasibility | None = geometry._cache.get("hover:" + q.key)
    if full is not None:
        return full.max_min_thrust
    key = "hover-max-min:" + q.key
    cached: float | None = geometry._cache.get(key)
    if cached is not None:
        return cached
    x_down = _max_min_lp(q, *_balance(geometry, q, drag_coefficient))
    max_min = float(x_down[-1]) if x_down is not None else -math.inf
    geometry._cache[key] = max_min
    return max_min


def _differing(bounds: FloatArray) -> dict[str, tuple[float, ...]]:
    """The per-drone bounds of :class:`HoverFeasibility` (N) when the drones' bounds differ.

    Nothing when every rotor shares one pair (the record is then as it always was).
    """
    if np.all(bounds == bounds[:, :1, :1]):
        return {}
    return {
        "drone_thrust_min": tuple(float(x) for x in bounds[0].min(axis=1)),
        "drone_thrust_max": tuple(float(x) for x in bounds[1].max(axis=1)),
    }
