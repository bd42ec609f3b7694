"""The full tier's build: every kernel a built-in scenario can call, compiled at numba's level 3.

Started detached by :func:`ct_pin.jit.start_warm_up` when a quick-tier process exits
(``docs/performance.md``, "Cold start"); ``python -m ct_pin.sim.warm`` runs it by hand.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

from ct_pin import jit
from ct_pin.config.scenario import Scenario, replace_field
from ct_pin.model.shapes import paper_triangle_spec, write_assembly
from ct_pin.sim.loop import Simulation


def warm_up() -> None:
    """Compile every kernel a built-in scenario can call at the full tier, then mark it done.

    The paper triangle's step with the pseudo-inverse, with the structured QP, in parts
    around a Python allocator, and with on-line estimation fed back, shared and per drone
    (``step_pinv_estimate``, ``step_qp_estimate``, ``shared_belief``, ``own_beliefs``; the
    kernels' types do not depend on the assembly); the READY
    marker sits in the folder of the sources it was built from; the caches of earlier sources are
    removed.
    """
    root = jit.cache_root()
    if root is None or jit.TIER != "full":
        raise SystemExit(f"the full tier needs a cache folder and CT_PIN_JIT=full ({jit.TIER})")
    stamp = jit.source_stamp()
    with tempfile.TemporaryDirectory() as tmp:  # needs no checkout: the generator's URDF
        urdf = write_assembly(paper_triangle_spec(), Path(tmp) / "paper_triangle.urdf")
        base = replace_field(replace_field(Scenario(), "urdf", str(urdf)), "duration", 0.01)
        ff = replace_field(base, "controller.thrust_law", "feedforward")
        qp = replace_field(ff, "allocator.type", "qp")
        # fed back: the shared belief's rebuild (shared_belief) is compiled with the step
        estimating = replace_field(
            replace_field(ff, "estimation.type", "decentralised"), "estimation.feed_back", True
        )
        qp_estimating = replace_field(estimating, "allocator.type", "qp")
        own = replace_field(estimating, "estimation.per_drone_belief", True)  # own_beliefs
        for sc in (base, qp, replace_field(qp, "allocator.solver", "daqp"), estimating,
                   qp_estimating, own):  # fmt: skip
            Simulation(sc).compile()
    if stamp == jit.source_stamp():  # no source changed while compiling
        (jit.tier_folder(root, "full", stamp) / "READY").write_text(time.strftime("%FT%T"))
        keep = {jit.tier_folder(root, t, stamp).name for t in ("full", "quick")}
        for old in (root / "numba").glob("*-*"):  # the caches of earlier sources
            if old.is_dir() and old.name not in keep:
                shutil.rmtree(old, ignore_errors=True)
    (root / "numba" / "warm-up.lock").unlink(missing_ok=True)


if __name__ == "__main__":
    warm_up()
