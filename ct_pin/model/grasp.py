"""The grasp matrix of eq. 5-7 and its (weighted) pseudo-inverse.

``W_i = [[I, 0], [hat(d_i), I]]`` maps drone i's contact wrench ``F_i = [f_i; tau_i]`` (at its
mount point) to its contribution to the object wrench about the CG; ``d_i`` is the vector from
the CG to mount i. ``F_o = W @ F`` with ``F = [F_1; ...; F_n]``.

numpy, except what on-line estimation's feedback runs at its rate in compiled code: the moved
pseudo-inverse (:func:`shift_pseudo_inverse_into`, a kernel that :func:`shifted_pseudo_inverse`
calls) and ``W M^-1 W^T`` (:func:`grasp_gram`, plain Python to a Python caller), each written
once.
"""

from __future__ import annotations

import numpy as np

from ct_pin.errors import AllocationError
from ct_pin.jit import njit, register_jitable
from ct_pin.spatial import FloatArray, skew


def grasp_matrix(d_cg_mounts: FloatArray) -> FloatArray:
    """Build ``W = [W_1 ... W_n]`` (eq. 6-7).

    Args:
        d_cg_mounts: vectors from the CG to each mount point, shape (n, 3), in the axes the
            wrenches are expressed in (m).

    Returns:
        W, shape (6, 6n).
    """
    d = np.asarray(d_cg_mounts, dtype=np.float64)
    n = d.shape[0]
    W = np.zeros((6, 6 * n))
    for i in range(n):
        W[:3, 6 * i : 6 * i + 3] = np.eye(3)
        W[3:, 6 * i : 6 * i + 3] = skew(d[i])
        W[3:, 6 * i + 3 : 6 * i + 6] = np.eye(3)
    return W


def pseudo_inverse(W: FloatArray) -> FloatArray:
    """Right pseudo-inverse ``W^T (W W^T)^-1`` of eq. 22, shape (6n, 6).

    Raises:
        AllocationError: if W does not have full row rank 6.
    """
    return weighted_pseudo_inverse(W, np.ones(W.shape[1]))


