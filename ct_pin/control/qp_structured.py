"""Compiled structured solver of the allocation QP (numba): ``allocator.solver: structured``.

The QP of :class:`ct_pin.control.allocation.QpAllocator` (``docs/allocation.md``), for n drones with
contact wrenches ``F_i`` (payload axes B, at mount i, N and N m)::

    minimise    1/2 sum_i F_i^T H_i F_i  (+ s/2 |e|^2)      H_i = diag(w_f x3, w_t x3)
    subject to  sum_i W_i F_i (+ e) = b                     (6 coupling equalities)
                lo_ik <= c_ik^T F_i <= hi_ik                (per drone: 4 thrust rows, boxes)

couples the drones only through the 6 equalities. The solver is the Goldfarb-Idnani dual
active-set method (the family daqp belongs to) with linear algebra that uses this structure:

- the working set is the coupling plus each drone's own active rows ``N_i`` (at most 6);
  each drone keeps the Cholesky factor ``L_i`` of ``N_i H_i^-1 N_i^T``, ``V_i = L_i^-1 N_i
  H_i^-1`` and its share ``P_i = (W_i V_i^T)(W_i V_i^T)^T`` of the Schur complement;
- the coupling multipliers ``nu`` (6) solve ``(M (+ I/s)) nu = b - sum_i W_i V_i^T L_i^-1
  beta_i`` with ``M = G - sum_i P_i = sum_i W_i J_i W_i^T``, ``G = W H^-1 W^T`` constant and
  ``J_i = H_i^-1 - V_i^T V_i``: one 6x6 Cholesky factor;
- every GI step (add the most violated row, or drop a row whose multiplier reaches 0) updates
  one drone's factor and M, and moves all drones' primal and multipliers: O(n) work.

So the cost is O(n) per working-set change, and the warm start (every drone's working set
from the previous call, after dropping rows whose multipliers turn negative) makes a
typical control step a single solve of the previous working set's KKT system plus a check.
The result is the QP's exact solution (round-off aside), not a tolerance-limited iterate. The
hard stage (no slack) is infeasible iff GI meets a row that depends on the working set with
no multiplier to decrease; with the slack the Schur complement ``M + I/s`` is positive
definite and only a drone's contradictory own rows make the problem infeasible.

Layout of the arrays (built by :func:`make_kernel_data`; n drones, m rows per drone):

- ``rows`` (n, m, 20): per row ``[c (6) | offset per unit up vector (3) | 1/|c| | box index |
  shift offset per unit b (6) | per unit up vector (3)]``:
  rows 0-3 are the rotor thrusts (``c = A_i[k]``, offset ``C_i[k]`` in N), the rest unit rows
  of the simple boxes (offset 0; box index = the bounded component 0-5 of ``F_i``, -1 for
  thrust rows).
- ``limits`` (n, m, 2): ``[lo, hi]`` before the weight offset (N for thrust rows, N or N m for
  boxes); thrust rows hold the health-scaled margin box.
- ``drone`` (n, 69): ``[d_i (3, m, CG to mount, B axes) | h_i (6) | 1 / h_i (6) | S_i (54)]``,
  ``S_i`` (6 x 9, row-major) the tilted mounts' shift: the solver solves for ``x_i`` and
  returns ``F_i = x_i + S_i [b; up]`` (``params[0, P_SHIFTED]`` = 1; zero and unused when
  every mount is level; ``ct_pin.control.allocation.tilted_mount_shift``). ``W S = 0``, so
  the coupling equalities are the same for x; each row's bounds are offset by
  ``c^T S_i [b; up]`` (``rows`` columns 11-19).
- ``params`` (13, 6): row 0 slack penalty, bound tolerance (N), wrench tolerance, pivot
  floor, ``max diag G`` (the ``P_*`` columns); rows 1-6 ``G = W H^-1 W^T``, rows 7-12 its
  Cholesky factor.
- ``ws_f`` (n, 24, 6): per drone ``F_i``, multipliers, ``L_i``, ``V_i``, ``P_i``,
  ``L_i^-1 beta_i``, the step directions and the certificate multipliers (the ``_F`` ...
  ``_CERT`` rows).
- ``ws_i`` (n, 24) int64: per drone the working set ``[k, bit mask, codes (6)]`` of the
  factors in ws_f (code ``2 row + side``, side 0: lower bound), then each stage's final
  working set ``[k, flag, codes (6)]`` of the previous call: the warm starts (the soft slot's
  flag: it is from the previous call).
- ``ws_b`` (n, 2, m): the row bounds ``[lo; hi]`` of the current call (offsets applied).
- ``scratch`` (:data:`SCRATCH_ROWS`, 6): scratch vectors and 6x6 matrices; its last three rows
  persist between calls: which stage the Schur complement M and its factor (rows 12-23) were
  assembled for (a stage whose warm start changes no drone's factors keeps them: they are
  what assembling them again would give), and the hard stage's infeasibility certificate.

Infeasibility certificate: when GI finds the hard stage infeasible, the row p it could not
add satisfies ``n_p = sum_i N_i^T r_i + W^T r_nu`` with every ``r_i <= 0`` (Farkas): on the
feasible set ``n_p^T F <= sum_i r_i^T beta_i + r_nu^T b < beta_p``. The normals are constant,
so the next call re-evaluates that bound with its own bounds and demand (O(active rows));
while it still proves infeasibility by a clear margin the hard stage is skipped (a run of
unreachable demands then costs one slack solve per call), otherwise GI decides as usual.

The entry points take ``model = (rows, limits, drone, params)`` and ``work = (ws_f, ws_i,
ws_b, scratch)`` tuples (:func:`allocate_world` takes the arrays one by one: cheaper to call
from Python) and write into output arrays given to them: nothing is allocated per call, so a
fused per-step kernel can call :func:`allocate_body` directly.

**Compile time** (``docs/performance.md``, "The QP's compile"). numba compiles each function
called from here on its own and then links and generates machine code for all of its callees
again inside every caller, so every level of calls costs the code beneath it once more:
:func:`allocate_world` and :func:`allocate_body`, thin levels over :func:`_stage`, are inlined
into their callers in numba's IR (``inline="always"``; inlining everything instead costs far
more in numba's typing). And a counter that starts at a constant (``k = 0``) is typed
``Literal[int]`` in numba's first pass over a loop, which compiles each callee it reaches once
more for that literal: such counters start as ``int(np.int64(0))``, a plain int64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ct_pin.jit import njit, register_jitable
from ct_pin.model.grasp import grasp_gram
from ct_pin.spatial import FloatArray

AVAILABLE = True  # numba is a dependency; kept for the callers that still ask

__all__ = [
    "AVAILABLE",
    "PARAM_ROWS",
    "STAGE_CODES",
    "STATUS_BEST_EFFORT",
    "STATUS_NON_FINITE",
    "STATUS_OK",
    "STATUS_SOLVER_FAILED",
    "KernelData",
    "StructuredQp",
    "allocate_body",
    "allocate_world",
    "make_kernel_data",
    "solve_stage",
    "stage_detail",
]

# ----------------------------------------------------------------------------- layout
ROW_COLS = 20  # c (6), offset per unit up vector (3), 1/|c|, box component (-1: thrust row),
# the tilted mounts' shift's offset per unit wrench (6) and per unit up vector (3)
DRONE_COLS = 69  # d (3), h (6), 1/h (6), the tilted mounts' shift S_i (6 x 9, row-major)
# ws_f rows (each 6 wide) per drone
_F = 0  # primal F_i
_U = 1  # multipliers of the working set
_L = 2  # 2-7: Cholesky factor of N H^-1 N^T
_V = 8  # 8-13: V = L^-1 N H^-1 (rows)
_P = 14  # 14-19: P = (W V^T)(W V^T)^T
_GAM = 20  # L^-1 beta
_R = 21  # step: multiplier direction
_Z = 22  # step: primal direction
_CERT = 23  # the hard stage's infeasibility certificate: multipliers of the hard slot's rows
WS_F_ROWS = 24
# ws_i columns: the working set the factors in ws_f belong to (k, mask, codes (6)), then the
# saved working sets of the hard and the soft stage (k, flag, codes (6)): the warm starts
_SLOT_HARD = 8
_SLOT_SOFT = 16
WS_I_COLS = 24
# scratch rows 0-50 are scratch; rows 51-53 persist between calls: which stage's Schur
# complement M and factor (rows 12-23) were last assembled (see _stage), the certificate's
# coupling multipliers and [valid, drone, row, side] of its row
_M_OF = 51  # [0]: 1 + the stage (0 hard, 1 soft) whose final working sets M was assembled for
_CERT_NU = 52
_CERT_ROW = 53
SCRATCH_ROWS = 54

# params row 0: scalars; rows 1-6: G = W H^-1 W^T; rows 7-12: its lower Cholesky factor
P_SLACK = 0  # slack penalty s of the soft stage
P_BOUND_TOL = 1  # absolute thrust bound tolerance (N): BOUND_TOL * (thrust_max - thrust_min)
P_WRENCH_TOL = 2  # relative wrench tolerance (WRENCH_TOL)
P_PIV_TOL = 3  # hard stage: the Schur complement counts as singular below this pivot
P_G_SCALE = 4  # max diag G
P_SHIFTED = 5  # 1.0: some mount is tilted, F = x + S [b; up] (the shift columns are used)
PARAM_ROWS = 13

#: Return values of :func:`allocate_body` (the :data:`ct_pin.control.allocation.STATUSES` index).
STATUS_OK = 0
STATUS_BEST_EFFORT = 1
STATUS_SOLVER_FAILED = 2
STATUS_NON_FINITE = 3  # allocate_world only: R or the wrench is not finite (nothing solved)

# stage codes (info[1], info[3])
_OK = 0
_INFEASIBLE = 1
_MAXITER = 2
_BOUNDS_VIOLATED = 3
_RESIDUAL = 4
_NOT_RUN = 5
#: Meaning of the stage codes in ``info`` (for messages).
STAGE_CODES: tuple[str, ...] = (
    "optimal",
    "infeasible",
    "iteration limit",
    "bounds violated",
    "wrench residual above tolerance",
    "not run",
)

_DEP_TOL = 1e-10  # a row depends on the working set below this pivot ratio
_PTOL = 1e-12  # relative primal feasibility tolerance
_INF = math.inf


# ----------------------------------------------------------------------------- small algebra
@njit(cache=True, fastmath=False)
def _chol_append(
    L: np.ndarray, N: np.ndarray, k: int, nv: np.ndarray, yv: np.ndarray, lrow: np.ndarray
) -> tuple[float, float]:
    """``lrow[:k] = L^-1 N[:k] yv``; return ``(nv . yv - |lrow|^2, nv . yv)``.

    L is the lower Cholesky factor of ``N[:k] diag(hinv) N[:k]^T`` and ``yv = hinv * nv``: the
    first value is the squared new pivot of the factor with row ``nv`` appended.
    """
    ss = 0.0
    for j in range(k):
        w = 0.0
        for c in range(6):
            w += N[j, c] * yv[c]
        for q in range(j):
            w -= L[j, q] * lrow[q]
        w /= L[j, j]
        lrow[j] = w
        ss += w * w
    nn = 0.0
    for c in range(6):
        nn += nv[c] * yv[c]
    return nn - ss, nn


@njit(cache=True, fastmath=False)
def _back(L: np.ndarray, k: int, v: np.ndarray, out: np.ndarray) -> None:
    """``out[:k] = L^-T v[:k]`` (out may be v)."""
    for j in range(k - 1, -1, -1):
        s = v[j]
        for q in range(j + 1, k):
            s -= L[q, j] * out[q]
        out[j] = s / L[j, j]


@njit(cache=True, fastmath=False)
def _forward(L: np.ndarray, k: int, v: np.ndarray, out: np.ndarray) -> None:
    """``out[:k] = L^-1 v[:k]`` (out may be v)."""
    for j in range(k):
        s = v[j]
        for q in range(j):
            s -= L[j, q] * out[q]
        out[j] = s / L[j, j]


@njit(cache=True, fastmath=False)
def _chol6(M: np.ndarray, Lm: np.ndarray, floor: float) -> bool:
    """Lower Cholesky factor of the 6x6 M; pivots below ``floor`` are raised to it.

    Returns True if one was (M is singular to that tolerance).
    """
    raised = False
    for j in range(6):
        s = M[j, j]
        for q in range(j):
            s -= Lm[j, q] * Lm[j, q]
        if not s > floor:
            s = floor
            raised = True
        Lm[j, j] = math.sqrt(s)
        for r in range(j + 1, 6):
            t = M[r, j]
            for q in range(j):
                t -= Lm[r, q] * Lm[j, q]
            Lm[r, j] = t / Lm[j, j]
        for r in range(j):
            Lm[r, j] = 0.0
    return raised


@njit(cache=True, fastmath=False)
def _solve6(Lm: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """``out = (Lm Lm^T)^-1 v`` (out may be v)."""
    _forward(Lm, int(np.int64(6)), v, out)
    _back(Lm, int(np.int64(6)), out, out)


@njit(cache=True, fastmath=False)
def _norm6(v: np.ndarray) -> float:
    s = 0.0
    for c in range(6):
        s += v[c] * v[c]
    return math.sqrt(s)


@njit(cache=True, fastmath=False)
def _w_mul(d: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """``out = W_i v = [v_f; d x v_f + v_t]``."""
    out[0] = v[0]
    out[1] = v[1]
    out[2] = v[2]
    out[3] = d[1] * v[2] - d[2] * v[1] + v[3]
    out[4] = d[2] * v[0] - d[0] * v[2] + v[4]
    out[5] = d[0] * v[1] - d[1] * v[0] + v[5]


@njit(cache=True, fastmath=False)
def _sub_w(
    drone: np.ndarray,
    i: int,
    r0: float,
    r1: float,
    r2: float,
    r3: float,
    r4: float,
    r5: float,
    v0: float,
    v1: float,
    v2: float,
    v3: float,
    v4: float,
    v5: float,
) -> tuple[float, float, float, float, float, float]:
    """``r - W_i v`` (:func:`_w_mul`'s arithmetic) on values held in locals.

    The passes over the drones keep their sums in locals, not arrays: to LLVM a store into an
    array may alias every other, which would load them again after each.
    """
    d0, d1, d2 = drone[i, 0], drone[i, 1], drone[i, 2]
    return (
        r0 - v0,
        r1 - v1,
        r2 - v2,
        r3 - (d1 * v2 - d2 * v1 + v3),
        r4 - (d2 * v0 - d0 * v2 + v4),
        r5 - (d0 * v1 - d1 * v0 + v5),
    )


@njit(cache=True, fastmath=False)
def _wt_mul(d: np.ndarray, mu: np.ndarray, out: np.ndarray) -> None:
    """``out = W_i^T mu = [mu_f + mu_t x d; mu_t]``."""
    out[0] = mu[0] + mu[4] * d[2] - mu[5] * d[1]
    out[1] = mu[1] + mu[5] * d[0] - mu[3] * d[2]
    out[2] = mu[2] + mu[3] * d[1] - mu[4] * d[0]
    out[3] = mu[3]
    out[4] = mu[4]
    out[5] = mu[5]


# ----------------------------------------------------------------------------- one drone
@njit(cache=True, fastmath=False)
def _rhs(bnd: np.ndarray, code: int) -> float:
    """Right-hand side beta of the half-space ``n^T F >= beta`` of a code (bnd: (2, m))."""
    row = code >> 1
    return bnd[0, row] if (code & 1) == 0 else -bnd[1, row]


@njit(cache=True, fastmath=False)
def _gamma(wf: np.ndarray, codes: np.ndarray, k: int, bnd: np.ndarray) -> None:
    """``L^-1 beta`` of a drone's working set (after its bounds changed or it was refactored).

    ``_rhs`` and ``_forward``'s arithmetic in their order, on ``wf`` indexed: a view costs a
    reference count (numba). :func:`_stage`'s warm start has the same loop on the whole
    arrays (it runs for every constrained drone of every call: no views at all there).
    """
    for j in range(k):
        code = codes[j]
        row = code >> 1
        g = bnd[0, row] if (code & 1) == 0 else -bnd[1, row]
        for q in range(j):
            g -= wf[_L + j, q] * wf[_GAM, q]
        wf[_GAM, j] = g / wf[_L + j, j]


@njit(cache=True, fastmath=False)
def _add_share(P: np.ndarray, M: np.ndarray, w: np.ndarray) -> None:
    """``P += w w^T``, ``M -= w w^T``."""
    for r in range(6):
        for c in range(6):
            x = w[r] * w[c]
            P[r, c] += x
            M[r, c] -= x


@njit(cache=True, fastmath=False)
def _rebuild(
    rows: np.ndarray,
    dr: np.ndarray,
    wf: np.ndarray,
    bnd: np.ndarray,
    codes: np.ndarray,
    k_src: int,
    M: np.ndarray,
    scr: np.ndarray,
) -> tuple[int, int]:
    """Refactor one drone for the working set ``codes[:k_src]`` (dependent rows dropped).

    Updates L, V, P and ``L^-1 beta`` in the drone's workspace ``wf`` (23, 6), and ``M`` (its
    old share added back, the new one taken off). Returns ``(k, mask)``.
    """
    d = dr[0:3]
    hinv = dr[9:15]
    L = wf[_L : _L + 6]
    V = wf[_V : _V + 6]
    P = wf[_P : _P + 6]
    N = scr[0:6]
    Y = scr[6:12]
    lrow = scr[40]
    w = scr[46]
    for r in range(6):
        for c in range(6):
            M[r, c] += P[r, c]
            P[r, c] = 0.0
    k = int(np.int64(0))
    mask = 0
    for j in range(k_src):
        code = codes[j]
        row = code >> 1
        sg = 1.0 - 2.0 * (code & 1)
        for c in range(6):
            N[k, c] = sg * rows[row, c]
            Y[k, c] = hinv[c] * N[k, c]
        dd, nn = _chol_append(L, N, k, N[k], Y[k], lrow)
        if dd > _DEP_TOL * nn:
            piv = math.sqrt(dd)
            for q in range(k):
                L[k, q] = lrow[q]
            L[k, k] = piv
            for c in range(6):
                s = Y[k, c]
                for q in range(k):
                    s -= lrow[q] * V[q, c]
                V[k, c] = s / piv
            _w_mul(d, V[k], w)
            _add_share(P, M, w)
            codes[k] = code
            mask |= 1 << code
            k += 1
    _gamma(wf, codes, k, bnd)
    return k, mask


@njit(cache=True, fastmath=False)
def _drop(
    rows: np.ndarray,
    dr: np.ndarray,
    wf: np.ndarray,
    bnd: np.ndarray,
    wi: np.ndarray,
    j: int,
    M: np.ndarray,
    scr: np.ndarray,
) -> None:
    """Remove entry j of a drone's working set (codes, multipliers) and refactor it."""
    k = wi[0]
    codes = wi[2:8]
    u = wf[_U]
    for q in range(j, k - 1):
        codes[q] = codes[q + 1]
        u[q] = u[q + 1]
    k2, mask = _rebuild(rows, dr, wf, bnd, codes, k - 1, M, scr)
    wi[0] = k2
    wi[1] = mask


