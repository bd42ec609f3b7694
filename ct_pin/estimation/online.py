"""The estimators of :mod:`ct_pin.estimation.estimators` as one compiled bank, for the run loop.

The run loop's compiled step (``ct_pin/sim/step.py``) calls :func:`bank_sample` once per
control step, after the allocation: it forms this step's regressor from the broadcast motion
(``q``, ``v`` and ``pin.aba``'s acceleration ``a``) and adds one sample to every estimator of
the bank, each from the readings it may use (``docs/estimation.md`` section 6). At the
estimation rate it calls :func:`bank_solve`. The arithmetic is that of the offline estimators,
written once: :func:`~ct_pin.estimation.regressor.body_regressor`,
:func:`~ct_pin.estimation.regressor.wrenches_to_body`,
:func:`~ct_pin.estimation.estimators.rls_gram`,
:func:`~ct_pin.estimation.estimators.rls_accumulate_gram` (``rls_accumulate``'s two halves) and
:func:`~ct_pin.estimation.estimators.rls_solve`; a test checks the in-loop estimates against
the offline estimators fed the same samples.

The bank holds k = n estimators in (n, ...) arrays; a centralised bank uses row 0 only. The
fitted parameters are the first ``p`` of ``theta = [m, m r_G, I_o]`` (``PARAMETER_SETS``:
``mass_cg_xy`` 3, ``mass_cg`` 4, ``all`` 10); the others are fixed at the belief.
"""

from __future__ import annotations

import math

import numpy as np

from ct_pin.estimation.estimators import (
    PARAMETER_SETS,
    rls_accumulate_gram,
    rls_gram,
    rls_solve,
    sample_forgetting,
)
from ct_pin.estimation.regressor import N_PARAMS, body_regressor, wrenches_to_body
from ct_pin.jit import njit

#: The bank's law (``flags[Flag.ESTIMATION]``): none, one centralised estimator, one
#: decentralised estimator per drone with the ``like_me`` or the ``share`` law.
EST_NONE, EST_CENTRALISED, EST_LIKE_ME, EST_SHARE = 0, 1, 2, 3

#: Parameters fitted per ``estimation.parameters``: the first p entries of theta.
PARAMETER_COUNT = {name: len(idx) for name, idx in PARAMETER_SETS.items()}
if any(PARAMETER_SETS[k] != tuple(range(v)) for k, v in PARAMETER_COUNT.items()):
    raise RuntimeError("ct_pin.estimation.online: a parameter set is not a prefix of theta")


#: The bank's scratch (``EST_WORK`` of the run loop's layout), flat: offsets of the full
#: regressor Y (6, 10), the scaled free columns Ys (6, p), their Gram matrix (p, p), the share
#: law's A_i Y (6, 10), the scaled target (6,), the wrench at B's origin (6,), the allocated
#: sum (6,), the acceleration and gravity in B (3,) each; then the n wrenches at the mounts.
#: One segment instead of fourteen allocations per control step.
WORK_Y, WORK_YS, WORK_GRAM, WORK_AY = 0, 60, 120, 220
WORK_B, WORK_AT_ORIGIN, WORK_S_DES, WORK_ACC, WORK_G, WORK_AT_MOUNT = 280, 286, 292, 298, 301, 304


def work_size(n: int) -> int:
    """Length of the bank's scratch for ``n`` drones (``EST_WORK``)."""
    return WORK_AT_MOUNT + 6 * n


@njit(cache=True, fastmath=False)
def _scaled(
    Y: np.ndarray,  # (6, 10) the full regressor (or A_i Y for the share law)
    p: int,
    scale: np.ndarray,  # (10,) parameter sizes
    row_scale: np.ndarray,  # (6,) row weights
    Ys: np.ndarray,  # (6, p) out: the free columns, scaled, as ``_Rls.add`` scales them
) -> None:
    for r in range(6):
        for j in range(p):
            Ys[r, j] = Y[r, j] * row_scale[r] * scale[j]


