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

A belief is rebuilt by one compiled call (``docs/performance.md``, "The feedback's rebuild,
compiled"): :func:`shared_belief` for the shared one, with a pseudo-inverse or the compiled
QP, and :func:`own_beliefs` for per-drone beliefs. They run the stages' own arithmetic (the
gain rule, the gain vector, the moved pseudo-inverse, the spatial inertia, the QP's payload
arrays), which the constructors run as plain Python (``register_jitable``), so each is
written once. With a plug-in allocator or the QP solved in Python the shared belief is
rebuilt in Python by the same functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from ct_pin.config.scenario import Scenario
from ct_pin.control.allocation import (
    PinvAllocator,
    QpAllocator,
    WeightedPinvAllocator,
    slack_penalty_of,
)
from ct_pin.control.drone import (
    GAIN_VECTOR_SIZE,
    DroneControllers,
    gain_vector_into,
    payload_parameters,
)
from ct_pin.control.gains import (
    G_KP_ETA,
    GAIN_PACK_SIZE,
    ControllerGains,
    drone_bodies,
    payload_scales_into,
    scale_packed,
)
from ct_pin.control.object_wrench import spatial_inertia_into
from ct_pin.control.qp_structured import set_payload_arrays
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
from ct_pin.jit import njit, register_jitable
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.model.grasp import shift_pseudo_inverse_into, shifted_pseudo_inverse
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

    def believe_allocator(
        self, payload_mass: float, p_body_cg: FloatArray, kernel_written: bool = False
    ) -> None: ...


#: Tolerances of the summary's time to converge: relative mass, CG distance (m).
CONVERGED_MASS, CONVERGED_CG_M = 0.05, 0.01
#: A solve is fed back only when some estimate moved by more than this since the last
#: feedback: relative mass, CG distance (m). A rebuild costs some 0.1 ms in a flight (one
#: compiled call and the allocator's record), and once the estimates settle it stops costing.
FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M = 1e-3, 1e-4

# :func:`shared_belief`'s configuration vector
(SB_SCALING, SB_REFERENCE_MASS, SB_GRAVITY, SB_THETA_MAX, SB_SLACK_WEIGHT, SB_QP,
 SB_TILTED) = range(7)  # fmt: skip