# ----------------------------------------------------------------------------- all drones
@njit(cache=True, fastmath=False, inline="always")
def _add_v_row(
    ws_f: np.ndarray,
    i: int,
    j: int,
    x: float,
    g0: float,
    g1: float,
    g2: float,
    g3: float,
    g4: float,
    g5: float,
) -> tuple[float, float, float, float, float, float]:
    """``g + x V_i[j]``, per component in locals.

    One term of ``V_i^T L_i^-1 beta_i``'s sums (:func:`_solve_coupling` and
    :func:`_warm_start` add them in the same order).
    """
    return (
        g0 + ws_f[i, _V + j, 0] * x,
        g1 + ws_f[i, _V + j, 1] * x,
        g2 + ws_f[i, _V + j, 2] * x,
        g3 + ws_f[i, _V + j, 3] * x,
        g4 + ws_f[i, _V + j, 4] * x,
        g5 + ws_f[i, _V + j, 5] * x,
    )


@njit(cache=True, fastmath=False)
def _solve_coupling(
    b: np.ndarray,
    drone: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    LM: np.ndarray,
    nu: np.ndarray,
    scr: np.ndarray,
) -> None:
    """``nu = (M (+ I/s))^-1 (b - sum_i W_i V_i^T L_i^-1 beta_i)``."""
    # indexed, never sliced (see _primal_dual); nu and g = V_i^T L_i^-1 beta_i in locals (a
    # store into scratch may alias ws_f to LLVM: ws_f would be loaded again after each)
    nu0, nu1, nu2, nu3, nu4, nu5 = b[0], b[1], b[2], b[3], b[4], b[5]
    for i in range(drone.shape[0]):
        k = ws_i[i, 0]
        if k == 0:
            continue
        g0 = g1 = g2 = g3 = g4 = g5 = 0.0
        for j in range(k):
            gj = ws_f[i, _GAM, j]
            g0, g1, g2, g3, g4, g5 = _add_v_row(ws_f, i, j, gj, g0, g1, g2, g3, g4, g5)
        nu0, nu1, nu2, nu3, nu4, nu5 = _sub_w(
            drone, i, nu0, nu1, nu2, nu3, nu4, nu5, g0, g1, g2, g3, g4, g5
        )  # nu -= W_i g
    nu[0] = nu0
    nu[1] = nu1
    nu[2] = nu2
    nu[3] = nu3
    nu[4] = nu4
    nu[5] = nu5
    _solve6(LM, nu, nu)


