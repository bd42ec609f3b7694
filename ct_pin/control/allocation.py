"""Wrench allocation: split the desired object wrench into per-drone contact wrenches (eq. 21-22).

Given the desired object wrench ``F_o^d`` (about the payload CG, world axes) and the attitude
``R_world_body``, an allocator returns each drone's desired contact wrench ``F_i^d`` (at its
mount point, world axes) with ``W F^d = F_o^d`` where possible. Three allocators share one
interface (:class:`Allocator`):

- ``pinv``: the paper's pseudo-inverse ``F^d = W^+ F_o^d`` (eq. 21-22), unit weights.
- ``weighted_pinv``: the weighted minimum-norm inverse (force and torque components weighted
  separately), which lets the CG moment go into force differences across the payload
  instead of equal contact torques (``docs/design.md`` section 4.7).
- ``qp``: a quadratic program with per-rotor thrust bounds and optional contact torque and
  lateral force bounds: exact (``W F = F_o^d``) and equal to ``weighted_pinv`` while no bound
  is active; when the demand is not reachable, the lifted QP with a wrench-error slack gives
  the closest reachable wrench.

Everything is computed in the payload frame B, where the grasp matrix ``W_B`` is constant
(``d_i`` from the CG to mount i in B axes): ``F_o^B = blockdiag(R, R)^T F_o^W`` and
``F_i^W = blockdiag(R, R) F_i^B``. The math is written out in ``docs/allocation.md``.

Rotor bounds. In static balance drone i's rotors supply its contact wrench plus its own weight:
``w_rotors^S = blockdiag(R_BS, R_BS)^T F_i^B + m_i g [u; c_i x u]`` with ``u = R_BS^T R^T e_z``
(world up in the sensor frame S), ``c_i`` the drone CoM in S. The implied thrusts are
``t_i = pinv(B_i) w_rotors^S = A_i F_i^B + C_i (R^T e_z)`` with ``B_i`` the 6x4 rotor wrench
matrix; ``A_i`` (4x6) and ``C_i`` (4x3) are constant.
"""

from __future__ import annotations

import abc
import copy
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ct_pin.errors import AllocationError
from ct_pin.jit import njit, register_jitable
from ct_pin.model.feasibility import hover_feasibility, hover_max_min_thrust
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.grasp import (
    grasp_gram,
    grasp_matrix,
    pseudo_inverse,
    shifted_pseudo_inverse,
    weighted_pseudo_inverse,
)
from ct_pin.model.mixer import rotor_thrust_bounds, rotor_wrench_matrix
from ct_pin.spatial import FloatArray, skew

if TYPE_CHECKING:  # imported where used: they cost ~30 MB and pinv runs never need them
    import qpsolvers
    import scipy.sparse as spa

    from ct_pin.control.qp_structured import KernelData

__all__ = [
    "ALLOCATORS",
    "HEADROOM_SHARE_ABOVE",
    "HEADROOM_SHARE_BELOW",
    "HOVER_ROOM_SHARE",
    "STATUSES",
    "STRUCTURED",
    "AllocationLimits",
    "AllocationResult",
    "Allocator",
    "PinvAllocator",
    "QpAllocator",
    "WeightedPinvAllocator",
    "available_qp_solvers",
    "build_allocation_qp",
    "derived_margin",
    "hover_margin_below",
    "implied_thrust_map",
    "limits_holding_hover",
    "make_allocator",
    "pinv_allocate",
    "pinv_up_allocate",
    "tilt_frames",
    "tilted_mount_shift",
]

#: Values of :attr:`AllocationResult.status`.
#: ``ok``: ``W F = F_o^d`` and every bound holds. ``saturated`` (pinv allocators only):
#: ``W F = F_o^d`` but an implied rotor thrust or a contact bound is violated.
#: ``best_effort`` (qp): the demand is not reachable within the bounds; the result is the
#: closest reachable wrench, bounds respected. ``solver_failed`` (qp): the solver did not
#: return a usable solution (or the bounds alone are contradictory, or the input was not
#: finite); the wrenches are the weighted pseudo-inverse fallback.
STATUSES: tuple[str, ...] = ("ok", "saturated", "best_effort", "solver_failed")

#: ``AllocationLimits.solver`` value of ct-pin's own compiled solver (:mod:`.qp_structured`).
STRUCTURED = "structured"

#: Relative tolerance on the unallocated wrench: ``best_effort`` when
#: ``||F_o^d - W F|| > WRENCH_TOL * max(1, ||F_o^d||)`` (N and N m mixed, Euclidean norm).
WRENCH_TOL = 1e-6

#: Tolerance, as a fraction of the thrust range ``thrust_max - thrust_min`` (the narrowest
#: drone's, :attr:`AllocationLimits.thrust_range`), for a QP rotor
#: thrust to count as at its bound and for a QP solution to count as respecting its bounds.
#: Polished OSQP and daqp solutions meet the bounds to ~1e-12 N; OSQP's unpolished best-effort
#: solutions (polishing fails on some saturated problems) only to ~1e-4 N.
BOUND_TOL = 1e-4

# qp_kernel.STATUS_OK, STATUS_BEST_EFFORT, STATUS_SOLVER_FAILED
_KERNEL_STATUSES = ("ok", "best_effort", "solver_failed")

_OSQP_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-7,
    "eps_rel": 1e-7,
    "polishing": True,
    "warm_starting": True,
    "verbose": False,
    "max_iter": 20000,
}
# The best-effort (slack) QP is ill-conditioned by design (slack penalty >> force weights);
# OSQP copes better without Ruiz scaling on most such problems, with it on the rest, so the
# allocator keeps one solver of each and tries them in turn.
_OSQP_SLACK_SETTINGS: tuple[dict[str, Any], ...] = (
    {**_OSQP_SETTINGS, "scaling": 0},
    _OSQP_SETTINGS,
)


def _check_finite(name: str, value: float, low: float | None, low_open: bool = True) -> None:
    """Raise AllocationError unless ``value`` is finite (and above ``low`` when given)."""
    ok = isinstance(value, int | float) and bool(np.isfinite(value))
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if not ok:
        rng = "a finite number"
        if low is not None:
            rng = f"a finite number {'>' if low_open else '>='} {low:g}"
        raise AllocationError(f"AllocationLimits.{name} must be {rng}, got {value!r}")


