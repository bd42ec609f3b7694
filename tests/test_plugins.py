"""Plug-in allocators and per-drone controllers: the examples fly, through the same loop."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ct_pin
from ct_pin.cli.main import main
from ct_pin.errors import ConfigError
from ct_pin.model.grasp import grasp_matrix
from ct_pin.sim.layout import Seg
from ct_pin.sim.loop import Simulation
from tests.conftest import CONFIGS

ROOT = CONFIGS.parent
TUNED = CONFIGS / "paper_triangle_tuned.yaml"
EQUAL = f"{ROOT / 'examples' / 'equal_share_allocator.py'}:EqualShareAllocator"
PD = f"{ROOT / 'examples' / 'pd_drone_controller.py'}:PdDroneController"


def test_equal_share_allocator_is_exact_and_flies() -> None:
    """W F^d = F_o^d at every logged step (the example's closed form), and the run completes
    toward the goal; the summary names the plug-in and says it ran in Python."""
    sc = ct_pin.load_scenario(TUNED, {"duration": 8.0, "allocator.type": EQUAL})
    res = ct_pin.run(sc)
    s = res.summary
    assert s["exit_status"] == "completed"
    assert s["allocator"] == EQUAL
    assert s["loop"]["allocation"].startswith("python")
    assert np.isfinite(s["allocation_time_s"]["mean"])
    sim = Simulation(sc)
    W_body = grasp_matrix(sim.geometry.d_body_cg_mounts)
    for k in range(0, len(res.log["t"]), 40):
        q = res.log["q"][k]
        Rw = _R(q)
        Rb = np.kron(np.eye(2), Rw)
        F = res.log["ft_des"][k]  # (n, 6) world
        F_body = (F.reshape(-1, 3) @ Rw).reshape(-1)  # each 3-vector into B
        np.testing.assert_allclose(Rb @ (W_body @ F_body), res.log["wrench_obj_des"][k], atol=1e-9)
    start = np.linalg.norm(res.log["position"][0] - res.log["goal"])
    assert s["final_position_error_m"] < 0.5 * start


def _R(q: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()


def test_pd_controller_flies_the_tuned_preset() -> None:
    sc = ct_pin.load_scenario(TUNED, {"duration": 20.0, "controller.type": PD})
    s = ct_pin.run(sc).summary
    assert s["exit_status"] == "completed"
    assert s["loop"]["controller"] == f"python ({PD})"
    assert s["final_position_error_m"] < 0.05
    assert s["max_tilt_rad"] < np.radians(15)


class Spy:
    """A controller that records what it was given (hover thrust, so the run stays calm)."""

    seen: list[tuple[int, Any]] = []  # noqa: RUF012 - shared across the instances on purpose

    def __init__(self, knowledge: ct_pin.DroneKnowledge) -> None:
        self.k = knowledge
        self.hover = knowledge.mixer @ np.array([1.0, 0.0, 0.0, 0.0])

    def step(self, observation: ct_pin.DroneObservation) -> np.ndarray:
        Spy.seen.append((self.k.index, observation))
        w = (self.k.geometry.payload_mass / self.k.n_drones + self.k.drone.mass) * 9.81
        return self.hover * w


def test_a_plugin_controller_sees_only_its_own_drone(monkeypatch: pytest.MonkeyPatch) -> None:
    """A bias on drone 2's sensor changes what drone 2 is given, and nothing drone 1 or 3 is;
    each observation holds one drone's wrenches (shape (6,)) and the broadcast state."""
    import sys
    import types

    mod = types.ModuleType("ct_pin_test_spy")
    mod.Spy = Spy  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ct_pin_test_spy", mod)
    base = ct_pin.load_scenario(TUNED, {"duration": 0.05, "controller.type": "ct_pin_test_spy:Spy"})
    biased = ct_pin.load_scenario(
        TUNED,
        {
            "duration": 0.05,
            "controller.type": "ct_pin_test_spy:Spy",
            "faults": [{"kind": "sensor_bias", "at": 0.0, "drone": 2, "force": [1.0, 0, 0]}],
        },
    )
    seen = []
    for sc in (base, biased):
        Spy.seen = []
        sim = Simulation(sc)
        for _ in range(10):
            sim.step()
        seen.append(Spy.seen)
    assert [i for i, _ in seen[0]] == [0, 1, 2] * 10
    for (i, a), (_, b) in zip(seen[0], seen[1], strict=True):
        assert a.ft_world.shape == a.wrench_des_world.shape == (6,)
        if i == 1:
            continue
        np.testing.assert_array_equal(a.ft_world, b.ft_world)
        np.testing.assert_array_equal(a.wrench_des_world, b.wrench_des_world)
    assert any(
        not np.array_equal(a.ft_world, b.ft_world)
        for (i, a), (_, b) in zip(seen[0], seen[1], strict=True)
        if i == 1
    )
    # the observation is a copy: writing it does not reach the loop's state
    sim = Simulation(base)
    Spy.seen = []
    sim.step()
    Spy.seen[0][1].ft_world[:] = 1e9
    assert np.all(sim.views[Seg.F_USED] < 1e8)


def test_compare_takes_a_plugin_allocator(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    code = main(
        ["compare", str(TUNED), "--allocators", f"pinv,{EQUAL}", "--out", str(out), "--quiet",
         "--no-plots", "--set", "duration=2"]
    )  # fmt: skip
    assert code == 0
    results = json.loads((out / "comparison.json").read_text())
    assert set(results) == {"pinv", EQUAL}
    assert (out / "EqualShareAllocator" / "summary.json").is_file()
    assert "EqualShareAllocator" in (out / "comparison.md").read_text()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("no_such_module_xyz:Thing", "cannot import"),
        ("examples/no_such_file.py:Thing", "not found"),
        (f"{ROOT / 'examples' / 'equal_share_allocator.py'}:Nope", "has no 'Nope'"),
        ("not a plugin", "plug-in"),
    ],
)
def test_a_bad_plugin_name_is_a_config_error(value: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as e:
        Simulation(ct_pin.load_scenario(TUNED, {"allocator.type": value}))
    assert e.value.field == "allocator.type"


def test_a_plug_in_allocator_is_told_the_estimated_payload(tmp_path: Path) -> None:
    """both_wrong (CG believed 10 cm off) with the equal-share plug-in, 3 s, the estimates fed
    back: the plug-in's set_believed_payload gets the drones' mean belief at each feedback, so
    its allocation is exact about the *estimated* CG (``W F = F_o^d`` with the grasp matrix
    about it, the example's closed form); a plug-in without the method is refused when built,
    naming the field, and with the belief per drone at load."""
    sc = ct_pin.load_scenario(
        CONFIGS / "estimation" / "both_wrong.yaml", {"duration": 3.0, "allocator.type": EQUAL}
    )
    sim = Simulation(sc)
    told: list[np.ndarray] = []
    tell = sim.allocator.set_believed_payload
    sim.allocator.set_believed_payload = lambda g: (told.append(g.p_body_cg.copy()), tell(g))
    while sim.t < sc.duration - 1e-9:
        if sim.step():
            break
    assert sim.estimation is not None and len(told) == sim.estimation.feedbacks >= 2
    believed = sim.views[Seg.OBJ_CG]  # the shared belief the step flies
    np.testing.assert_allclose(told[-1], believed, rtol=0, atol=1e-15)
    geo = sim.geometry  # the initial belief: its mounts relative to the CG now believed
    d_now = geo.d_body_cg_mounts + geo.p_body_cg - believed
    np.testing.assert_allclose(sim.allocator.d_mean_body, d_now.mean(axis=0), atol=1e-12)
    bare = tmp_path / "bare.py"
    bare.write_text(
        "import numpy as np\n"
        "from ct_pin import AllocationResult\n"
        "class Bare:\n"
        "    def __init__(self, geometry, limits):\n"
        "        self.n = geometry.n\n"
        "    def allocate(self, R, wrench):\n"
        "        return AllocationResult.from_wrenches(np.tile(wrench / self.n, (self.n, 1)))\n"
    )
    no_method = ct_pin.load_scenario(
        CONFIGS / "estimation" / "both_wrong.yaml", {"allocator.type": f"{bare}:Bare"}
    )
    with pytest.raises(ConfigError, match="set_believed_payload") as err:
        Simulation(no_method)
    assert err.value.field == "estimation.feed_back"
    with pytest.raises(ConfigError, match="per_drone_belief"):
        ct_pin.load_scenario(
            CONFIGS / "estimation" / "both_wrong.yaml",
            {"allocator.type": EQUAL, "estimation.per_drone_belief": True},
        )
