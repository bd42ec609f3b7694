"""The estimators of :mod:`ct_pin.estimation.estimators` as one compiled bank, for the run loop.

The run loop's compiled step (``ct_pin/sim/step.py``) calls :func:`bank_sample` once per
control step, after the allocation: it forms this step's regressor from the broadcast motion
(``q``, ``v`` and ``pin.aba``'s acceleration ``a``) and adds one sample to every estimator of
the bank, each from the readings it may use (``docs/estimation.md`` section 6). At the
estimation rate it calls :func:`bank_solve`. The arithmetic is that of the offline estimators,
written once: :func:`~ct_pin.estimation.regressor.body_regressor`,
:func:`~ct_pin.estimation.regressor.wrenches_to_body`,
:func:`~ct_pin.estimation.estimators.rls_accumulate` and
:func:`~ct_pin.estimation.estimators.rls_solve`; a test checks the in-loop estimates against
the offline estimators fed the same samples.

The bank holds k = n estimators in (n, ...) arrays; a centralised bank uses row 0 only. The
fitted parameters are the first ``p`` of ``theta = [m, m r_G, I_o]`` (``PARAMETER_SETS``:
``mass_cg_xy`` 3, ``mass_cg`` 4, ``all`` 10); the others are fixed at the belief.
"""

from __future__ import annotations

import math

import numpy as np

from ct_pin.estimation.estimators import PARAMETER_SETS, rls_accumulate, rls_solve
from ct_pin.estimation.regressor import N_PARAMS, body_regressor, wrenches_to_body
from ct_pin.jit import njit
from ct_pin.signals import rotation_from_quaternion

#: The bank's law (``flags[Flag.ESTIMATION]``): none, one centralised estimator, one
#: decentralised estimator per drone with the ``like_me`` or the ``share`` law.
EST_NONE, EST_CENTRALISED, EST_LIKE_ME, EST_SHARE = 0, 1, 2, 3

#: Parameters fitted per ``estimation.parameters``: the first p entries of theta.
PARAMETER_COUNT = {name: len(idx) for name, idx in PARAMETER_SETS.items()}
if any(PARAMETER_SETS[k] != tuple(range(v)) for k, v in PARAMETER_COUNT.items()):
    raise RuntimeError("ct_pin.estimation.online: a parameter set is not a prefix of theta")


@njit(cache=True, fastmath=False)
def _add(
    Y: np.ndarray,  # (6, 10) the full regressor (or A_i Y for the share law)
    b: np.ndarray,  # (6,) the target
    p: int,
    theta_belief: np.ndarray,  # (10,) the prior; theta[p:] fixed at it
    scale: np.ndarray,  # (10,) parameter sizes
    row_scale: np.ndarray,  # (6,) row weights
    forgetting: float,
    info: np.ndarray,  # (10, 10) in place (the leading p x p block)
    vec: np.ndarray,  # (10,) in place (the leading p)
    Ys: np.ndarray,  # (6, p) scratch
    bs: np.ndarray,  # (6,) scratch
) -> None:
    """One sample ``Y theta = b`` into one estimator, as ``_Rls.add`` does."""
    for r in range(6):
        s = b[r]
        for j in range(p, N_PARAMS):
            s -= Y[r, j] * theta_belief[j]
        bs[r] = s * row_scale[r]
        for j in range(p):
            Ys[r, j] = Y[r, j] * row_scale[r] * scale[j]
    rls_accumulate(info[:p, :p], vec[:p], Ys, bs, forgetting)


@njit(cache=True, fastmath=False)
def bank_sample(
    q: np.ndarray,  # (7,) free-flyer configuration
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
    """
    n = F_meas.shape[0]
    R = np.empty((3, 3))
    rotation_from_quaternion(q, R)
    w = v[3:6]
    acc = np.empty(3)
    acc[0] = a[0] + w[1] * v[2] - w[2] * v[1]
    acc[1] = a[1] + w[2] * v[0] - w[0] * v[2]
    acc[2] = a[2] + w[0] * v[1] - w[1] * v[0]
    g_body = np.empty(3)
    for k in range(3):
        g_body[k] = R[0, k] * gravity_world[0] + R[1, k] * gravity_world[1]
        g_body[k] += R[2, k] * gravity_world[2]
    Y = np.empty((6, N_PARAMS))
    body_regressor(w, a[3:6], acc, g_body, Y)
    Ys = np.empty((6, p))
    bs = np.empty(6)
    at_mount = np.empty((n, 6))
    at_origin = np.empty(6)
    if law == EST_CENTRALISED:
        for i in range(n):
            for k in range(6):
                if not math.isfinite(F_meas[i, k]):
                    return  # a dropout: no sample
        wrenches_to_body(R, F_meas, p_body_mounts, at_mount, at_origin)
        _add(Y, at_origin, p, theta_belief[0], scale, row_scale, forgetting, info[0], vec[0],
             Ys, bs)  # fmt: skip
        samples[0] += 1.0
        return
    # like_me: sum_j G_j (F_j^d + dF_i) = sum_j G_j F_j^d + [n df; n dtau + P x df], B axes,
    # with dF_i = F_i - F_i^d (world, rotated to B) and P the sum of the mounts
    s_des = np.empty(6)
    if law == EST_LIKE_ME and not beliefs:
        wrenches_to_body(R, F_des, p_body_mounts, at_mount, s_des)
    P0, P1, P2 = 0.0, 0.0, 0.0
    for j in range(n):
        P0 += p_body_mounts[j, 0]
        P1 += p_body_mounts[j, 1]
        P2 += p_body_mounts[j, 2]
    AY = np.empty((6, N_PARAMS))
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
            df = np.empty(6)
            for r in range(3):
                f = 0.0
                t = 0.0
                for k in range(3):
                    f += R[k, r] * (F_meas[i, k] - F_des[i, k])
                    t += R[k, r] * (F_meas[i, 3 + k] - F_des[i, 3 + k])
                df[r] = f
                df[3 + r] = t
            at_origin[0] = s_des[0] + n * df[0]
            at_origin[1] = s_des[1] + n * df[1]
            at_origin[2] = s_des[2] + n * df[2]
            at_origin[3] = s_des[3] + n * df[3] + P1 * df[2] - P2 * df[1]
            at_origin[4] = s_des[4] + n * df[4] + P2 * df[0] - P0 * df[2]
            at_origin[5] = s_des[5] + n * df[5] + P0 * df[1] - P1 * df[0]
            _add(Y, at_origin, p, theta_belief[i], scale, row_scale, forgetting, info[i],
                 vec[i], Ys, bs)  # fmt: skip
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
            _add(AY, at_mount[0], p, theta_belief[i], scale, row_scale, forgetting, info[i],
                 vec[i], Ys, bs)  # fmt: skip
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