@dataclass(frozen=True)
class AllocationLimits:
    """Bounds, weights and solver choice of an allocator.

    Attributes:
        thrust_min: lowest thrust one rotor can produce (N).
        thrust_max: highest thrust one rotor can produce (N), > thrust_min and > 0.
        margin: the QP keeps every rotor inside ``[thrust_min + margin_below, thrust_max -
            margin]`` (N, >= 0; the two together less than the thrust range) so the drones'
            own feedback keeps authority (:func:`derived_margin`).
        margin_below: the margin above ``thrust_min`` (N, >= 0); None: the same as ``margin``.
        drag_coefficient: rotor drag torque per unit thrust (m, >= 0).
        torque_max: bound on each component of each drone's contact torque, payload axes
            (N m, >= 0), or None for no bound. QP only.
        lateral_force_max: bound on the payload-frame x and y components of each drone's
            contact force (N, >= 0), or None for no bound. QP only.
        force_weight: weight of contact force components in the weighted norm (1/N^2, > 0).
        torque_weight: weight of contact torque components (1/(N m)^2, > 0).
        slack_weight: weight of the wrench-error slack in the best-effort QP, relative to the
            weakest direction of the weighted grasp (> 0): ``P_e = slack_weight /
            lambda_min(W M^-1 W^T)``. Used only when the demand is not reachable; larger
            values give a closer wrench at the price of harder (slower) solves.
        solver: ``structured`` (ct-pin's compiled solver for this QP's structure,
            :mod:`.qp_structured`; needs numba) or a qpsolvers backend name; ``osqp`` and
            ``daqp`` use solvers set up once.
        drone_thrust_min: each drone's own lowest rotor thrust (N), one per drone, drone 1
            first; None: ``thrust_min`` for every drone (``rotors.per_drone``).
        drone_thrust_max: each drone's own highest rotor thrust (N), likewise; None:
            ``thrust_max`` for every drone. Every bound on a rotor (the QP's box, the pinv
            allocators' saturation verdict) is its own drone's; the margins are the same for
            every rotor, and must fit the narrowest range (:attr:`thrust_range`).

    """

    thrust_min: float
    thrust_max: float
    margin: float = 0.0
    margin_below: float | None = None
    drag_coefficient: float = 0.016
    torque_max: float | None = None
    lateral_force_max: float | None = None
    force_weight: float = 1.0
    torque_weight: float = 1.0
    slack_weight: float = 1e6
    solver: str = "structured"
    drone_thrust_min: tuple[float, ...] | None = None
    drone_thrust_max: tuple[float, ...] | None = None

    @property
    def lower_margin(self) -> float:
        """The margin above ``thrust_min`` (N): ``margin_below``, or ``margin`` when None."""
        return self.margin if self.margin_below is None else self.margin_below

    def _drone_pairs(self) -> list[tuple[float, float]]:
        """``(thrust_min, thrust_max)`` of each drone (N); one shared pair without per-drone."""
        lo, hi = self.drone_thrust_min, self.drone_thrust_max
        if lo is None and hi is None:
            return [(self.thrust_min, self.thrust_max)]
        n = len(lo if lo is not None else hi)  # type: ignore[arg-type]
        return list(
            zip(
                lo if lo is not None else (self.thrust_min,) * n,
                hi if hi is not None else (self.thrust_max,) * n,
                strict=True,
            )
        )

    @property
    def narrowest(self) -> tuple[float, float]:
        """``(thrust_min, thrust_max)`` (N) of the drone with the narrowest thrust range."""
        return min(self._drone_pairs(), key=lambda p: p[1] - p[0])

    @property
    def thrust_range(self) -> float:
        """The narrowest rotor thrust range ``thrust_max - thrust_min`` over the drones (N)."""
        lo, hi = self.narrowest
        return hi - lo

    @property
    def largest_thrust_max(self) -> float:
        """The highest upper rotor bound over the drones (N)."""
        return max(hi for _, hi in self._drone_pairs())

    def rotor_bounds(self, n: int) -> FloatArray:
        """Per-rotor ``[thrust_min; thrust_max]`` (N), shape (2, n, 4), drone-major.

        Raises:
            AllocationError: per-drone bounds for another number of drones than ``n``.
        """
        lo = self.thrust_min if self.drone_thrust_min is None else self.drone_thrust_min
        hi = self.thrust_max if self.drone_thrust_max is None else self.drone_thrust_max
        try:
            return rotor_thrust_bounds(lo, hi, n)
        except ValueError:
            raise AllocationError(
                f"AllocationLimits.drone_thrust_min / drone_thrust_max must give one bound per "
                f"drone ({n}), got {self.drone_thrust_min!r} and {self.drone_thrust_max!r}"
            ) from None

    def __post_init__(self) -> None:
        _check_finite("thrust_min", self.thrust_min, None)
        _check_finite("thrust_max", self.thrust_max, 0.0)
        if not self.thrust_max > self.thrust_min:
            raise AllocationError(
                f"AllocationLimits.thrust_max must be > thrust_min ({self.thrust_min!r}), "
                f"got {self.thrust_max!r}"
            )
        for name in ("drone_thrust_min", "drone_thrust_max"):
            values = getattr(self, name)
            if values is not None:
                if not isinstance(values, tuple) or not values:
                    raise AllocationError(
                        f"AllocationLimits.{name} must be a non-empty tuple, one bound per "
                        f"drone (N), or None, got {values!r}"
                    )
                for v in values:
                    _check_finite(name, v, None if name == "drone_thrust_min" else 0.0)
        lo_d, hi_d = self.drone_thrust_min, self.drone_thrust_max
        if lo_d is not None and hi_d is not None and len(lo_d) != len(hi_d):
            raise AllocationError(
                f"AllocationLimits.drone_thrust_min and drone_thrust_max must give a bound for "
                f"the same drones, got {len(lo_d)} and {len(hi_d)}"
            )
        for i, (lo, hi) in enumerate(self._drone_pairs()):
            if not hi > lo:
                raise AllocationError(
                    f"AllocationLimits: drone {i + 1}'s thrust_max must be > its thrust_min "
                    f"({lo!r}), got {hi!r}"
                )
        lo, hi = self.narrowest
        _check_finite("margin", self.margin, 0.0, low_open=False)
        if self.margin_below is None:
            half_range = 0.5 * (hi - lo)
            if not self.margin < half_range:
                raise AllocationError(
                    f"AllocationLimits.margin must be in [0, {half_range:g}) N (half the thrust "
                    f"range [{lo:g}, {hi:g}]) so the thrust box is non-empty, got {self.margin!r}"
                )
        else:
            _check_finite("margin_below", self.margin_below, 0.0, low_open=False)
            if not self.margin + self.margin_below < hi - lo:
                raise AllocationError(
                    f"AllocationLimits.margin + margin_below ({self.margin!r} + "
                    f"{self.margin_below!r}) must be less than the thrust range "
                    f"[{lo:g}, {hi:g}] so the thrust box is non-empty"
                )
        _check_finite("drag_coefficient", self.drag_coefficient, 0.0, low_open=False)
        if self.torque_max is not None:
            _check_finite("torque_max", self.torque_max, 0.0, low_open=False)
        if self.lateral_force_max is not None:
            _check_finite("lateral_force_max", self.lateral_force_max, 0.0, low_open=False)
        for name in ("force_weight", "torque_weight", "slack_weight"):
            _check_finite(name, getattr(self, name), 0.0)
        if not isinstance(self.solver, str) or not self.solver:
            raise AllocationError(
                f"AllocationLimits.solver must be {STRUCTURED!r} or a qpsolvers backend name, "
                f"one of {available_qp_solvers()}, got {self.solver!r}"
            )


@dataclass(frozen=True)
class AllocationResult:
    """Output of one :meth:`Allocator.allocate` call (n drones).

    Attributes:
        wrenches_world: desired contact wrenches ``F_i^d = [f; tau]`` at each mount, world
            axes (N, N m), shape (n, 6).
        unallocated_world: ``F_o^d - W F^d`` about the CG, world axes (N, N m), shape (6,).
        rotor_thrusts: implied static rotor thrusts ``t_i`` (N), shape (n, 4).
        active_bounds: per rotor, -1 at/below its lower bound, +1 at/above its upper bound,
            0 inside; int8, shape (n, 4). Pinv allocators compare against the physical box
            ``effectiveness * [thrust_min, thrust_max]``, the QP against its margin box.
        status: one of :data:`STATUSES`.
        feasible: True iff ``status == "ok"``: the wrench is allocated and every bound holds.
        solve_time_s: wall time of the whole ``allocate`` call (s).
        detail: the solver's own status or the reason for a failure ("" when ok).

    """

    wrenches_world: FloatArray
    unallocated_world: FloatArray
    rotor_thrusts: FloatArray
    active_bounds: np.ndarray
    status: str
    feasible: bool
    solve_time_s: float
    detail: str = ""

    @classmethod
    def from_wrenches(
        cls,
        wrenches_world: FloatArray,
        unallocated_world: FloatArray | None = None,
        solve_time_s: float = float("nan"),
    ) -> AllocationResult:
        """A result with only the wrenches known (for plug-in allocators; ``docs/api.md``).

        Implied rotor thrusts are NaN and no bound is reported active; status ``ok``.
        """
        F = np.asarray(wrenches_world, dtype=np.float64)
        n = F.shape[0]
        return cls(
            wrenches_world=F,
            unallocated_world=np.zeros(6) if unallocated_world is None else unallocated_world,
            rotor_thrusts=np.full((n, 4), np.nan),
            active_bounds=np.zeros((n, 4), dtype=np.int8),
            status="ok",
            feasible=True,
            solve_time_s=solve_time_s,
        )


#: Shares of the static hover headroom a derived margin may take, above and below
#: (:func:`derived_margin`).
HEADROOM_SHARE_ABOVE = 1.0 / 3.0
HEADROOM_SHARE_BELOW = 0.95
#: The share of the room between the min-max split and the box's top that a hover split inside
#: the QP's box keeps free above it (:func:`hover_margin_below`). Measured on the allocation
#: envelope (odd-symmetric rules, qp, 30 s): 0 (the box just holds the hover) left the
#: rectangle at 1.8 kg, CG 0.23 m, leaving the tracking envelope at 7.7 s; 0.5 flew it but the
#: triangle at 2.1 kg, CG 0.061 m, then left the envelope at 9.3 s (uncapped: 2.7 cm off);
#: 0.25 flies both (0.26 mm, 8.7 mm).
HOVER_ROOM_SHARE = 0.25


def derived_margin(
    allowance: float, headroom_above: float, headroom_below: float, shared_bounds: bool = True
) -> tuple[float, float]:
    """The QP's thrust margins (N), above and below, when the scenario does not fix them.

    A margin is what the drones' own feedback may add to a rotor beyond the QP's plan
    (``allowance``, :meth:`DroneControllers.feedback_thrust_allowance
    <ct_pin.control.drone.DroneControllers.feedback_thrust_allowance>`), but never more than a
    share of the static hover headroom on that side (``headroom_above = thrust_max - min max
    t``, ``headroom_below = max min t - thrust_min``, N, from
    :func:`ct_pin.model.feasibility.hover_feasibility`). The shares differ because the plan
    itself needs room above hover and hardly any below: every manoeuvre (a climb, the tilt
    that makes a lateral force, ``1 / cos`` of it) raises the thrusts, so above hover the plan
    keeps 2/3 of the headroom (:data:`HEADROOM_SHARE_ABOVE`), while below it the feedback gets
    nearly all of it (:data:`HEADROOM_SHARE_BELOW`). Measured on a 1.5 kg plate
    (``docs/allocation.md``, "Margin"): with 0.66 N of headroom above, a 0.5 N margin left the
    qp 0.16 m off, 0.22 N flies to 0.8 mm; with rotors that cannot idle below 2.3 N (0.54 N of
    headroom below), 0.18 N diverges and 0.5 N flies to 2 um. With no headroom (hover
    infeasible) a margin is 0.

    Drones that differ (``shared_bounds=False``, ``rotors.per_drone``): the headrooms are the
    largest every rotor keeps from its own drone's bound (the tightest rotor decides), and one
    margin on each side holds for every rotor, conservative for the others. The two LPs'
    splits may then put a weak drone at opposite ends of its range (its rotors idle in one,
    at their limit in the other), so the margin below takes at most ``1 -
    HEADROOM_SHARE_ABOVE`` of its headroom: the box the two margins leave then still holds a
    hover split (the LPs' splits mixed 2:1), on every rotor.

    Returns:
        ``(margin, margin_below)``: below ``thrust_max`` and above ``thrust_min`` (N).
    """
    above = min(allowance, HEADROOM_SHARE_ABOVE * headroom_above)
    share_below = HEADROOM_SHARE_BELOW if shared_bounds else 1.0 - HEADROOM_SHARE_ABOVE
    below = min(allowance, share_below * headroom_below)
    return float(max(0.0, above)), float(max(0.0, below))


