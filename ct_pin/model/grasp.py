"""The grasp matrix of eq. 5-7 and its (weighted) pseudo-inverse, pure numpy.

``W_i = [[I, 0], [hat(d_i), I]]`` maps drone i's contact wrench ``F_i = [f_i; tau_i]`` (at its
mount point) to its contribution to the object wrench about the CG; ``d_i`` is the vector from
the CG to mount i. ``F_o = W @ F`` with ``F = [F_1; ...; F_n]``.
"""

from __future__ import annotations

import numpy as np

from ct_pin.errors import AllocationError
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
    rank), at a fraction of the cost.
    """
    out = np.array(K, dtype=np.float64)
    out[:, :3] += K[:, 3:] @ skew(np.asarray(shift, dtype=np.float64))
    return out