SB_SIZE = 7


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
        self._compiled = self._compiled_feedback(sim)
        self._own = self._compiled_own_beliefs()
        # per-drone beliefs agree by a common pull toward the prior, for a while ("Agreement")
        self._pull = cfg.agreement_pull if self.beliefs else 0.0
        self._pull_steps = round((cfg.start_time + cfg.agreement_s) * control_hz)
        fed = V(Seg.EST_FED)  # the last fed-back belief of each estimator: views of it
        fed[:, 0], fed[:, 1:] = geo.payload_mass, geo.p_body_cg
        self._fed_mass, self._fed_cg = fed[: self.k, 0], fed[: self.k, 1:]
        self._ok, self._moved = np.zeros(n), np.zeros(n)

    def _belief_config(self) -> FloatArray:
        """The ``SB_*`` configuration vector both rebuild kernels read (no QP entries)."""
        cfg, geo = self.sim.sc.controller, self.geometry
        config = np.zeros(SB_SIZE)
        config[SB_SCALING] = cfg.gain_scaling == "payload"
        config[SB_REFERENCE_MASS] = cfg.reference_mass if cfg.gain_scaling == "payload" else 1.0
        config[SB_GRAVITY] = geo.gravity
        config[SB_THETA_MAX] = float(np.deg2rad(cfg.fuzzy.theta_max_deg))
        return config

    def _compiled_feedback(self, sim: _Loop) -> tuple[Any, ...] | None:
        """:func:`shared_belief`'s arguments after the estimates (None: no compiled rebuild).

        None with per-drone beliefs (:func:`own_beliefs`) or without feedback. The shared
        belief is rebuilt by one compiled call when the allocator is a pseudo-inverse (its
        matrix is ``PINV``) or the compiled QP (its payload's arrays); a plug-in allocator and
        the QP solved in Python keep the Python rebuild.
        """
        if self.beliefs or not self.cfg.feed_back:
            return None
        al = getattr(sim, "allocator", None)
        kernel = al._kernel if isinstance(al, QpAllocator) else None
        if kernel is None and type(al) not in (PinvAllocator, WeightedPinvAllocator):
            return None  # a plug-in allocator or a QP solved in Python: told in Python
        geo = self.geometry
        m_d, c_d, I_d = self._drones
        config = self._belief_config()
        n = self.n
        arrays: tuple[np.ndarray, ...]
        if isinstance(al, QpAllocator) and kernel is not None:
            model = al._model
            config[SB_SLACK_WEIGHT] = al.limits.slack_weight
            config[SB_QP] = 1.0
            config[SB_TILTED] = float(al._tilted)
            shift0 = np.ascontiguousarray(model._origin.shift_wpinv)
            c0 = np.array(model._origin.geometry.p_body_cg)
            arrays = (kernel.drone, kernel.rows, kernel.params, kernel.ws_i, kernel.ws_f,
                      kernel.scratch)  # fmt: skip
        else:  # placeholders of the QP's arrays' types
            shift0, c0 = np.zeros((6 * n, 9)), np.array(geo.p_body_cg)
            arrays = (np.zeros((n, 1)), np.zeros((n, 1, 1)), np.zeros((1, 6)),
                      np.zeros((n, 1), dtype=np.int64), np.zeros((n, 1, 1)),
                      np.zeros((1, 6)))  # fmt: skip
        V = self.views
        self._belief = np.zeros(4)
        return (
            config, self._written_gains.packed(), np.array(geo.payload_inertia_cg), m_d, c_d,
            I_d, np.array([d.p_body_sensor for d in geo.drones], dtype=np.float64),
            np.ascontiguousarray(self.K_body), np.array(geo.p_body_cg), shift0, c0,
            V[Seg.GAINS], V[Seg.REF_PARAMS], V[Seg.D_BODY], V[Seg.M_SHARE], V[Seg.PINV],
            V[Seg.OBJ_INERTIA], V[Seg.OBJ_CG], *arrays,
            self._belief,
        )  # fmt: skip

    def _compiled_own_beliefs(self) -> tuple[Any, ...] | None:
        """:func:`own_beliefs`' arguments after the estimates (None: no per-drone beliefs)."""
        if not self.beliefs:
            return None
        geo, V = self.geometry, self.views
        config = self._belief_config()
        prior = np.concatenate([self._prior_gains.kp_eta, self._prior_gains.kd_eta])
        nonzero = np.flatnonzero(prior)  # the factor's reference: the first nonzero one
        prior_alpha = np.array([nonzero[0], prior[nonzero[0]]] if nonzero.size else [-1.0, 1.0])
        m_d, c_d, I_d = self._drones
        self._shared_fed = np.zeros(4)
        return (
            config, self._written_gains.packed(), prior_alpha, np.array(geo.payload_inertia_cg),
            m_d, c_d, I_d, np.array([d.p_body_sensor for d in geo.drones], dtype=np.float64),
            np.ascontiguousarray(self.K_body), np.array(geo.p_body_cg), V[Seg.GAINS],
            V[Seg.D_BODY], V[Seg.M_SHARE], V[Seg.BELIEF_PINV_ROWS], V[Seg.BELIEF_OBJ_CG],
            V[Seg.BELIEF_OBJ_INERTIA], V[Seg.BELIEF_ALPHA_SCALE], V[Seg.OBJ_INERTIA],
            V[Seg.OBJ_CG], self._shared_fed,
        )  # fmt: skip

    def own_call(self) -> tuple[Any, ...]:
        """:func:`own_beliefs`' arguments in this run (empty: no per-drone beliefs)."""
        if self._own is None:
            return ()
        V = self.views
        return (self.k, V[Seg.EST_THETA], self._ok, self._moved, V[Seg.EST_FED], *self._own)

    def compile(self) -> None:
        """Compile (or load from numba's cache) what the feedback calls itself."""
        import numba

        V = self.views
        args = (self.k, V[Seg.EST_THETA], V[Seg.EST_FED], FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M,
                self._ok, self._moved)  # fmt: skip
        estimates_moved.compile(tuple(numba.typeof(x) for x in args))

    def belief_call(self) -> tuple[Any, ...]:
        """:func:`shared_belief`'s arguments in this run (empty: the feedback is Python).

        The run loop compiles the kernel with the step's parts (a cold start's compile
        helper can take it: ``Simulation.compile_plan``).
        """
        if self._compiled is None:
            return ()
        V = self.views
        return (self.k, V[Seg.EST_THETA], self._ok, V[Seg.EST_FED], *self._compiled)

    # ------------------------------------------------------------------ reading the bank
    def estimates(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Each estimator's last solved mass (kg, (k,)), CG in B (m, (k, 3)), condition (k,)."""
        theta = self.views[Seg.EST_THETA][: self.k]
        with np.errstate(divide="ignore", invalid="ignore"):
            cg = theta[:, 1:4] / theta[:, :1]
        return theta[:, 0].copy(), cg, self.views[Seg.EST_EXCITATION][: self.k, 0].copy()

    # ------------------------------------------------------------------ feedback
    def _believed(self, mass: float, p_body_cg: FloatArray) -> AssemblyGeometry:
        return self.geometry.with_payload(mass, p_body_cg)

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
        if self._compiled is not None:  # the shared belief, by one compiled call
            shared_belief(*self.belief_call())
            m_o, c = float(self._belief[0]), self._belief[1:]
            self.sim.believe_allocator(m_o, c, kernel_written=True)
            if self.law == EST_SHARE:
                V[Seg.EST_SHARE][:] = share_maps(self._believed(m_o, c), V[Seg.PINV])
            self.feedbacks += 1
            return
        if self._own is not None:  # each moved drone's own belief, by one compiled call
            own_beliefs(*self.own_call())
            if self.law == EST_SHARE:  # drone i's share map needs its whole allocation
                ok, moved = self._ok[: self.k] > 0.0, self._moved[: self.k] > 0.0
                for i in np.flatnonzero(ok & moved):
                    c = self._fed_cg[i]
                    own = self._believed(float(self._fed_mass[i]), c)
                    V[Seg.EST_SHARE][i] = share_maps(own, self._allocation(c))[i]
            self.feedbacks += 1
            return
        # the shared belief in Python: a plug-in allocator, the QP solved in Python
        mass, cg, _ = self.estimates()
        ok = self._ok[: self.k] > 0.0
        self._fed_mass[ok], self._fed_cg[ok] = mass[ok], cg[ok]
        shared = self._believed(float(np.mean(mass[ok])), np.mean(cg[ok], axis=0))
        spatial_inertia_into(shared.payload_mass, shared.p_body_cg,
                             self.geometry.payload_inertia_cg, V[Seg.OBJ_INERTIA])  # fmt: skip
        V[Seg.OBJ_CG][:] = shared.p_body_cg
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
        # a QP's model, a plug-in's belief (the pseudo-inverses need nothing more)
        sim.believe_allocator(shared.payload_mass, shared.p_body_cg)
        if self.law == EST_SHARE:
            V[Seg.EST_SHARE][:] = share_maps(shared, V[Seg.PINV])
        self.feedbacks += 1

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


@njit(cache=True, fastmath=False)
def shared_belief(
    k: int,  # estimators in the bank
    theta: np.ndarray,  # (n, 10) each estimator's last solved theta
    ok: np.ndarray,  # (n,) 1.0 where the estimate is usable (:func:`estimates_moved`)
    fed: np.ndarray,  # (n, 4) out: each usable estimate, now fed back: mass (kg), CG in B (m)
    config: np.ndarray,  # (SB_SIZE,) the SB_* entries
    reference_gains: np.ndarray,  # (43,) the written gains, packed (GAIN_PACK)
    payload_inertia_cg: np.ndarray,  # (3, 3) the believed inertia about the CG, B axes
    m_d: np.ndarray,  # (n,) the drones as bodies (DroneBodies)
    c_d: np.ndarray,  # (n, 3)
    I_d: np.ndarray,  # (n, 3, 3)
    p_mounts: np.ndarray,  # (n, 3) the mounts in B (m)
    K0: np.ndarray,  # (6n, 6) the allocation's pseudo-inverse about the CG c0
    c_pinv: np.ndarray,  # (3,) the CG K0 is taken about (m, B)
    shift0: np.ndarray,  # (6n, 9) the QP's tilted mounts' shift about the CG c_qp
    c_qp: np.ndarray,  # (3,) the CG the QP's model was built about
    gains: np.ndarray,  # (n, 32) out: GAINS
    ref_params: np.ndarray,  # (16,) out: REF_PARAMS
    d_body: np.ndarray,  # (n, 3) out: D_BODY
    m_share: np.ndarray,  # (n,) out: M_SHARE
    pinv: np.ndarray,  # (6n, 6) out: PINV
    obj_inertia: np.ndarray,  # (6, 6) out: OBJ_INERTIA, the belief's spatial inertia at B
    obj_cg: np.ndarray,  # (3,) out: OBJ_CG
    qp_drone: np.ndarray,  # the compiled QP's KernelData arrays (placeholders without one)
    qp_rows: np.ndarray,
    qp_params: np.ndarray,
    qp_ws_i: np.ndarray,
    qp_ws_f: np.ndarray,
    qp_scratch: np.ndarray,
    belief: np.ndarray,  # (4,) out: the belief's mass (kg) and CG in B (m)
) -> None:
    """The shared belief from the usable estimates: the feedback's rebuild, compiled.

    The belief is the mean of the usable estimates (mass, CG). It writes what
    :meth:`OnlineEstimation.feed_back` writes for it, by the stages' own arithmetic: the
    drones' gain vector and the reference model's gains (:func:`~ct_pin.control.gains.
    payload_scales_into`, :func:`~ct_pin.control.gains.scale_packed` with ``gain_scaling:
    payload``; :func:`~ct_pin.control.drone.gain_vector_into`), the CG levers and shares, the
    pseudo-inverse moved to the belief (:func:`~ct_pin.model.grasp.shift_pseudo_inverse_into`)
    and, with the compiled QP, its payload's arrays (:func:`~ct_pin.control.qp_structured.
    set_payload_arrays`, the slack's weight by :func:`~ct_pin.control.allocation.
    slack_penalty_of`) and the spatial inertia (:func:`~ct_pin.control.object_wrench.
    spatial_inertia_into`). The allocator's own record of the belief stays with the caller.
    """
    n = m_d.shape[0]
    count = 0
    mass = 0.0
    cg = np.zeros(3)
    for e in range(k):
        if ok[e] > 0.0:
            m = theta[e, 0]
            fed[e, 0] = m
            mass += m
            for j in range(3):
                c = theta[e, 1 + j] / m
                fed[e, 1 + j] = c
                cg[j] += c
            count += 1
    mass /= count
    for j in range(3):
        cg[j] /= count
    belief[0] = mass
    shift = np.empty(3)  # the CG's move from where the pseudo-inverse was taken
    for j in range(3):
        belief[1 + j] = cg[j]
        obj_cg[j] = cg[j]
        shift[j] = cg[j] - c_pinv[j]
    spatial_inertia_into(mass, cg, payload_inertia_cg, obj_inertia)
    for i in range(n):
        for j in range(3):
            d_body[i, j] = p_mounts[i, j] - cg[j]
        m_share[i] = m_d[i] + mass / n
    shift_pseudo_inverse_into(K0, shift, pinv)
    scaled, vector = np.empty(GAIN_PACK_SIZE), np.empty(GAIN_VECTOR_SIZE)
    _belief_gains(mass, cg, config, reference_gains, payload_inertia_cg, m_d, c_d, I_d, scaled,
                  vector)  # fmt: skip
    g = config[SB_GRAVITY]
    # element by element: a broadcasting slice assignment is a loop nest of its own to compile
    for i in range(gains.shape[0]):
        for j in range(GAIN_VECTOR_SIZE):
            gains[i, j] = vector[j]
    for j in range(15):  # kp kd kp_eta kd_eta lam: GAIN_PACK's first 15
        ref_params[j] = scaled[j]
    ref_params[15] = g
    if config[SB_QP] > 0.0:
        tilted = config[SB_TILTED] > 0.0
        S = np.zeros((n, 6, 9))
        if tilted:
            moved = np.empty((6 * n, 6))
            for j in range(3):
                shift[j] = cg[j] - c_qp[j]
            shift_pseudo_inverse_into(shift0[:, :6], shift, moved)
            for r in range(6 * n):
                for j in range(6):
                    S[r // 6, r % 6, j] = moved[r, j]
                for j in range(6, 9):
                    S[r // 6, r % 6, j] = shift0[r, j]
        slack = slack_penalty_of(d_body, qp_drone[:, 3:9], config[SB_SLACK_WEIGHT])
        set_payload_arrays(
            qp_drone, qp_rows, qp_params, qp_ws_i, qp_ws_f, qp_scratch, d_body, S, tilted, slack
        )


@register_jitable
def _belief_gains(
    mass: float,  # the believed payload mass (kg)
    cg: np.ndarray,  # (3,) its CG in B (m)
    config: np.ndarray,  # (SB_SIZE,)
    reference_gains: np.ndarray,  # (43,) the written gains, packed
    payload_inertia_cg: np.ndarray,  # (3, 3)
    m_d: np.ndarray,
    c_d: np.ndarray,
    I_d: np.ndarray,
    scaled: np.ndarray,  # (43,) out: the gains for the belief, packed
    vector: np.ndarray,  # (32,) out: the drone kernel's gain vector for it
) -> None:
    """``payload_parameters``' gains for a belief, by its own arithmetic (both kernels')."""
    if config[SB_SCALING] > 0.0:
        rho_J = np.empty(3)
        rho_m = payload_scales_into(
            mass, config[SB_REFERENCE_MASS], cg, payload_inertia_cg, m_d, c_d, I_d, rho_J
        )
        scale_packed(reference_gains, rho_m, rho_J, scaled)
    else:
        for j in range(GAIN_PACK_SIZE):
            scaled[j] = reference_gains[j]
    fl = np.empty(3)
    gain_vector_into(scaled, mass, m_d.shape[0], config[SB_GRAVITY], config[SB_THETA_MAX],
                     vector, fl)  # fmt: skip


@njit(cache=True, fastmath=False)
def own_beliefs(
    k: int,  # estimators in the bank (n)
    theta: np.ndarray,  # (n, 10) each estimator's last solved theta
    ok: np.ndarray,  # (n,) 1.0 where the estimate is usable (:func:`estimates_moved`)
    moved: np.ndarray,  # (n,) 1.0 where it moved since it was last fed back
    fed: np.ndarray,  # (n, 4) out: each estimate fed back now: mass (kg), CG in B (m)
    config: np.ndarray,  # (SB_SIZE,) the SB_* entries (no QP: per-drone beliefs need a pinv)
    reference_gains: np.ndarray,  # (43,) the written gains, packed (GAIN_PACK)
    prior_alpha: np.ndarray,  # (2,) eq. 18's first nonzero prior gain: its index in
    #   [kp_eta, kd_eta] (-1: none) and its value (the prior's, REF_PARAMS')
    payload_inertia_cg: np.ndarray,  # (3, 3)
    m_d: np.ndarray,  # (n,) the drones as bodies (DroneBodies)
    c_d: np.ndarray,  # (n, 3)
    I_d: np.ndarray,  # (n, 3, 3)
    p_mounts: np.ndarray,  # (n, 3) the mounts in B (m)
    K0: np.ndarray,  # (6n, 6) the allocation's pseudo-inverse about the CG c_pinv
    c_pinv: np.ndarray,  # (3,)
    gains: np.ndarray,  # (n, 32) out: GAINS, the rows of the drones fed back
    d_body: np.ndarray,  # (n, 3) out: D_BODY, likewise
    m_share: np.ndarray,  # (n,) out: M_SHARE
    pinv_rows: np.ndarray,  # (n, 6, 6) out: BELIEF_PINV_ROWS
    belief_cg: np.ndarray,  # (n, 3) out: BELIEF_OBJ_CG
    belief_inertia: np.ndarray,  # (n, 6, 6) out: BELIEF_OBJ_INERTIA
    alpha_scale: np.ndarray,  # (n,) out: BELIEF_ALPHA_SCALE
    obj_inertia: np.ndarray,  # (6, 6) out: OBJ_INERTIA, of the mean of the beliefs fed back
    obj_cg: np.ndarray,  # (3,) out: OBJ_CG, likewise (the log's F_o^d; no drone flies it)
    shared: np.ndarray,  # (4,) out: that mean: mass (kg), CG in B (m)
) -> int:
    """Each moved drone's own belief from its own estimate, compiled (``per_drone_belief``).

    For every usable estimate that moved, drone i's rows of the step's parameters: its CG,
    its rows of its own pseudo-inverse about that CG
    (:func:`~ct_pin.model.grasp.shift_pseudo_inverse_into` on its 6 rows), its CG lever and
    share, its gain vector (:func:`_belief_gains`: ``gain_scaling: payload`` rescales it; the
    automatic FL force scale and eq. 26's offset follow its own mass) and its eq. 18 gains as
    one factor on the shared ``REF_PARAMS``' alpha, which stays the prior's (the rule scales
    ``kp_eta`` and ``kd_eta`` by one mass factor: its first nonzero one over the prior's), and
    its spatial inertia (:func:`~ct_pin.control.object_wrench.spatial_inertia_into`).
    Returns how many were fed back.
    """
    n = m_d.shape[0]
    count = 0
    mass = 0.0
    cg = np.zeros(3)
    own = np.empty(3)
    shift = np.empty(3)
    K_rows = np.empty((6, 6))
    out_rows = np.empty((6, 6))
    scaled, vector = np.empty(GAIN_PACK_SIZE), np.empty(GAIN_VECTOR_SIZE)
    index, prior = int(prior_alpha[0]), prior_alpha[1]
    for e in range(k):
        if not (ok[e] > 0.0 and moved[e] > 0.0):
            continue
        m = theta[e, 0]
        fed[e, 0] = m
        for j in range(3):
            own[j] = theta[e, 1 + j] / m
            fed[e, 1 + j] = own[j]
            belief_cg[e, j] = own[j]
            d_body[e, j] = p_mounts[e, j] - own[j]
            shift[j] = own[j] - c_pinv[j]
            cg[j] += own[j]
        mass += m
        count += 1
        m_share[e] = m_d[e] + m / n
        spatial_inertia_into(m, own, payload_inertia_cg, belief_inertia[e])
        for r in range(6):
            for j in range(6):
                K_rows[r, j] = K0[6 * e + r, j]
        shift_pseudo_inverse_into(K_rows, shift, out_rows)
        for r in range(6):
            for j in range(6):
                pinv_rows[e, r, j] = out_rows[r, j]
        _belief_gains(m, own, config, reference_gains, payload_inertia_cg, m_d, c_d, I_d,
                      scaled, vector)  # fmt: skip
        for j in range(GAIN_VECTOR_SIZE):
            gains[e, j] = vector[j]
        alpha_scale[e] = scaled[G_KP_ETA + index] / prior if index >= 0 else 1.0
    if count > 0:
        shared[0] = mass / count
        for j in range(3):
            shared[1 + j] = cg[j] / count
            obj_cg[j] = shared[1 + j]
        spatial_inertia_into(shared[0], obj_cg, payload_inertia_cg, obj_inertia)
    return count
