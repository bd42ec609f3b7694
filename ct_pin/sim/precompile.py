"""A cold compile on two cores: a helper process compiles part of a step meanwhile.

numba compiles in one thread, and a cold first run spends most of its time there
(``docs/performance.md``, "Cold start"). A cold first run flies in parts (no whole-step
kernel), and the parts do not call one another (``sense``, the allocation, the estimators,
the drones' controllers, the divergence check, the plant's stage), so :meth:`Simulation.compile
<ct_pin.sim.loop.Simulation.compile>` starts ``python -m ct_pin.sim.precompile FILE`` on some
of them while it compiles the others itself (shared so that both finish together), waits for
it, then loads the helper's parts from numba's on-disk cache (the two processes share
``NUMBA_CACHE_DIR`` and ``NUMBA_OPT``: the child inherits the tier's settings).

``FILE`` is a pickle of ``[(kernel name, argument types)]``, numba's types of the arguments
the parent's :class:`~ct_pin.sim.loop.Simulation` calls the kernel with (kernel types do not
depend on the values, only on the packed state's shapes): the child compiles each named kernel
(:func:`ct_pin.sim.step.kernel`) for those types and exits 0. It builds no simulation of its
own (its imports are those of the compiled stages, about 0.6 s, not the 1.3 s of a model, a
controller and its FL surface). Anything the child cannot do, the parent does itself: the
helper only ever saves time.

Used only at the quick tier (a cache being built), with 2 or more cores, and when the cache
is cold (a part is in neither this process nor the cache); ``CT_PIN_COMPILE_HELPER=0`` turns
it off (the test suite does, and turns it on where it tests it). The parent's side is
:class:`ct_pin.jit.CompileHelper`.
"""

from __future__ import annotations

import pickle
import sys


def main(argv: list[str]) -> int:
    """The child: compile the named kernels for the pickled argument types."""
    from ct_pin.sim.step import kernel

    with open(argv[0], "rb") as fh:
        jobs = pickle.load(fh)  # written by the parent, just now (numba's types)
    for name, signature in jobs:
        kernel(name).compile(signature)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