def hover_margin_below(geometry: AssemblyGeometry, limits: AllocationLimits) -> float | None:
    """A cap on the margin below (N) so that the QP's thrust box holds a hover with room above.

    :func:`derived_margin` takes each side's margin from its own LP (the min-max split for the
    margin above, the max-min split for the one below), but the box both leave, ``[thrust_min
    + margin_below, thrust_max - margin]``, may hold the level hover with no room to spare: a
    heavy, offset payload needs its far drones' rotors low for the near drone's to stay below
    the top. Measured on the rectangle (1.8 kg, CG 0.23 m, rotors [0, 5] N): margins 0.28 /
    2.43 N leave a box whose best hover split needs 4.717 of its 4.722 N top, so the first
    demand (a climb and a lateral force) is ``best_effort``, 0.12 N m of moment short, with the
    far drone's rotors on the lower bound and the near drone's on the upper; the drones'
    feedback then pins rotors and the payload leaves the tracking envelope at 5.8 s. The cap
    is the margin below that leaves a hover split inside the box with every rotor at most
    ``thrust_max - margin - HOVER_ROOM_SHARE * room`` (``room``: from the min-max split to the
    box's top): ``HEADROOM_SHARE_BELOW`` times the max-min LP's headroom below under that
    upper bound (:func:`ct_pin.model.feasibility.hover_max_min_thrust`, the geometry's
    payload, every rotor healthy). With it (2.06 N) that point ends 0.26 mm from its goal at 30 s.

    It applies only where every rotor can idle (``thrust_min`` 0). Above a physical minimum
    the margin below is what keeps the plan off a bound the plant enforces: capped the same
    way, ``configs/allocation/both_bounds.yaml`` (rotors in [2.3, 6] N) ended 3.6 mm off
    instead of 18 um, and with a room share of 0.5 ``lower_bound.yaml`` (rotors >= 2.3 N)
    ended 8.9 cm off instead of 8 um.

    Returns:
        The cap (N), or None when none applies: a rotor minimum above 0, the hover infeasible,
        or no room above the min-max split under the margin above.
    """
    bounds = limits.rotor_bounds(geometry.n)  # (2, n, 4) each rotor's own [min; max]
    if np.any(bounds[0] > 0.0):
        return None  # a physical minimum: the margin below keeps the plan off it (see above)
    drag = limits.drag_coefficient
    hover = hover_feasibility(geometry, bounds[0], bounds[1], drag)
    if not hover.feasible:
        return None
    # room between the min-max split and the box's top, common to every rotor (N)
    room = hover.thrust_max - hover.min_max_thrust - limits.margin
    if not room > 0.0:
        return None
    top = bounds[1] - limits.margin - HOVER_ROOM_SHARE * room
    # Only the max-min LP under ``top``: the min-max split keeps every rotor ``room`` below
    # its own bound less ``margin``, so under ``top`` too: the box holds a hover (no verdict).
    held = hover_max_min_thrust(geometry, bounds[0], top, drag)
    if not np.isfinite(held):  # pragma: no cover - the min-max split lies under top
        return None
    return float(max(0.0, HEADROOM_SHARE_BELOW * (held - float(bounds[0].min()))))


def limits_holding_hover(geometry: AssemblyGeometry, limits: AllocationLimits) -> AllocationLimits:
    """``limits`` with the margin below lowered to :func:`hover_margin_below` where that is lower.

    What :class:`QpAllocator` plans with: its thrust box then holds the level hover of the
    geometry's payload, with room above, whatever the margins were (derived or fixed).
    """
    cap = hover_margin_below(geometry, limits)
    if cap is None or not limits.lower_margin > cap:
        return limits
    return replace(limits, margin_below=cap)


def _same_but_margins(a: AllocationLimits, b: AllocationLimits) -> bool:
    """Whether ``a`` and ``b`` differ at most in their margins, which no model depends on.

    :class:`_AllocationModel` reads the rotor bounds, the weights, the drag and the simple
    boxes of its limits; the thrust box its allocator plans in takes the margins at each use.
    """
    return replace(a, margin=0.0, margin_below=None) == replace(b, margin=0.0, margin_below=None)


def available_qp_solvers() -> list[str]:
    """Names of the installed qpsolvers backends (``qpsolvers.available_solvers``)."""
    import qpsolvers

    return list(qpsolvers.available_solvers)


def _check_solver(name: str) -> None:
    available = available_qp_solvers()
    if name not in available:
        raise AllocationError(
            f"QP solver {name!r} is unknown or not installed; valid: {STRUCTURED!r} (ct-pin's "
            f"compiled solver) or an installed qpsolvers backend: {available}. Install more "
            f"with 'pip install ct-pin[solvers]' or 'pip install qpsolvers[{name}]'."
        )


@register_jitable
def slack_penalty_of(
    d_body: np.ndarray,  # (n, 3) CG to mount vectors, B axes (m)
    weights: np.ndarray,  # (n, 6) each drone's cost weights of [f; tau]
    slack_weight: float,  # AllocationLimits.slack_weight
) -> float:
    """The soft stage's slack weight: ``slack_weight / lambda_min(G)``, ``G = W M^-1 W^T``.

    :meth:`_AllocationModel._slack_penalty`'s arithmetic (plain Python, or inline in the
    compiled feedback, ``ct_pin.sim.estimation``); G by :func:`~ct_pin.model.grasp.grasp_gram`.
    """
    G = np.empty((6, 6))
    grasp_gram(d_body, weights, G)
    return slack_weight / np.linalg.eigvalsh(G)[0]


