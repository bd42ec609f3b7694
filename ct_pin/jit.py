"""The compiler of ct-pin's compiled stages: numba's ``njit``, with one set of options.

Every stage of a control step is written once, as a function compiled with :func:`njit`, in its
domain module (``docs/design.md`` section 5.1, "One step, written once"). ``cache=True`` keeps
the machine code on disk between runs; ``fastmath=False`` keeps IEEE semantics, so the compiled
stages and the numpy test oracles agree to round-off.
"""

from __future__ import annotations

from numba import njit

__all__ = ["njit"]
