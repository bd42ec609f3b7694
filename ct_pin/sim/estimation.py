"""On-line payload estimation in the run loop: the bank's segments, its feedback, its report.

The scenario's ``estimation:`` section (``docs/estimation.md`` section 6) turns on a bank of
estimators in the compiled step (:func:`ct_pin.sim.step.estimate_payload`, the arithmetic in
:mod:`ct_pin.estimation.online`). This module writes the bank's parameters into the packed
state, and at the estimation rate, with ``feed_back``, rewrites the believed payload that the
step uses from the estimates:

- **shared belief** (centralised; a decentralised bank without ``per_drone_belief``, and what
  the drones share with it: the mean of the drones' estimates): ``OBJ_INERTIA`` and
  ``OBJ_CG`` (eq. 20), ``PINV`` (the grasp matrix about the believed CG), ``D_BODY`` and
  ``M_SHARE`` (the drones' CG levers and shares), ``GAINS`` and ``REF_PARAMS`` (the gains,
  rescaled with ``gain_scaling: payload``; the automatic FL force scale and eq. 26's offset
  follow the mass in any case);
- **per-drone beliefs** (decentralised, ``per_drone_belief``): drone i's ``BELIEF_OBJ_INERTIA[i]``,
  ``BELIEF_OBJ_CG[i]`` and ``BELIEF_PINV_ROWS[i]`` (its own F_o^d and its own rows of its own
  allocation), and its rows of ``D_BODY`` and ``M_SHARE``. The drone controllers' gain vector
  and the reference model are one shared vector in the compiled step, so they follow the mean.

The payload's rotational inertia about its CG stays the initial belief's (``INERTIA_INV_BODY``
is not rewritten); only the mass and the CG are fed back.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from ct_pin.config.scenario import Scenario
from ct_pin.control.drone import DroneControllers, payload_parameters
from ct_pin.control.gains import ControllerGains, assembly_inertia_cg, drone_bodies
from ct_pin.control.reference import reference_params
from ct_pin.estimation.estimators import CONDITION_LIMIT, _Rls, share_maps
from ct_pin.estimation.offline import EstimateHistory, identifiability_report
from ct_pin.estimation.online import (
    EST_CENTRALISED,
    EST_LIKE_ME,
    EST_SHARE,
    PARAMETER_COUNT,
    estimates_moved,
)
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.grasp import shifted_pseudo_inverse
from ct_pin.sim.layout import Flag, Seg, Stat
from ct_pin.spatial import FloatArray


class _Loop(Protocol):
    """What the bank needs of :class:`ct_pin.sim.loop.Simulation` (no import: no cycle)."""

    sc: Scenario
    n: int
    geometry: AssemblyGeometry
    controllers: DroneControllers
    flags: np.ndarray
    _v: Callable[[Seg], FloatArray]

    def believe_allocator(self, geo: AssemblyGeometry) -> None: ...


#: Tolerances of the summary's time to converge: relative mass, CG distance (m).
CONVERGED_MASS, CONVERGED_CG_M = 0.05, 0.01
#: A solve is fed back only when some estimate moved by more than this since the last
#: feedback: relative mass, CG distance (m). Rebuilding the belief costs 0.2-0.7 ms in Python
#: (the gains' rescaling, the pseudo-inverse), so once the estimates settle it stops costing.
FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M = 1e-3, 1e-4


class OnlineEstimation:
    """The in-loop estimator bank of a :class:`~ct_pin.sim.loop.Simulation`.

    Args:
        sim: the simulation, with its parameters written (``PINV`` holds the allocation).

    Attributes:
        k: estimators in the bank (1 centralised, n decentralised).
        every: control steps between solves.
        sample_every: control steps between samples (1: every step).
        feedbacks: how many times the belief was rewritten (solves whose estimates moved by
            more than :data:`FEEDBACK_MASS_TOL` or :data:`FEEDBACK_CG_TOL_M`).
    """

    def __init__(self, sim: _Loop) -> None:
        cfg = self.cfg = sim.sc.estimation
        self.sim = sim
        n = self.n = sim.n
        geo = self.geometry = sim.geometry  # the initial belief (the estimators' prior)
        V = sim._v
        self.law = {"centralised": EST_CENTRALISED}.get(
            cfg.type, EST_LIKE_ME if cfg.law == "like_me" else EST_SHARE
        )
        self.k = 1 if self.law == EST_CENTRALISED else n
        rls = _Rls(geo, cfg.parameters, cfg.forgetting, 0.0)
        control_hz = sim.sc.rates.control_hz
        self.every = round(control_hz / cfg.rate_hz)
        self.sample_every = 1 if cfg.sample_hz is None else round(control_hz / cfg.sample_hz)
        self.start = math.ceil(cfg.start_time * control_hz - 1e-9)
        V(Seg.EST_SCALE)[:] = rls.scale_full
        V(Seg.EST_ROW_SCALE)[:] = rls.row_scale
        V(Seg.EST_CONFIG)[:] = (
            cfg.forgetting, 0.0, FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M, cfg.forgetting_residual
        )  # fmt: skip
        V(Seg.EST_THETA_BELIEF)[:] = rls.theta_belief
        V(Seg.EST_THETA)[:] = rls.theta_belief
        V(Seg.EST_EXCITATION)[:] = (math.inf, 0.0)
        self.K_body = np.array(V(Seg.PINV))
        V(Seg.EST_SHARE)[:] = share_maps(geo, self.K_body)
        for i in range(n):  # per-drone beliefs start at the shared one
            V(Seg.BELIEF_OBJ_INERTIA)[i] = V(Seg.OBJ_INERTIA)
            V(Seg.BELIEF_OBJ_CG)[i] = V(Seg.OBJ_CG)
            V(Seg.BELIEF_PINV_ROWS)[i] = self.K_body[6 * i : 6 * i + 6]
        self.beliefs = cfg.feed_back and cfg.per_drone_belief and self.law != EST_CENTRALISED
        for flag, value in (
            (Flag.ESTIMATION, self.law), (Flag.EST_PARAMS, PARAMETER_COUNT[cfg.parameters]),
            (Flag.EST_START, self.start), (Flag.EST_EVERY, self.every),
            (Flag.EST_SAMPLE_EVERY, self.sample_every),
            (Flag.BELIEFS, self.beliefs),
        ):  # fmt: skip
            sim.flags[flag] = int(value)
        self.views = {seg: V(seg) for seg in Seg}
        self.feedbacks = 0
        # what the gains' rebuild needs and does not depend on the payload
        self._written_gains = ControllerGains.from_config(sim.sc.controller)
        self._drones = drone_bodies(geo)
        self._prior_gains = payload_parameters(
            geo, sim.sc.controller, self._written_gains, self._drones
        ).gain_set
        V(Seg.BELIEF_ALPHA_SCALE)[:] = 1.0
        # per-drone beliefs agree by a common pull toward the prior, for a while ("Agreement")
        self._pull = cfg.agreement_pull if self.beliefs else 0.0
        self._pull_steps = round((cfg.start_time + cfg.agreement_s) * control_hz)
        fed = V(Seg.EST_FED)  # the last fed-back belief of each estimator: views of it
        fed[:, 0], fed[:, 1:] = geo.payload_mass, geo.p_body_cg
        self._fed_mass, self._fed_cg = fed[: self.k, 0], fed[: self.k, 1:]
        self._ok, self._moved = np.zeros(n), np.zeros(n)

    def compile(self) -> None:
        """Compile (or load from numba's cache) what the feedback calls itself."""
        import numba

        V = self.views
        args = (self.k, V[Seg.EST_THETA], V[Seg.EST_FED], FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M,
                self._ok, self._moved)  # fmt: skip
        estimates_moved.compile(tuple(numba.typeof(x) for x in args))
        g = self.geometry  # the gains' rebuild at the feedback's rate, compiled
        assembly_inertia_cg(g.payload_mass, g.p_body_cg, g.payload_inertia_cg, g, compiled=True)

    # ------------------------------------------------------------------ reading the bank
    def estimates(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Each estimator's last solved mass (kg, (k,)), CG in B (m, (k, 3)), condition (k,)."""
        theta = self.views[Seg.EST_THETA][: self.k]
        with np.errstate(divide="ignore", invalid="ignore"):
            cg = theta[:, 1:4] / theta[:, :1]
        return theta[:, 0].copy(), cg, self.views[Seg.EST_EXCITATION][: self.k, 0].copy()

    # ------------------------------------------------------------------ feedback
    def _believed(self, mass: float, p_body_cg: FloatArray) -> AssemblyGeometry:
        return dataclasses.replace(
            self.geometry, payload_mass=float(mass), p_body_cg=np.array(p_body_cg), _cache={}
        )

    def _allocation(self, p_body_cg: FloatArray) -> FloatArray:
        """The allocator's body-frame (weighted) pseudo-inverse about the CG ``p_body_cg``.

        ``p_body_cg`` in B (m); returns (6n, 6): the initial belief's matrix, moved to that CG
        (:func:`~ct_pin.model.grasp.shifted_pseudo_inverse`).
        """
        return shifted_pseudo_inverse(self.K_body, p_body_cg - self.geometry.p_body_cg)

    def feed_back(self) -> None:
        """Rewrite the believed payload the step uses from the last solved estimates.

        The run loop calls it after each step whose estimators solved and moved (the compiled
        step's flag, :func:`~ct_pin.estimation.online.estimates_moved`), before the
        integration; it does nothing unless some usable estimate moved.
        """
        V = self.views
        if self._pull > 0.0 and V[Seg.STATS][Stat.STEPS] < self._pull_steps:  # "Agreement"
            theta = V[Seg.EST_THETA][: self.k]
            theta += self._pull * (V[Seg.EST_THETA_BELIEF][: self.k] - theta)
        if not estimates_moved(
            self.k, V[Seg.EST_THETA], V[Seg.EST_FED], FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M,
            self._ok, self._moved,
        ):  # fmt: skip
            return
        mass, cg, _ = self.estimates()
        ok = self._ok[: self.k] > 0.0
        if self.beliefs:  # each drone whose own estimate moved rebuilds its own belief
            ok &= self._moved[: self.k] > 0.0
        self._fed_mass[ok], self._fed_cg[ok] = mass[ok], cg[ok]
        I_cg = self.geometry.payload_inertia_cg
        shared = self._believed(float(np.mean(mass[ok])), np.mean(cg[ok], axis=0))
        # the shared belief: what every drone flies on without per-drone beliefs; with them,
        # only the log's shared F_o^d (no drone uses it), the mean of those just fed back
        V[Seg.OBJ_INERTIA][:] = pin.Inertia(shared.payload_mass, shared.p_body_cg, I_cg).matrix()
        V[Seg.OBJ_CG][:] = shared.p_body_cg
        if self.beliefs:
            for i in np.nonzero(ok)[0]:
                self._own_belief(int(i), self._believed(mass[i], cg[i]))
            self.feedbacks += 1
            return
        sim = self.sim
        # only what depends on the mass and the CG, by the constructors' own functions
        # (DroneControllers, ReferenceModel): not their mixers, surface or inertia
        pp = payload_parameters(shared, sim.sc.controller, self._written_gains, self._drones)
        g = pp.gain_set
        V[Seg.GAINS][:] = pp.gains
        V[Seg.REF_PARAMS][:] = reference_params(
            g.kp, g.kd, g.kp_eta, g.kd_eta, g.lam, shared.gravity
        )
        V[Seg.D_BODY][:] = pp.d_body
        V[Seg.M_SHARE][:] = pp.m_share
        V[Seg.PINV][:] = self._allocation(shared.p_body_cg)
        sim.believe_allocator(shared)  # a QP's model (the pseudo-inverses need nothing more)
        if self.law == EST_SHARE:
            V[Seg.EST_SHARE][:] = share_maps(shared, V[Seg.PINV])
        self.feedbacks += 1

    def _own_belief(self, i: int, geo: AssemblyGeometry) -> None:
        """Drone i's belief from its own estimate ``geo`` (its rows of the step's parameters).

        Its F_o^d (spatial inertia and CG), its rows of its own pseudo-inverse about its CG,
        its CG lever and share, its gains (rescaled with ``gain_scaling: payload``, with the
        automatic FL force scale and eq. 26's offset from its own mass) and its eq. 18 gains
        (the factor on the shared ``REF_PARAMS``' alpha, which stays the prior's).
        """
        V = self.views
        cg = geo.p_body_cg
        K = self._allocation(cg)
        V[Seg.BELIEF_OBJ_INERTIA][i] = pin.Inertia(
            geo.payload_mass, cg, self.geometry.payload_inertia_cg
        ).matrix()
        V[Seg.BELIEF_OBJ_CG][i] = cg
        V[Seg.BELIEF_PINV_ROWS][i] = K[6 * i : 6 * i + 6]
        pp = payload_parameters(geo, self.sim.sc.controller, self._written_gains, self._drones)
        V[Seg.D_BODY][i] = pp.d_body[i]
        V[Seg.M_SHARE][i] = pp.m_share[i]
        V[Seg.GAINS][i] = pp.gains
        V[Seg.BELIEF_ALPHA_SCALE][i] = self._alpha_scale(pp.gain_set)
        if self.law == EST_SHARE:
            V[Seg.EST_SHARE][i] = share_maps(geo, K)[i]

    def _alpha_scale(self, gains: ControllerGains) -> float:
        """Eq. 18's gains ``gains`` over those in ``REF_PARAMS`` (the prior's): one factor.

        The gain rule scales ``kp_eta`` and ``kd_eta`` by the same mass factor
        (:func:`~ct_pin.control.gains.scale_gains`); 1 when the prior's are all zero.
        """
        prior = np.concatenate([self._prior_gains.kp_eta, self._prior_gains.kd_eta])
        own = np.concatenate([gains.kp_eta, gains.kd_eta])
        k = np.flatnonzero(prior)
        return float(own[k[0]] / prior[k[0]]) if k.size else 1.0

    # ------------------------------------------------------------------ the report
    def report(self, log: dict[str, np.ndarray], truth: AssemblyGeometry) -> dict[str, Any]:
        """``summary.json: estimation``: final estimates, errors, time to converge, warning.

        Args:
            log: the run's log arrays (``estimate_mass``, ``estimate_cg``,
                ``estimate_condition``; a centralised bank's single estimate in every column).
            truth: the true payload at the end of the run (the URDF's; with a moving mass,
                its CG where the mass ended, ``Simulation.true_geometry``).
        """
        cfg = self.cfg
        k = self.k
        m_true, c_true = float(truth.payload_mass), truth.p_body_cg
        out: dict[str, Any] = {
            "type": cfg.type,
            "law": cfg.law if cfg.type == "decentralised" else None,
            "parameters": cfg.parameters,
            "rate_hz": cfg.rate_hz,
            "sample_hz": cfg.sample_hz,
            "feed_back": cfg.feed_back,
            "feedbacks": self.feedbacks,
            "samples": [int(s) for s in self.views[Seg.EST_SAMPLES][:k]],
            "true_mass_kg": m_true,
            "true_cg_m": [float(x) for x in c_true],
        }
        t = log.get("t")
        if t is None or len(t) == 0:
            return out
        hist = EstimateHistory(
            t=np.asarray(t),
            mass=np.asarray(log["estimate_mass"])[:, :k],
            p_body_cg=np.asarray(log["estimate_cg"])[:, :k],
            condition=np.asarray(log["estimate_condition"])[:, :k],
            identifiable=np.asarray(log["estimate_condition"])[:, :k] < CONDITION_LIMIT,
        )
        m_end, c_end = hist.mass[-1], hist.p_body_cg[-1]
        conv = hist.time_to_within(m_true, c_true, CONVERGED_MASS, CONVERGED_CG_M)
        ident = identifiability_report(hist)
        out.update(
            {
                "final_mass_kg": [float(x) for x in m_end],
                "final_cg_m": [[float(x) for x in c] for c in c_end],
                "mass_error_relative": [float(abs(x - m_true) / m_true) for x in m_end],
                "cg_error_m": [float(np.linalg.norm(c - c_true)) for c in c_end],
                "converged_within": {"mass_relative": CONVERGED_MASS, "cg_m": CONVERGED_CG_M},
                "time_to_converge_s": [None if math.isnan(x) else float(x) for x in conv],
                "final_condition": ident["final_condition"],
                "identifiable": ident["identifiable"],
                "warning": ident["warning"],
            }
        )
        return out