@dataclass
class _AllocationModel:
    """Everything that depends only on geometry and limits, in the payload frame B.

    Shapes use n drones and ``nv = 6n + 6`` QP variables ``x = [F^B; e^B]``.
    """

    geometry: AssemblyGeometry
    limits: AllocationLimits
    n: int = field(init=False)
    W: FloatArray = field(init=False)  # (6, 6n) grasp matrix in B
    weights: FloatArray = field(init=False)  # (6n,) force/torque weights
    pinv: FloatArray = field(init=False)  # (6n, 6) unit-weight pseudo-inverse
    wpinv: FloatArray = field(init=False)  # (6n, 6) weighted pseudo-inverse
    A3: FloatArray = field(init=False)  # (n, 4, 6) thrusts per unit contact wrench (B axes)
    A_blk: FloatArray = field(init=False)  # (4n, 6n) block diagonal of A3
    C: FloatArray = field(init=False)  # (4n, 3) thrusts per unit "world up in B axes" vector
    T_pinv: FloatArray = field(init=False)  # (4n, 6) A_blk @ pinv
    T_wpinv: FloatArray = field(init=False)  # (4n, 6) A_blk @ wpinv
    slack_penalty: float = field(init=False)  # diagonal of P for e
    shift_pinv: FloatArray = field(init=False)  # (6n, 9) tilted mounts' shift, unit weights
    shift_wpinv: FloatArray = field(init=False)  # (6n, 9) the same, weighted
    box_index: np.ndarray = field(init=False)  # indices of F^B with a constant box bound
    box_bound: FloatArray = field(init=False)  # their (symmetric) bounds
    rotor_min: FloatArray = field(init=False)  # (4n,) each rotor's own thrust_min (N)
    rotor_max: FloatArray = field(init=False)  # (4n,) each rotor's own thrust_max (N)
    # the model as its constructor built it, which for_payload moves (round-off does not add up
    # over a flight's rebuilds)
    _origin: _AllocationModel = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        geometry, limits = self.geometry, self.limits
        n = geometry.n
        self.n = n
        bounds = limits.rotor_bounds(n)
        self.rotor_min, self.rotor_max = bounds[0].ravel(), bounds[1].ravel()
        self.weights = np.tile(
            np.repeat([limits.force_weight, limits.torque_weight], 3).astype(np.float64), n
        )
        self._drones_part()
        self._payload_part()
        self._origin = self

    def for_payload(self, geometry: AssemblyGeometry) -> _AllocationModel:
        """This model for ``geometry``, the same drones with another believed payload.

        Only what depends on the payload's CG (the grasp matrix and what is derived from it)
        is computed again; the drones' rotor maps are shared with this model (never written).
        What on-line estimation's feedback rebuilds at every moved belief.

        The payload's part is the constructed model's moved to the new CG: a CG shift s moves
        every ``d_i`` by ``-s``, so ``W' = T W`` with ``T = [[1, 0], [-hat(s), 1]]``, and every
        map of the object wrench derived from W (the pseudo-inverses, their thrust maps, the
        tilted mounts' shift's wrench columns: W' has W's null space) is the old one times
        ``T^-1`` (:func:`~ct_pin.model.grasp.shifted_pseudo_inverse`). The same arrays as
        recomputing them to round-off (``test_a_model_moved_to_another_payload_equals_one_
        built_for_it``), with no SVD or rank check: about a tenth of the cost.
        """
        origin = self._origin
        s = np.asarray(geometry.p_body_cg, dtype=np.float64) - origin.geometry.p_body_cg
        moved = copy.copy(self)
        moved.geometry = geometry
        moved.W = grasp_matrix(geometry.d_body_cg_mounts)
        moved.pinv = shifted_pseudo_inverse(origin.pinv, s)
        moved.wpinv = shifted_pseudo_inverse(origin.wpinv, s)
        moved.T_pinv = shifted_pseudo_inverse(origin.T_pinv, s)
        moved.T_wpinv = shifted_pseudo_inverse(origin.T_wpinv, s)
        moved.shift_pinv = origin.moved_shift("shift_pinv", s)
        moved.shift_wpinv = origin.moved_shift("shift_wpinv", s)
        moved.slack_penalty = moved._slack_penalty()
        return moved

    def moved_shift(self, name: str, s: FloatArray) -> FloatArray:
        """This model's tilted mounts' shift ``name``, for the CG moved by ``s`` (m, B).

        ``name``: ``shift_pinv`` or ``shift_wpinv``, (6n, 9), columns ``[F_o^B (6) | z_B
        (3)]``: its object wrench columns times ``T^-1``; unchanged (zero) with level mounts.
        """
        shift: FloatArray = getattr(self, name)
        if not shift.any():
            return shift
        return np.hstack([shifted_pseudo_inverse(shift[:, :6], s), shift[:, 6:]])

    def _payload_part(self) -> None:
        """The grasp matrix about the CG and what follows from it (the payload's part)."""
        geometry, limits, n = self.geometry, self.limits, self.n
        self.W = grasp_matrix(geometry.d_body_cg_mounts)
        self.pinv = pseudo_inverse(self.W)
        try:
            self.wpinv = weighted_pseudo_inverse(self.W, self.weights)
        except AllocationError:
            if np.linalg.matrix_rank(self.W) < 6:
                raise  # the geometry: mounts on one line
            raise AllocationError(
                f"torque_weight / force_weight = {limits.torque_weight:g} / "
                f"{limits.force_weight:g} makes the weighted grasp matrix numerically singular "
                "(the mounts themselves are fine); keep the ratio within [1e-8, 1e8]"
            ) from None

        self.T_pinv = self.A_blk @ self.pinv
        self.T_wpinv = self.A_blk @ self.wpinv
        self.shift_pinv = tilted_mount_shift(geometry, self.W, self.pinv, np.ones(6 * n))
        self.shift_wpinv = tilted_mount_shift(geometry, self.W, self.wpinv, self.weights)

        self.slack_penalty = self._slack_penalty()

    def _slack_penalty(self) -> float:
        """The slack's cost weight for the grasp matrix W.

        Normalised by the weakest direction of ``G = W M^-1 W^T`` (G is the same in every
        frame), so ``slack_weight`` means the same for any geometry and weights: with no bound
        active the slack QP would leave ``(I + s G)^-1 F_o``, at most ``||F_o|| / (1 +
        slack_weight)``.
        """
        return float(
            slack_penalty_of(
                np.ascontiguousarray(self.geometry.d_body_cg_mounts),
                self.weights.reshape(self.n, 6), self.limits.slack_weight,
            )
        )  # fmt: skip

    def _drones_part(self) -> None:
        """The drones' rotor maps and the simple boxes: nothing of the payload."""
        geometry, limits, n = self.geometry, self.limits, self.n
        self.A3 = np.zeros((n, 4, 6))
        self.C = np.zeros((4 * n, 3))
        for i, drone in enumerate(geometry.drones):
            B = rotor_wrench_matrix(drone, limits.drag_coefficient)
            if np.linalg.matrix_rank(B) < 4:
                raise AllocationError(
                    f"{drone.name}: its rotor wrench matrix has rank < 4 (rotor layout cannot "
                    "produce independent thrust, roll, pitch and yaw)"
                )
            B_pinv = np.linalg.pinv(B)  # (4, 6)
            R_bs = drone.R_body_sensor
            self.A3[i, :, :3] = B_pinv[:, :3] @ R_bs.T
            self.A3[i, :, 3:] = B_pinv[:, 3:] @ R_bs.T
            # weight support m g [u; c x u] with u = R_BS^T z_B, z_B = R^T e_z
            support = np.vstack([np.eye(3), skew(drone.p_sensor_com)]) @ R_bs.T
            self.C[4 * i : 4 * i + 4] = drone.mass * geometry.gravity * (B_pinv @ support)
        self.A_blk = np.zeros((4 * n, 6 * n))
        for i in range(n):
            self.A_blk[4 * i : 4 * i + 4, 6 * i : 6 * i + 6] = self.A3[i]

        index: list[np.ndarray] = []
        bound: list[np.ndarray] = []
        if limits.torque_max is not None:
            idx = (6 * np.arange(n)[:, None] + np.arange(3, 6)).ravel()
            index.append(idx)
            bound.append(np.full(idx.size, float(limits.torque_max)))
        if limits.lateral_force_max is not None:
            idx = (6 * np.arange(n)[:, None] + np.arange(2)).ravel()
            index.append(idx)
            bound.append(np.full(idx.size, float(limits.lateral_force_max)))
        self.box_index = np.concatenate(index) if index else np.zeros(0, dtype=np.intp)
        self.box_bound = np.concatenate(bound) if bound else np.zeros(0)

    def thrust_map(self) -> FloatArray:
        """``[A_i | C_i]`` per drone, shape (n, 4, 9) (:func:`implied_thrust_map`)."""
        return np.concatenate([self.A3, self.C.reshape(self.n, 4, 3)], axis=2)

    @property
    def nv(self) -> int:
        """Number of QP variables."""
        return 6 * self.n + 6

    def thrust_box(
        self, effectiveness: FloatArray, margin: float, margin_below: float | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Per-rotor thrust bounds (N), each shape (4n,), scaled by rotor effectiveness.

        ``margin`` below each rotor's own ``thrust_max``, ``margin_below`` (None: ``margin``)
        above its own ``thrust_min`` (:meth:`AllocationLimits.rotor_bounds`).
        """
        eff = effectiveness.ravel()
        below = margin if margin_below is None else margin_below
        lo = eff * (self.rotor_min + below)
        hi = eff * (self.rotor_max - margin)
        return lo, hi

    def p_diag(self) -> FloatArray:
        """Diagonal of the QP cost matrix P, shape (nv,)."""
        return np.concatenate([self.weights, np.full(6, self.slack_penalty)])

    def problem(
        self,
        wrench_body: FloatArray,
        up_body: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        with_slack: bool = True,
    ) -> qpsolvers.Problem:
        """Build the QP for one step as a dense :class:`qpsolvers.Problem`.

        With the slack: variables ``[F^B; e]``, ``W_B F + e = F_o^B``; without it: variables
        ``F^B``, ``W_B F = F_o^B`` (infeasible when the bounds cannot meet the demand). With
        tilted mounts the cost is the weighted distance from the shift
        (:meth:`shift`): ``1/2 (F - s)^T P (F - s)``.
        """
        import qpsolvers

        n6 = 6 * self.n
        nv = n6 + 6 if with_slack else n6
        offset = self.C @ up_body
        P = np.diag(self.p_diag()[:nv])
        q = np.zeros(nv)
        q[:n6] = -self.weights * self.shift(wrench_body, up_body)
        G_thr = np.zeros((4 * self.n, nv))
        G_thr[:, :n6] = self.A_blk
        G = np.vstack([G_thr, -G_thr])
        h = np.concatenate([hi - offset, offset - lo])
        A = np.hstack([self.W, np.eye(6)]) if with_slack else self.W.copy()
        if not self.box_index.size:
            return qpsolvers.Problem(P, q, G, h, A, wrench_body.copy())
        lb = np.full(nv, -np.inf)
        ub = np.full(nv, np.inf)
        lb[self.box_index] = -self.box_bound
        ub[self.box_index] = self.box_bound
        return qpsolvers.Problem(P, q, G, h, A, wrench_body.copy(), lb, ub)

    def shift(self, wrench_body: FloatArray, up_body: FloatArray) -> FloatArray:
        """The tilted mounts' shift of the weighted allocation (6n,), zero for level mounts.

        ``shift_wpinv [F_o^B; z_B]`` (:func:`tilted_mount_shift`): in the null space of W, so
        the QP in ``F - shift`` has the same equality and, with no bound active, the
        solution ``wpinv F_o^B + shift``.
        """
        return np.asarray(self.shift_wpinv @ np.concatenate([wrench_body, up_body]))

    def constraint_matrix(self, with_slack: bool) -> spa.csc_matrix:
        """OSQP's constant ``A``: rows ``[equality (6); thrusts (4n); boxes]``."""
        import scipy.sparse as spa

        n6 = 6 * self.n
        nv = n6 + 6 if with_slack else n6
        nb = self.box_index.size
        A = np.zeros((6 + 4 * self.n + nb, nv))
        A[:6, :n6] = self.W
        if with_slack:
            A[:6, n6:] = np.eye(6)
        A[6 : 6 + 4 * self.n, :n6] = self.A_blk
        A[6 + 4 * self.n + np.arange(nb), self.box_index] = 1.0
        return spa.csc_matrix(A)


def implied_thrust_map(geometry: AssemblyGeometry, limits: AllocationLimits) -> FloatArray:
    """``[A_i | C_i]`` per drone, shape (n, 4, 9): rotor thrusts implied by a contact wrench.

    Drone i's static rotor thrusts are ``t_i = A_i F_i^B + C_i z_B`` (N) for its contact wrench
    ``F_i^B`` (payload axes, at its mount) and world up in payload axes ``z_B = R^T e_z``
    (section 3 of ``docs/allocation.md``); the same map every built-in allocator uses.
    """
    return _AllocationModel(geometry, limits).thrust_map()


#: A mount counts as tilted when its thrust axis leaves the payload's z by more than this
#: (the x and y components of ``R_BS e_z``); below it the drone is allocated as level.
TILT_TOL = 1e-12


def tilt_frames(geometry: AssemblyGeometry) -> FloatArray:
    """Each drone's mount tilt frame M (rotation B <- M), shape (n, 3, 3).

    The smallest rotation taking the payload's ``e_z`` to the drone's thrust axis ``a = R_BS
    e_z`` (no twist about it): :func:`ct_pin.control.drone.tilt_frame`, the frame the drone's
    controller reads its demands in. Identity for level and only yawed mounts.
    """
    from ct_pin.control.drone import tilt_frame

    out = np.zeros((geometry.n, 3, 3))
    for i, drone in enumerate(geometry.drones):
        a = drone.R_body_sensor[:, 2]
        if abs(a[0]) <= TILT_TOL and abs(a[1]) <= TILT_TOL:
            out[i] = np.eye(3)
        else:
            tilt_frame(float(a[0]), float(a[1]), float(a[2]), out[i])
    return out


def tilted_mount_shift(
    geometry: AssemblyGeometry, W: FloatArray, K: FloatArray, weights: FloatArray
) -> FloatArray:
    """The shift that makes an allocation ``F = K F_o^B`` feasible for tilted mounts, (6n, 9).

    A drone thrusts only along its own axis ``a_i`` (payload axes); its controller turns the
    components of its rotor force demand ``r_i = f_i + m_i g z_B`` (contact force plus its own
    weight, ``z_B = R^T e_z``) across its mount tilt frame M_i (:func:`tilt_frames`) into a
    tilt of the shared attitude. The plan asks of each tilted drone the tilt request a level
    drone would get from the same allocation, ``P (R_M^T r_i) = P r_i^level`` (P: the x and y
    rows), with ``r_i^level = K_i F_o^B + m_i g z_B``: at hover the request is ~0 and the
    rotor force lies along ``a_i``, as the rotors can make it. The shifted allocation
    ``F = K F_o^B + shift [F_o^B; z_B]`` keeps ``W F = F_o^B`` exactly (the shift lies in the
    null space of W) and meets those 2 equalities per tilted drone in least squares (exactly
    when they are compatible, e.g. mounts canted symmetrically), with the least weighted norm
    ``shift^T diag(weights) shift``. All mounts level: zero, and every allocation is as before.

    Args:
        geometry: the assembly.
        W: the grasp matrix in B (6, 6n).
        K: the allocator's (weighted) pseudo-inverse (6n, 6).
        weights: the cost weights of F's components (6n,).
    """
    n = geometry.n
    Rm = tilt_frames(geometry)
    tilted = [i for i in range(n) if not np.array_equal(Rm[i], np.eye(3))]
    shift = np.zeros((6 * n, 9))
    if not tilted:
        return shift
    # E F = the tilt requests of the tilted drones (M's x, y rows of each force), G = E - P
    E = np.zeros((2 * len(tilted), 6 * n))
    G = np.zeros_like(E)
    for j, i in enumerate(tilted):
        E[2 * j : 2 * j + 2, 6 * i : 6 * i + 3] = Rm[i].T[:2]
        G[2 * j : 2 * j + 2, 6 * i : 6 * i + 3] = Rm[i].T[:2] - np.eye(3)[:2]
    # r^level = K F_o^B + [m_i g z_B; 0] per drone, as a map of [F_o^B; z_B]
    r_level = np.zeros((6 * n, 9))
    r_level[:, :6] = K
    for i, drone in enumerate(geometry.drones):
        r_level[6 * i : 6 * i + 3, 6:] = drone.mass * geometry.gravity * np.eye(3)
    # F = K F_o + Z y with Z an H-orthonormal basis of null(W): E Z y = -G r^level
    h_isqrt = 1.0 / np.sqrt(weights)
    _, sv, vt = np.linalg.svd(W * h_isqrt)
    rank = int(np.sum(sv > 1e-12 * sv[0]))
    Z = h_isqrt[:, None] * vt[rank:].T
    y = np.linalg.pinv(E @ Z, rcond=1e-9) @ (-G @ r_level)
    return np.asarray(Z @ y, dtype=np.float64)


def _to_body(R_world_body: FloatArray, wrench_world: FloatArray) -> FloatArray:
    """``blockdiag(R, R)^T @ wrench``, shape (6,)."""
    return (np.reshape(wrench_world, (2, 3)) @ R_world_body).ravel()


def build_allocation_qp(
    geometry: AssemblyGeometry,
    limits: AllocationLimits,
    R_world_body: FloatArray,
    wrench_world_at_cg: FloatArray,
    effectiveness: FloatArray | None = None,
    with_slack: bool = True,
) -> qpsolvers.Problem:
    """Build the lifted allocation QP for one step, fresh (for inspection and any solver).

    Variables ``x = [F^B (6n); e (6)]``: the contact wrenches ``F_i^B = [f; tau]`` at each mount
    and the unallocated wrench ``e`` about the CG, all in payload axes B (N, N m). The problem::

        minimise    1/2 x^T P x,   P = diag(w_f, w_f, w_f, w_t, w_t, w_t, ..., s, ..., s)
        subject to  W_B F + e = F_o^B                              (A x = b)
                    lo - C z_B <= A_blk F <= hi - C z_B            (G x <= h, both sides)
                    |tau_ij| <= torque_max, |f_ix|, |f_iy| <= lateral_force_max   (lb, ub)

    with ``z_B = R^T e_z``, ``lo, hi = effectiveness * (thrust_min + margin_below, thrust_max -
    margin)`` (each rotor's own drone's bounds, :meth:`AllocationLimits.rotor_bounds`) and
    ``s`` the normalised slack penalty (``docs/allocation.md``).

    Args:
        geometry: the assembly.
        limits: bounds and weights (``limits.solver`` is not used here).
        R_world_body: payload attitude, rotation W <- B, shape (3, 3).
        wrench_world_at_cg: desired object wrench ``F_o^d`` about the CG, world axes (N, N m),
            shape (6,).
        effectiveness: rotor effectiveness in [0, 1], shape (n, 4); None means all healthy.
        with_slack: False drops ``e`` and makes ``W_B F = F_o^B`` a hard equality (the
            problem :class:`QpAllocator` solves first; infeasible when the demand is not
            reachable).

    Returns:
        The problem; ``solution.x[:6n]`` rotated by ``blockdiag(R, R)`` gives ``F^d`` in world
        axes.

    """
    model = _AllocationModel(geometry, limits)
    eff = np.ones((model.n, 4)) if effectiveness is None else _check_health(effectiveness, model.n)
    R = np.asarray(R_world_body, dtype=np.float64)
    lo, hi = model.thrust_box(eff, limits.margin, limits.lower_margin)
    wrench_body = _to_body(R, np.asarray(wrench_world_at_cg, dtype=np.float64))
    return model.problem(wrench_body, R[2].copy(), lo, hi, with_slack)


def _check_health(effectiveness: FloatArray, n: int) -> FloatArray:
    eff = np.array(effectiveness, dtype=np.float64)
    if eff.shape != (n, 4) or not np.all(np.isfinite(eff)) or eff.min() < 0 or eff.max() > 1:
        raise AllocationError(
            f"rotor effectiveness must be an ({n}, 4) array of numbers in [0, 1], got {eff!r}"
        )
    return eff


class Allocator(abc.ABC):
    """Base class: maps ``(R_world_body, F_o^d)`` to per-drone contact wrenches.

    Args:
        geometry: the assembly (mount points, drones' rotor layouts and masses).
        limits: bounds, weights and solver.

    Raises:
        AllocationError: if the grasp matrix lacks rank 6 or a drone's rotor layout is singular.

    """

    name: ClassVar[str]

    def __init__(
        self,
        geometry: AssemblyGeometry,
        limits: AllocationLimits,
        *,
        _model: _AllocationModel | None = None,
    ) -> None:
        self.geometry = geometry
        self.limits = limits
        # _model: one already built for this geometry and these limits (a QP's rebuild)
        self._model = _AllocationModel(geometry, limits) if _model is None else _model
        self._effectiveness = np.ones((geometry.n, 4))

    def implied_thrust_map(self) -> FloatArray:
        """This allocator's ``[A_i | C_i]`` per drone, (n, 4, 9) (:func:`implied_thrust_map`)."""
        return self._model.thrust_map()

    @property
    def effectiveness(self) -> FloatArray:
        """Rotor effectiveness known to the allocator, shape (n, 4), copy."""
        return self._effectiveness.copy()

    def set_drone_health(self, effectiveness: FloatArray) -> None:
        """Tell the allocator how much thrust each rotor can still produce.

        Rotor k of drone i can produce thrusts in ``effectiveness[i, k] * [thrust_min,
        thrust_max]`` (drone i's own bounds; a rotor at 0 produces nothing); reported thrusts
        are produced thrusts.

        Args:
            effectiveness: values in [0, 1] (1 = healthy), shape (n, 4).

        Raises:
            AllocationError: on a wrong shape or a value outside [0, 1].

        """
        self._effectiveness = _check_health(effectiveness, self.geometry.n)
        self._health_changed()

    def _health_changed(self) -> None:  # noqa: B027 - optional hook
        """Update whatever depends on the rotor effectiveness (subclass hook)."""

    @abc.abstractmethod
    def allocate(
        self, R_world_body: FloatArray, wrench_world_at_cg: FloatArray
    ) -> AllocationResult:
        """Allocate the desired object wrench to the drones.

        Args:
            R_world_body: payload attitude, rotation W <- B, shape (3, 3).
            wrench_world_at_cg: desired object wrench ``F_o^d = [f; tau]`` about the CG, world
                axes (N, N m), shape (6,).

        Returns:
            The contact wrenches and diagnostics.

        """


class _PinvBase(Allocator):
    """Precomputed (weighted) pseudo-inverse in B: one matrix-vector product per call.

    ``[F^B; t] = M [F_o^B; z_B]`` with the constant ``M = [[K, 0], [A_blk K, C]]`` (K the
    pseudo-inverse) and ``[F_o^B; z_B]`` one 3x3 product ``[f; tau; e_z] R``.
    """

    _use_weights: ClassVar[bool]

    def __init__(self, geometry: AssemblyGeometry, limits: AllocationLimits) -> None:
        super().__init__(geometry, limits)
        m = self._model
        n = m.n
        K = m.wpinv if self._use_weights else m.pinv
        T = m.T_wpinv if self._use_weights else m.T_pinv
        shift = m.shift_wpinv if self._use_weights else m.shift_pinv
        C = m.C
        if shift.any():  # tilted mounts (tilted_mount_shift); level mounts keep K as it is
            K = K + shift[:, :6]
            T = m.A_blk @ K
            C = C + m.A_blk @ shift[:, 6:]
        # rows: F^B (6n), t (4n), -t (4n)
        self._M = np.zeros((14 * n, 9))
        self._M[: 6 * n, :6] = K
        self._M[: 6 * n, 6:] = shift[:, 6:]
        self._M[6 * n : 10 * n, :6] = T
        self._M[6 * n : 10 * n, 6:] = C
        self._M[10 * n :] = -self._M[6 * n : 10 * n]
        #: the body-frame (weighted) pseudo-inverse (6n, 6) that :func:`pinv_allocate` applies
        #: (with tilted mounts, shifted: :func:`tilted_mount_shift`)
        self.K_body: FloatArray = np.ascontiguousarray(K)
        #: the allocation's part per unit world-up vector ``z_B = R^T e_z`` (6n, 3): zero
        #: unless a mount is tilted (:func:`pinv_up_allocate` adds it)
        self.K_up_body: FloatArray = np.ascontiguousarray(shift[:, 6:])
        self._buf = np.zeros((3, 3))
        self._buf[2, 2] = 1.0
        self._box_index = m.box_index
        self._box_bound = m.box_bound * (1.0 + 1e-9) + 1e-12
        self._tilted = bool(shift.any())
        self._health_changed()

    def _health_changed(self) -> None:
        lo, hi = self._model.thrust_box(self._effectiveness, 0.0)
        tol = 1e-9 * max(1.0, self.limits.largest_thrust_max)
        # [t; -t] >= _at: at or beyond a bound; > _beyond: violated
        self._at = np.concatenate([hi - tol, -lo - tol])
        self._beyond = np.concatenate([hi + tol, -lo + tol])

    def allocate(
        self, R_world_body: FloatArray, wrench_world_at_cg: FloatArray
    ) -> AllocationResult:
        """See :meth:`Allocator.allocate`. Non-finite inputs propagate to the outputs.

        ``unallocated_world`` is zero: ``W W^+ = I`` holds by construction (rank 6 checked at
        construction), so ``W F^d = F_o^d`` to round-off.
        """
        t0 = time.perf_counter()
        R = np.ascontiguousarray(R_world_body, dtype=np.float64)
        n = self._model.n
        wrenches_world = np.empty((n, 6))
        pinv_allocate(R, np.ascontiguousarray(wrench_world_at_cg, dtype=np.float64), self.K_body,
                      wrenches_world)  # fmt: skip
        if self._tilted:
            pinv_up_allocate(R, self.K_up_body, wrenches_world)
        # the implied rotor thrusts (diagnostics): [t; -t] = M[6n:] [F_o^B; z_B]
        buf = self._buf
        buf[:2] = np.reshape(wrench_world_at_cg, (2, 3))
        y = self._M @ (buf @ R).ravel()
        thrusts = y[6 * n : 10 * n]
        at = y[6 * n :] >= self._at
        active = at[: 4 * n].view(np.int8) - at[4 * n :].view(np.int8)
        violated = bool((y[6 * n :] > self._beyond).any())
        if self._box_index.size and not violated:
            violated = bool((np.abs(y[self._box_index]) > self._box_bound).any())
        return AllocationResult(
            wrenches_world=wrenches_world,
            unallocated_world=np.zeros(6),
            rotor_thrusts=thrusts.reshape(n, 4),
            active_bounds=active.reshape(n, 4),
            status="saturated" if violated else "ok",
            feasible=not violated,
            solve_time_s=time.perf_counter() - t0,
            detail="implied thrusts or contact bounds violated" if violated else "",
        )


class PinvAllocator(_PinvBase):
    """The paper's pseudo-inverse allocation ``F^d = W^T (W W^T)^-1 F_o^d`` (eq. 21-22).

    Bounds are not enforced; they only set ``status``, ``feasible`` and ``active_bounds``.
    """

    name = "pinv"
    _use_weights = False


class WeightedPinvAllocator(_PinvBase):
    """Weighted minimum-norm allocation ``argmin F^T M F s.t. W F = F_o^d``.

    ``M = diag(force_weight x3, torque_weight x3, ...)``; a large torque weight moves the CG
    moment from contact torques into force differences across the payload. Bounds are not
    enforced.
    """

    name = "weighted_pinv"
    _use_weights = True


class _PersistentOsqp:
    """One OSQP solver set up once (constant P and A); each solve updates only l and u."""

    def __init__(
        self,
        P_diag: FloatArray,
        A: spa.csc_matrix,
        lower: FloatArray,
        upper: FloatArray,
        settings: dict[str, Any],
    ) -> None:
        import osqp
        import scipy.sparse as spa

        self._solver = osqp.OSQP()
        self._solver.setup(
            P=spa.diags(P_diag, format="csc"),
            q=np.zeros(P_diag.size),
            A=A,
            l=lower,
            u=upper,
            **settings,
        )
        self._rejected = (
            int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE),
            int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE),
            int(osqp.SolverStatus.OSQP_DUAL_INFEASIBLE),
            int(osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE),
            int(osqp.SolverStatus.OSQP_NON_CVX),
            int(osqp.SolverStatus.OSQP_UNSOLVED),
        )
        self._n_rows = A.shape[0]

    def solve(self, lower: FloatArray, upper: FloatArray) -> tuple[FloatArray | None, str]:
        """Return ``(x, status)``.

        x is None when OSQP found the problem infeasible; after an iteration or time limit it
        is the last iterate, which the caller accepts only if it passes its own checks.
        """
        self._solver.update(l=lower, u=upper)
        res = self._solver.solve(raise_error=False)
        if int(res.info.status_val) in self._rejected:
            return None, f"osqp: {res.info.status}"
        return np.array(res.x, dtype=np.float64), f"osqp: {res.info.status}"

    def restart_from(self, x: FloatArray) -> None:
        """Warm-start the next solve at x with zero duals (after a failed solve)."""
        self._solver.warm_start(x=x, y=np.zeros(self._n_rows))