@njit(cache=True, fastmath=False)
def _add(
    Y: np.ndarray,  # (6, 10) the full regressor (or A_i Y for the share law)
    b: np.ndarray,  # (6,) the target
    p: int,
    e: int,  # the estimator
    theta_belief: np.ndarray,  # (n, 10) the priors; theta[p:] fixed at them
    row_scale: np.ndarray,  # (6,) row weights
    forgetting: float,
    Ys: np.ndarray,  # (6, p) Y's free columns, scaled (:func:`_scaled`)
    gram: np.ndarray,  # (p, p) Ys^T Ys (:func:`~ct_pin.estimation.estimators.rls_gram`)
    info: np.ndarray,  # (n, 10, 10) in place (row e's leading p x p block)
    vec: np.ndarray,  # (n, 10) in place (row e's leading p)
    bs: np.ndarray,  # (6,) scratch
    theta_now: np.ndarray,  # (n, 10) every estimator's last solved theta
    residual_ref: float,  # sample_forgetting's r_ref (N); 0: every sample forgets lambda
) -> None:
    """One sample ``Y theta = b`` into estimator ``e``, as ``_Rls.add`` does."""
    forgetting = sample_forgetting(Y, b, theta_now[e], row_scale, forgetting, residual_ref)
    for r in range(6):
        s = b[r]
        for j in range(p, N_PARAMS):
            s -= Y[r, j] * theta_belief[e, j]
        bs[r] = s * row_scale[r]
    rls_accumulate_gram(info, vec, e, gram, Ys, bs, forgetting)


