"""On-line payload estimation in the run loop (issue 18 items 4-5, docs/estimation.md section 6)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.control.allocation import QpAllocator, make_allocator
from ct_pin.control.drone import DroneControllers
from ct_pin.control.reference import ReferenceModel
from ct_pin.errors import ConfigError
from ct_pin.estimation.estimators import (
    CentralisedRLS,
    PayloadEstimate,
    PayloadMotion,
    decentralised_estimators,
)
from ct_pin.estimation.online import estimates_moved
from ct_pin.model.geometry import AssemblyGeometry
from ct_pin.sim.estimation import FEEDBACK_CG_TOL_M, FEEDBACK_MASS_TOL, OnlineEstimation
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation, allocation_limits
from ct_pin.sim.run import run
from tests.conftest import CONFIGS

TUNED = CONFIGS / "paper_triangle_tuned.yaml"
EXCITATION = CONFIGS / "estimation" / "triangle_excitation.yaml"
CG_WRONG = CONFIGS / "estimation" / "cg_wrong_10cm.yaml"
BOTH_WRONG = CONFIGS / "estimation" / "both_wrong.yaml"
UPPER_BOUND = CONFIGS / "estimation" / "upper_bound_cg_wrong.yaml"


def _with(sc: Scenario, **fields: Any) -> Scenario:
    for key, value in fields.items():
        sc = replace_field(sc, key.replace("__", "."), value)
    return sc


def test_estimation_none_leaves_every_log_array_unchanged() -> None:
    """No section, ``type: none`` (with other fields set): the same arrays, bit for bit."""
    sc = _with(load_scenario(TUNED), duration=0.5)
    absent = run(sc)
    none = run(_with(sc, estimation__type="none", estimation__feed_back=True,
                     estimation__rate_hz=50.0))  # fmt: skip
    assert absent.log.keys() == none.log.keys()
    assert not any(k.startswith("estimate_") for k in absent.log)
    for key in absent.log:
        np.testing.assert_array_equal(absent.log[key], none.log[key], err_msg=key)
    assert "estimation" not in absent.summary and "estimation" not in none.summary


def _fly_by_hand(
    sc: Scenario,
    steps: int,
    offline: list[Any],
    centralised: bool,
    every: int = 1,
    solve_every: int | None = None,
) -> Simulation:
    """Step the loop, feeding ``offline`` estimators the same samples (pin.aba's acceleration),
    those of every ``every``-th step from the first; with ``solve_every``, solving them where
    the bank solves (after the sample of every ``solve_every``-th step), as a residual-scaled
    forgetting needs (each sample is weighed against the last solve)."""
    sim = Simulation(sc)
    p = sim.plant
    for step in range(steps):
        a = pin.aba(p.model, p.data, p.q, p.v, p.tau0, p.fext).copy()
        q, v = p.q.copy(), p.v.copy()
        assert sim.step() == 0
        V = sim.views
        motion = PayloadMotion.from_pinocchio(q, v, a)
        F_meas, F_des = V[Seg.F_MEAS].copy(), V[Seg.F_DES].copy()
        if step % every == 0:
            for est in offline:
                est.add(motion, F_meas if centralised else F_meas[est.index], F_des)
        if solve_every is not None and (step + 1) % solve_every == 0:
            for est in offline:
                est.estimate(0.0)
    return sim


@pytest.mark.parametrize(
    ("kind", "law", "parameters", "sample_hz", "residual"),
    [("centralised", "like_me", "all", None, 0.0),
     ("decentralised", "like_me", "mass_cg_xy", None, 0.0),
     ("decentralised", "share", "mass_cg", None, 0.0),
     ("decentralised", "like_me", "mass_cg_xy", 500.0, 0.0),
     ("centralised", "like_me", "all", 200.0, 0.0),
     ("decentralised", "like_me", "mass_cg_xy", None, 0.05),
     ("decentralised", "share", "mass_cg", 500.0, 0.05)],
)  # fmt: skip
def test_in_loop_estimates_equal_the_offline_estimators_on_the_same_samples(
    kind: str, law: str, parameters: str, sample_hz: float | None, residual: float
) -> None:
    """The compiled bank equals ``CentralisedRLS`` / ``DecentralisedEstimator`` fed by hand.

    1.5 s of the excitation manoeuvre at 1 kHz, solved at 100 Hz; the last step solves. With
    ``sample_hz`` the bank samples every k-th step from the first and the offline estimators
    are fed those steps only. The centralised fit of all ten parameters also recovers the
    URDF's mass and CG (noise-free readings, exact accelerations). With ``residual`` (the
    forgetting scaled by each sample's prediction error, ``forgetting_residual``; forgetting
    0.995 per sample), the offline estimators solve where the bank does, as the weights need.
    """
    forgetting = 0.995 if residual else 1.0
    sc = _with(load_scenario(EXCITATION), duration=1.5, estimation__type=kind,
               estimation__law=law, estimation__parameters=parameters,
               estimation__rate_hz=100.0, estimation__sample_hz=sample_hz,
               estimation__forgetting=forgetting,
               estimation__forgetting_residual=residual)  # fmt: skip
    every = 1 if sample_hz is None else round(1000.0 / sample_hz)
    probe = Simulation(sc)
    believed = probe.geometry
    if kind == "centralised":
        offline: list[Any] = [CentralisedRLS(believed, parameters)]
    else:
        offline = decentralised_estimators(believed, law, probe.views[Seg.PINV], parameters,
                                           forgetting, forgetting_residual=residual)  # fmt: skip
    # the same samples with plain forgetting: the residual's weights must change the estimates
    plain = decentralised_estimators(believed, law, probe.views[Seg.PINV], parameters,
                                     forgetting) if residual else []  # fmt: skip
    sim = _fly_by_hand(sc, 1500, offline + plain, kind == "centralised", every,
                       10 if residual else None)  # fmt: skip
    for ours, theirs in zip(offline, plain, strict=False):
        assert abs(ours.estimate(1.5).mass - theirs.estimate(1.5).mass) > 1e-6
    assert sim.estimation is not None
    mass, cg, cond = sim.estimation.estimates()
    for k, est in enumerate(offline):
        e: PayloadEstimate = est.estimate(1.5)
        assert mass[k] == pytest.approx(e.mass, rel=1e-10, abs=0)
        np.testing.assert_allclose(cg[k], e.p_body_cg, rtol=0, atol=1e-10)
        assert cond[k] == pytest.approx(e.condition, rel=1e-6)
        assert sim.views[Seg.EST_SAMPLES][k] == e.samples == 1500 // every
    if kind == "centralised":
        truth = sim.am.geometry
        assert abs(mass[0] - truth.payload_mass) < 1e-8
        np.testing.assert_allclose(cg[0], truth.p_body_cg, rtol=0, atol=1e-8)


def test_per_drone_beliefs_that_agree_allocate_as_the_shared_belief(monkeypatch: Any) -> None:
    """Per-drone object wrenches and allocation rows equal the shared ones while equal.

    With the feedback switched off, ``per_drone_belief`` runs the per-drone allocation stage
    and the per-drone ``like_me`` sum on beliefs that all equal the shared one: every log
    array and every estimate equals the shared-belief run's to round-off.
    """
    monkeypatch.setattr(OnlineEstimation, "feed_back", lambda self: None)
    sc = _with(load_scenario(BOTH_WRONG), duration=1.0, rates__log_hz=1000.0)
    shared, own = run(sc), run(_with(sc, estimation__per_drone_belief=True))
    assert shared.log.keys() == own.log.keys()
    for key in shared.log:
        if key not in ("alloc_time", "_meta"):
            np.testing.assert_allclose(own.log[key], shared.log[key], rtol=0, atol=1e-11,
                                       err_msg=key)  # fmt: skip
    assert own.summary["estimation"]["feedbacks"] == 0


def test_decentralised_estimates_converge_with_feedback_on_the_tuned_preset() -> None:
    """both_wrong (mass 30 % high, CG 10 cm off), feedforward law, the mean fed back.

    The issue's target is 5 % and 1 cm within 10 s of flight. The bound asserted here is that
    target after 4 s, for every drone, staying within it from the first time on; the measured
    convergence is 1.0 s (the second solve at 2 Hz) and the estimates end within 0.1 % and 1 mm
    (docs/estimation.md section 6).
    """
    sc = _with(load_scenario(BOTH_WRONG), duration=4.0)
    res = run(sc)
    est = res.summary["estimation"]
    assert res.summary["exit_status"] == "completed"
    assert max(est["mass_error_relative"]) < 0.05
    assert max(est["cg_error_m"]) < 0.01
    assert all(t is not None and t <= 3.0 for t in est["time_to_converge_s"])
    solves = 4.0 * sc.estimation.rate_hz
    assert 0 < est["feedbacks"] <= solves and est["warning"] is None  # at most one per solve
    # each drone's estimate over time; the drones may disagree while converging
    assert res.log["estimate_mass"].shape == (len(res.log["t"]), 3)
    assert res.log["estimate_cg"].shape == (len(res.log["t"]), 3, 3)


def test_per_drone_beliefs_agree_and_converge_with_the_agreement_pull() -> None:
    """both_wrong with each drone flying its own estimate (no communication), 6 s.

    The drones' disagreement is an internal force no drone's own reading can see
    (docs/estimation.md section 6, "Agreement"); the common pull toward the prior over the
    first 4 s removes most of it. With it every drone ends within the issue's 5 % and 1 cm
    (measured 0.5 % and 3.3 mm), having converged by the first solve after the pull ends;
    without it the worst drone ends more than twice as far off in mass and CG (measured
    4.8 % and 12.1 mm).
    """
    sc = _with(load_scenario(BOTH_WRONG), duration=6.0, estimation__per_drone_belief=True)
    pulled, unpulled = run(sc), run(_with(sc, estimation__agreement_pull=0.0))
    est = pulled.summary["estimation"]
    assert pulled.summary["exit_status"] == "completed"
    assert max(est["mass_error_relative"]) < 0.05
    assert max(est["cg_error_m"]) < 0.01
    pull_end = sc.estimation.start_time + sc.estimation.agreement_s
    first_solve_after = pull_end + 1.0 / sc.estimation.rate_hz
    assert all(t is not None and t <= first_solve_after + 1e-9 for t in est["time_to_converge_s"])
    alone = unpulled.summary["estimation"]
    assert max(est["mass_error_relative"]) < 0.5 * max(alone["mass_error_relative"])
    assert max(est["cg_error_m"]) < 0.5 * max(alone["cg_error_m"])


def test_per_drone_feedback_writes_each_drones_own_belief() -> None:
    """With ``per_drone_belief`` drone i's rows are those the constructors build for its own
    estimate, bit for bit: its gains (``gain_scaling: payload``, the automatic FL force scale
    and eq. 26's offset from its own mass), CG lever and share; its object wrench (Pinocchio's
    spatial inertia to round-off) and its rows of its own pseudo-inverse; its eq. 18 gains as
    a factor on the prior's ``REF_PARAMS``, which no drone's estimate rewrites (nothing is
    shared)."""
    sc = _with(load_scenario(BOTH_WRONG), estimation__per_drone_belief=True)
    sim = Simulation(sc)
    est = sim.estimation
    assert est is not None
    V = sim.views
    ref_params_before = V[Seg.REF_PARAMS].copy()
    mass = np.array([0.21, 0.23, 0.19])
    cg = np.array([[0.081, 0.069, 0.0], [0.079, 0.071, 0.0], [0.092, 0.062, 0.0]])
    V[Seg.EST_THETA][:3, 0] = mass
    V[Seg.EST_THETA][:3, 1:4] = mass[:, None] * cg
    est._pull = 0.0  # the estimates as written (the pull is tested in a flight above)
    est.feed_back()
    np.testing.assert_array_equal(V[Seg.REF_PARAMS], ref_params_before)
    r, c = sc.rotors, sc.controller
    prior = sim.geometry
    g0 = sim.controllers.gain_set
    prior_ref = ReferenceModel(g0.kp, g0.kd, g0.kp_eta, g0.kd_eta, prior.payload_inertia_cg,
                               c.reference_velocity, g0.lam, prior.gravity)  # fmt: skip
    np.testing.assert_array_equal(V[Seg.REF_PARAMS], prior_ref.params)
    limits0 = allocation_limits(sc, sim.controllers, prior)
    K0 = make_allocator(sc.allocator.type, prior, limits0).K_body
    for i in range(3):
        own = dataclasses.replace(prior, payload_mass=float(mass[i]), p_body_cg=cg[i], _cache={})
        ctrl = DroneControllers(own, c, sim.controllers.rule_base, r.thrust_min, r.thrust_max,
                                r.drag_coefficient)  # fmt: skip
        np.testing.assert_array_equal(V[Seg.GAINS][i], ctrl.gains)
        np.testing.assert_array_equal(V[Seg.D_BODY][i], ctrl.d_body[i])
        np.testing.assert_array_equal(V[Seg.M_SHARE][i], ctrl.m_share[i])
        g = ctrl.gain_set  # its eq. 18 gains: the factor times the prior's
        np.testing.assert_allclose(V[Seg.BELIEF_ALPHA_SCALE][i] * ref_params_before[6:12],
                                   np.concatenate([g.kp_eta, g.kd_eta]), rtol=1e-14)  # fmt: skip
        assert V[Seg.BELIEF_ALPHA_SCALE][i] != 1.0  # the mass differs from the prior's
        K = make_allocator(sc.allocator.type, own, allocation_limits(sc, ctrl, own)).K_body
        rows = V[Seg.BELIEF_PINV_ROWS][i]
        np.testing.assert_allclose(rows, K[6 * i : 6 * i + 6], rtol=0,
                                   atol=1e-12 * np.abs(K).max())  # fmt: skip
        assert not np.allclose(rows, K0[6 * i : 6 * i + 6])
        inertia = pin.Inertia(mass[i], cg[i], prior.payload_inertia_cg).matrix()  # Pinocchio's
        np.testing.assert_allclose(V[Seg.BELIEF_OBJ_INERTIA][i], inertia, rtol=0,
                                   atol=1e-15 * np.abs(inertia).max())  # fmt: skip
        np.testing.assert_array_equal(V[Seg.BELIEF_OBJ_CG][i], cg[i])


def test_feed_back_flies_within_twice_the_known_payload_run() -> None:
    """cg_wrong_10cm over 12 s (the manoeuvre and part of the transfer): fed back, the
    distance to the goal at the end is within 2x that of the run that knows the payload."""
    sc = _with(load_scenario(CG_WRONG), duration=12.0)
    known = run(_with(sc, belief__cg_error=(0.0, 0.0, 0.0), estimation__type="none"))
    estimated = run(sc)
    e_known = known.summary["final_position_error_m"]
    e_est = estimated.summary["final_position_error_m"]
    assert e_est <= 2.0 * e_known


def test_estimation_section_is_validated() -> None:
    sc = load_scenario(BOTH_WRONG)
    with pytest.raises(ConfigError, match="rate_hz"):
        _with(sc, estimation__rate_hz=300.0)
    for sample_hz in (300.0, 5.0, 25.0):  # not a divisor of 1 kHz; below 10 Hz; not a multiple
        with pytest.raises(ConfigError, match="sample_hz"):
            _with(sc, estimation__sample_hz=sample_hz)
    _with(sc, allocator__type="qp")  # the QP's model is rebuilt for the belief
    with pytest.raises(ConfigError, match="per_drone_belief"):  # one solve for every drone
        _with(sc, allocator__type="qp", estimation__per_drone_belief=True)
    with pytest.raises(ConfigError, match="type"):
        _with(sc, estimation__type="central")


def _old_moved(theta: np.ndarray, fed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The feedback's test as it was written in numpy: (usable, moved) per estimator."""
    mass = theta[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cg = theta[:, 1:4] / theta[:, :1]
    ok = np.isfinite(mass) & (mass > 0.0) & np.all(np.isfinite(cg), axis=1)
    moved = (np.abs(mass - fed[:, 0]) > FEEDBACK_MASS_TOL * fed[:, 0]) | (
        np.linalg.norm(cg - fed[:, 1:], axis=1) > FEEDBACK_CG_TOL_M
    )
    return ok, moved & ok


def test_compiled_feedback_test_equals_the_numpy_one() -> None:
    """``estimates_moved`` (in the step) decides as the feedback's numpy test did, including
    non-finite and non-positive masses and changes at the tolerances' scale."""
    rng = np.random.default_rng(7)
    fed = np.tile([0.2, 0.08, 0.07, 0.0], (3, 1))
    for trial in range(400):
        theta = np.zeros((3, 10))
        m = 0.2 * (1.0 + rng.choice([0.0, 5e-4, 2e-3]) * rng.choice([-1.0, 1.0], 3))
        cg = fed[:, 1:] + rng.choice([0.0, 5e-5, 2e-4]) * rng.normal(size=(3, 3))
        theta[:, 0], theta[:, 1:4] = m, m[:, None] * cg
        if trial % 5 == 0:
            theta[trial % 3, 0] = rng.choice([0.0, -0.1, np.nan, np.inf])
        ok, moved = np.zeros(3), np.zeros(3)
        due = estimates_moved(3, theta, fed, FEEDBACK_MASS_TOL, FEEDBACK_CG_TOL_M, ok, moved)
        ok_old, moved_old = _old_moved(theta, fed)
        np.testing.assert_array_equal(ok > 0, ok_old)
        np.testing.assert_array_equal((moved > 0) & ok_old, moved_old)
        assert due == bool(moved_old.any())


def _feed(sim: Simulation, mass: np.ndarray, cg: np.ndarray) -> AssemblyGeometry:
    """Write the estimators' solved ``mass`` (k,) and ``cg`` (k, 3), feed them back, and
    return the shared belief they make (their mean)."""
    V = sim.views
    V[Seg.EST_THETA][: len(mass), 0] = mass
    V[Seg.EST_THETA][: len(mass), 1:4] = mass[:, None] * cg
    assert sim.estimation is not None
    sim.estimation.feed_back()
    return dataclasses.replace(
        sim.geometry, payload_mass=float(np.mean(mass)), p_body_cg=np.mean(cg, axis=0), _cache={}
    )


@pytest.mark.parametrize("allocator", ["pinv", "weighted_pinv"])
def test_feedback_writes_what_the_constructors_build(allocator: str) -> None:
    """The feedback rewrites only the belief's mass- and CG-dependent parameters, by the
    constructors' own functions: the gains, the reference model's parameters, the levers and
    shares equal a ``DroneControllers`` and a ``ReferenceModel`` built for the fed-back
    payload bit for bit; the moved pseudo-inverse equals the one recomputed about the new CG
    to 1e-12."""
    sc = _with(load_scenario(BOTH_WRONG), allocator__type=allocator)
    sim = Simulation(sc)
    V = sim.views
    mass = np.array([0.21, 0.205, 0.198])
    cg = np.array([[0.081, 0.069, 0.0], [0.079, 0.071, 0.0], [0.082, 0.072, 0.0]])
    believed = _feed(sim, mass, cg)
    assert sim.estimation is not None and sim.estimation.feedbacks == 1
    r, c = sc.rotors, sc.controller
    ctrl = DroneControllers(believed, c, sim.controllers.rule_base, r.thrust_min, r.thrust_max,
                            r.drag_coefficient)  # fmt: skip
    g = ctrl.gain_set
    ref = ReferenceModel(g.kp, g.kd, g.kp_eta, g.kd_eta, believed.payload_inertia_cg,
                         c.reference_velocity, g.lam, believed.gravity)  # fmt: skip
    for seg, value in ((Seg.GAINS, ctrl.gains), (Seg.REF_PARAMS, ref.params),
                       (Seg.D_BODY, ctrl.d_body), (Seg.M_SHARE, ctrl.m_share)):  # fmt: skip
        np.testing.assert_array_equal(
            V[seg], np.broadcast_to(value, V[seg].shape), err_msg=seg.name
        )
    limits = allocation_limits(sc, ctrl, believed)
    K = make_allocator(sc.allocator.type, believed, limits).K_body
    np.testing.assert_allclose(V[Seg.PINV], K, rtol=0, atol=1e-12 * np.abs(K).max())
    np.testing.assert_array_equal(V[Seg.OBJ_CG], believed.p_body_cg)


@pytest.mark.parametrize(
    ("config", "allocator"),
    [(UPPER_BOUND, "qp"), (CONFIGS / "rectangle_canted_20.yaml", "qp"), (BOTH_WRONG, "pinv")],
)
def test_the_compiled_feedback_writes_what_the_python_rebuild_writes(
    config: Any, allocator: str
) -> None:
    """The shared belief's compiled rebuild (``shared_belief``) against the same feedback in
    Python (the constructors' functions, ``QpAllocator.set_believed_payload``), on level and
    tilted mounts, twice (the second move within the limits' tolerance, no LP): every
    parameter the step reads, the compiled QP's arrays and the allocator's settled geometry
    and model agree to 1e-12 (the same arithmetic; only LAPACK's eigenvalues and Cholesky
    factor, numba's and numpy's, may differ in the last bits)."""
    base = _with(load_scenario(config), allocator__type=allocator)
    if base.estimation.type == "none":  # the canted rectangle: estimate as both_wrong does
        est = load_scenario(BOTH_WRONG).estimation
        base = dataclasses.replace(base, estimation=est)
    sims = [Simulation(base), Simulation(base)]
    assert sims[0].estimation is not None and sims[1].estimation is not None
    assert sims[0].estimation._compiled is not None
    sims[1].estimation._compiled = None  # the Python rebuild
    if config != BOTH_WRONG:  # level and tilted mounts both covered
        assert sims[0].allocator._tilted == (config != UPPER_BOUND)
    g = sims[0].geometry
    for move in (0.012, 0.013):
        drones = np.arange(sims[0].n)
        mass = g.payload_mass * (1.0 + 0.01 * np.sin(drones))  # the drones disagree a little
        cg = g.p_body_cg + move * np.array([1.0, -0.5, 0.0]) + 1e-3 * drones[:, None]
        for sim in sims:
            _feed(sim, mass, cg)
        (a, b) = sims
        for seg in (Seg.GAINS, Seg.REF_PARAMS, Seg.D_BODY, Seg.M_SHARE, Seg.PINV, Seg.OBJ_CG,
                    Seg.OBJ_INERTIA, Seg.EST_FED):  # fmt: skip
            np.testing.assert_allclose(a.views[seg], b.views[seg], rtol=0, atol=1e-12,
                                       err_msg=seg.name)  # fmt: skip
        if allocator != "qp":
            continue
        ka, kb = a.allocator._kernel, b.allocator._kernel
        for x, y in zip(ka.model, kb.model, strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
        ma, mb = a.allocator._model, b.allocator._model  # a's settles here
        np.testing.assert_allclose(a.allocator.geometry.p_body_cg, b.allocator.geometry.p_body_cg,
                                   rtol=0, atol=1e-15)  # fmt: skip
        for name in ("W", "pinv", "wpinv", "T_pinv", "T_wpinv", "shift_wpinv", "slack_penalty"):
            np.testing.assert_allclose(getattr(ma, name), getattr(mb, name), rtol=1e-12,
                                       atol=1e-12, err_msg=name)  # fmt: skip
    assert sims[0].estimation.feedbacks == sims[1].estimation.feedbacks == 2


def test_qp_feedback_plans_as_a_qp_built_for_the_belief() -> None:
    """With the upper rotor bound binding and a rotor at half its thrust, a fed-back belief
    gives the QP (compiled solver, its arrays rewritten in place) the allocations of a QP
    constructed for that belief with the same health: to 1e-9 N, bounds active. A second,
    small move keeps the limits (no LP) and still rebuilds the grasp matrix."""
    sc = load_scenario(UPPER_BOUND)
    sim = Simulation(sc)
    al = sim.allocator
    assert isinstance(al, QpAllocator)
    health = np.ones((sim.n, 4))
    health[2, 1] = 0.5
    al.set_drone_health(health)
    rng = np.random.default_rng(3)
    R = pin.rpy.rpyToMatrix(0.05, -0.03, 0.4)
    weight = sim.geometry.total_mass * sim.geometry.gravity
    demands = [np.r_[0.2 * rng.normal(size=2), weight * f, 0.05 * rng.normal(size=3)]
               for f in (0.9, 1.0, 1.05)]  # fmt: skip
    mass = np.full(sim.n, sim.geometry.payload_mass * 1.02)
    cg = sim.geometry.p_body_cg + np.array([[0.03, -0.01, 0.0]] * sim.n)
    for step, (m, c) in enumerate(((mass, cg), (mass * 1.001, cg + 0.001))):
        believed = _feed(sim, m, c)
        if step == 0:
            limits = allocation_limits(sc, sim.controllers, believed)
            fresh = make_allocator("qp", believed, limits)
        else:  # within the limits' tolerance: the limits it plans with are kept
            fresh = QpAllocator(believed, al.limits, hover_capped=True)
        fresh.set_drone_health(health)
        active = 0
        for w in demands:
            ours, theirs = al.allocate(R, w), fresh.allocate(R, w)
            np.testing.assert_allclose(ours.rotor_thrusts, theirs.rotor_thrusts, rtol=0, atol=1e-9)
            np.testing.assert_allclose(ours.wrenches_world, theirs.wrenches_world, atol=1e-9)
            top = fresh.limits.thrust_max - fresh.limits.margin - 1e-6
            active += int(np.any(theirs.rotor_thrusts >= top))
        assert active > 0  # the comparison covers an upper bound in use
    assert sim.estimation is not None and sim.estimation.feedbacks == 2


def test_qp_with_feedback_flies_as_the_weighted_pseudo_inverse_while_no_bound_is_active() -> None:
    """both_wrong with the qp and with weighted_pinv, the estimates fed back, 4 s: a QP with
    no bound active is the weighted pseudo-inverse, so the two flights (and their estimates)
    agree to 1e-8, through every rebuild of the QP's model. (No margin: the derived one is
    active at take-off, 12 % of these steps, and the flights then differ by 0.6 mm.)"""
    sc = _with(load_scenario(BOTH_WRONG), duration=4.0, allocator__margin=0.0)
    qp = run(_with(sc, allocator__type="qp"))
    wpinv = run(_with(sc, allocator__type="weighted_pinv"))
    assert qp.summary["estimation"]["feedbacks"] >= 3
    assert qp.summary["bound_active_fraction"] == 0.0
    for key in ("position", "q", "estimate_mass", "estimate_cg"):
        np.testing.assert_allclose(qp.log[key], wpinv.log[key], rtol=0, atol=1e-8, err_msg=key)


def test_qp_with_the_belief_estimated_beats_the_wrong_belief_where_bounds_bind() -> None:
    """upper_bound_cg_wrong, 15 s: believed 10 cm off, the qp's plan is clipped in every step
    and the payload is still 0.5 m off; with the estimates fed back (the QP rebuilt for them)
    the plan is flown in most steps again, the payload is within a tenth of that distance, and
    the contact-wrench errors over the last 5 s are under a quarter of the wrong belief's."""
    sc = _with(load_scenario(UPPER_BOUND), duration=15.0)
    wrong = run(_with(sc, estimation__type="none")).summary
    estimated = run(sc).summary
    assert wrong["saturated_fraction"] > 0.9
    assert estimated["saturated_fraction"] < 0.6
    assert estimated["final_position_error_m"] < 0.1 * wrong["final_position_error_m"]
    rms_w = wrong["contact_wrench_rms_error_last_5s"]
    rms_e = estimated["contact_wrench_rms_error_last_5s"]
    assert rms_e["force_N"] < 0.25 * rms_w["force_N"]
    assert rms_e["torque_Nm"] < 0.25 * rms_w["torque_Nm"]


def test_the_qp_and_estimation_in_one_kernel_fly_as_the_parts() -> None:
    """upper_bound_cg_wrong, 3 s: stepped by one kernel (``step_qp_estimate``) and by the
    parts it is made of, the flight, the estimates and every feedback are the same to the
    bit (the kernel only saves the calls)."""
    sc = _with(load_scenario(UPPER_BOUND), duration=3.0, estimation__rate_hz=10.0)
    logs = []
    for parts in (False, True):
        sim = Simulation(sc)
        if parts:
            sim._fast = -1
        sim.compile()
        assert sim.describe()["step"] == ("in parts" if parts else "one kernel (step_qp_estimate)")
        states = []
        for _ in range(round(sc.duration * sc.rates.control_hz)):
            assert sim.step() == 0
            states.append(np.concatenate([sim.plant.q, sim.views[Seg.EST_THETA].ravel()]))
        logs.append((np.array(states), sim.estimation.feedbacks if sim.estimation else 0))
    (whole, fb_whole), (parts_, fb_parts) = logs
    assert fb_whole == fb_parts >= 5
    np.testing.assert_array_equal(whole, parts_)