class _DirectDaqp:
    """daqp called directly on arrays prepared once (qpsolvers would rebuild them each call).

    Same interface as :class:`_PersistentOsqp`: constant H and A, only the bounds change; the
    previous solution warm-starts the active set. Rows ``[equality (6); the rest]``.
    """

    def __init__(self, P_diag: FloatArray, A: spa.csc_matrix) -> None:
        import daqp

        self._daqp = daqp
        self._H = np.ascontiguousarray(np.diag(P_diag))  # daqp wants contiguous arrays
        self._f = np.zeros(P_diag.size)
        self._A = np.ascontiguousarray(A.toarray())
        self._sense = np.zeros(self._A.shape[0], dtype=np.int32)
        self._sense[:6] = 5  # equality rows
        self._x: FloatArray | None = None

    def solve(self, lower: FloatArray, upper: FloatArray) -> tuple[FloatArray | None, str]:
        """Return ``(x, status)``; x None unless daqp reports an optimum."""
        kwargs = {} if self._x is None else {"primal_start": self._x}
        x, _, flag, _ = self._daqp.solve(
            self._H, self._f, self._A, np.ascontiguousarray(upper), np.ascontiguousarray(lower),
            self._sense.copy(), **kwargs,
        )  # fmt: skip
        if flag < 1:
            self._x = None
            return None, f"daqp: exit flag {flag}"
        self._x = np.asarray(x, dtype=np.float64)
        return self._x, "daqp: optimal"

    def restart_from(self, x: FloatArray) -> None:
        """Warm-start the next solve at x."""
        self._x = np.array(x, dtype=np.float64)