@njit(cache=True, fastmath=False)
def bank_sample(
    R: np.ndarray,  # (3, 3) R_world_body of this step's q
    v: np.ndarray,  # (6,) local velocity
    a: np.ndarray,  # (6,) local spatial acceleration (pin.aba)
    law: int,  # EST_CENTRALISED, EST_LIKE_ME or EST_SHARE
    p: int,  # fitted parameters (the first p of theta)
    gravity_world: np.ndarray,  # (3,) m/s^2
    p_body_mounts: np.ndarray,  # (n, 3) the mounts in B (m)
    F_meas: np.ndarray,  # (n, 6) the sensors' readings, world, at the mounts (N, N m)
    F_des: np.ndarray,  # (n, 6) the allocated wrenches, world, at the mounts
    beliefs: bool,  # like_me: drone i's own F^d from its own belief (wrench_obj_des, cg)
    wrench_obj_des: np.ndarray,  # (n, 6) drone i's F_o^d about its believed CG, world
    p_body_cg: np.ndarray,  # (n, 3) drone i's believed CG in B (m)
    share: np.ndarray,  # (n, 6, 6) share law's A_i
    scale: np.ndarray,  # (10,)
    row_scale: np.ndarray,  # (6,)
    forgetting: float,
    theta_belief: np.ndarray,  # (n, 10)
    info: np.ndarray,  # (n, 10, 10) in place
    vec: np.ndarray,  # (n, 10) in place
    samples: np.ndarray,  # (n,) in place
    work: np.ndarray,  # (work_size(n),) scratch
    theta_now: np.ndarray,  # (n, 10) every estimator's last solved theta (EST_THETA)
    residual_ref: float,  # r_ref (N) of sample_forgetting; 0: every sample forgets lambda
) -> None:
    """Add this control step's sample to every estimator of the bank.

    A non-finite reading (a dropout) gives no sample to the estimators that read it: the
    centralised one on any drone's, drone i's on its own.

    - centralised: ``sum_i G_i F_i = Y theta`` (as :class:`CentralisedRLS`);
    - ``like_me``: ``sum_j G_j (F_j^d + F_i - F_i^d) = Y theta`` (as
      :class:`DecentralisedEstimator`); with ``beliefs`` drone i computes every ``F_j^d``
      from its own belief, whose sum at B's origin is its own F_o^d moved there from its
      believed CG (the pseudo-inverse reassembles it exactly: ``W K = 1``);
    - ``share``: ``F_i = A_i Y theta`` in B axes at mount i.

    Every ``like_me`` estimator (and the centralised one) has the same regressor, the payload's
    motion, so its scaled columns and their Gram matrix (the information update) are formed
    once per step; the n estimators differ in their targets only.
    """
    n = F_meas.shape[0]
    w = v[3:6]
    acc = work[WORK_ACC : WORK_ACC + 3]
    acc[0] = a[0] + w[1] * v[2] - w[2] * v[1]
    acc[1] = a[1] + w[2] * v[0] - w[0] * v[2]
    acc[2] = a[2] + w[0] * v[1] - w[1] * v[0]
    g_body = work[WORK_G : WORK_G + 3]
    for k in range(3):
        g_body[k] = R[0, k] * gravity_world[0] + R[1, k] * gravity_world[1]
        g_body[k] += R[2, k] * gravity_world[2]
    Y = work[WORK_Y : WORK_Y + 6 * N_PARAMS].reshape((6, N_PARAMS))
    body_regressor(w, a[3:6], acc, g_body, Y)
    Ys = work[WORK_YS : WORK_YS + 6 * p].reshape((6, p))
    gram = work[WORK_GRAM : WORK_GRAM + p * p].reshape((p, p))
    bs = work[WORK_B : WORK_B + 6]
    at_mount = work[WORK_AT_MOUNT : WORK_AT_MOUNT + 6 * n].reshape((n, 6))
    at_origin = work[WORK_AT_ORIGIN : WORK_AT_ORIGIN + 6]
    if law != EST_SHARE:  # one regressor for the whole bank
        _scaled(Y, p, scale, row_scale, Ys)
        rls_gram(Ys, gram)
    if law == EST_CENTRALISED:
        for i in range(n):
            for k in range(6):
                if not math.isfinite(F_meas[i, k]):
                    return  # a dropout: no sample
        wrenches_to_body(R, F_meas, p_body_mounts, at_mount, at_origin)
        _add(Y, at_origin, p, 0, theta_belief, row_scale, forgetting, Ys, gram, info, vec, bs,
             theta_now, residual_ref)  # fmt: skip
        samples[0] += 1.0
        return
    # like_me: sum_j G_j (F_j^d + dF_i) = sum_j G_j F_j^d + [n df; n dtau + P x df], B axes,
    # with dF_i = F_i - F_i^d (world, rotated to B) and P the sum of the mounts
    s_des = work[WORK_S_DES : WORK_S_DES + 6]
    if law == EST_LIKE_ME and not beliefs:
        wrenches_to_body(R, F_des, p_body_mounts, at_mount, s_des)
    P0, P1, P2 = 0.0, 0.0, 0.0
    for j in range(n):
        P0 += p_body_mounts[j, 0]
        P1 += p_body_mounts[j, 1]
        P2 += p_body_mounts[j, 2]
    AY = work[WORK_AY : WORK_AY + 6 * N_PARAMS].reshape((6, N_PARAMS))
    for i in range(n):
        ok = True
        for k in range(6):
            ok = ok and math.isfinite(F_meas[i, k])
        if not ok:
            continue  # drone i's dropout: no sample for drone i
        if law == EST_LIKE_ME:
            if beliefs:  # drone i's own F_o^d moved from its believed CG to B's origin
                wrenches_to_body(R, wrench_obj_des[i : i + 1], p_body_cg[i : i + 1],
                                 at_mount[:1], s_des)  # fmt: skip
            df0, df1, df2, dt0, dt1, dt2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            for k in range(3):  # dF_i in B axes: R^T (F_i - F_i^d)
                df0 += R[k, 0] * (F_meas[i, k] - F_des[i, k])
                df1 += R[k, 1] * (F_meas[i, k] - F_des[i, k])
                df2 += R[k, 2] * (F_meas[i, k] - F_des[i, k])
                dt0 += R[k, 0] * (F_meas[i, 3 + k] - F_des[i, 3 + k])
                dt1 += R[k, 1] * (F_meas[i, 3 + k] - F_des[i, 3 + k])
                dt2 += R[k, 2] * (F_meas[i, 3 + k] - F_des[i, 3 + k])
            at_origin[0] = s_des[0] + n * df0
            at_origin[1] = s_des[1] + n * df1
            at_origin[2] = s_des[2] + n * df2
            at_origin[3] = s_des[3] + n * dt0 + P1 * df2 - P2 * df1
            at_origin[4] = s_des[4] + n * dt1 + P2 * df0 - P0 * df2
            at_origin[5] = s_des[5] + n * dt2 + P0 * df1 - P1 * df0
            _add(Y, at_origin, p, i, theta_belief, row_scale, forgetting, Ys, gram, info, vec, bs,
             theta_now, residual_ref)  # fmt: skip
        else:  # share: F_i = A_i Y theta, at mount i, B axes
            wrenches_to_body(R, F_meas[i : i + 1], p_body_mounts[i : i + 1], at_mount[:1],
                             at_origin)  # fmt: skip
            A = share[i]
            for r in range(6):
                for c in range(N_PARAMS):
                    s = 0.0
                    for k in range(6):
                        s += A[r, k] * Y[k, c]
                    AY[r, c] = s
            _scaled(AY, p, scale, row_scale, Ys)
            rls_gram(Ys, gram)
            _add(AY, at_mount[0], p, i, theta_belief, row_scale, forgetting, Ys, gram, info, vec,
                 bs, theta_now, residual_ref)  # fmt: skip
        samples[i] += 1.0