@njit(cache=True, fastmath=False)
def _primal_dual(
    b: np.ndarray,
    inv_s: float,
    rows: np.ndarray,
    drone: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    nu: np.ndarray,
    res: np.ndarray,
    tol: float,
    scr: np.ndarray,
) -> tuple[bool, int, int, int]:
    """Every drone's ``F_i`` and multipliers for the coupling multipliers nu.

    ``q = W_i^T nu``, ``t = L^-1 beta - V q``, ``F = H^-1 q + V^T t``; then one projection
    onto the active rows, ``delta = L^-1 (beta - N F)``, ``F += V^T delta``, ``t += delta``
    (F is a difference of terms of size ``|H^-1 q|``, which is huge when the slack stage
    leaves a large wrench unallocated: this restores ``N F = beta`` to round-off of F and
    keeps stationarity exact); ``u = L^-T t``. Also the coupling residual ``b - nu / s - sum_i
    W_i F_i`` of the new F into res (the refinement's, formed here: no second pass over F),
    and :func:`_most_violated`'s search on the new F (its arithmetic, the drones in order:
    the same row to the bit, without a pass that loads F again). Returns ``(negative, drone,
    row, side)``: True if a multiplier is negative, and the most violated row (drone -1: none
    outside ``tol``).
    """
    # indexed, never sliced: a view per drone costs a reference count each (numba), a third
    # of this pass at n = 48 (docs/performance.md); the arithmetic is _wt_mul's, _rhs's,
    # _forward's and _back's, in their order (the same results to the bit)
    t = scr[38]
    r = scr[39]
    m = rows.shape[1]
    negative = False
    best = tol
    bw = -1  # the most violated row as one int, 2 (m drone + row) + side (fewer live values)
    nu0, nu1, nu2, nu3, nu4, nu5 = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    # the coupling residual (_w_mul's arithmetic, the drones in order), in locals
    res0, res1, res2 = b[0] - inv_s * nu0, b[1] - inv_s * nu1, b[2] - inv_s * nu2
    res3, res4, res5 = b[3] - inv_s * nu3, b[4] - inv_s * nu4, b[5] - inv_s * nu5
    for i in range(drone.shape[0]):
        d0, d1, d2 = drone[i, 0], drone[i, 1], drone[i, 2]
        q = (
            nu0 + nu4 * d2 - nu5 * d1,
            nu1 + nu5 * d0 - nu3 * d2,
            nu2 + nu3 * d1 - nu4 * d0,
            nu3,
            nu4,
            nu5,
        )  # W_i^T nu
        # F_i in locals until it is final: to LLVM a store into ws_f may alias every other
        # array (numba marks none as distinct), so F kept in ws_f is stored and loaded again
        # around each step; ``F + V^T t`` is per component ``f_c + (sum_j V_jc t_j)``, j in
        # order, with each pass's sums in locals
        f0, f1, f2 = drone[i, 9] * q[0], drone[i, 10] * q[1], drone[i, 11] * q[2]
        f3, f4, f5 = drone[i, 12] * q[3], drone[i, 13] * q[4], drone[i, 14] * q[5]
        k = ws_i[i, 0]
        if k > 0:
            # t = L^-1 beta - V q, and the sums of V^T t in the same pass (row j of V in
            # locals, loaded once for both), added to F after it
            s0 = s1 = s2 = s3 = s4 = s5 = 0.0
            for j in range(k):
                v0, v1, v2 = ws_f[i, _V + j, 0], ws_f[i, _V + j, 1], ws_f[i, _V + j, 2]
                v3, v4, v5 = ws_f[i, _V + j, 3], ws_f[i, _V + j, 4], ws_f[i, _V + j, 5]
                tj = ws_f[i, _GAM, j]
                tj -= v0 * q[0]
                tj -= v1 * q[1]
                tj -= v2 * q[2]
                tj -= v3 * q[3]
                tj -= v4 * q[4]
                tj -= v5 * q[5]
                t[j] = tj
                s0 += v0 * tj
                s1 += v1 * tj
                s2 += v2 * tj
                s3 += v3 * tj
                s4 += v4 * tj
                s5 += v5 * tj
            f0, f1, f2, f3, f4, f5 = f0 + s0, f1 + s1, f2 + s2, f3 + s3, f4 + s4, f5 + s5
            # delta = L^-1 (beta - N F), row by row (row j's forward step needs the rows
            # before it only), with V^T delta's sums and t += delta in the same pass
            s0 = s1 = s2 = s3 = s4 = s5 = 0.0
            for j in range(k):
                code = ws_i[i, 2 + j]
                row = code >> 1
                sg = 1.0 - 2.0 * (code & 1)
                s = ws_b[i, 0, row] if (code & 1) == 0 else -ws_b[i, 1, row]
                s -= sg * rows[i, row, 0] * f0
                s -= sg * rows[i, row, 1] * f1
                s -= sg * rows[i, row, 2] * f2
                s -= sg * rows[i, row, 3] * f3
                s -= sg * rows[i, row, 4] * f4
                s -= sg * rows[i, row, 5] * f5
                for q2 in range(j):
                    s -= ws_f[i, _L + j, q2] * r[q2]
                rj = s / ws_f[i, _L + j, j]
                r[j] = rj
                s0 += ws_f[i, _V + j, 0] * rj
                s1 += ws_f[i, _V + j, 1] * rj
                s2 += ws_f[i, _V + j, 2] * rj
                s3 += ws_f[i, _V + j, 3] * rj
                s4 += ws_f[i, _V + j, 4] * rj
                s5 += ws_f[i, _V + j, 5] * rj
                t[j] += rj
            f0, f1, f2, f3, f4, f5 = f0 + s0, f1 + s1, f2 + s2, f3 + s3, f4 + s4, f5 + s5
            for j in range(k - 1, -1, -1):  # u = L^-T t
                s = t[j]
                for q2 in range(j + 1, k):
                    s -= ws_f[i, _L + q2, j] * ws_f[i, _U, q2]
                uj = s / ws_f[i, _L + j, j]
                ws_f[i, _U, j] = uj
                if uj < 0.0:
                    negative = True
        ws_f[i, _F, 0] = f0
        ws_f[i, _F, 1] = f1
        ws_f[i, _F, 2] = f2
        ws_f[i, _F, 3] = f3
        ws_f[i, _F, 4] = f4
        ws_f[i, _F, 5] = f5
        res0, res1, res2, res3, res4, res5 = _sub_w(
            drone, i, res0, res1, res2, res3, res4, res5, f0, f1, f2, f3, f4, f5
        )
        best, bw = _search_drone(
            rows, ws_f, ws_b, i, ws_i[i, 1], f0, f1, f2, f3, f4, f5, best, bw
        )  # _most_violated's search of drone i, on F in locals
    res[0] = res0
    res[1] = res1
    res[2] = res2
    res[3] = res3
    res[4] = res4
    res[5] = res5
    j, p, side = _decode_row(bw, m)
    return negative, j, p, side


@njit(cache=True, fastmath=False)
def _assemble(
    params: np.ndarray, inv_s: float, ws_f: np.ndarray, ws_i: np.ndarray, M: np.ndarray
) -> None:
    """``M = G + I/s - sum_i P_i`` from scratch."""
    for r in range(6):
        for c in range(6):
            M[r, c] = params[1 + r, c]
        M[r, r] += inv_s
    for i in range(ws_f.shape[0]):
        if ws_i[i, 0] == 0:
            continue
        for r in range(6):
            for c in range(6):
                M[r, c] -= ws_f[i, _P + r, c]


@njit(cache=True, fastmath=False)
def _greedy(
    rows: np.ndarray,
    drone: np.ndarray,
    params: np.ndarray,
    inv_s: float,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    M: np.ndarray,
    LM: np.ndarray,
    floor: float,
    scr: np.ndarray,
) -> None:
    """Rebuild the working sets row by row, skipping rows that make M singular.

    Used when the warm start's rows, all together, fix a direction of the coupling (the
    Schur complement ``M (+ I/s)`` is singular to the pivot floor).
    """
    n = rows.shape[0]
    for r in range(6):
        for c in range(6):
            M[r, c] = params[1 + r, c]
        M[r, r] += inv_s
    _chol6(M, LM, floor)
    Mt = scr[24:30]
    LMt = scr[30:36]
    N = scr[0:6]
    Y = scr[6:12]
    lrow = scr[40]
    w = scr[46]
    vrow = scr[47]
    for i in range(n):
        d = drone[i, 0:3]
        hinv = drone[i, 9:15]
        wf = ws_f[i]
        L = wf[_L : _L + 6]
        V = wf[_V : _V + 6]
        P = wf[_P : _P + 6]
        codes = ws_i[i, 2:8]
        k_src = ws_i[i, 0]
        for r in range(6):
            for c in range(6):
                P[r, c] = 0.0
        k = int(np.int64(0))
        mask = 0
        for j in range(k_src):
            code = codes[j]
            row = code >> 1
            sg = 1.0 - 2.0 * (code & 1)
            for c in range(6):
                N[k, c] = sg * rows[i, row, c]
                Y[k, c] = hinv[c] * N[k, c]
            dd, nn = _chol_append(L, N, k, N[k], Y[k], lrow)
            if not dd > _DEP_TOL * nn:
                continue
            piv = math.sqrt(dd)
            for c in range(6):
                s = Y[k, c]
                for q in range(k):
                    s -= lrow[q] * V[q, c]
                vrow[c] = s / piv
            _w_mul(d, vrow, w)
            for r in range(6):
                for c in range(6):
                    Mt[r, c] = M[r, c] - w[r] * w[c]
            if _chol6(Mt, LMt, floor):
                continue
            for q in range(k):
                L[k, q] = lrow[q]
            L[k, k] = piv
            for c in range(6):
                V[k, c] = vrow[c]
            for r in range(6):
                for c in range(6):
                    M[r, c] = Mt[r, c]
                    LM[r, c] = LMt[r, c]
                    P[r, c] += w[r] * w[c]
            codes[k] = code
            mask |= 1 << code
            k += 1
        ws_i[i, 0] = k
        ws_i[i, 1] = mask
        _gamma(wf, codes, k, ws_b[i])


