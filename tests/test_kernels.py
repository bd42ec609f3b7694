"""The compiled drone kernel against the numpy reference path, step by step and over runs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ct_pin.config.scenario import ControllerConfig, load_scenario, replace_field
from ct_pin.control.drone import DroneControllers
from ct_pin.control.fuzzy import paper_rule_base
from ct_pin.control.reference import Reference
from ct_pin.model.urdf import AssemblyModel
from ct_pin.signals import object_state
from ct_pin.sim.run import run
from tests.conftest import CONFIGS

FIELDS = ("thrust_cmd", "u", "fl_inputs", "attitude_des", "rddot_z_des", "collective")


@pytest.mark.parametrize("typ", ["fuzzy", "linear"])
@pytest.mark.parametrize("law", ["paper", "feedforward"])
def test_kernel_equals_numpy_path(paper_model: AssemblyModel, typ: str, law: str) -> None:
    cfg = dataclasses.replace(ControllerConfig(), type=typ, thrust_law=law)
    ref_bank = DroneControllers(
        paper_model.geometry, dataclasses.replace(cfg, implementation="numpy"),
        paper_rule_base(), 0.0, 8.0, 0.016,
    )  # fmt: skip
    fast = DroneControllers(paper_model.geometry, cfg, paper_rule_base(), 0.0, 8.0, 0.016)
    assert fast._use_kernel and not ref_bank._use_kernel
    rng = np.random.default_rng(4)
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
            F_meas[1, 2] = np.nan  # the fault path too
        a = ref_bank.step(st, ref, F_des, F_meas, 1e-3)
        b = fast.step(st, ref, F_des, F_meas, 1e-3)
        for f in FIELDS:
            np.testing.assert_allclose(getattr(b, f), getattr(a, f), rtol=0, atol=1e-12, err_msg=f)
        np.testing.assert_array_equal(a.saturated, b.saturated)
        np.testing.assert_array_equal(a.ft_held, b.ft_held)
    np.testing.assert_allclose(fast.eta_F, ref_bank.eta_F, atol=1e-12)


def test_run_log_identical_to_reference_path() -> None:
    """A short closed-loop run with the compiled path reproduces the numpy path's log."""
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 2.0)
    fast = run(sc).log
    slow = run(replace_field(sc, "controller.implementation", "numpy")).log
    for key in ("q", "ft_true", "thrust", "u"):
        np.testing.assert_allclose(fast[key], slow[key], rtol=0, atol=1e-9, err_msg=key)


def test_surface_run_close_to_exact_mamdani_run() -> None:
    """The interpolated FL surface changes a run by far less than the tracking tolerance."""
    sc = replace_field(load_scenario(CONFIGS / "paper_triangle_tuned.yaml"), "duration", 1.0)
    fast = run(sc).log
    exact = run(replace_field(sc, "controller.fuzzy.evaluation", "exact")).log
    assert np.abs(fast["position"] - exact["position"]).max() < 1e-3
    assert np.abs(fast["attitude_des"] - exact["attitude_des"]).max() < np.deg2rad(0.1)
