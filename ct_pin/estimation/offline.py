"""Running an estimator over a run's log (``log.npz``, ``docs/log-format.md``).

The log holds the broadcast state (``q``, ``velocity``, ``omega``, world) and every drone's
contact wrench (``ft_meas``, ``ft_true``, ``ft_des``, world, at the mounts) at ``rates.log_hz``;
the accelerations are not logged, so :func:`log_motion` differentiates the velocities
(second-order central differences in time). That limits the accuracy: the thrusts, and with
them the accelerations, change at every control step. Measured on
``configs/estimation/triangle_excitation.yaml`` (logged at the 1 kHz control rate), the
centralised estimator on ``ft_true`` ends 2e-7 kg and 7e-6 m from the truth, not at
round-off (``docs/estimation.md`` section 4). For exact accelerations, step a
:class:`~ct_pin.sim.loop.Simulation` by hand with ``pin.aba``'s acceleration
(``tests/test_estimation.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ct_pin.estimation.estimators import (
    CONDITION_LIMIT,
    PayloadEstimate,
    PayloadEstimator,
    PayloadMotion,
)
from ct_pin.spatial import FloatArray


@dataclass(frozen=True)
class EstimateHistory:
    """Estimates over time, one column per estimator (drone i's for a decentralised bank).

    Attributes:
        t: sample times (s), (T,).
        mass: payload mass (kg), (T, k).
        p_body_cg: CG in B (m), (T, k, 3).
        condition: condition number of the information matrix, (T, k).
        identifiable: condition below the limit, (T, k) bool.
    """

    t: FloatArray
    mass: FloatArray
    p_body_cg: FloatArray
    condition: FloatArray
    identifiable: np.ndarray

    @classmethod
    def from_estimates(
        cls, t: FloatArray, rows: Sequence[Sequence[PayloadEstimate]]
    ) -> EstimateHistory:
        """From ``rows[sample][estimator]``."""
        return cls(
            t=np.asarray(t, dtype=np.float64),
            mass=np.array([[e.mass for e in r] for r in rows]),
            p_body_cg=np.array([[e.p_body_cg for e in r] for r in rows]),
            condition=np.array([[e.condition for e in r] for r in rows]),
            identifiable=np.array([[e.identifiable for e in r] for r in rows], dtype=bool),
        )

    def time_to_within(
        self, mass: float, p_body_cg: FloatArray, mass_tol: float, cg_tol: float
    ) -> FloatArray:
        """Per estimator, the first time (s) after which every estimate stays within tolerance.

        ``mass_tol`` relative (|m - mass| / mass), ``cg_tol`` in m (|r_G - p_body_cg|); NaN when
        the last estimate is outside.
        """
        ok = (np.abs(self.mass - mass) <= mass_tol * mass) & (
            np.linalg.norm(self.p_body_cg - np.asarray(p_body_cg), axis=-1) <= cg_tol
        )
        out = np.full(ok.shape[1], np.nan)
        for k in range(ok.shape[1]):
            bad = np.nonzero(~ok[:, k])[0]
            if ok[-1, k]:
                out[k] = self.t[0] if bad.size == 0 else self.t[min(bad[-1] + 1, len(self.t) - 1)]
        return out


def _rotations(q: FloatArray) -> FloatArray:
    """``R_world_body`` (T, 3, 3) from the free-flyer poses ``q`` (T, 7) (quaternion xyzw)."""
    x, y, z, w = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def log_motion(log: Mapping[str, np.ndarray]) -> list[PayloadMotion]:
    """The payload's motion at every sample of a log, accelerations by central differences.

    Uses ``t`` (s), ``q`` (T, 7), ``velocity`` (T, 3) m/s and ``omega`` (T, 3) rad/s (world).
    """
    t = np.asarray(log["t"], dtype=np.float64)
    R = _rotations(np.asarray(log["q"], dtype=np.float64))
    v_w = np.asarray(log["velocity"], dtype=np.float64)
    w_w = np.asarray(log["omega"], dtype=np.float64)
    a_w = np.gradient(v_w, t, axis=0, edge_order=2)
    al_w = np.gradient(w_w, t, axis=0, edge_order=2)
    return [PayloadMotion.from_world(R[k], w_w[k], al_w[k], a_w[k]) for k in range(t.size)]


def estimate_from_log(
    log: Mapping[str, np.ndarray],
    estimators: Sequence[PayloadEstimator],
    source: str = "ft_meas",
    centralised: bool = False,
    every: int = 1,
    skip_ends: int = 2,
) -> EstimateHistory:
    """Run estimators over a log; estimator k of a decentralised bank reads drone k only.

    Args:
        log: the log arrays (``ct_pin.load_run(dir).log`` or ``ct_pin.run(sc).log``).
        estimators: a decentralised bank (one per drone, in drone order) or, with
            ``centralised``, any number of estimators each given every drone's wrench.
        source: the contact wrenches to read: ``ft_meas`` (what the sensors report) or
            ``ft_true``.
        centralised: give each estimator every drone's wrench (n, 6), else drone k's (6,).
        every: use every ``every``-th sample.
        skip_ends: samples left out at each end (one-sided differences there).

    Returns:
        The estimates after each used sample. Samples with a non-finite reading (a dropout)
        are skipped by the estimator that reads them.
    """
    if source not in ("ft_meas", "ft_true"):
        raise ValueError(f"source must be ft_meas or ft_true, got {source!r}")
    motion = log_motion(log)
    F = np.asarray(log[source], dtype=np.float64)
    F_des = np.asarray(log["ft_des"], dtype=np.float64)
    t = np.asarray(log["t"], dtype=np.float64)
    if not centralised and len(estimators) != F.shape[1]:
        raise ValueError(f"a decentralised bank needs one estimator per drone ({F.shape[1]})")
    rows: list[list[PayloadEstimate]] = []
    times: list[float] = []
    last: list[PayloadEstimate | None] = [None] * len(estimators)
    for k in range(skip_ends, t.size - skip_ends, every):
        row = []
        for j, est in enumerate(estimators):
            reading = F[k] if centralised else F[k, j]
            if np.all(np.isfinite(reading)):
                e = est.update(float(t[k]), motion[k], reading, F_des[k])
            else:  # a dropout: no sample
                e = last[j] or est.estimate(float(t[k]))
            last[j] = e
            row.append(e)
        rows.append(row)
        times.append(float(t[k]))
    return EstimateHistory.from_estimates(np.array(times), rows)


def identifiability_report(
    history: EstimateHistory, limit: float = CONDITION_LIMIT
) -> dict[str, Any]:
    """The estimates' identifiability at the end of a history, with a warning when ill-posed.

    Returns:
        ``final_condition`` (per estimator), ``max_condition_limit`` (the limit),
        ``identifiable`` (per estimator: the final condition below the limit),
        ``first_identifiable_s`` (per estimator: from when on the condition stays below the
        limit, or None) and ``warning`` (a sentence naming the estimators that cannot be
        trusted, or None).
    """
    cond = history.condition
    ok = cond < limit
    first: list[float | None] = []
    for k in range(cond.shape[1]):
        bad = np.nonzero(~ok[:, k])[0]
        if not ok[-1, k]:
            first.append(None)
        else:
            first.append(float(history.t[0] if bad.size == 0 else history.t[bad[-1] + 1]))
    untrusted = [k + 1 for k in range(cond.shape[1]) if not ok[-1, k]]
    warning = None
    if untrusted:
        warning = (
            f"estimator(s) {untrusted}: the information matrix is ill-conditioned (condition "
            f"{max(cond[-1, k - 1] for k in untrusted):.3g} >= {limit:g}); the motion did not "
            "excite every estimated parameter, so their estimates cannot be trusted (fly an "
            "excitation manoeuvre, ct_pin.estimation.excitation, or estimate fewer parameters)"
        )
    return {
        "final_condition": [float(c) for c in cond[-1]],
        "max_condition_limit": limit,
        "identifiable": [bool(x) for x in ok[-1]],
        "first_identifiable_s": first,
        "warning": warning,
    }