@njit(cache=True, fastmath=False, inline="always")
def _search_drone(
    rows: np.ndarray,
    ws_f: np.ndarray,
    ws_b: np.ndarray,
    i: int,
    mask: int,
    f0: float,
    f1: float,
    f2: float,
    f3: float,
    f4: float,
    f5: float,
    best: float,
    bw: int,
) -> tuple[float, int]:
    """Drone i's rows outside the working set (``mask``) against the best so far.

    Distances are scaled by 1/|c| (so in units of F); the boxes (rows 4 on) are unit rows:
    ``c^T F`` is the bounded component of F itself and ``1/|c| = 1``, which for a finite F
    gives the full dot product's distances to the bit (up to the sign of a zero), at a sixth
    of the work. F is drone i's (in locals; the boxes read their component from ws_f, which
    holds the same F). Returns ``(best, bw)``, the row as one int ``2 (m drone + row) +
    side`` (fewer live values than three). The one search of :func:`_most_violated` and of
    :func:`_primal_dual`'s fused pass.
    """
    m = rows.shape[1]
    for row in range(m):
        if (mask >> (2 * row)) & 3:
            continue
        if row < 4:
            a = (
                rows[i, row, 0] * f0 + rows[i, row, 1] * f1 + rows[i, row, 2] * f2
                + rows[i, row, 3] * f3 + rows[i, row, 4] * f4 + rows[i, row, 5] * f5
            )  # fmt: skip
            inv_norm = rows[i, row, 9]
        else:
            a = ws_f[i, _F, int(rows[i, row, 10])]
            inv_norm = 1.0
        v = (ws_b[i, 0, row] - a) * inv_norm
        if v > best:
            best = v
            bw = 2 * (m * i + row)
        v = (a - ws_b[i, 1, row]) * inv_norm
        if v > best:
            best = v
            bw = 2 * (m * i + row) + 1
    return best, bw


@njit(cache=True, fastmath=False, inline="always")
def _decode_row(bw: int, m: int) -> tuple[int, int, int]:
    """``(drone, row, side)`` of :func:`_search_drone`'s ``bw`` (drone -1 when bw < 0)."""
    if bw < 0:
        return -1, 0, 0
    return bw // (2 * m), (bw >> 1) % m, bw & 1


@njit(cache=True, fastmath=False)
def _most_violated(
    rows: np.ndarray, ws_f: np.ndarray, ws_i: np.ndarray, ws_b: np.ndarray, tol: float
) -> tuple[int, int, int]:
    """``(drone, row, side)`` of the row furthest outside its bounds, or drone -1.

    Rows within ``tol`` do not count (:func:`_search_drone`, the drones in order).
    """
    best = tol
    bw = -1
    for i in range(rows.shape[0]):
        best, bw = _search_drone(
            rows, ws_f, ws_b, i, ws_i[i, 1], ws_f[i, _F, 0], ws_f[i, _F, 1], ws_f[i, _F, 2],
            ws_f[i, _F, 3], ws_f[i, _F, 4], ws_f[i, _F, 5], best, bw,
        )  # fmt: skip
    return _decode_row(bw, rows.shape[1])


@njit(cache=True, fastmath=False)
def _kkt(
    b: np.ndarray,
    inv_s: float,
    rows: np.ndarray,
    drone: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    LM: np.ndarray,
    rhs: bool,
    tol: float,
    scr: np.ndarray,
) -> tuple[bool, int, int, int]:
    """Solve the KKT system of the current working sets (factor LM of ``M + I/s`` given).

    ``rhs``: nu (scratch row 36) holds the coupling's right-hand side of these working sets
    already (:func:`_warm_start` forms it), else :func:`_solve_coupling` forms it.

    ``nu`` (scratch row 36) from the Schur complement, every drone's F and multipliers, then
    iterative refinement of nu on the coupling residual ``b - W F - nu / s`` computed from F
    (the slack stage's system has condition ~ s |G|; one or two refinement steps bring F to
    round-off). Returns ``(negative, drone, row, side)``: True if a multiplier is negative,
    and the final F's most violated row outside ``tol`` (:func:`_primal_dual`'s search).
    """
    nu = scr[36]
    res = scr[37]
    if rhs:
        _solve6(LM, nu, nu)
    else:
        _solve_coupling(b, drone, ws_f, ws_i, LM, nu, scr)
    negative, j, p, side = _primal_dual(b, inv_s, rows, drone, ws_f, ws_i, ws_b, nu, res, tol, scr)
    scale = 0.0
    for c in range(6):
        scale = max(scale, abs(b[c]), abs(inv_s * nu[c]))
    previous = _INF
    for _ in range(3):
        rn = _norm6(res)  # the residual of _primal_dual's F
        if rn <= 1e-14 * max(1.0, scale) or rn > 0.25 * previous:  # done, or at round-off
            break
        previous = rn
        _solve6(LM, res, res)
        for c in range(6):
            nu[c] += res[c]
        negative, j, p, side = _primal_dual(
            b, inv_s, rows, drone, ws_f, ws_i, ws_b, nu, res, tol, scr
        )
    return negative, j, p, side


@njit(cache=True, fastmath=False)
def _store_certificate(
    rows: np.ndarray,
    drone: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    j: int,
    p: int,
    side: int,
    npv: np.ndarray,
    rnu: np.ndarray,
    scr: np.ndarray,
) -> None:
    """Keep GI's infeasibility certificate (the module docstring) if its identity holds.

    At detection every drone's ``_R`` row holds its multipliers ``r_i`` (<= 0) for its
    working set and ``rnu`` the coupling's; checks ``n_p = sum_i N_i^T r_i + W^T r_nu``
    block by block to round-off before keeping them.
    """
    w = scr[46]
    ok = True
    for i in range(drone.shape[0]):
        k = ws_i[i, 0]
        _wt_mul(drone[i, 0:3], rnu, w)
        scale = 1.0
        for c in range(6):
            scale = max(scale, abs(w[c]))
        for q in range(k):
            code = ws_i[i, 2 + q]
            sg = 1.0 - 2.0 * (code & 1)
            r = ws_f[i, _R, q]
            ws_f[i, _CERT, q] = r
            for c in range(6):
                x = r * sg * rows[i, code >> 1, c]
                w[c] += x
                scale = max(scale, abs(x))
        for c in range(6):
            target = npv[c] if i == j else 0.0
            if abs(w[c] - target) > 1e-9 * scale:
                ok = False
    for c in range(6):
        scr[_CERT_NU, c] = rnu[c]
    scr[_CERT_ROW, 0] = 1.0 if ok else 0.0
    scr[_CERT_ROW, 1] = j
    scr[_CERT_ROW, 2] = p
    scr[_CERT_ROW, 3] = side


@njit(cache=True, fastmath=False)
def _certified_infeasible(
    b: np.ndarray, ws_f: np.ndarray, ws_i: np.ndarray, ws_b: np.ndarray, scr: np.ndarray
) -> bool:
    """True if the stored certificate proves ``W F = b`` unreachable with this call's bounds.

    ``beta_p - (sum_i r_i^T beta_i + r_nu^T b)`` over the hard slot's working sets (those the
    certificate was made on) must exceed 1e-7 of the size of its terms.
    """
    if scr[_CERT_ROW, 0] == 0.0:
        return False
    j = int(scr[_CERT_ROW, 1])
    p = int(scr[_CERT_ROW, 2])
    side = int(scr[_CERT_ROW, 3])
    beta_p = ws_b[j, 0, p] if side == 0 else -ws_b[j, 1, p]
    bound = 0.0
    scale = abs(beta_p)
    for c in range(6):
        x = scr[_CERT_NU, c] * b[c]
        bound += x
        scale += abs(x)
    for i in range(ws_f.shape[0]):
        for q in range(ws_i[i, _SLOT_HARD]):
            x = ws_f[i, _CERT, q] * _rhs(ws_b[i], ws_i[i, _SLOT_HARD + 2 + q])
            bound += x
            scale += abs(x)
    return beta_p - bound > 1e-7 * max(1.0, scale)


@njit(cache=True, fastmath=False)
def _warm_start(
    b: np.ndarray,
    rows: np.ndarray,
    drone: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    M: np.ndarray,
    scr: np.ndarray,
    slot: int,
    factored: bool,
) -> bool:
    """:func:`_stage`'s warm start: the working sets saved at ``slot`` into ws_i's first columns.

    A drone whose set is the one its factors belong to (``factored``) gets its ``L^-1 beta``
    for this call's bounds (``_gamma``'s loop, on the whole arrays: no views per drone); the
    others are refactored (:func:`_rebuild`, M updated). With each drone's ``L^-1 beta`` also
    the coupling's right-hand side ``b - sum_i W_i V_i^T L_i^-1 beta_i`` into nu (scratch row
    36): :func:`_solve_coupling`'s sums, the drones in order, in locals (no second pass over
    V and ``L^-1 beta`` when the working sets stay). Returns True if a drone was refactored.
    """
    changed = False
    nu0, nu1, nu2, nu3, nu4, nu5 = b[0], b[1], b[2], b[3], b[4], b[5]
    for i in range(rows.shape[0]):
        k = ws_i[i, slot]
        same = factored and k == ws_i[i, 0]
        for j in range(k):
            if ws_i[i, slot + 2 + j] != ws_i[i, 2 + j]:
                same = False
        if not same:
            changed = True
            for j in range(k):
                ws_i[i, 2 + j] = ws_i[i, slot + 2 + j]
            k, mask = _rebuild(rows[i], drone[i], ws_f[i], ws_b[i], ws_i[i, 2:8], k, M, scr)
            ws_i[i, 0] = k
            ws_i[i, 1] = mask
        if k == 0:
            continue
        g0 = g1 = g2 = g3 = g4 = g5 = 0.0
        for j in range(k):
            if same:
                code = ws_i[i, 2 + j]
                row = code >> 1
                g = ws_b[i, 0, row] if (code & 1) == 0 else -ws_b[i, 1, row]
                for q2 in range(j):
                    g -= ws_f[i, _L + j, q2] * ws_f[i, _GAM, q2]
                gj = g / ws_f[i, _L + j, j]
                ws_f[i, _GAM, j] = gj
            else:
                gj = ws_f[i, _GAM, j]  # _rebuild's
            g0, g1, g2, g3, g4, g5 = _add_v_row(ws_f, i, j, gj, g0, g1, g2, g3, g4, g5)
        nu0, nu1, nu2, nu3, nu4, nu5 = _sub_w(
            drone, i, nu0, nu1, nu2, nu3, nu4, nu5, g0, g1, g2, g3, g4, g5
        )  # nu -= W_i g
    scr[36, 0] = nu0
    scr[36, 1] = nu1
    scr[36, 2] = nu2
    scr[36, 3] = nu3
    scr[36, 4] = nu4
    scr[36, 5] = nu5
    return changed