@njit(cache=True, fastmath=False)
def bank_solve(
    k: int,  # estimators in the bank (1 or n)
    p: int,
    scale: np.ndarray,  # (10,)
    prior_weight: float,
    theta_belief: np.ndarray,  # (n, 10)
    info: np.ndarray,  # (n, 10, 10)
    vec: np.ndarray,  # (n, 10)
    theta: np.ndarray,  # (n, 10) out: each estimator's theta, fixed entries at the belief
    excitation: np.ndarray,  # (n, 2) out: condition number, smallest eigenvalue
) -> None:
    """Solve every estimator of the bank (as ``_Rls.estimate``)."""
    prior = np.empty(p)
    out = np.empty(p)
    S = np.empty((p, p))
    for e in range(k):
        for j in range(p):
            prior[j] = theta_belief[e, j] / scale[j]
            for c in range(p):
                S[j, c] = info[e, j, c]
        rls_solve(S, vec[e, :p].copy(), prior, prior_weight, out, excitation[e])
        for j in range(N_PARAMS):
            theta[e, j] = out[j] * scale[j] if j < p else theta_belief[e, j]


@njit(cache=True, fastmath=False)
def estimates_moved(
    k: int,  # estimators in the bank (1 or n)
    theta: np.ndarray,  # (n, 10) each estimator's last solved theta
    fed: np.ndarray,  # (n, 4) each estimator's last fed-back mass (kg) and CG in B (m)
    mass_tol: float,  # relative mass change that counts as moved
    cg_tol: float,  # CG distance (m) that counts as moved
    ok: np.ndarray,  # (n,) out: 1.0 where the estimate is usable (finite, positive mass)
    moved: np.ndarray,  # (n,) out: 1.0 where it moved by more than a tolerance since ``fed``
) -> bool:
    """Whether some usable estimate moved since it was last fed back (the feedback is due).

    The CG is ``m r_G / m``; an estimate is usable when its mass is finite and positive and
    its CG finite. It moved when ``|m - m_fed| > mass_tol m_fed`` or ``|r_G - r_G,fed| >
    cg_tol``. Compiled so that the step decides without a call into Python.
    """
    due = False
    for e in range(k):
        m = theta[e, 0]
        ok[e] = 0.0
        moved[e] = 0.0
        if not (math.isfinite(m) and m > 0.0):
            continue
        c0, c1, c2 = theta[e, 1] / m, theta[e, 2] / m, theta[e, 3] / m
        if not (math.isfinite(c0) and math.isfinite(c1) and math.isfinite(c2)):
            continue
        ok[e] = 1.0
        d0, d1, d2 = c0 - fed[e, 1], c1 - fed[e, 2], c2 - fed[e, 3]
        if (
            abs(m - fed[e, 0]) > mass_tol * fed[e, 0]
            or math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) > cg_tol
        ):
            moved[e] = 1.0
            due = True
    return due
