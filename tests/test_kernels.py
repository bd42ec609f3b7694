"""The compiled drone stages against the numpy oracle, step by step; the FL surface over a run.

``process_readings`` + ``drone_step`` (the package) against ``tests.oracles.stages.OracleDrones``
(independent numpy) on random inputs, for both FL evaluations the oracle knows: the bilinear
surface the drones fly (to round-off) and, over a whole run, the exact Mamdani inference (to
the surface's interpolation error). The loop-against-oracle equivalence of whole runs with the
surface is ``tests/test_loop.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ct_pin.config.scenario import ControllerConfig, load_scenario, replace_field
from ct_pin.control.drone import DroneControllers, fuzzy_surface
from ct_pin.control.fuzzy import mamdani_exact, paper_rule_base
from ct_pin.control.reference import Reference
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import object_state
from ct_pin.sim.loop import Simulation
from ct_pin.sim.run import run
from tests import stage_calls as calls
from tests.conftest import CONFIGS
from tests.oracles import loop as oracle_loop
from tests.oracles.loop import bilinear, run_oracle
from tests.oracles.stages import OracleDrones

FIELDS = ("thrust", "u", "fl_inputs", "attitude_des", "rddot_z_des", "collective")


@pytest.mark.parametrize("filter_tau", [0.0, 0.02])
@pytest.mark.parametrize("typ", ["fuzzy", "linear"])
@pytest.mark.parametrize("law", ["paper", "feedforward"])
def test_drone_step_equals_the_oracle(
    paper_model: AssemblyModel, typ: str, law: str, filter_tau: float
) -> None:
    cfg = dataclasses.replace(
        ControllerConfig(), type=typ, thrust_law=law, ft_filter_time_constant=filter_tau
    )
    c = DroneControllers(paper_model.geometry, cfg, paper_rule_base(), 0.0, 8.0, 0.016)
    dt = 1e-3
    fl = None
    if typ == "fuzzy":
        lo, hi = c.rule_base.input_universe
        fl = lambda x, y: bilinear(c.surface_values, lo, hi, x, y)  # noqa: E731
    oracle = OracleDrones(c, dt, fl)
    mem = calls.DroneState(3)
    rng = np.random.default_rng(4)
    seen_sat = seen_fl_clip = 0
    for k in range(100):
        q = np.concatenate([rng.normal(size=3), rng.normal(scale=0.1, size=3), [1.0]])
        q[3:] /= np.linalg.norm(q[3:])
        st = object_state(q, rng.normal(scale=0.3, size=6), 0.0)
        ref = Reference(
            rng.normal(size=3), rng.normal(size=3), np.zeros(3), rng.normal(size=3), np.zeros(3),
            rng.normal(scale=0.3, size=6), rng.normal(size=3),
        )  # fmt: skip
        F_des = rng.normal(scale=0.5, size=(3, 6))
        F_meas = F_des + rng.normal(scale=0.2, size=(3, 6))
        if k % 7 == 3:
            F_meas[1, 2] = np.nan  # the held-reading path too
        if k == 0:
            F_meas[2, 0] = np.inf  # before any finite reading: the desired wrench is used
        used, held, n_held = calls.readings(c, mem, F_des, F_meas, dt)
        out = calls.step(c, st, ref, F_des, used, mem.eta_F, dt)
        o_used, o_held = oracle.readings(F_des, F_meas)
        o = oracle.step(st, ref, F_des, o_used, dt)
        np.testing.assert_allclose(used, o_used, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(held > 0.5, o_held)
        assert n_held == int(o_held.sum())
        for f in FIELDS:
            np.testing.assert_allclose(out[f], o[f], rtol=0, atol=1e-12, err_msg=f"step {k} {f}")
        np.testing.assert_array_equal(out["saturated"] > 0.5, o["saturated"])
        seen_sat += bool(o["saturated"].any())
        seen_fl_clip += bool((np.abs(o["fl_inputs"]) == 1.0).any())
    np.testing.assert_allclose(mem.eta_F, oracle.eta_F, rtol=0, atol=1e-12)
    assert seen_sat and seen_fl_clip  # rotor bounds and FL saturation were exercised


def test_surface_run_close_to_exact_mamdani_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """The interpolated FL surface changes a run by far less than the tracking tolerance.

    The package's run (surface) against the oracle run with ``OracleDrones(fl=None)``, the
    exact Mamdani inference. At the same inputs the two FL outputs differ by at most the
    surface's interpolation error ``eps`` (``FuzzySurface.max_abs_error``: 2.9e-3 at 401 x 401,
    docs/fuzzy.md), i.e. ``theta_max eps`` = 0.04 deg of desired tilt per step; checked first
    on the inputs the exact run met. Over the run the desired tilts stay within twice that (the
    two runs' states drift apart only a little) and the positions within 1e-3 m, 2 % of the
    settling tolerance (0.05 m).
    """
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 1.0)
    monkeypatch.setattr(oracle_loop, "OracleDrones", lambda c, dt, fl: OracleDrones(c, dt, None))
    exact = run_oracle(sc).log
    fast = run(sc).log
    c = Simulation(sc).controllers
    eps = fuzzy_surface(c.rule_base, sc.controller.fuzzy.grid).max_abs_error
    assert eps < 5e-3
    lo, hi = c.rule_base.input_universe
    X = exact["fl_inputs"]  # the surface's error on the inputs this run met (pitch, roll)
    for force, torque in ((0, 2), (1, 3)):
        surf = bilinear(c.surface_values, lo, hi, X[..., force], X[..., torque])
        assert np.abs(surf - mamdani_exact(c.rule_base, X[..., force], X[..., torque])).max() <= eps
    bound = c.theta_max * eps
    assert np.abs(fast["attitude_des"] - exact["attitude_des"]).max() < 2 * bound
    assert np.abs(fast["position"] - exact["position"]).max() < 1e-3
    assert np.abs(fast["attitude_des"]).max() > 10 * bound  # the FL was working, not idle


@pytest.mark.parametrize("case", ["upper_bound", "both_bounds"])
def test_the_qps_own_implied_thrusts_give_the_bound_statistics_recomputed(case: str) -> None:
    """``allocate_qp`` writes its implied rotor thrusts into ``IMPLIED_THRUST`` and
    ``record_allocation`` then only checks them: through a flight with bounds active, they
    equal the thrusts ``record_allocation`` computes itself from ``F_DES`` (the marker
    cleared) to 1e-12 N, and either way the step's bound statistics come out the same."""
    from ct_pin.sim import step as S  # noqa: N812
    from ct_pin.sim.layout import Seg, Stat

    sim = Simulation(replace_field(load_scenario(CONFIGS / "allocation" / f"{case}.yaml"),
                                   "duration", 1.0))  # fmt: skip
    sim.compile()
    V = sim.views
    for step in range(400):
        sim.step()
        assert V[Seg.IMPLIED_STEP][0] == sim.stats[Stat.STEPS]  # the QP wrote them
        if step % 40:
            continue
        saved = sim.buf.copy()
        runs = []
        for marker in (sim.stats[Stat.STEPS], -1.0):  # checked as given, then recomputed
            sim.buf[:] = saved
            V[Seg.IMPLIED_STEP][0] = marker
            S.record_allocation(sim.buf, sim.off, sim.flags)
            runs.append((V[Seg.IMPLIED_THRUST].copy(), V[Seg.STATS].copy()))
        sim.buf[:] = saved
        (t_given, st_given), (t_own, st_own) = runs
        np.testing.assert_allclose(t_given, t_own, rtol=0, atol=1e-12)
        for stat in (Stat.BOUND_STEPS, Stat.MAX_BOUND_VIOLATION):
            assert st_given[stat] == st_own[stat], stat.name
    assert sim.stats[Stat.BOUND_STEPS] > 0  # bounds were active: the checks were exercised
