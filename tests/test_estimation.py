"""Payload mass and CG estimation (ct_pin.estimation, docs/estimation.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import ct_pin
from ct_pin.estimation.estimators import (
    CONDITION_LIMIT,
    CentralisedRLS,
    DecentralisedEstimator,
    PayloadMotion,
    decentralised_estimators,
    sample_forgetting,
    share_maps,
)
from ct_pin.estimation.excitation import (
    excitation_duration,
    excitation_waypoints,
    excitation_yaml,
    with_excitation,
)
from ct_pin.estimation.offline import estimate_from_log
from ct_pin.estimation.regressor import (
    body_regressor,
    inertia_from_theta,
    theta_from_inertia,
    wrenches_to_body,
)
from ct_pin.model.urdf import AssemblyModel
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation, belief_geometry
from ct_pin.spatial import skew

CONFIG = "configs/estimation/triangle_excitation.yaml"


def test_regressor_equals_pinocchio_body_regressor() -> None:
    """Y theta is Pinocchio's bodyRegressor with the spatial acceleration (an independent code)."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        w, alpha, acc, g, v = (rng.normal(size=3) for _ in range(5))
        Y = np.zeros((6, 10))
        body_regressor(w, alpha, acc, g, Y)
        # Pinocchio's spatial acceleration omits w x v; gravity enters as -g
        a_spatial = np.r_[acc - np.cross(w, v) - g, alpha]
        ref = pin.bodyRegressor(pin.Motion(np.r_[v, w]), pin.Motion(a_spatial))
        np.testing.assert_allclose(Y, ref, atol=1e-13)


def test_parameters_match_pinocchio_and_round_trip() -> None:
    rng = np.random.default_rng(2)
    c = rng.normal(size=3) * 0.1
    A = rng.normal(size=(3, 3))
    I_cg = A @ A.T + np.eye(3)
    theta = theta_from_inertia(0.7, c, I_cg)
    np.testing.assert_allclose(theta, pin.Inertia(0.7, c, I_cg).toDynamicParameters(), atol=1e-14)
    m, c2, I2 = inertia_from_theta(theta)
    assert m == pytest.approx(0.7)
    np.testing.assert_allclose(c2, c, atol=1e-14)
    np.testing.assert_allclose(I2, I_cg, atol=1e-13)


def test_wrenches_to_body_moves_to_the_origin() -> None:
    rng = np.random.default_rng(3)
    R = pin.rpy.rpyToMatrix(*rng.normal(size=3))
    F = rng.normal(size=(3, 6))
    p = rng.normal(size=(3, 3))
    at_mount, at_origin = np.zeros((3, 6)), np.zeros(6)
    wrenches_to_body(R, F, p, at_mount, at_origin)
    expect = np.zeros(6)
    for i in range(3):
        f, t = R.T @ F[i, :3], R.T @ F[i, 3:]
        expect += np.r_[f, t + np.cross(p[i], f)]
    np.testing.assert_allclose(at_origin, expect, atol=1e-14)


def test_share_maps_reassemble_the_wrench() -> None:
    """sum_i G_i A_i = 1: the shares of a wrench at B's origin add back to it."""
    am = AssemblyModel("urdf/paper_triangle.urdf")
    geo = am.geometry
    A = share_maps(geo)
    total = np.zeros((6, 6))
    for i, d in enumerate(geo.drones):
        G = np.eye(6)
        G[3:, :3] = skew(d.p_body_sensor)
        total += G @ A[i]
    np.testing.assert_allclose(total, np.eye(6), atol=1e-12)


def _fly(sc: ct_pin.Scenario, steps: int, on_step):  # type: ignore[no-untyped-def]
    """Step a Simulation by hand, giving each step's motion (pin.aba's acceleration)."""
    sim = Simulation(sc)
    p = sim.plant
    for _ in range(steps):
        # the loop's own aba call sees the same q, v, fext: the same acceleration
        a = pin.aba(p.model, p.data, p.q, p.v, p.tau0, p.fext).copy()
        q, v, t = p.q.copy(), p.v.copy(), p.t
        assert sim.step() == 0
        V = sim.views
        on_step(
            t,
            PayloadMotion.from_pinocchio(q, v, a),
            V[Seg.F_TRUE].reshape(-1, 6),
            V[Seg.F_MEAS].reshape(-1, 6),
            V[Seg.F_DES].reshape(-1, 6),
        )
    return sim