@njit(cache=True, fastmath=False)
def _stage(
    soft: bool,
    b: np.ndarray,
    rows: np.ndarray,
    drone: np.ndarray,
    params: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    scr: np.ndarray,
    tol_base: float,
    slot: int,
    factored: bool,
) -> tuple[int, int]:
    """Solve one stage from the working sets saved at column ``slot`` of ws_i.

    ``factored``: every drone's L, V, P match the working set in ws_i's first columns (only
    drones whose saved set differs are refactored). If none is, and this stage's previous call
    ended on the Schur complement assembled for these working sets (scratch row ``_M_OF``),
    M and its factor are kept instead of being assembled again. On return ws_f holds the
    solution (code ``_OK``: the final working set's KKT solution, refined) or the last
    iterate, and the final working set is in ws_i (first columns and the slot). Returns
    ``(code, steps)``: steps counts rows added to or dropped from the working sets.
    """
    n, m = rows.shape[0], rows.shape[1]
    inv_s = 1.0 / params[0, P_SLACK] if soft else 0.0
    floor = 0.1 * inv_s if soft else params[0, P_PIV_TOL]
    M = scr[12:18]
    LM = scr[18:24]
    npv = scr[41]
    a = scr[42]
    cw = scr[43]
    rnu = scr[44]
    q = scr[45]
    w = scr[46]
    vw = scr[47]
    lrow = scr[40]
    # --- warm start: the previous working sets, refactored if needed, dual feasible
    m_of = 2.0 if soft else 1.0
    changed = _warm_start(b, rows, drone, ws_f, ws_i, ws_b, M, scr, slot, factored)
    # assembled: M and LM are _assemble's and _chol6's (no pivot raised) for the working sets
    # in ws_i; if they were at the end of this stage's previous call and no factor changed
    # since, they are kept (the same to the bit; most control steps change no working set)
    assembled = not changed and scr[_M_OF, 0] == m_of
    scr[_M_OF, 0] = 0.0
    rhs = True  # nu holds the warm start's right-hand side
    kept = not changed  # ws_i's first columns are the slot's
    if not assembled:
        _assemble(params, inv_s, ws_f, ws_i, M)
        assembled = not _chol6(M, LM, floor)
        if not assembled:
            _greedy(rows, drone, params, inv_s, ws_f, ws_i, ws_b, M, LM, floor, scr)
            rhs = False  # the working sets changed: _kkt forms nu's right-hand side again
            kept = False
    steps = 0
    max_steps = 4 * n * m + 50
    while True:
        negative, j, p, side = _kkt(b, inv_s, rows, drone, ws_f, ws_i, ws_b, LM, rhs, tol_base, scr)
        rhs = False
        if not negative:
            break
        for i in range(n):  # drop every row with a negative multiplier, then solve again
            k = ws_i[i, 0]
            u = ws_f[i, _U]
            codes = ws_i[i, 2:8]
            kk = int(np.int64(0))
            for j in range(k):
                if u[j] >= 0.0:
                    codes[kk] = codes[j]
                    kk += 1
            if kk < k:
                steps += k - kk
                k2, mask = _rebuild(rows[i], drone[i], ws_f[i], ws_b[i], codes, kk, M, scr)
                ws_i[i, 0] = k2
                ws_i[i, 1] = mask
        _assemble(params, inv_s, ws_f, ws_i, M)
        assembled = not _chol6(M, LM, floor)
    tol = tol_base
    code = _MAXITER
    gi_steps = 0
    # --- Goldfarb-Idnani: add the most violated row; drop rows whose multiplier reaches 0
    # j, p, side: the most violated row of the last _kkt's F (its search), until a GI step
    # moves F
    while steps < max_steps:
        if gi_steps > 0:
            j, p, side = _most_violated(rows, ws_f, ws_i, ws_b, tol)
        if j < 0 and gi_steps > 0:
            # the working set's KKT solution afresh (the iterate carries round-off); GI
            # goes on if it shows a violation
            _assemble(params, inv_s, ws_f, ws_i, M)
            assembled = not _chol6(M, LM, floor)
            _, j, p, side = _kkt(b, inv_s, rows, drone, ws_f, ws_i, ws_b, LM, False, tol, scr)
            gi_steps = 0
        if j < 0:
            code = _OK
            break
        sg = 1.0 - 2.0 * side
        hinv_j = drone[j, 9:15]
        for c in range(6):
            npv[c] = sg * rows[j, p, c]
        bp = ws_b[j, 0, p] if side == 0 else -ws_b[j, 1, p]
        sp = -bp
        for c in range(6):
            sp += npv[c] * ws_f[j, _F, c]
        up = 0.0
        added = False
        infeasible = False
        while steps < max_steps:
            steps += 1
            gi_steps += 1
            kj = ws_i[j, 0]
            Vj = ws_f[j, _V : _V + 6]
            # a = J_j n_p, lrow = V_j n_p, dd = n_p^T J_j n_p (drone j alone)
            nn = 0.0
            for c in range(6):
                nn += npv[c] * hinv_j[c] * npv[c]
            dd = nn
            for q2 in range(kj):
                s = 0.0
                for c in range(6):
                    s += Vj[q2, c] * npv[c]
                lrow[q2] = s
                dd -= s * s
            own_dep = kj == 6 or not dd > _DEP_TOL * nn
            zn = 0.0
            if own_dep:
                for c in range(6):
                    rnu[c] = 0.0
            else:
                for c in range(6):
                    s = hinv_j[c] * npv[c]
                    for q2 in range(kj):
                        s -= Vj[q2, c] * lrow[q2]
                    a[c] = s
                _w_mul(drone[j, 0:3], a, cw)
                _solve6(LM, cw, rnu)
                zn = dd
                for c in range(6):
                    zn -= cw[c] * rnu[c]
            dep = own_dep or not zn > _DEP_TOL * nn
            # directions: r_i (multipliers, -), z_i (primal) of every drone; dual step bound
            t1 = _INF
            bl = -1
            bj = int(np.int64(-1))
            for i in range(n):
                ki = ws_i[i, 0]
                wf = ws_f[i]
                _wt_mul(drone[i, 0:3], rnu, q)
                for c in range(6):
                    q[c] = -q[c]
                if i == j:
                    for c in range(6):
                        q[c] += npv[c]
                for q2 in range(ki):
                    s = 0.0
                    for c in range(6):
                        s += wf[_V + q2, c] * q[c]
                    vw[q2] = s
                for c in range(6):
                    s = drone[i, 9 + c] * q[c]
                    for q2 in range(ki):
                        s -= wf[_V + q2, c] * vw[q2]
                    wf[_Z, c] = s
                if ki == 0:
                    continue
                r = wf[_R]
                _back(wf[_L : _L + 6], ki, vw, r)
                for q2 in range(ki):
                    if r[q2] > 0.0:
                        tt = wf[_U, q2] / r[q2]
                        if tt < t1:
                            t1 = tt
                            bl = i
                            bj = q2
            if dep:
                if bl < 0:
                    infeasible = True
                    if not soft:
                        _store_certificate(rows, drone, ws_f, ws_i, j, p, side, npv, rnu, scr)
                    break
                t = t1
            else:
                t = min(t1, -sp / zn)
            for i in range(n):
                ki = ws_i[i, 0]
                wf = ws_f[i]
                for q2 in range(ki):
                    wf[_U, q2] -= t * wf[_R, q2]
                if not dep:
                    for c in range(6):
                        wf[_F, c] += t * wf[_Z, c]
            up += t
            if not dep and t >= -sp / zn:
                # full step: row p joins drone j's working set
                piv = math.sqrt(dd)
                wf = ws_f[j]
                L = wf[_L : _L + 6]
                g = wf[_GAM]
                for q2 in range(kj):
                    L[kj, q2] = lrow[q2]
                L[kj, kj] = piv
                gk = bp
                for c in range(6):
                    Vj[kj, c] = a[c] / piv
                for q2 in range(kj):
                    gk -= lrow[q2] * g[q2]
                g[kj] = gk / piv
                _w_mul(drone[j, 0:3], Vj[kj], w)
                _add_share(wf[_P : _P + 6], M, w)
                code_p = 2 * p + side
                ws_i[j, 2 + kj] = code_p
                ws_i[j, 0] = kj + 1
                ws_i[j, 1] |= 1 << code_p
                wf[_U, kj] = up
                _chol6(M, LM, floor)
                assembled = False
                added = True
                break
            # partial step: the blocking row leaves its drone's working set
            if not dep:
                sp += t * zn
            _drop(rows[bl], drone[bl], ws_f[bl], ws_b[bl], ws_i[bl], bj, M, scr)
            _chol6(M, LM, floor)
            assembled = False
        if infeasible:
            code = _INFEASIBLE
            break
        if not added:
            break
    if code == _OK and assembled:
        scr[_M_OF, 0] = m_of
    if kept and steps == 0:  # no row added or dropped: the slot holds the final sets already
        return code, steps
    for i in range(n):
        k = ws_i[i, 0]
        ws_i[i, slot] = k
        for j in range(k):
            ws_i[i, slot + 2 + j] = ws_i[i, 2 + j]
    return code, steps


# ----------------------------------------------------------------------------- entry points
@njit(cache=True, fastmath=False)
def _prepare(
    rows: np.ndarray,
    limits: np.ndarray,
    ws_b: np.ndarray,
    up_body: np.ndarray,
    b: np.ndarray,
    shifted: bool,
) -> float:
    """Bounds of this call, ``limits - offset . up`` (and the shift's offset), into ws_b.

    ``shifted``: some mount is tilted (``params[0, P_SHIFTED]``). Returns the absolute
    feasibility tolerance of the rows (N, or N m for torque boxes).
    """
    n, m = rows.shape[0], rows.shape[1]
    bscale = 0.0
    u0, u1, u2 = up_body[0], up_body[1], up_body[2]
    if shifted:
        for i in range(n):
            for r in range(m):
                off = rows[i, r, 6] * u0 + rows[i, r, 7] * u1 + rows[i, r, 8] * u2
                for c in range(6):
                    off += rows[i, r, 11 + c] * b[c]
                off += rows[i, r, 17] * u0 + rows[i, r, 18] * u1 + rows[i, r, 19] * u2
                lo = limits[i, r, 0] - off
                hi = limits[i, r, 1] - off
                ws_b[i, 0, r] = lo
                ws_b[i, 1, r] = hi
                bscale = max(bscale, abs(lo), abs(hi))
        return _PTOL * (1.0 + bscale)
    # every mount level (P_SHIFTED 0): the box rows' offset columns are 0, so their offset is
    # the zero z (its sign as the full sum gives it) and their sums are skipped; their scale
    # is kept in a maximum of its own (of values >= 0 or NaN, which max skips in any order:
    # the same bscale) so that it does not wait for the thrust rows' one
    z = 0.0 * u0 + 0.0 * u1 + 0.0 * u2
    bbox = 0.0
    for i in range(n):
        for r in range(4):
            off = rows[i, r, 6] * u0 + rows[i, r, 7] * u1 + rows[i, r, 8] * u2
            lo = limits[i, r, 0] - off
            hi = limits[i, r, 1] - off
            ws_b[i, 0, r] = lo
            ws_b[i, 1, r] = hi
            bscale = max(bscale, abs(lo), abs(hi))
        for r in range(4, m):
            lo = limits[i, r, 0] - z
            hi = limits[i, r, 1] - z
            ws_b[i, 0, r] = lo
            ws_b[i, 1, r] = hi
            bbox = max(bbox, abs(lo), abs(hi))
    return _PTOL * (1.0 + max(bscale, bbox))