def weighted_pseudo_inverse(W: FloatArray, weights: FloatArray) -> FloatArray:
    """Weighted minimum-norm right inverse: ``argmin F^T diag(weights) F  s.t.  W F = b``.

    The solution is ``F = M^-1 W^T (W M^-1 W^T)^-1 b`` with ``M = diag(weights)``.

    Args:
        W: grasp matrix, shape (6, 6n).
        weights: positive weight per entry of F, shape (6n,).

    Returns:
        The (6n, 6) matrix mapping b to F.

    Raises:
        AllocationError: if a weight is not positive or W lacks full row rank.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (W.shape[1],) or not np.all(w > 0) or not np.all(np.isfinite(w)):
        raise AllocationError(
            f"allocation weights must be {W.shape[1]} positive finite numbers, got {w!r}"
        )
    Minv_Wt = W.T / w[:, None]
    G = W @ Minv_Wt
    if np.linalg.matrix_rank(G) < 6:
        raise AllocationError(
            "the grasp matrix has rank < 6: the mounts cannot produce every object wrench "
            "(are all mounts on one line?)"
        )
    return Minv_Wt @ np.linalg.inv(G)


def shifted_pseudo_inverse(K: FloatArray, shift: FloatArray) -> FloatArray:
    """The (weighted) pseudo-inverse ``K`` of a grasp matrix, for a CG moved by ``shift``.

    ``K`` (6n, 6) maps the object wrench about a CG c to the contact wrenches (the result of
    :func:`pseudo_inverse` or :func:`weighted_pseudo_inverse` of ``grasp_matrix`` about c);
    ``shift`` (3,) is c' - c (m), in the wrenches' axes. Every ``d_i`` moves by ``-shift``, so
    ``W' = T W`` with ``T = [[1, 0], [-hat(shift), 1]]``, and (any weights) ``K' = K T^-1``:
    ``K`` applied to the wrench moved from c' to c, ``[f; tau + shift x f]``. The same matrix
    as recomputing it about c' to round-off, without the rank check (a CG shift keeps W's
    rank), at a fraction of the cost. The arithmetic is :func:`shift_pseudo_inverse_into`.
    """
    K = np.ascontiguousarray(K, dtype=np.float64)
    out = np.empty_like(K)
    shift_pseudo_inverse_into(K, np.ascontiguousarray(shift, dtype=np.float64), out)
    return out


@njit(cache=True, fastmath=False)
def shift_pseudo_inverse_into(
    K: np.ndarray,  # (m, 6) a map of the object wrench [f; tau] about the CG c (m = 6n)
    shift: np.ndarray,  # (3,) c' - c (m)
    out: np.ndarray,  # (m, 6) out: K T^-1, the same map for the CG c' (may not alias K)
) -> None:
    """:func:`shifted_pseudo_inverse`'s arithmetic: ``out = [K_f + K_tau hat(shift) | K_tau]``.

    ``T^-1 = [[1, 0], [hat(shift), 1]]``, so only the force columns change.
    """
    s0, s1, s2 = shift[0], shift[1], shift[2]
    for r in range(K.shape[0]):
        a0, a1, a2 = K[r, 3], K[r, 4], K[r, 5]
        out[r, 0] = K[r, 0] + (a1 * s2 - a2 * s1)
        out[r, 1] = K[r, 1] + (a2 * s0 - a0 * s2)
        out[r, 2] = K[r, 2] + (a0 * s1 - a1 * s0)
        out[r, 3] = a0
        out[r, 4] = a1
        out[r, 5] = a2


@register_jitable
def grasp_gram(
    d_cg_mounts: np.ndarray,  # (n, 3) CG to mount vectors (m)
    weights: np.ndarray,  # (n, 6) each drone's cost weights of [f; tau] (> 0)
    G: np.ndarray,  # (6, 6) out
) -> None:
    """``G = W M^-1 W^T = sum_i W_i diag(1 / w_i) W_i^T`` (M = diag(weights)).

    The matrix the weighted pseudo-inverse inverts (:func:`weighted_pseudo_inverse`), the QP's
    coupling and its slack's normalisation (``ct_pin.control.allocation``) stand on. The same
    in any frame the mounts are given in. Per drone, with ``D = hat(d_i)``, ``F = diag(1 /
    w_f)`` and ``Q = diag(1 / w_tau)``: ``[[F, F D^T], [D F, D F D^T + Q]]``.
    """
    for j in range(6):
        for k in range(6):
            G[j, k] = 0.0
    for i in range(d_cg_mounts.shape[0]):  # the blocks in closed form: few operations
        x, y, z = d_cg_mounts[i, 0], d_cg_mounts[i, 1], d_cg_mounts[i, 2]
        f0, f1, f2 = 1.0 / weights[i, 0], 1.0 / weights[i, 1], 1.0 / weights[i, 2]
        G[0, 0] += f0
        G[1, 1] += f1
        G[2, 2] += f2
        G[0, 4] += f0 * z  # F D^T
        G[0, 5] -= f0 * y
        G[1, 3] -= f1 * z
        G[1, 5] += f1 * x
        G[2, 3] += f2 * y
        G[2, 4] -= f2 * x
        G[3, 3] += f1 * z * z + f2 * y * y + 1.0 / weights[i, 3]  # D F D^T + Q
        G[4, 4] += f0 * z * z + f2 * x * x + 1.0 / weights[i, 4]
        G[5, 5] += f0 * y * y + f1 * x * x + 1.0 / weights[i, 5]
        G[3, 4] -= f2 * x * y
        G[3, 5] -= f1 * x * z
        G[4, 5] -= f0 * y * z
    for j in range(6):
        for k in range(j):
            G[j, k] = G[k, j]