def test_centralised_recovers_mass_and_cg_to_1e6_on_an_exciting_noise_free_run() -> None:
    """Exact wrenches and accelerations: the regression is exact, from a wrong belief."""
    sc = ct_pin.load_scenario(CONFIG, {"duration": 2.0})
    am = AssemblyModel(sc.urdf_path)
    true = am.geometry
    believed, _ = belief_geometry(sc, true)
    assert abs(believed.payload_mass - true.payload_mass) > 0.05  # the belief is wrong
    # all ten parameters: with I_o fixed at the belief (parallel axes from the wrong m, r_G)
    # the fit would be biased by the rotational terms
    est = {"all": CentralisedRLS(believed, "all")}

    def on_step(t, motion, F_true, F_meas, F_des):  # type: ignore[no-untyped-def]
        for e in est.values():
            e.add(motion, F_true)

    _fly(sc, 1500, on_step)
    for name, e in est.items():
        r = e.estimate(1.5)
        assert abs(r.mass - true.payload_mass) < 1e-6, name
        assert np.abs(r.p_body_cg - true.p_body_cg).max() < 1e-6, name
    full = est["all"].estimate(1.5)
    assert full.inertia_cg is not None
    np.testing.assert_allclose(full.inertia_cg, true.payload_inertia_cg, atol=1e-8)


def test_a_sample_forgets_by_how_badly_the_last_estimate_predicts_it() -> None:
    """``sample_forgetting`` in closed form: a sample the estimate predicts exactly forgets
    nothing, one off by half of r_ref (in N; a torque counts over the lever) forgets a
    quarter of ``1 - lambda``, one off by r_ref or more forgets ``lambda``; r_ref 0 or
    lambda 1 is plain forgetting. And an RLS fed samples its estimate predicts keeps all of
    its information, where plain forgetting lets it decay by lambda per sample."""
    rng = np.random.default_rng(4)
    Y = rng.normal(size=(6, 10))
    theta = rng.normal(size=10)
    row_scale = np.array([1.0, 1.0, 1.0, 1 / 0.3, 1 / 0.3, 1 / 0.3])
    lam, ref = 0.99, 0.2
    b = Y @ theta
    assert sample_forgetting(Y, b, theta, row_scale, lam, ref) == 1.0
    for k, err, share in ((0, 0.1, 0.25), (4, 0.03, 0.25), (2, 0.2, 1.0), (1, 5.0, 1.0)):
        off = b.copy()
        off[k] += err  # row 4, a torque: 0.03 N m over the 0.3 m lever is 0.1 N
        expect = 1.0 - (1.0 - lam) * share
        assert sample_forgetting(Y, off, theta, row_scale, lam, ref) == pytest.approx(expect)
    assert sample_forgetting(Y, b + 1.0, theta, row_scale, lam, 0.0) == lam
    assert sample_forgetting(Y, b + 1.0, theta, row_scale, 1.0, ref) == 1.0
    # an estimator on exact data (its prior the truth) keeps its information
    am = AssemblyModel("urdf/paper_triangle.urdf")
    geo = am.geometry
    motion = PayloadMotion(
        R_world_body=pin.rpy.rpyToMatrix(0.1, -0.05, 0.3), omega_body=np.array([0.1, 0.2, 0.0]),
        alpha_body=np.array([0.3, -0.1, 0.2]), acc_body=np.array([0.2, 0.1, 9.9]),
    )  # fmt: skip
    infos = []
    for residual in (0.0, 0.1):
        est = CentralisedRLS(geo, "all", forgetting=lam, forgetting_residual=residual)
        Yf = est._rls.regressor(motion)
        exact = Yf @ est._rls.theta_belief  # the wrench the believed (true) payload needs
        for _ in range(50):
            est._rls.add(Yf, exact)
        infos.append(est._rls.info.copy())
    gram = infos[1] / 50.0  # one sample's Y^T Y, kept 50 times
    np.testing.assert_allclose(infos[0], gram * sum(lam**k for k in range(50)), rtol=1e-12)