@njit(cache=True, fastmath=False, inline="always")
def _thrusts_residual(
    rows: np.ndarray,
    limits: np.ndarray,
    drone: np.ndarray,
    i: int,
    up_body: np.ndarray,
    F_out: np.ndarray,
    res_out: np.ndarray,
    thr_out: np.ndarray,
    bound_tol: float,
) -> bool:
    """Drone i's thrusts ``A_i F_i + C_i z_B`` into thr_out; ``W_i F_i`` off res_out.

    Returns True if the thrusts are within the margin box to ``bound_tol`` (N).
    """
    within = True
    for k in range(4):
        t = rows[i, k, 6] * up_body[0] + rows[i, k, 7] * up_body[1] + rows[i, k, 8] * up_body[2]
        for c in range(6):
            t += rows[i, k, c] * F_out[i, c]
        thr_out[i, k] = t
        if t < limits[i, k, 0] - bound_tol or t > limits[i, k, 1] + bound_tol:
            within = False
    d0, d1, d2 = drone[i, 0], drone[i, 1], drone[i, 2]
    f0, f1, f2 = F_out[i, 0], F_out[i, 1], F_out[i, 2]
    res_out[0] -= f0
    res_out[1] -= f1
    res_out[2] -= f2
    res_out[3] -= d1 * f2 - d2 * f1 + F_out[i, 3]
    res_out[4] -= d2 * f0 - d0 * f2 + F_out[i, 4]
    res_out[5] -= d0 * f1 - d1 * f0 + F_out[i, 5]
    return within


@njit(cache=True, fastmath=False)
def _add_shift(
    drone: np.ndarray, i: int, b: np.ndarray, up_body: np.ndarray, F_out: np.ndarray
) -> None:
    """``F_out[i] += S_i [b; up]``: the tilted mounts' shift of drone i (payload axes)."""
    for r in range(6):
        o = 15 + 9 * r
        t = drone[i, o + 6] * up_body[0] + drone[i, o + 7] * up_body[1]
        t += drone[i, o + 8] * up_body[2]
        for c in range(6):
            t += drone[i, o + c] * b[c]
        F_out[i, r] += t


@njit(cache=True, fastmath=False)
def _collect(
    rows: np.ndarray,
    limits: np.ndarray,
    drone: np.ndarray,
    ws_f: np.ndarray,
    b: np.ndarray,
    up_body: np.ndarray,
    F_out: np.ndarray,
    res_out: np.ndarray,
    thr_out: np.ndarray,
    bound_tol: float,
    shifted: bool,
) -> bool:
    """The solution in ws_f plus the shift, boxes clipped, into F_out; thrusts; ``b - W F``.

    Returns True if every thrust is within its margin box to ``bound_tol``.
    """
    n, m = rows.shape[0], rows.shape[1]
    # F_i, up and the residual in locals (each box clips its component of F_i, picked by a
    # branch): to LLVM every store into F_out, thr_out or res_out may alias every other array,
    # which would load them again after each; the clipping and _thrusts_residual's arithmetic
    # in their order (the same results to the bit)
    u0, u1, u2 = up_body[0], up_body[1], up_body[2]
    res0, res1, res2, res3, res4, res5 = b[0], b[1], b[2], b[3], b[4], b[5]
    within = True
    for i in range(n):
        if shifted:
            for c in range(6):
                F_out[i, c] = ws_f[i, _F, c]
            _add_shift(drone, i, b, up_body, F_out)
            f0, f1, f2 = F_out[i, 0], F_out[i, 1], F_out[i, 2]
            f3, f4, f5 = F_out[i, 3], F_out[i, 4], F_out[i, 5]
        else:
            f0, f1, f2 = ws_f[i, _F, 0], ws_f[i, _F, 1], ws_f[i, _F, 2]
            f3, f4, f5 = ws_f[i, _F, 3], ws_f[i, _F, 4], ws_f[i, _F, 5]
        for r in range(4, m):
            comp = int(rows[i, r, 10])
            lo, hi = limits[i, r, 0], limits[i, r, 1]
            if comp == 0:
                f0 = min(max(f0, lo), hi)
            elif comp == 1:
                f1 = min(max(f1, lo), hi)
            elif comp == 2:
                f2 = min(max(f2, lo), hi)
            elif comp == 3:
                f3 = min(max(f3, lo), hi)
            elif comp == 4:
                f4 = min(max(f4, lo), hi)
            elif comp == 5:
                f5 = min(max(f5, lo), hi)
        F_out[i, 0] = f0
        F_out[i, 1] = f1
        F_out[i, 2] = f2
        F_out[i, 3] = f3
        F_out[i, 4] = f4
        F_out[i, 5] = f5
        for k in range(4):
            t = rows[i, k, 6] * u0 + rows[i, k, 7] * u1 + rows[i, k, 8] * u2
            t += rows[i, k, 0] * f0
            t += rows[i, k, 1] * f1
            t += rows[i, k, 2] * f2
            t += rows[i, k, 3] * f3
            t += rows[i, k, 4] * f4
            t += rows[i, k, 5] * f5
            thr_out[i, k] = t
            if t < limits[i, k, 0] - bound_tol or t > limits[i, k, 1] + bound_tol:
                within = False
        res0, res1, res2, res3, res4, res5 = _sub_w(
            drone, i, res0, res1, res2, res3, res4, res5, f0, f1, f2, f3, f4, f5
        )
    res_out[0] = res0
    res_out[1] = res1
    res_out[2] = res2
    res_out[3] = res3
    res_out[4] = res4
    res_out[5] = res5
    return within


@njit(cache=True, fastmath=False, inline="always")
def allocate_body(
    model: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    work: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    wrench_body: np.ndarray,
    up_body: np.ndarray,
    F_out: np.ndarray,
    res_out: np.ndarray,
    thr_out: np.ndarray,
    info: np.ndarray,
) -> int:
    """The two-stage allocation of ``QpAllocator.allocate``, payload axes.

    Hard stage (``W F = b``); if it is solved, within the bounds (``BOUND_TOL``) and exact
    (``WRENCH_TOL``): ok. Else the soft stage (slack): ok or best_effort by its residual, if
    within the bounds. Else the weighted pseudo-inverse: solver_failed (and the warm starts
    are forgotten). The simple boxes are clipped as the Python path does. Each stage starts
    from its own final working sets of the previous call (the soft stage from the hard
    stage's if it did not run then), kept in ``work``: in a run of unreachable demands the
    hard stage meets its infeasibility again in a few steps.

    Args:
        model: ``(rows, limits, drone, params)``, see the module docstring.
        work: ``(ws_f, ws_i, ws_b, scratch)``, see the module docstring.
        wrench_body: desired object wrench ``F_o^B`` about the CG, payload axes (N, N m), (6,).
        up_body: world up in payload axes ``R^T e_z``, (3,).
        F_out: contact wrenches ``F_i^B`` at each mount, payload axes (N, N m), (n, 6), written.
        res_out: unallocated wrench ``F_o^B - W F`` (N, N m), (6,), written.
        thr_out: implied rotor thrusts (N), (n, 4), written.
        info: (4,) int64, written: hard-stage steps and code, soft-stage steps and code
            (:data:`STAGE_CODES`; ``not run`` when skipped); steps count working-set rows
            added or dropped.

    Returns:
        ``STATUS_OK``, ``STATUS_BEST_EFFORT`` or ``STATUS_SOLVER_FAILED``.

    """
    rows, limits, drone, params = model
    ws_f, ws_i, ws_b, scr = work
    n = rows.shape[0]
    b = wrench_body
    shifted = params[0, P_SHIFTED] != 0.0
    tol_base = _prepare(rows, limits, ws_b, up_body, b, shifted)
    bound_tol = params[0, P_BOUND_TOL]
    tol_w = params[0, P_WRENCH_TOL] * max(1.0, _norm6(b))
    info[0] = 0
    info[1] = _NOT_RUN
    info[2] = 0
    info[3] = _NOT_RUN
    for stage in range(2):  # 0: hard, 1: soft (one call site each: shorter compile)
        soft = stage == 1
        if soft and ws_i[0, _SLOT_SOFT + 1] == 0:  # start from the hard stage's final sets
            for i in range(n):
                ws_i[i, _SLOT_SOFT] = ws_i[i, 0]
                for j in range(6):
                    ws_i[i, _SLOT_SOFT + 2 + j] = ws_i[i, 2 + j]
        slot = _SLOT_SOFT if soft else _SLOT_HARD
        if not soft and _certified_infeasible(b, ws_f, ws_i, ws_b, scr):
            info[1] = _INFEASIBLE
            continue
        if not soft:
            scr[_CERT_ROW, 0] = 0.0  # the stage stores a new one if it finds infeasibility
        code, steps = _stage(
            soft, b, rows, drone, params, ws_f, ws_i, ws_b, scr, tol_base, slot, True
        )
        if soft:
            ws_i[0, _SLOT_SOFT + 1] = 1
        info[2 * stage] = steps
        info[2 * stage + 1] = code
        if code != _OK:
            continue
        within = _collect(
            rows, limits, drone, ws_f, b, up_body, F_out, res_out, thr_out, bound_tol, shifted
        )
        exact = _norm6(res_out) <= tol_w
        if within and (soft or exact):
            if not soft:
                ws_i[0, _SLOT_SOFT + 1] = 0  # the soft stage's working sets are out of date
            return STATUS_OK if exact else STATUS_BEST_EFFORT
        info[2 * stage + 1] = _BOUNDS_VIOLATED if not within else _RESIDUAL
    # weighted pseudo-inverse F_i = H_i^-1 W_i^T G^-1 b; forget the working sets
    scr[_CERT_ROW, 0] = 0.0
    scr[_M_OF, 0] = 0.0
    for i in range(n):
        for j in range(WS_I_COLS):
            ws_i[i, j] = 0
        for r in range(6):
            for c in range(6):
                ws_f[i, _P + r, c] = 0.0
    mu = scr[36]
    q = scr[45]
    _solve6(params[7:13], b, mu)
    for c in range(6):
        res_out[c] = b[c]
    for i in range(n):
        _wt_mul(drone[i, 0:3], mu, q)
        for c in range(6):
            F_out[i, c] = drone[i, 9 + c] * q[c]
        if shifted:
            _add_shift(drone, i, b, up_body, F_out)
        _thrusts_residual(rows, limits, drone, i, up_body, F_out, res_out, thr_out, bound_tol)
    return STATUS_SOLVER_FAILED


