"""A cold compile on two cores: a helper process compiles part of a step meanwhile.

numba compiles in one thread, and a cold first run spends most of its time there
(``docs/performance.md``, "Cold start"). A cold first run flies in parts (no whole-step
kernel), and the parts do not call one another (``sense``, the allocation, the estimators,
the drones' controllers, the divergence check, the plant's stage), so :meth:`Simulation.compile
<ct_pin.sim.loop.Simulation.compile>` starts ``python -m ct_pin.sim.precompile FILE`` on some
of them while it compiles the others itself (shared so that both finish together), waits for
it, then loads the helper's parts from numba's on-disk cache (the two processes share
``NUMBA_CACHE_DIR`` and ``NUMBA_OPT``: the child inherits the tier's settings).

``FILE`` is a pickle of ``(scenario, [kernel names])``: the child builds the same
:class:`~ct_pin.sim.loop.Simulation` (kernel types do not depend on the values, only on the
shapes of the packed state), compiles the named kernels (:meth:`Simulation.kernel
<ct_pin.sim.loop.Simulation.kernel>`) and exits 0. Anything the child cannot do, the parent
does itself: the helper only ever saves time.

Used only at the quick tier (a cache being built), with 2 or more cores, and when the cache
is cold (a part is in neither this process nor the cache); ``CT_PIN_COMPILE_HELPER=0`` turns
it off (the test suite does, and turns it on where it tests it). The parent's side is
:class:`ct_pin.jit.CompileHelper`.
"""

from __future__ import annotations

import pickle
import sys


def main(argv: list[str]) -> int:
    """The child: build the Simulation of the pickled scenario, compile the named kernels."""
    import numba

    from ct_pin.sim.loop import Simulation

    with open(argv[0], "rb") as fh:
        scenario, names = pickle.load(fh)  # written by the parent, just now
    calls = Simulation(scenario)._calls()
    for name in names:
        Simulation.kernel(name).compile(tuple(numba.typeof(x) for x in calls[name]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
