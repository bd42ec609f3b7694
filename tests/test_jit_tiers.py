"""The two compile tiers of ct_pin/jit.py: which one a process picks, and the warm-up's lock.

Each case is a fresh interpreter (the tier is chosen when ct_pin.jit is first imported), with
its own empty cache folder; nothing here compiles a kernel.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

PROBE = (
    "import json, os, ct_pin.jit as j, numba.core.config as c; "
    "print(json.dumps({'tier': j.TIER, 'opt': int(c.OPT), 'cache': c.CACHE_DIR, "
    "'stamp': j.source_stamp()}))"
)


def _probe(env_extra: dict[str, str]) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "CT_PIN_"))}
    env.update(env_extra)
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_no_complete_full_cache_means_the_quick_tier(tmp_path: Path) -> None:
    got = _probe({"CT_PIN_CACHE_DIR": str(tmp_path)})
    assert got["tier"] == "quick"
    assert got["opt"] == 1
    assert got["cache"] == str(tmp_path / "numba" / f"quick-{got['stamp']}")


def test_a_ready_marker_for_these_sources_means_the_full_tier(tmp_path: Path) -> None:
    stamp = _probe({"CT_PIN_CACHE_DIR": str(tmp_path)})["stamp"]
    other = tmp_path / "numba" / "full-0123456789abcdef01234567"  # other sources: ignored
    other.mkdir(parents=True)
    (other / "READY").write_text("")
    assert _probe({"CT_PIN_CACHE_DIR": str(tmp_path)})["tier"] == "quick"
    full = tmp_path / "numba" / f"full-{stamp}"
    full.mkdir()
    (full / "READY").write_text("")
    got = _probe({"CT_PIN_CACHE_DIR": str(tmp_path)})
    assert got["tier"] == "full"
    assert got["opt"] == 3
    assert got["cache"] == str(full)


def test_an_edited_source_gets_a_cache_of_its_own(tmp_path: Path) -> None:
    """numba checks a cached kernel against its own file only; the stamp covers every file."""
    import ct_pin.jit as jit

    pkg = tmp_path / "pkg"
    (pkg / "control").mkdir(parents=True)
    (pkg / "step.py").write_text("# calls drone_step\n")
    callee = pkg / "control" / "drone.py"
    callee.write_text("# drone_step\n")
    before = jit.source_stamp(pkg)
    st = callee.stat()
    os.utime(callee, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    assert jit.source_stamp(pkg) != before  # only the callee changed
    os.utime(callee, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert jit.source_stamp(pkg) == before
    assert jit.tier_folder(tmp_path, "quick", before).name == f"quick-{before}"


def test_forced_tiers_and_the_users_own_numba_settings(tmp_path: Path) -> None:
    assert _probe({"CT_PIN_CACHE_DIR": str(tmp_path), "CT_PIN_JIT": "full"})["tier"] == "full"
    mine = str(tmp_path / "mine")
    got = _probe({"CT_PIN_CACHE_DIR": str(tmp_path), "NUMBA_CACHE_DIR": mine})
    assert got["tier"] == "user" and got["cache"] == mine and got["opt"] == 3
    got = _probe({"CT_PIN_CACHE_DIR": ""})  # caches off
    assert got["tier"] == "user"


def test_one_warm_up_at_a_time(tmp_path: Path) -> None:
    """A fresh lock (another build running) stops a second build from starting."""
    code = (
        "import ct_pin.jit as j; p = j.start_warm_up(); print('started' if p else 'skipped'); "
        "p and p.kill()"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "CT_PIN_"))}
    env["CT_PIN_CACHE_DIR"] = str(tmp_path)
    (tmp_path / "numba").mkdir()
    (tmp_path / "numba" / "warm-up.lock").write_text("1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "skipped"
    (tmp_path / "numba" / "warm-up.lock").unlink()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "started"


HELPER_PROBE = """
import json, sys
import numba
from ct_pin.config.scenario import load_scenario
from ct_pin.sim import step as S
from ct_pin.sim.loop import Simulation
sim = Simulation(load_scenario(sys.argv[1]))
sim.compile()
calls = sim._calls()
def stats(name):
    sig = tuple(numba.typeof(x) for x in calls[name])
    st = getattr(S, name).stats
    return {"hits": st.cache_hits.get(sig, 0), "misses": st.cache_misses.get(sig, 0)}
codes = [sim.step() for _ in range(20)]
print(json.dumps({name: stats(name) for name in ("sense", "control_drones", "step_pinv")}
                 | {"codes": codes, "t": sim.plant.t, "step": sim.describe()["step"]}))
"""


def test_a_cold_compile_shares_its_work_with_a_helper_process(tmp_path: Path) -> None:
    """ct_pin.sim.precompile: on a cold quick-tier cache the run flies in parts (no whole-step
    kernel), starts a helper on ``sense`` and compiles the rest itself; it then loads ``sense``
    from the cache the helper wrote (a cache hit, no compile of its own), and the step built
    of the parts runs. This one compiles."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "CT_PIN_"))}
    env.update({"CT_PIN_CACHE_DIR": str(tmp_path), "CT_PIN_JIT": "quick",
                "CT_PIN_COMPILE_HELPER": "1"})  # fmt: skip
    config = Path(__file__).resolve().parent.parent / "configs" / "paper_triangle_tuned.yaml"
    out = subprocess.run(
        [sys.executable, "-c", HELPER_PROBE, str(config)],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["sense"] == {"hits": 1, "misses": 0}, got  # the helper compiled it
    assert got["control_drones"] == {"hits": 0, "misses": 1}, got  # this process did
    assert got["step_pinv"] == {"hits": 0, "misses": 0}, got  # neither compiled nor loaded
    assert got["step"] == "in parts", got
    assert got["codes"] == [0] * 20 and got["t"] > 0.0
