"""The compiler of ct-pin's compiled stages: numba's ``njit``, with one set of options.

Every stage of a control step is written once, as a function compiled with :func:`njit`, in its
domain module (``docs/design.md`` section 5.1, "One step, written once"). ``cache=True`` keeps
the machine code on disk between runs; ``fastmath=False`` keeps IEEE semantics, so the compiled
stages and the numpy test oracles agree to round-off.

The first run after an install or an edit compiles what its scenario uses (the step functions
it calls and their callees); :class:`CompileWatch` tells the user so and measures the time it
takes, which a run reports apart from its real-time factor.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from types import TracebackType

from numba import njit
from numba.core import event

__all__ = ["CompileWatch", "njit"]


class _Listener(event.Listener):
    """Accumulates the wall time of outermost numba compilations, per thread."""

    def __init__(self) -> None:
        self.local = threading.local()

    def on_start(self, event: event.Event) -> None:
        loc = self.local
        depth = getattr(loc, "depth", 0)
        if depth == 0:
            loc.t0 = time.perf_counter()
            for watch in list(getattr(loc, "watches", ())):
                watch._started()
        loc.depth = depth + 1

    def on_end(self, event: event.Event) -> None:
        loc = self.local
        loc.depth -= 1
        if loc.depth == 0:
            dt = time.perf_counter() - loc.t0
            for watch in list(getattr(loc, "watches", ())):
                watch.seconds += dt


_LISTENER = _Listener()
event.register("numba:compile", _LISTENER)


class CompileWatch:
    """Measures numba compilation in this thread while active (a context manager).

    Args:
        on_first: called once, when the first compilation inside the block starts (e.g. to
            tell the user that the first run compiles).

    Attributes:
        seconds: wall time spent compiling inside the block (s).
        compiled: whether anything was compiled.
    """

    def __init__(self, on_first: Callable[[], None] | None = None) -> None:
        self.on_first = on_first
        self.seconds = 0.0
        self.compiled = False

    def _started(self) -> None:
        if not self.compiled and self.on_first is not None:
            self.on_first()
        self.compiled = True

    def __enter__(self) -> CompileWatch:
        loc = _LISTENER.local
        if not hasattr(loc, "watches"):
            loc.watches = []
        loc.watches.append(self)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        _LISTENER.local.watches.remove(self)
