"""The compiled structured QP of this checkout against the one of another commit, in one process.

    python benchmarks/qp_kernel_ab.py [--against HEAD~1] [--sizes 3,12,48,96] [--rounds 9]

For kernel work on ``ct_pin/control/qp_structured.py``: the other commit's module is taken
with ``git show REV:ct_pin/control/qp_structured.py`` into a temporary folder and imported
under another name, so both kernels run in this process on the same data. For each number of
drones n the heavy sequence of ``benchmarks/qp_kernel_bench.py`` (``record``: 400 control
steps of the bench's heavy polygon, rotor bounds active in every step) is replayed through
``allocate_world`` in a compiled loop, once per round for each kernel, the order alternating,
each replay timed by the thread's CPU time. Printed: each kernel's median microseconds per
call and the median (min..max) of the rounds' ratios this/other, and whether the two kernels'
outputs of the last call are equal to the bit. No timing is asserted anywhere; on a shared
machine read the ratio, not the microseconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

os.environ.setdefault("CT_PIN_JIT", "full")

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench import polygon_assembly  # noqa: E402
from numba import njit  # noqa: E402
from qp_kernel_bench import record  # noqa: E402

import ct_pin.control.qp_structured as this_kernel  # noqa: E402
from ct_pin.control.allocation import QpAllocator  # noqa: E402

MODULE = "ct_pin/control/qp_structured.py"


def other_kernel(rev: str, folder: Path) -> ModuleType:
    """``MODULE`` at commit ``rev``, imported as a module of its own."""
    source = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{MODULE}"],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    path = folder / "qp_structured_other.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("qp_structured_other", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def replay_loop(module: ModuleType) -> Any:
    """A compiled loop calling ``module.allocate_world`` on every recorded step, ``reps`` times."""
    allocate_world = module.allocate_world

    @njit(cache=False)
    def loop(rows, limits, drone, params, ws_f, ws_i, ws_b, scratch, Rs, wrenches,
             F, res, thrusts, active, info, reps):  # fmt: skip
        for _ in range(reps):
            for t in range(Rs.shape[0]):
                allocate_world(
                    rows, limits, drone, params, ws_f, ws_i, ws_b, scratch, Rs[t],
                    wrenches[t], F, res, thrusts, active, info,
                )  # fmt: skip

    return loop


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="HEAD", help="the other commit (default HEAD)")
    ap.add_argument("--sizes", default="3,12,48,96", help="numbers of drones")
    ap.add_argument("--rounds", type=int, default=9, help="alternating replays per kernel")
    ap.add_argument("--steps", type=int, default=400, help="control steps recorded")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        loops = {
            "this": replay_loop(this_kernel),
            "other": replay_loop(other_kernel(args.against, folder)),
        }
        for n in (int(s) for s in args.sizes.split(",")):
            geometry, limits, calls = record(polygon_assembly(n, True, folder), True, args.steps)
            limits = dataclasses.replace(limits, solver="structured")
            Rs = np.array([c[0] for c in calls])
            wrenches = np.array([c[1] for c in calls])
            state = {}
            for name, loop in loops.items():
                k = QpAllocator(geometry, limits)._kernel
                assert k is not None
                arrays = [a.copy() for a in (*k.model, *k.work)]
                outs = [np.empty((n, 6)), np.empty(6), np.empty((n, 4)),
                        np.empty((n, 4), np.int8), np.zeros(4, np.int64)]  # fmt: skip
                loop(*arrays, Rs[:1], wrenches[:1], *outs, 1)  # compiles
                state[name] = (arrays, outs)
            times: dict[str, list[float]] = {name: [] for name in loops}
            for r in range(args.rounds):
                for name in ("this", "other") if r % 2 == 0 else ("other", "this"):
                    arrays, outs = state[name]
                    t0 = time.thread_time()
                    loops[name](*arrays, Rs, wrenches, *outs, 2)
                    times[name].append((time.thread_time() - t0) / (2 * len(Rs)) * 1e6)
            ratios = [a / b for a, b in zip(times["this"], times["other"], strict=True)]
            same = all(
                np.array_equal(a, b)
                for a, b in zip(state["this"][1], state["other"][1], strict=True)
            )
            print(
                f"n = {n}: this {np.median(times['this']):.2f} us, {args.against} "
                f"{np.median(times['other']):.2f} us per call; this/other {np.median(ratios):.3f} "
                f"({min(ratios):.3f}..{max(ratios):.3f}); last outputs equal to the bit: {same}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