@njit(cache=True, fastmath=False, inline="always")
def allocate_world(
    rows: np.ndarray,
    limits: np.ndarray,
    drone: np.ndarray,
    params: np.ndarray,
    ws_f: np.ndarray,
    ws_i: np.ndarray,
    ws_b: np.ndarray,
    scratch: np.ndarray,
    R: np.ndarray,
    wrench_world: np.ndarray,
    F_world: np.ndarray,
    res_world: np.ndarray,
    thrusts: np.ndarray,
    active: np.ndarray,
    info: np.ndarray,
) -> int:
    """:func:`allocate_body` in world axes, into the outputs of ``AllocationResult``.

    Args:
        rows: constraint rows (n, m, 20), see the module docstring.
        limits: row bounds before offsets (n, m, 2).
        drone: mount vectors, weights and shifts (n, 69).
        params: scalars, G and its Cholesky factor (13, 6).
        ws_f: per-drone solver state (n, 23, 6).
        ws_i: working sets (n, 8), int64.
        ws_b: bounds of the call (n, 2, m).
        scratch: (SCRATCH_ROWS, 6).
        R: payload attitude ``R_world_body`` (3, 3).
        wrench_world: desired object wrench ``F_o^d`` about the CG, world axes (N, N m), (6,).
        F_world: written: contact wrenches ``F_i^d`` at each mount, world axes (n, 6).
        res_world: written: unallocated wrench ``F_o^d - W F^d``, world axes (6,).
        thrusts: written: implied rotor thrusts (N), (n, 4).
        active: written: per rotor -1 at/below its lower margin bound (to ``BOUND_TOL``; also
            a dead rotor), +1 at/above the upper, else 0; int8 (n, 4).
        info: written: see :func:`allocate_body`, int64 (4,).

    Returns:
        The :func:`allocate_body` status, or ``STATUS_NON_FINITE`` (nothing solved, outputs
        untouched) if R or the wrench is not finite.

    """
    n = rows.shape[0]
    for r in range(3):
        for c in range(3):
            if not math.isfinite(R[r, c]):
                return STATUS_NON_FINITE
    for c in range(6):
        if not math.isfinite(wrench_world[c]):
            return STATUS_NON_FINITE
    wb = scratch[48]
    up = scratch[49]
    resb = scratch[50]
    for c in range(3):
        wb[c] = R[0, c] * wrench_world[0] + R[1, c] * wrench_world[1] + R[2, c] * wrench_world[2]
        wb[3 + c] = (
            R[0, c] * wrench_world[3] + R[1, c] * wrench_world[4] + R[2, c] * wrench_world[5]
        )
        up[c] = R[2, c]
    status = allocate_body(
        (rows, limits, drone, params),
        (ws_f, ws_i, ws_b, scratch),
        wb,
        up,
        F_world,
        resb,
        thrusts,
        info,
    )
    for r in range(3):
        res_world[r] = R[r, 0] * resb[0] + R[r, 1] * resb[1] + R[r, 2] * resb[2]
        res_world[3 + r] = R[r, 0] * resb[3] + R[r, 1] * resb[4] + R[r, 2] * resb[5]
    tol = params[0, P_BOUND_TOL]
    # R in locals: to LLVM each store into F_world may alias R (loaded again after each)
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    for i in range(n):
        f0, f1, f2 = F_world[i, 0], F_world[i, 1], F_world[i, 2]
        t0, t1, t2 = F_world[i, 3], F_world[i, 4], F_world[i, 5]
        F_world[i, 0] = r00 * f0 + r01 * f1 + r02 * f2
        F_world[i, 1] = r10 * f0 + r11 * f1 + r12 * f2
        F_world[i, 2] = r20 * f0 + r21 * f1 + r22 * f2
        F_world[i, 3] = r00 * t0 + r01 * t1 + r02 * t2
        F_world[i, 4] = r10 * t0 + r11 * t1 + r12 * t2
        F_world[i, 5] = r20 * t0 + r21 * t1 + r22 * t2
        for k in range(4):
            t = thrusts[i, k]
            if t <= limits[i, k, 0] + tol:
                active[i, k] = -1
            elif t >= limits[i, k, 1] - tol:
                active[i, k] = 1
            else:
                active[i, k] = 0
    return status


@njit(cache=True, fastmath=False)
def solve_stage(
    model: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    work: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    b: np.ndarray,
    soft: bool,
    refactor: bool,
    F_out: np.ndarray,
    nu_out: np.ndarray,
) -> tuple[int, int]:
    """One stage alone, with the bounds as given in ``model``'s limits (offsets ignored).

    Args:
        model: ``(rows, limits, drone, params)``.
        work: ``(ws_f, ws_i, ws_b, scratch)``; the working sets warm-start the solve.
        b: right-hand side of the coupling equalities (6,).
        soft: False for the hard stage ``W F = b``, True for ``W F + e = b`` with slack.
        refactor: True if ws_i's working sets were set from outside (factors stale); the
            stage starts from its own saved working sets (hard or soft slot).
        F_out: the drones' solutions ``F_i`` (n, 6), written.
        nu_out: the coupling multipliers (6,), written (``e = nu / s`` with the slack).

    Returns:
        ``(code, GI steps)``, code as in :data:`STAGE_CODES`.

    """
    rows, limits, drone, params = model
    ws_f, ws_i, ws_b, scr = work
    n = rows.shape[0]
    tol_base = _prepare(rows, limits, ws_b, np.zeros(3), b, False)
    slot = _SLOT_SOFT if soft else _SLOT_HARD
    code, steps = _stage(
        soft, b, rows, drone, params, ws_f, ws_i, ws_b, scr, tol_base, slot, not refactor
    )
    for i in range(n):
        for c in range(6):
            F_out[i, c] = ws_f[i, _F, c]
    for c in range(6):
        nu_out[c] = scr[36, c]
    return code, steps