def test_decentralised_estimates_use_only_their_own_reading() -> None:
    am = AssemblyModel("urdf/paper_triangle.urdf")
    geo = am.geometry
    rng = np.random.default_rng(4)
    motions = [
        PayloadMotion.from_pinocchio(
            pin.SE3ToXYZQUAT(
                pin.SE3(pin.rpy.rpyToMatrix(*(0.1 * rng.normal(size=3))), np.zeros(3))
            ),
            rng.normal(size=6),
            rng.normal(size=6),
        )
        for _ in range(10)
    ]
    F = rng.normal(size=(10, 3, 6))
    F_des = rng.normal(size=(10, 3, 6))
    for law in ("like_me", "share"):
        a, b = decentralised_estimators(geo, law), decentralised_estimators(geo, law)
        G = F.copy()
        G[:, 1] += 5.0  # drone 2's reading changes
        for k in range(10):
            ra = [e.update(0.0, motions[k], F[k, i], F_des[k]) for i, e in enumerate(a)]
            rb = [e.update(0.0, motions[k], G[k, i], F_des[k]) for i, e in enumerate(b)]
        for i in (0, 2):
            np.testing.assert_array_equal(ra[i].theta, rb[i].theta)
        assert not np.array_equal(ra[1].theta, rb[1].theta)