class QpAllocator(Allocator):
    """Constrained allocation: thrust, contact torque and lateral force bounds.

    Each call solves, in the payload frame B, first the QP with the hard equality
    ``W_B F = F_o^B`` (``build_allocation_qp(..., with_slack=False)``): while it is feasible
    its solution is exact, and equals the weighted pseudo-inverse when no bound is active.
    Only when it is infeasible (or its solver fails) the lifted QP with the wrench-error slack
    ``e`` (:func:`build_allocation_qp`) gives the closest reachable wrench (status
    ``best_effort``). Why two stages: the slack alone biases every feasible solution by
    ``(I + s G_active)^-1 F_o``, up to 1e-3 of ``F_o`` when bounds are active (see
    ``docs/allocation.md``).

    For ``limits.solver == "structured"`` the whole call (both stages, the checks, the
    fallback, the world-axes outputs) is one compiled call of
    :func:`ct_pin.control.qp_structured.allocate_world`: a dual active-set solver that uses the QP's
    structure (O(n) per active-set change, warm-started from the previous call's active sets;
    same solution as daqp to round-off). For ``"osqp"`` both problems live in persistent
    OSQP solvers set up here (constant P and A; each call updates l and u only and
    warm-starts); for ``"daqp"`` the arrays are prepared once and daqp is called directly,
    warm-started. Any other installed qpsolvers backend solves freshly built problems each
    call. ``allocate`` never raises on numerical trouble: it returns
    ``status="solver_failed"`` with the weighted pseudo-inverse.

    Raises:
        AllocationError: unknown or uninstalled solver (``structured`` without numba);
            ``torque_max == 0`` with all mounts on one line (the force-only grasp has rank
            < 6); see also :class:`Allocator`.

    """

    name = "qp"

    def __init__(
        self,
        geometry: AssemblyGeometry,
        limits: AllocationLimits,
        *,
        hover_capped: bool = False,
        _model: _AllocationModel | None = None,
    ) -> None:
        if limits.solver not in ("osqp", "daqp", STRUCTURED):
            _check_solver(limits.solver)
        self._kernel: KernelData | None = None
        #: what the QP plans with: ``limits`` with its margin below capped so that the box
        #: holds the level hover (:func:`limits_holding_hover`; the run loop reads this);
        #: ``hover_capped``: they already are (two LPs fewer)
        if not hover_capped:
            limits = limits_holding_hover(geometry, limits)
        super().__init__(geometry, limits, _model=_model)
        m = self._model
        self._tilted = bool(m.shift_wpinv.any())
        if limits.torque_max == 0.0:
            force_grasp = m.W.reshape(6, m.n, 6)[:, :, :3].reshape(6, 3 * m.n)
            rank = int(np.linalg.matrix_rank(force_grasp))
            if rank < 6:
                raise AllocationError(
                    f"torque_max = 0 leaves only contact forces, and their grasp matrix has rank "
                    f"{rank} < 6 (are all mounts on one line?): some object torques could never "
                    "be produced"
                )
        n4 = 4 * m.n
        self._rows_thr = slice(6, 6 + n4)
        self._l = np.concatenate([np.zeros(6 + n4), -m.box_bound])
        self._u = np.concatenate([np.zeros(6 + n4), m.box_bound])
        self._bound_tol = BOUND_TOL * limits.thrust_range
        self._hard: _PersistentOsqp | _DirectDaqp | None = None
        self._soft: list[_PersistentOsqp | _DirectDaqp] = []
        if limits.solver == STRUCTURED:
            from ct_pin.control import qp_structured as qp_kernel

            if not qp_kernel.AVAILABLE:  # pragma: no cover - numba is a dependency
                raise AllocationError(
                    f"QP solver {STRUCTURED!r} needs numba, which is not installed"
                )
            self._kernel = qp_kernel.make_kernel_data(
                m.A3,
                m.C,
                geometry.d_body_cg_mounts,
                m.weights,
                m.box_index,
                m.box_bound,
                m.slack_penalty,
                self._bound_tol,
                WRENCH_TOL,
                m.shift_wpinv if self._tilted else None,
            )
            self._kernel_info = np.zeros(4, dtype=np.int64)
            self._kernel_call = qp_kernel.allocate_world
            self._kernel_detail = qp_kernel.stage_detail
            self._kernel_non_finite = qp_kernel.STATUS_NON_FINITE
        self._health_changed()
        if limits.solver == "daqp":
            _check_solver("daqp")
            p_diag = m.p_diag()
            self._hard = _DirectDaqp(p_diag[: 6 * m.n], m.constraint_matrix(False))
            self._soft = [_DirectDaqp(p_diag, m.constraint_matrix(True))]
        elif limits.solver == "osqp":
            self._update_bounds(np.zeros(6), np.array([0.0, 0.0, 1.0]))
            p_diag = m.p_diag()
            self._hard = _PersistentOsqp(
                p_diag[: 6 * m.n], m.constraint_matrix(False), self._l, self._u, _OSQP_SETTINGS
            )
            self._soft = [
                _PersistentOsqp(p_diag, m.constraint_matrix(True), self._l, self._u, settings)
                for settings in _OSQP_SLACK_SETTINGS
            ]

    def _health_changed(self) -> None:
        # the rotor bounds: the drones' part of the model, the same before a pending belief
        # settles (no need to settle it)
        self._lo, self._hi = self._model_now.thrust_box(
            self._effectiveness, self.limits.margin, self.limits.lower_margin
        )
        if self._kernel is not None:
            self._kernel.set_thrust_box(self._lo, self._hi)

    # A belief fed back to the compiled solver rewrites its arrays at once, and the geometry
    # and the model only when first asked for (:meth:`_settle`): a run's step never asks, so
    # the feedback pays for neither (about 0.1 ms of numpy a rebuild, docs/estimation.md
    # section 6). ``_pending``: the believed geometry, or its payload's (mass, CG), not yet
    # settled.
    _pending: AssemblyGeometry | tuple[float, FloatArray] | None = None

    @property
    def geometry(self) -> AssemblyGeometry:
        """The assembly with the payload the allocator plans for (the believed one)."""
        if self._pending is not None:
            self._settle()
        return self._geometry

    @geometry.setter
    def geometry(self, geometry: AssemblyGeometry) -> None:
        self._geometry, self._pending = geometry, None

    @property
    def _model(self) -> _AllocationModel:
        if self._pending is not None:
            self._settle()
        return self._model_now

    @_model.setter
    def _model(self, model: _AllocationModel) -> None:
        self._model_now = model

    def _settle(self) -> None:
        """Take the pending belief's geometry and its model.

        The model is :meth:`_AllocationModel.for_payload`'s, as :meth:`set_believed_payload`
        would have built it.
        """
        pending, self._pending = self._pending, None
        if isinstance(pending, tuple):
            pending = self._geometry.with_payload(*pending)
        assert pending is not None
        self._geometry, self._model_now = pending, self._model_now.for_payload(pending)

    def payload_arrays_written(self, payload_mass: float, p_body_cg: FloatArray) -> None:
        """The compiled feedback has rewritten the solver's payload arrays for this belief.

        What :meth:`set_believed_payload` (without limits) does, when a compiled caller has
        already written the arrays :meth:`~ct_pin.control.qp_structured.KernelData.set_payload`
        writes (``ct_pin.sim.estimation``): the geometry and the model follow on first use.

        Args:
            payload_mass: the believed payload mass (kg).
            p_body_cg: its CG in B (m), (3,).
        """
        self._pending = (float(payload_mass), np.array(p_body_cg, dtype=np.float64))

    def set_believed_payload(
        self,
        geometry: AssemblyGeometry,
        limits: AllocationLimits | None = None,
        *,
        arrays_written: bool = False,
    ) -> None:
        """Plan from now on for the believed payload ``geometry`` (on-line estimation's feedback).

        Rebuilds everything the constructor derives from the payload (the grasp matrix about
        the believed CG, the QP's model and, with ``limits``, the margin capped to hold the
        believed hover) by the constructor itself; without ``limits``, only the model's
        payload part (:meth:`_AllocationModel.for_payload`) and, for the compiled solver,
        its payload's arrays (:meth:`~ct_pin.control.qp_structured.KernelData.set_payload`).
        It keeps the rotor health. The compiled solver's arrays are overwritten in place, so
        a run loop that holds them (``step_qp``) sees the new model; its warm start is
        dropped (the old working sets' factors belong to the old grasp matrix), so the next
        call solves from scratch.

        Args:
            geometry: the same assembly with the believed payload mass and CG.
            limits: the limits for it, before the hover cap (as given to the constructor);
                None keeps the limits it plans with and the drones' part of its model (no
                LP, no rotor maps: well under 0.1 ms with the compiled solver, its model built
                only when asked for, instead of some milliseconds).
            arrays_written: the compiled solver's payload arrays already hold ``geometry``'s
                (the compiled feedback wrote them, ``ct_pin.sim.estimation``): only the rest
                follows, as after :meth:`payload_arrays_written`.

        Raises:
            AllocationError: as the constructor.

        """
        if (
            limits is not None
            and self._kernel is not None
            and _same_but_margins(limits, self.limits)
        ):
            # only the margins move: the payload's arrays as below, then the limits capped
            # for the belief and the thrust box they leave (nothing else depends on them)
            capped = limits_holding_hover(geometry, limits)
            self.set_believed_payload(geometry, arrays_written=arrays_written)
            self.limits = capped
            self._health_changed()
            return
        if limits is None:  # the same limits: the drones' part of the model is kept too
            if self._kernel is not None and arrays_written:
                self._pending = geometry
                return
            if self._kernel is not None:
                # the compiled solver: its payload's arrays rewritten in place, nothing else
                # (what the constructor derives beyond the model follows the limits, or is
                # the same for any CG: a CG shift keeps the force grasp's rank and the tilt);
                # the model itself follows when first asked for (a QP step never asks)
                # the moves are taken from its origin; the weights are the drones' (a pending
                # belief need not settle)
                model = self._model_now
                d_body = np.ascontiguousarray(geometry.d_body_cg_mounts)
                s = (
                    np.asarray(geometry.p_body_cg, dtype=np.float64)
                    - model._origin.geometry.p_body_cg
                )
                self._kernel.set_payload(
                    d_body,
                    slack_penalty_of(d_body, model.weights.reshape(model.n, 6),
                                     self.limits.slack_weight),
                    model._origin.moved_shift("shift_wpinv", s) if self._tilted else None,
                )  # fmt: skip
                self._pending = geometry
                return
            model = self._model.for_payload(geometry)
            fresh = QpAllocator(geometry, self.limits, hover_capped=True, _model=model)
        elif _same_but_margins(limits, self.limits):  # the drones' part of the model is kept
            fresh = QpAllocator(geometry, limits, _model=self._model.for_payload(geometry))
        else:
            fresh = QpAllocator(geometry, limits)
        fresh._effectiveness = self._effectiveness
        kernel = self._kernel
        if kernel is not None and fresh._kernel is not None:
            for old, new in zip(kernel.model, fresh._kernel.model, strict=True):
                old[...] = new
            kernel.reset_warm_start()
            fresh._kernel = kernel
        self.__dict__.update(fresh.__dict__)
        self._health_changed()

    def _update_bounds(
        self, wrench_body: FloatArray, up_body: FloatArray, shift: FloatArray | None = None
    ) -> None:
        """The persistent solvers' bounds for ``x = F - shift`` (tilted mounts; else F)."""
        m = self._model
        offset = m.C @ up_body
        self._l[:6] = wrench_body
        self._u[:6] = wrench_body
        if shift is not None:
            offset = offset + m.A_blk @ shift
            rows_box = slice(6 + 4 * m.n, None)
            self._l[rows_box] = -m.box_bound - shift[m.box_index]
            self._u[rows_box] = m.box_bound - shift[m.box_index]
        self._l[self._rows_thr] = self._lo - offset
        self._u[self._rows_thr] = self._hi - offset

    def _solve(
        self,
        wrench_body: FloatArray,
        up_body: FloatArray,
        with_slack: bool,
        persistent: _PersistentOsqp | _DirectDaqp | None,
    ) -> tuple[FloatArray | None, str]:
        """Solve one of the two QPs; return ``(x, solver_status)``, x None on failure.

        ``persistent`` is the prepared OSQP or daqp solver to use, or None for a fresh
        qpsolvers problem.
        """
        try:
            if persistent is not None:
                return persistent.solve(self._l, self._u)
            import qpsolvers

            problem = self._model.problem(wrench_body, up_body, self._lo, self._hi, with_slack)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(problem, solver=self.limits.solver)
            if not solution.found or solution.x is None:
                return None, f"{self.limits.solver}: no solution"
            return np.asarray(solution.x, dtype=np.float64), f"{self.limits.solver}: solved"
        except Exception as exc:  # never raise on numerical trouble
            return None, f"{self.limits.solver}: {type(exc).__name__}: {exc}"

    def _thrusts(self, F_body: FloatArray, up_body: FloatArray) -> FloatArray:
        m = self._model
        return np.einsum("kij,kj->ki", m.A3, F_body.reshape(m.n, 6)).ravel() + m.C @ up_body

    def _clip_box(self, F_body: FloatArray) -> FloatArray:
        """Clip the simple (torque, lateral force) bounds; solvers meet them to a tolerance."""
        box = self._model.box_index
        if box.size:
            bound = self._model.box_bound
            F_body[box] = np.clip(F_body[box], -bound, bound)
        return F_body

    def _within_bounds(self, thrusts: FloatArray) -> bool:
        tol = self._bound_tol
        return not (np.any(thrusts < self._lo - tol) or np.any(thrusts > self._hi + tol))

    def allocate(
        self, R_world_body: FloatArray, wrench_world_at_cg: FloatArray
    ) -> AllocationResult:
        """See :meth:`Allocator.allocate`.

        Status ``ok``: the hard-equality QP was solved (``||F_o^d - W F|| <= WRENCH_TOL
        max(1, ||F_o^d||)``, thrusts within ``BOUND_TOL``). ``best_effort``: it was not, and the
        slack QP's closest wrench leaves more than that unallocated. ``solver_failed``: neither
        gave a finite solution within the bounds (or the input was not finite).
        """
        t0 = time.perf_counter()
        if self._kernel is not None:
            return self._allocate_structured(R_world_body, wrench_world_at_cg, t0)
        m = self._model
        n6 = 6 * m.n
        R = np.asarray(R_world_body, dtype=np.float64)
        wrench_world = np.asarray(wrench_world_at_cg, dtype=np.float64)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(wrench_world))):
            return self._failure(R, np.zeros(6), np.array([0.0, 0.0, 1.0]), t0, "non-finite input")
        wrench_body = _to_body(R, wrench_world)
        up_body = R[2].copy()
        # tilted mounts: the persistent solvers solve for F - shift (the fresh qpsolvers
        # problem for F itself, with the shift in its cost)
        shift = m.shift(wrench_body, up_body) if self._tilted else None
        self._update_bounds(wrench_body, up_body, shift)
        tol = WRENCH_TOL * max(1.0, float(np.linalg.norm(wrench_body)))

        x, detail = self._solve(wrench_body, up_body, with_slack=False, persistent=self._hard)
        if x is not None and x.shape == (n6,) and np.all(np.isfinite(x)):
            if shift is not None and self._hard is not None:
                x = x + shift
            x = self._clip_box(x)
            thrusts = self._thrusts(x, up_body)
            residual = wrench_body - m.W @ x
            if self._within_bounds(thrusts) and np.linalg.norm(residual) <= tol:
                return self._result(R, x, residual, thrusts, "ok", t0, detail)
        details = [f"hard equality: {detail}"]

        # persistent OSQP: unscaled first (better on these saturated problems), then Ruiz-scaled
        candidates: list[_PersistentOsqp | _DirectDaqp | None] = [*self._soft] or [None]
        for soft in candidates:
            x, detail = self._solve(wrench_body, up_body, with_slack=True, persistent=soft)
            details.append(f"with slack: {detail}")
            if x is None or x.shape != (n6 + 6,) or not np.all(np.isfinite(x)):
                continue
            F_body = x[:n6] + shift if shift is not None and soft is not None else x[:n6]
            F_body = self._clip_box(F_body)
            thrusts = self._thrusts(F_body, up_body)
            if not self._within_bounds(thrusts):
                details[-1] += " (bounds violated)"
                continue
            if self._hard is not None:
                self._hard.restart_from(F_body if shift is None else F_body - shift)
            residual = wrench_body - m.W @ F_body  # the truth, whatever the solver's e says
            status = "best_effort" if np.linalg.norm(residual) > tol else "ok"
            return self._result(R, F_body, residual, thrusts, status, t0, "; ".join(details))
        return self._failure(R, wrench_body, up_body, t0, "; ".join(details))

    def _allocate_structured(
        self, R_world_body: FloatArray, wrench_world_at_cg: FloatArray, t0: float
    ) -> AllocationResult:
        """``allocate`` on the compiled two-stage kernel (:func:`qp_kernel.allocate_world`)."""
        k = self._kernel
        assert k is not None
        R = np.ascontiguousarray(R_world_body, dtype=np.float64)
        wrench = np.ascontiguousarray(wrench_world_at_cg, dtype=np.float64)
        if R.shape != (3, 3) or wrench.shape != (6,):  # the kernel does not check indices
            raise ValueError(
                f"allocate needs R_world_body (3, 3) and wrench_world_at_cg (6,), got "
                f"{R.shape} and {wrench.shape}"
            )
        n = k.n
        F_world = np.empty((n, 6))
        res_world = np.empty(6)
        thrusts = np.empty((n, 4))
        active = np.empty((n, 4), dtype=np.int8)
        info = self._kernel_info
        status = self._kernel_call(
            k.rows, k.limits, k.drone, k.params, k.ws_f, k.ws_i, k.ws_b, k.scratch,
            R, wrench, F_world, res_world, thrusts, active, info,
        )  # fmt: skip
        if status == self._kernel_non_finite:
            return self._failure(R, np.zeros(6), np.array([0.0, 0.0, 1.0]), t0, "non-finite input")
        name = _KERNEL_STATUSES[status]
        return AllocationResult(
            wrenches_world=F_world,
            unallocated_world=res_world,
            rotor_thrusts=thrusts,
            active_bounds=active,
            status=name,
            feasible=status == 0,
            solve_time_s=time.perf_counter() - t0,
            detail="" if status == 0 else self._kernel_detail(info),
        )

    def _result(
        self,
        R: FloatArray,
        F_body: FloatArray,
        residual_body: FloatArray,
        thrusts: FloatArray,
        status: str,
        t0: float,
        detail: str,
    ) -> AllocationResult:
        n = self._model.n
        tol = self._bound_tol
        at_lo = thrusts <= self._lo + tol
        at_hi = thrusts >= self._hi - tol
        active = at_hi.view(np.int8) - at_lo.view(np.int8)
        active[at_lo & at_hi] = -1  # a dead rotor (lo == hi == 0) reads as "at its lower bound"
        return AllocationResult(
            wrenches_world=(F_body.reshape(2 * n, 3) @ R.T).reshape(n, 6),
            unallocated_world=(residual_body.reshape(2, 3) @ R.T).ravel(),
            rotor_thrusts=thrusts.reshape(n, 4),
            active_bounds=active.reshape(n, 4),
            status=status,
            feasible=status == "ok",
            solve_time_s=time.perf_counter() - t0,
            detail="" if status == "ok" else detail,
        )

    def _failure(
        self, R: FloatArray, wrench_body: FloatArray, up_body: FloatArray, t0: float, detail: str
    ) -> AllocationResult:
        """Weighted pseudo-inverse fallback (finite whenever the inputs are finite)."""
        m = self._model
        if not np.all(np.isfinite(R)):
            R, up_body = np.eye(3), np.array([0.0, 0.0, 1.0])
        F_body = m.wpinv @ wrench_body
        thrusts = m.T_wpinv @ wrench_body + m.C @ up_body
        if self._tilted:
            F_body = F_body + m.shift(wrench_body, up_body)
            thrusts = self._thrusts(F_body, up_body)
        residual_body = wrench_body - m.W @ F_body
        return self._result(R, F_body, residual_body, thrusts, "solver_failed", t0, detail)