# ----------------------------------------------------------------------------- Python side
@dataclass
class KernelData:
    """Model and workspace arrays of the compiled allocation (see the module docstring).

    Attributes:
        rows: (n, m, 20) constraint rows, thrust offsets, inverse norms, box components, shifts.
        limits: (n, m, 2) row bounds before the weight offset (N; N m for torque boxes).
        drone: (n, 69) mount vectors (m, B axes), cost weights, their inverses, shifts.
        params: (13, 6) scalars, ``G`` and its Cholesky factor.
        ws_f: (n, 23, 6) per-drone solver state.
        ws_i: (n, 8) int64 working sets (the warm start).
        ws_b: (n, 2, m) bounds of the current call.
        scratch: (SCRATCH_ROWS, 6) scratch.

    """

    rows: FloatArray
    limits: FloatArray
    drone: FloatArray
    params: FloatArray
    ws_f: FloatArray
    ws_i: np.ndarray
    ws_b: FloatArray
    scratch: FloatArray

    @property
    def n(self) -> int:
        """Number of drones."""
        return int(self.rows.shape[0])

    @property
    def model(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(rows, limits, drone, params)``."""
        return (self.rows, self.limits, self.drone, self.params)

    @property
    def work(self) -> tuple[FloatArray, np.ndarray, FloatArray, FloatArray]:
        """``(ws_f, ws_i, ws_b, scratch)``."""
        return (self.ws_f, self.ws_i, self.ws_b, self.scratch)

    def set_thrust_box(self, lo: FloatArray, hi: FloatArray) -> None:
        """Set the thrust rows' bounds (N), each shape (4n,): the health-scaled margin box."""
        self.limits[:, :4, 0] = np.reshape(lo, (self.n, 4))
        self.limits[:, :4, 1] = np.reshape(hi, (self.n, 4))

    def reset_warm_start(self) -> None:
        """Forget the working sets and the certificate: the next solve starts afresh."""
        self.ws_i[:] = 0
        self.ws_f[:] = 0.0
        self.scratch[:] = 0.0

    def set_payload(
        self, d_body: FloatArray, slack_penalty: float, shift: FloatArray | None = None
    ) -> None:
        """Rewrite, in place, what depends on the payload's CG, and forget the warm start.

        The arguments are :func:`make_kernel_data`'s of the same names, for the moved CG: the
        mount vectors, ``G`` and its factor, the slack's weight, the tilted mounts' shift and
        its row offsets; the rotor rows, weights, boxes and thrust box stay. The same arrays
        as :func:`make_kernel_data` builds for them (it calls this), so a run loop that holds
        them sees the new model (estimation's feedback).
        """
        n = self.n
        d = np.ascontiguousarray(d_body, dtype=np.float64).reshape(n, 3)
        S = np.zeros((n, 6, 9)) if shift is None else np.asarray(shift, dtype=np.float64)
        set_payload_arrays(
            self.drone, self.rows, self.params, self.ws_i, self.ws_f, self.scratch, d,
            np.ascontiguousarray(S).reshape(n, 6, 9), shift is not None and bool(np.any(S)),
            float(slack_penalty),
        )  # fmt: skip


@register_jitable
def set_payload_arrays(
    drone: np.ndarray,  # (n, DRONE_COLS) KernelData.drone, rewritten in place
    rows: np.ndarray,  # (n, m, ROW_COLS) KernelData.rows: the shift's offsets rewritten
    params: np.ndarray,  # (PARAM_ROWS, 6) KernelData.params: slack, G, its factor
    ws_i: np.ndarray,  # KernelData's warm start, forgotten
    ws_f: np.ndarray,
    scratch: np.ndarray,
    d_body: np.ndarray,  # (n, 3) CG to mount vectors, payload axes (m)
    shift: np.ndarray,  # (n, 6, 9) each drone's rows of the tilted mounts' shift (zeros: level)
    shifted: bool,  # some mount is tilted (the shift is used)
    slack_penalty: float,  # the soft stage's slack weight s
) -> None:
    """:meth:`KernelData.set_payload`'s arithmetic (plain Python, or inline in a kernel).

    The mount vectors, ``G = sum_i W_i H_i^-1 W_i^T`` (:func:`~ct_pin.model.grasp.grasp_gram`
    on the weights ``h``) and its Cholesky factor, the slack's weight, the shift and each row's
    offsets ``c^T S_i`` (the row's normal times the drone's shift); the warm start is zeroed.
    """
    # element by element: numba compiles each broadcasting slice assignment into a loop nest
    # of its own, seconds of a cold compile for these few copies
    for i in range(d_body.shape[0]):
        for k in range(3):
            drone[i, k] = d_body[i, k]
        for r in range(6):
            for j in range(9):
                drone[i, 15 + 9 * r + j] = shift[i, r, j]
        for row in range(rows.shape[1]):
            for j in range(9):
                acc = 0.0
                if shifted:  # the offsets c^T S_i; zero with level mounts
                    for c in range(6):
                        acc += rows[i, row, c] * shift[i, c, j]
                rows[i, row, 11 + j] = acc
    G = np.empty((6, 6))
    grasp_gram(d_body, drone[:, 3:9], G)
    params[0, P_SLACK] = slack_penalty
    scale = 0.0
    for k in range(6):
        scale = max(scale, G[k, k])
    params[0, P_G_SCALE] = scale
    params[0, P_PIV_TOL] = 1e-10 * scale
    params[0, P_SHIFTED] = 1.0 if shifted else 0.0
    L = np.linalg.cholesky(G)
    for j in range(6):
        for k in range(6):
            params[1 + j, k] = G[j, k]
            params[7 + j, k] = L[j, k]
    ws_i.fill(0)
    ws_f.fill(0.0)
    scratch.fill(0.0)


def make_kernel_data(
    A3: FloatArray,
    C: FloatArray,
    d_body: FloatArray,
    weights: FloatArray,
    box_index: np.ndarray,
    box_bound: FloatArray,
    slack_penalty: float,
    bound_tol: float,
    wrench_tol: float,
    shift: FloatArray | None = None,
) -> KernelData:
    """Pack the allocation model for the compiled solver.

    Args:
        A3: thrusts per unit contact wrench, payload axes (1/m for torques), shape (n, 4, 6).
        C: thrust offsets per unit "world up in B axes" vector (N), shape (4n, 3).
        d_body: CG to mount vectors, payload axes (m), shape (n, 3).
        weights: cost weights of the components of F, shape (6n,) (``[w_f x3, w_t x3]`` per
            drone, > 0).
        box_index: indices into F (6n) with a simple symmetric bound, shape (nb,); every drone
            must have the same number of them.
        box_bound: their bounds (N or N m, >= 0), shape (nb,).
        slack_penalty: cost weight s of the soft stage's slack.
        bound_tol: absolute tolerance on the thrust bounds (N).
        wrench_tol: relative tolerance on the unallocated wrench.
        shift: the tilted mounts' shift (6n, 9) of ``F = x + shift [b; up]``
            (:func:`ct_pin.control.allocation.tilted_mount_shift`, in the null space of W), or
            None (every mount level): the solver then solves for x, the bounds offset by it.

    Returns:
        The arrays, with a zero thrust box (set it with :meth:`KernelData.set_thrust_box`).

    Raises:
        ValueError: if the drones have different numbers of simple bounds or a row is zero.

    """
    A3 = np.asarray(A3, dtype=np.float64)
    n = A3.shape[0]
    box_index = np.asarray(box_index, dtype=np.intp)
    per_drone: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for idx, bound in zip(box_index, np.asarray(box_bound, dtype=np.float64), strict=True):
        per_drone[int(idx) // 6].append((int(idx) % 6, float(bound)))
    nbox = {len(p) for p in per_drone}
    if len(nbox) != 1:
        raise ValueError(f"every drone needs the same number of simple bounds, got {nbox}")
    m = 4 + nbox.pop()
    if 2 * m > 62:
        raise ValueError(f"at most 31 rows per drone, got {m}")
    rows = np.zeros((n, m, ROW_COLS))
    limits = np.zeros((n, m, 2))
    Cn = np.asarray(C, dtype=np.float64).reshape(n, 4, 3)
    for i in range(n):
        rows[i, :4, :6] = A3[i]
        rows[i, :4, 6:9] = Cn[i]
        rows[i, :4, 10] = -1.0
        for j, (comp, bound) in enumerate(per_drone[i]):
            rows[i, 4 + j, comp] = 1.0
            rows[i, 4 + j, 10] = comp
            limits[i, 4 + j] = (-bound, bound)
    norms = np.linalg.norm(rows[:, :, :6], axis=2)
    if np.any(norms <= 0):
        raise ValueError("a constraint row of the allocation QP is zero")
    rows[:, :, 9] = 1.0 / norms
    h = np.asarray(weights, dtype=np.float64).reshape(n, 6)
    drone = np.zeros((n, DRONE_COLS))
    drone[:, 3:9] = h
    drone[:, 9:15] = 1.0 / h
    params = np.zeros((PARAM_ROWS, 6))
    params[0, P_BOUND_TOL] = bound_tol
    params[0, P_WRENCH_TOL] = wrench_tol
    data = KernelData(
        rows=rows,
        limits=limits,
        drone=drone,
        params=params,
        ws_f=np.zeros((n, WS_F_ROWS, 6)),
        ws_i=np.zeros((n, WS_I_COLS), dtype=np.int64),
        ws_b=np.zeros((n, 2, m)),
        scratch=np.zeros((SCRATCH_ROWS, 6)),
    )
    data.set_payload(d_body, slack_penalty, shift)  # the mounts, G and the shift
    return data


def stage_detail(info: np.ndarray) -> str:
    """``hard equality: ...; with slack: ...`` from :func:`allocate_body`'s info array."""
    parts = [f"hard equality: structured: {STAGE_CODES[int(info[1])]} ({int(info[0])} steps)"]
    if int(info[3]) != _NOT_RUN:
        parts.append(f"with slack: structured: {STAGE_CODES[int(info[3])]} ({int(info[2])} steps)")
    return "; ".join(parts)


class StructuredQp:
    """One stage of the allocation QP on the compiled solver, interface of ``_DirectDaqp``.

    ``solve(lower, upper)`` takes the row bounds of ``_AllocationModel.constraint_matrix``:
    ``[equality (6): l = u = b; thrusts (4n, offsets included); boxes (nb, in box_index
    order)]`` and returns ``x = F`` (6n), or ``[F; e]`` (6n + 6) with the slack, ``e = b - W
    F``. Each solve is warm-started from the previous one's working sets.

    Args:
        A3: thrusts per unit contact wrench, payload axes, shape (n, 4, 6).
        d_body: CG to mount vectors, payload axes (m), shape (n, 3).
        weights: cost weights of F, shape (6n,).
        box_index: indices into F with a simple bound, shape (nb,).
        box_bound: their bounds, shape (nb,) (replaced by the bounds given to ``solve``).
        slack_penalty: cost weight of the slack.
        with_slack: solve the soft stage (slack e) instead of the hard one.

    """

    def __init__(
        self,
        A3: FloatArray,
        d_body: FloatArray,
        weights: FloatArray,
        box_index: np.ndarray,
        box_bound: FloatArray,
        slack_penalty: float,
        with_slack: bool,
    ) -> None:
        n = int(np.shape(A3)[0])
        self._data = make_kernel_data(
            A3, np.zeros((4 * n, 3)), d_body, weights, box_index, box_bound, slack_penalty, 0, 0
        )
        self._with_slack = with_slack
        self._n = n
        self._refactor = False
        box_index = np.asarray(box_index, dtype=np.intp)
        m = self._data.rows.shape[1]
        # row of l/u (after the 6 equalities) -> (drone, row of that drone)
        self._drone_of = np.zeros(4 * n + box_index.size, dtype=np.intp)
        self._row_of = np.zeros(4 * n + box_index.size, dtype=np.intp)
        self._drone_of[: 4 * n] = np.repeat(np.arange(n), 4)
        self._row_of[: 4 * n] = np.tile(np.arange(4), n)
        seen = np.zeros(n, dtype=np.intp)
        for j, idx in enumerate(box_index):
            i = int(idx) // 6
            self._drone_of[4 * n + j] = i
            self._row_of[4 * n + j] = 4 + seen[i]
            seen[i] += 1
        if not np.all(seen == m - 4):  # pragma: no cover - make_kernel_data checks this
            raise ValueError("inconsistent box_index")
        self._F = np.zeros((n, 6))
        self._nu = np.zeros(6)
        #: GI steps of the last solve.
        self.last_steps = 0

    def solve(self, lower: FloatArray, upper: FloatArray) -> tuple[FloatArray | None, str]:
        """Return ``(x, status)``; x None unless the stage was solved."""
        lower = np.asarray(lower, dtype=np.float64)
        upper = np.asarray(upper, dtype=np.float64)
        b = np.ascontiguousarray(lower[:6])
        lim = self._data.limits
        lim[self._drone_of, self._row_of, 0] = lower[6:]
        lim[self._drone_of, self._row_of, 1] = upper[6:]
        code, steps = solve_stage(
            self._data.model,
            self._data.work,
            b,
            self._with_slack,
            self._refactor,
            self._F,
            self._nu,
        )
        self._refactor = False
        self.last_steps = int(steps)
        if code != _OK:
            return None, f"structured: {STAGE_CODES[code]} ({steps} steps)"
        F = self._F.ravel().copy()
        if not self._with_slack:
            return F, f"structured: optimal ({steps} steps)"
        d = self._data.drone[:, :3]
        f, tau = self._F[:, :3], self._F[:, 3:]
        W_F = np.concatenate([f.sum(axis=0), (np.cross(d, f) + tau).sum(axis=0)])
        return np.concatenate([F, b - W_F]), f"structured: optimal ({steps} steps)"

    def restart_from(self, x: FloatArray) -> None:
        """Warm-start the next solve at x.

        Each drone's working set becomes the rows that x meets with equality under the last
        bounds (x: F (6n), or [F; e] with the slack).
        """
        F = np.reshape(np.asarray(x, dtype=np.float64)[: 6 * self._n], (self._n, 6))
        rows, lim, ws_i = self._data.rows, self._data.limits, self._data.ws_i
        slot = _SLOT_SOFT if self._with_slack else _SLOT_HARD
        ws_i[:, slot : slot + 8] = 0
        for i in range(self._n):
            a = rows[i, :, :6] @ F[i]
            k = 0
            for r in range(rows.shape[1]):
                tol = 1e-9 * (1.0 + abs(a[r]))
                for side in (0, 1):
                    if k < 6 and abs(a[r] - lim[i, r, side]) <= tol:
                        ws_i[i, slot + 2 + k] = 2 * r + side
                        k += 1
                        break
            ws_i[i, slot] = k
        self._refactor = True