def test_decentralised_laws_are_exact_when_the_wrenches_follow_their_assumption() -> None:
    """like_me: equal tracking errors; share: F_i = A_i Y theta. Then each law is exact."""
    am = AssemblyModel("urdf/paper_triangle.urdf")
    true = am.geometry
    believed = dataclasses.replace(
        true, payload_mass=0.26, p_body_cg=true.p_body_cg + np.array([0.1, 0, 0]), _cache={}
    )
    theta = theta_from_inertia(true.payload_mass, true.p_body_cg, true.payload_inertia_cg)
    rng = np.random.default_rng(5)
    A = share_maps(believed)
    like, share = (
        decentralised_estimators(believed, law, parameters="all") for law in ("like_me", "share")
    )
    mounts = np.array([d.p_body_sensor for d in true.drones])
    for _ in range(30):
        R = pin.rpy.rpyToMatrix(*(0.2 * rng.normal(size=3)))
        motion = PayloadMotion(R, rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        Y = np.zeros((6, 10))
        body_regressor(motion.omega_body, motion.alpha_body, motion.acc_body,
                       R.T @ [0, 0, -true.gravity], Y)  # fmt: skip
        w_origin = Y @ theta
        F_body = np.stack([A[i] @ w_origin for i in range(3)])  # share's assumption
        F_world = np.concatenate([F_body[:, :3] @ R.T, F_body[:, 3:] @ R.T], axis=1)
        # like_me: some desired wrenches, each drone missing them by the same error e
        e = rng.normal(size=6)
        F_des = F_world - e
        for i in range(3):
            r_like = like[i].update(0.0, motion, F_world[i], F_des)
            r_share = share[i].update(0.0, motion, F_world[i])
    assert mounts.shape == (3, 3)
    for r in (r_like, r_share):
        assert r.mass == pytest.approx(true.payload_mass, abs=1e-10)
        np.testing.assert_allclose(r.p_body_cg, true.p_body_cg, atol=1e-10)


def test_decentralised_estimates_converge_on_the_tuned_preset_with_a_cg_error_belief() -> None:
    """Tuned preset (feedforward law), CG believed 10 cm off and mass 30 % high.

    Tolerance from the analysis (docs/estimation.md section 2): the like_me law's error is
    sum_j G_j (dF_j - dF_i), the differences between the drones' contact-wrench tracking
    errors; under the feedforward law they are below 0.01 N, i.e. below 1 % of the payload's
    weight (1.96 N) and a CG error below 1 cm at the mounts' 0.3 m lever. Target: 5 % and 1 cm
    within 4 s of the start of the excitation manoeuvre.
    """
    sc = ct_pin.load_scenario(CONFIG, {"duration": 4.0})
    am = AssemblyModel(sc.urdf_path)
    true = am.geometry
    believed, _ = belief_geometry(sc, true)
    bank = decentralised_estimators(believed)
    hist: list[list] = []

    def on_step(t, motion, F_true, F_meas, F_des):  # type: ignore[no-untyped-def]
        for i, e in enumerate(bank):
            e.add(motion, F_meas[i], F_des)
        if round(t * 1000) % 100 == 0:
            hist.append([e.estimate(t) for e in bank])

    _fly(sc, 4000, on_step)
    late = hist[len(hist) // 2 :]  # from 2 s on, every estimate stays within tolerance
    for row in late:
        for r in row:
            assert abs(r.mass - true.payload_mass) < 0.05 * true.payload_mass
            assert np.linalg.norm(r.p_body_cg[:2] - true.p_body_cg[:2]) < 0.01
            assert r.identifiable


def test_offline_log_estimation_on_a_run_logged_at_the_control_rate() -> None:
    """From log.npz alone (differentiated velocities): close, but not to round-off."""
    sc = ct_pin.load_scenario(CONFIG, {"duration": 3.0})
    res = ct_pin.run(sc)
    true = AssemblyModel(sc.urdf_path).geometry
    believed, _ = belief_geometry(sc, true)
    h = estimate_from_log(res.log, [CentralisedRLS(believed, "mass_cg")], "ft_true", True, every=5)
    assert h.mass.shape == (len(h.t), 1)
    assert abs(h.mass[-1, 0] - true.payload_mass) < 1e-4
    assert np.abs(h.p_body_cg[-1, 0] - true.p_body_cg).max() < 1e-3
    hd = estimate_from_log(res.log, decentralised_estimators(believed), every=5)
    assert hd.mass.shape == (len(hd.t), 3)
    within = hd.time_to_within(true.payload_mass, true.p_body_cg, 0.05, 0.01)
    assert np.all(within <= 3.0)


def test_hover_leaves_the_vertical_cg_unidentifiable() -> None:
    """At level hover Y sees m and the horizontal CG only: c_z keeps the belief, flagged."""
    am = AssemblyModel("urdf/paper_triangle.urdf")
    geo = am.geometry
    believed = dataclasses.replace(
        geo, p_body_cg=geo.p_body_cg + np.array([0.0, 0.0, 0.05]), _cache={}
    )
    est = CentralisedRLS(believed, "mass_cg")
    hover = PayloadMotion(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))
    # the contact wrenches that hold the true payload still
    Y = np.zeros((6, 10))
    body_regressor(np.zeros(3), np.zeros(3), np.zeros(3), np.array([0, 0, -geo.gravity]), Y)
    w = Y @ theta_from_inertia(geo.payload_mass, geo.p_body_cg, geo.payload_inertia_cg)
    F = np.zeros((3, 6))
    F[0] = w  # all of it at B's origin through drone 1's mount, moved there
    F[0, 3:] -= np.cross(geo.drones[0].p_body_sensor, w[:3])
    r = est.update(0.0, hover, F)
    assert r.condition == np.inf and not r.identifiable
    assert r.mass == pytest.approx(geo.payload_mass, abs=1e-12)
    np.testing.assert_allclose(r.p_body_cg[:2], geo.p_body_cg[:2], atol=1e-12)
    assert r.p_body_cg[2] == pytest.approx(believed.p_body_cg[2])
    # without the vertical CG the same data are perfectly conditioned
    r3 = DecentralisedEstimator(0, believed, "share").update(0.0, hover, F[0])
    assert r3.condition < CONDITION_LIMIT


def test_excitation_manoeuvre_and_the_shipped_config() -> None:
    wps = excitation_waypoints((0.0, 0.0, 0.0))
    assert wps[-1].position == (0.0, 0.0, 0.0) and wps[-1].dwell > 0
    assert len({w.position for w in wps}) == len(wps)  # every excursion a new point
    shipped = ct_pin.load_scenario(CONFIG)
    assert excitation_yaml(wps) == excitation_yaml(shipped.trajectory.waypoints[: len(wps)])
    base = ct_pin.load_scenario("configs/paper_triangle_tuned.yaml")
    sc = with_excitation(base)
    assert sc.duration == pytest.approx(base.duration + excitation_duration())
    assert sc.trajectory.waypoints[-1].position == base.goal.position
    traj = Simulation(sc).trajectory
    assert traj is not None
    r, v, _, _ = traj.at(excitation_duration())  # back at the start, at rest
    np.testing.assert_allclose(r, base.initial_state.position, atol=1e-12)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)


def test_identifiability_report_warns_when_ill_conditioned() -> None:
    from ct_pin.estimation.offline import EstimateHistory, identifiability_report

    t = np.array([0.0, 1.0, 2.0])
    h = EstimateHistory(
        t=t, mass=np.ones((3, 2)), p_body_cg=np.zeros((3, 2, 3)),
        condition=np.array([[np.inf, np.inf], [10.0, np.inf], [5.0, 1e9]]),
        identifiable=np.zeros((3, 2), dtype=bool),
    )  # fmt: skip
    rep = identifiability_report(h)
    assert rep["identifiable"] == [True, False]
    assert rep["first_identifiable_s"] == [1.0, None]
    assert rep["warning"] is not None and "[2]" in rep["warning"]
    h2 = dataclasses.replace(h, condition=np.full((3, 2), 3.0))
    assert identifiability_report(h2)["warning"] is None