ALLOCATORS: dict[str, type[Allocator]] = {
    cls.name: cls for cls in (PinvAllocator, WeightedPinvAllocator, QpAllocator)
}


def make_allocator(name: str, geometry: AssemblyGeometry, limits: AllocationLimits) -> Allocator:
    """Create an allocator by name (``pinv``, ``weighted_pinv`` or ``qp``).

    Raises:
        AllocationError: on an unknown name (the message lists the valid ones), or any error of
            the allocator's constructor.

    """
    try:
        cls = ALLOCATORS[name]
    except (KeyError, TypeError):
        raise AllocationError(
            f"unknown allocator {name!r}; valid names: {sorted(ALLOCATORS)}"
        ) from None
    return cls(geometry, limits)


@njit(cache=True, fastmath=False)
def pinv_allocate(
    R: np.ndarray,  # (3, 3) broadcast R_world_body
    wrench_world_at_cg: np.ndarray,  # (6,) F_o^d about the CG, world (N, N m)
    K: np.ndarray,  # (6n, 6) body-frame (weighted) pseudo-inverse of the grasp matrix
    out: np.ndarray,  # (n, 6) out: F_i^d at the mounts, world (N, N m)
) -> None:
    """Eq. 21-22 in the payload frame: ``F_i^B = K_i [R^T f; R^T tau]``, rotated to world."""
    n = out.shape[0]
    fod = wrench_world_at_cg
    z = np.empty(6)
    for c in range(3):
        z[c] = R[0, c] * fod[0] + R[1, c] * fod[1] + R[2, c] * fod[2]
        z[3 + c] = R[0, c] * fod[3] + R[1, c] * fod[4] + R[2, c] * fod[5]
    yb = np.empty(6)
    for i in range(n):
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += K[6 * i + r, c] * z[c]
            yb[r] = s
        for r in range(3):
            out[i, r] = R[r, 0] * yb[0] + R[r, 1] * yb[1] + R[r, 2] * yb[2]
            out[i, 3 + r] = R[r, 0] * yb[3] + R[r, 1] * yb[4] + R[r, 2] * yb[5]


@njit(cache=True, fastmath=False)
def pinv_up_allocate(
    R: np.ndarray,  # (3, 3) broadcast R_world_body
    K_up: np.ndarray,  # (6n, 3) the allocation per unit world up in B axes (K_up_body)
    out: np.ndarray,  # (n, 6) F_i^d at the mounts, world (N, N m), added to in place
) -> None:
    """Add tilted mounts' part ``F_i^B += K_up_i z_B``, ``z_B = R^T e_z``, rotated to world.

    After :func:`pinv_allocate`; ``K_up`` is zero (and this adds nothing) unless a mount is
    tilted (:func:`tilted_mount_shift`).
    """
    n = out.shape[0]
    yb = np.empty(6)
    for i in range(n):
        for r in range(6):
            yb[r] = (
                K_up[6 * i + r, 0] * R[2, 0]
                + K_up[6 * i + r, 1] * R[2, 1]
                + (K_up[6 * i + r, 2] * R[2, 2])
            )
        for r in range(3):
            out[i, r] += R[r, 0] * yb[0] + R[r, 1] * yb[1] + R[r, 2] * yb[2]
            out[i, 3 + r] += R[r, 0] * yb[3] + R[r, 1] * yb[4] + R[r, 2] * yb[5]
