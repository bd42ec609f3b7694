"""The fused loop against the staged loop and the numpy reference path, to round-off."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ct_pin.config.scenario import Scenario, load_scenario, replace_field
from ct_pin.control.object_wrench import ObjectWrench
from ct_pin.control.reference import Reference
from ct_pin.errors import SimulationError
from ct_pin.model.urdf import AssemblyModel
from ct_pin.plant.dynamics import Plant, RotorParams
from ct_pin.signals import object_state
from ct_pin.sim import step as kernels
from ct_pin.sim.loop import FusedLoop, fused_applies
from ct_pin.sim.run import Simulation, run
from tests.conftest import CONFIGS

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

TUNED = CONFIGS / "paper_triangle_tuned.yaml"


def _tuned(seconds: float, **fields: Any) -> Scenario:
    sc = replace_field(load_scenario(TUNED), "duration", seconds)
    for key, value in fields.items():
        sc = replace_field(sc, key.replace("__", "."), value)
    return sc


def _assert_same_runs(a: dict[str, Any], b: dict[str, Any], atol: float = 1e-9) -> None:
    assert a.keys() == b.keys()
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.shape == y.shape, key
        if x.dtype == bool:
            np.testing.assert_array_equal(x, y, err_msg=key)
        elif key != "alloc_time":
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=key)


SUMMARY_KEYS = (
    "exit_status", "duration_s", "final_position_error_m", "settle_time_s", "max_abs_yaw_rad",
    "max_tilt_rad", "peak_rotor_thrust_N", "saturated_fraction", "ft_readings_held",
)  # fmt: skip


def _assert_same_summaries(a: dict[str, Any], b: dict[str, Any]) -> None:
    for key in SUMMARY_KEYS:
        x, y = a[key], b[key]
        if isinstance(x, float):
            assert y == pytest.approx(x, abs=1e-9), key
        else:
            assert x == y, key


CASES: dict[str, dict[str, Any]] = {
    "tuned (paper law, FT filter)": {},
    "feedforward, noise, delay, motor lag, 2 substeps": {
        "controller__thrust_law": "feedforward",
        "sensors__force_noise_std": 0.1,
        "sensors__torque_noise_std": 0.01,
        "sensors__force_bias": (0.05, -0.02, 0.01),
        "sensors__delay_steps": 1,
        "rotors__time_constant": 0.02,
        "rates__sim_hz": 2000.0,
    },
    "linear controller, lambda reference, weighted pinv": {
        "controller__type": "linear",
        "controller__reference_velocity": "lambda",
        "allocator__type": "weighted_pinv",
        "controller__ft_filter_time_constant": 0.0,
    },
    "qp (daqp) from Python between the kernels": {
        "allocator__type": "qp",
        "allocator__solver": "daqp",
    },
    "qp (structured) compiled in the step": {
        "allocator__type": "qp",
        "allocator__solver": "structured",
    },
    "believed payload differs from the URDF": {
        "belief__payload_mass": 1.2,
        "belief__cg_error": (0.02, -0.01, 0.0),
    },
}


@pytest.mark.parametrize("case", list(CASES))
def test_fused_run_equals_staged_and_numpy_paths(case: str) -> None:
    """Same log and summary as the staged loop and as the all-numpy reference path."""
    sc = _tuned(1.0, **CASES[case])
    fused = run(sc)
    staged = run(replace_field(sc, "loop", "staged"))
    numpy_path = run(replace_field(sc, "controller.implementation", "numpy"))
    assert fused_applies(Simulation(sc))[0]
    _assert_same_runs(fused.log, staged.log)
    _assert_same_runs(fused.log, numpy_path.log)
    _assert_same_summaries(fused.summary, staged.summary)
    _assert_same_summaries(fused.summary, numpy_path.summary)


def test_fused_structured_qp_with_active_bounds_equals_daqp() -> None:
    """The heavy payload with rotor bounds active in most steps: the compiled QP inside the
    fused step flies the same run as daqp on the staged loop (an independent solver)."""
    sc = replace_field(load_scenario(CONFIGS / "heavy_offset.yaml"), "duration", 1.5)
    sc = replace_field(replace_field(sc, "allocator.type", "qp"), "rotors.thrust_max", 5.5)
    fused = run(replace_field(sc, "allocator.solver", "structured"))
    daqp = run(replace_field(replace_field(sc, "allocator.solver", "daqp"), "loop", "staged"))
    sim = Simulation(replace_field(sc, "allocator.solver", "structured"))
    loop = FusedLoop(sim)
    active = 0
    for _ in range(300):
        loop.step()
        active += bool(loop.qp_active.any())
    assert active == 300  # a rotor bound is active in every step
    _assert_same_runs(fused.log, daqp.log, atol=1e-8)
    _assert_same_summaries(fused.summary, daqp.summary)
    # and a demand out of reach (best effort), where the slack stage decides
    sc = replace_field(sc, "rotors.thrust_max", 5.0)
    fused = run(replace_field(sc, "allocator.solver", "structured"))
    daqp = run(replace_field(replace_field(sc, "allocator.solver", "daqp"), "loop", "staged"))
    _assert_same_runs(fused.log, daqp.log, atol=1e-7)
    assert np.abs(fused.log["unallocated"]).max() > 1e-3


def test_fused_divergence_stops_like_the_staged_loop() -> None:
    """A run that tips over stops at the same step with the same reason on both paths."""
    sc = _tuned(3.0, initial_state__angular_velocity=(8.0, 0.0, 0.0), limits__max_tilt_deg=20.0)
    fused, staged = run(sc), run(replace_field(sc, "loop", "staged"))
    assert fused.summary["exit_status"] == "diverged: tilt beyond limit"
    _assert_same_summaries(fused.summary, staged.summary)
    _assert_same_runs(fused.log, staged.log)


def test_faults_use_the_staged_loop() -> None:
    sc = replace_field(
        load_scenario(CONFIGS / "reliability" / "rotor_loss_50_pinv.yaml"), "duration", 0.2
    )
    ok, why = fused_applies(Simulation(sc))
    assert not ok and "fault" in why
    assert run(sc).summary["exit_status"] == "completed"


def test_object_wrench_closed_form_equals_pinocchio_rnea(paper_model: AssemblyModel) -> None:
    """``kernels._object_wrench`` is eq. 20 as ``pin.rnea`` computes it (ObjectWrench)."""
    ow = ObjectWrench(paper_model)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = np.concatenate([rng.normal(size=3), rng.normal(size=4)])
        q[3:] /= np.linalg.norm(q[3:])
        state = object_state(q, rng.normal(size=6), 0.0)
        ref = Reference(
            rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), rng.normal(size=3),
            np.zeros(3), rng.normal(size=6), rng.normal(size=3),
        )  # fmt: skip
        expected = ow.desired(q, state, ref)
        packed = np.zeros(24)
        packed[0:3], packed[3:6], packed[9:12] = ref.rddot_or, ref.rdot_or, ref.alpha_or
        got = np.zeros(6)
        kernels._object_wrench(
            state.R_world_body, packed, ow.model.inertias[1].matrix(), ow.p_body_cg,
            ow.model.gravity.linear.copy(), got,
        )  # fmt: skip
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_compiled_plant_equals_numpy_plant(paper_model: AssemblyModel) -> None:
    """RKMK4 stage arithmetic in the kernel, motor lag, faults: same trajectory."""
    rotors = RotorParams(thrust_min=0.3, thrust_max=6.0, time_constant=0.03)
    fast = Plant(paper_model, rotors, 1e-3)
    ref = Plant(paper_model, rotors, 1e-3, implementation="numpy")
    assert fast._compiled and not ref._compiled
    rng = np.random.default_rng(5)
    q0, v0 = pin.neutral(paper_model.model), rng.normal(scale=0.5, size=6)
    fast.set_state(q0, v0)
    ref.set_state(q0, v0)
    for k in range(1500):
        if k == 400:
            eff = np.ones((3, 4))
            eff[2, 1] = 0.4
            fast.effectiveness, ref.effectiveness = eff, eff.copy()
        if k == 800:
            fast.stuck[(1, 3)] = ref.stuck[(1, 3)] = 2.5
        cmd = rng.uniform(0.0, 7.0, size=(3, 4))
        fast.step(cmd)
        ref.step(cmd)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.v, ref.v, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.actual_thrusts, ref.actual_thrusts)


def test_non_finite_reading_is_held_on_the_fused_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """A NaN F/T reading (every 10th step) is replaced by the drone's last valid one, as in the
    staged loop (``tests/test_simulation.py``): same log, same count of held readings."""
    from ct_pin.plant.sensors import FtSensors

    sc = _tuned(0.5)
    count = {"staged": 0, "fused": 0}
    original = FtSensors.measure_from_true

    def flaky(self: FtSensors, R: np.ndarray, *true: np.ndarray) -> np.ndarray:
        out = original(self, R, *true)
        count["staged"] += 1
        if count["staged"] % 10 == 0:
            out = out.copy()
            out[0, 2] = np.nan
        return out

    monkeypatch.setattr(FtSensors, "measure_from_true", flaky)
    staged = run(replace_field(sc, "loop", "staged"))
    monkeypatch.undo()

    original_sense = kernels.fused_sense

    def sense_then_nan(*args: Any) -> None:
        # args: q, v, a, err, par, st, out, off, flags, fext; stop before the allocation,
        # poison the reading, then continue as the kernel would.
        flags = args[8]
        flags[kernels.F_MODE] = 1
        original_sense(*args)
        flags[kernels.F_MODE] = 0
        count["fused"] += 1
        out, off, n = args[6], args[7], int(flags[kernels.F_N])
        if count["fused"] % 10 == 0:
            out[off[kernels.O_FMEAS] + 2] = np.nan
        # the pinv allocation the kernel would have done next
        loop = current["loop"]
        loop._allocate()
        kernels.fused_act(*args[4:])
        assert n == 3

    current: dict[str, FusedLoop] = {}
    original_init = FusedLoop.__init__

    def init(self: FusedLoop, sim: Simulation) -> None:
        original_init(self, sim)
        current["loop"] = self

    monkeypatch.setattr(FusedLoop, "__init__", init)
    monkeypatch.setattr(kernels, "fused_sense", sense_then_nan)
    fused = run(sc)
    assert fused.summary["ft_readings_held"] == staged.summary["ft_readings_held"] == 50
    _assert_same_runs(fused.log, staged.log)
    assert fused.log["ft_held"].any()


def test_crash_in_the_fused_loop_keeps_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    original = FusedLoop.step

    def flaky(self: FusedLoop) -> int:
        calls["n"] += 1
        if calls["n"] > 300:
            raise RuntimeError("kernel exploded")
        return original(self)

    monkeypatch.setattr(FusedLoop, "step", flaky)
    with pytest.raises(SimulationError, match="kernel exploded"):
        run(_tuned(1.0), tmp_path)
    z = np.load(tmp_path / "log.npz")
    assert 0.25 < z["t"][-1] < 0.31  # what was flown is kept, the last step included


def test_fused_loop_shares_state_with_the_components() -> None:
    """After fused steps the simulation's components hold the loop's state (one state)."""
    sim = Simulation(_tuned(1.0))
    loop = FusedLoop(sim)
    for _ in range(200):
        assert loop.step() == 0
    assert np.abs(sim.controllers.eta_F).max() > 0
    assert np.shares_memory(sim.controllers.eta_F, loop.st)
    assert np.shares_memory(sim.reference.rdot_or, loop.st)
    assert sim.plant.t == pytest.approx(0.2)
