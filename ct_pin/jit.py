"""The compiler of ct-pin's compiled stages: numba's ``njit``, with one set of options.

Every stage of a control step is written once, as a function compiled with :func:`njit`, in its
domain module (``docs/design.md`` section 5.1, "One step, written once"). ``cache=True`` keeps
the machine code on disk between runs; ``fastmath=False`` keeps IEEE semantics, so the compiled
stages and the numpy test oracles agree to round-off.

The first run after an install or an edit compiles what its scenario uses (the step functions
it calls and their callees); :class:`CompileWatch` tells the user so and measures the time it
takes, which a run reports apart from its real-time factor.

**Two tiers** (``docs/performance.md``, "Cold start"). LLVM's optimisation is most of a compile:
at numba's default level 3 the tuned preset's step takes about 36 s to compile, at level 1
about 19 s, and runs about 1.6x slower. So a process that finds no complete level-3 cache for
the current sources (a fresh install, or an edited source) compiles at level 1 into a cache of
its own (the *quick* tier) and, when it exits having compiled, starts one detached low-priority
process (``python -m ct_pin.sim.warm``) that compiles every kernel at level 3 into the *full*
tier's cache and marks it complete; later processes use that. Both caches live under
``CT_PIN_CACHE_DIR`` (default ``$XDG_CACHE_HOME/ct-pin`` or ``~/.cache/ct-pin``), outside the
checkout, so they survive a reinstall; numba re-validates every entry against its source file.
``CT_PIN_JIT=full`` or ``quick`` forces a tier; a ``NUMBA_OPT`` or ``NUMBA_CACHE_DIR`` the user
set is respected as it is (no tiers). This has to run before numba is first imported.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar

#: Optimisation level of the quick tier (numba's ``NUMBA_OPT``; the full tier keeps numba's 3).
QUICK_OPT = 1
PACKAGE = Path(__file__).resolve().parent


def cache_root() -> Path | None:
    """ct-pin's cache folder (``CT_PIN_CACHE_DIR``; None when set empty: no caches)."""
    root = os.environ.get("CT_PIN_CACHE_DIR")
    if root is None:
        root = str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ct-pin")
    return Path(root) if root else None


def source_stamp(package: Path | None = None) -> str:
    """What a complete full-tier cache was built from: a hash of the sources and versions.

    Every ct-pin source file's path, size and modification time, and the Python and numba
    versions. ``package``: the source folder (default ct-pin's own).
    """
    import importlib.metadata

    h = hashlib.sha256(f"{sys.version}|{importlib.metadata.version('numba')}".encode())
    root = PACKAGE if package is None else package
    for f in sorted(root.rglob("*.py")):
        st = f.stat()
        h.update(f"{f.relative_to(root)}|{st.st_size}|{st.st_mtime_ns}".encode())
    return h.hexdigest()[:24]


def tier_folder(root: Path, tier: str, stamp: str) -> Path:
    """Numba's cache folder of ``tier`` for the sources ``stamp`` (:func:`source_stamp`).

    One folder per state of the sources: numba re-checks a cached function against its own
    file only, so a kernel that inlines a stage from another file (``step_pinv`` calls
    ``drone_step``) would otherwise be reused stale after an edit to that file.
    """
    return root / "numba" / f"{tier}-{stamp}"


def _select_tier() -> str:
    """``full``, ``quick`` or ``user`` (the user's own numba settings), and set numba's env."""
    if "NUMBA_OPT" in os.environ or "NUMBA_CACHE_DIR" in os.environ:
        return "user"
    root = cache_root()
    if root is None:
        return "user"
    forced = os.environ.get("CT_PIN_JIT", "")
    try:
        stamp = source_stamp()
    except OSError:
        return "user"
    if forced in ("full", "quick"):
        tier = forced
    else:
        tier = "full" if (tier_folder(root, "full", stamp) / "READY").is_file() else "quick"
    os.environ["NUMBA_CACHE_DIR"] = str(tier_folder(root, tier, stamp))
    if tier == "quick":
        os.environ["NUMBA_OPT"] = str(QUICK_OPT)
    if "numba" in sys.modules:  # imported before us: make it read the settings again
        import numba.core.config

        numba.core.config.reload_config()
    return tier


#: The tier of this process: ``full`` (numba's level 3, the complete cache), ``quick`` (level
#: :data:`QUICK_OPT` while the full cache is being built) or ``user`` (numba as configured).
TIER = _select_tier()

from numba import njit  # noqa: E402 - after the tier's settings
from numba.core import event  # noqa: E402
from numba.extending import register_jitable  # noqa: E402

# ``register_jitable``: a helper that njit callers compile inline and Python callers run as
# plain Python (no compile). For arithmetic that a constructor runs once in Python and a
# compiled kernel runs at a rate: written once, and a cold first run compiles nothing for it.

__all__ = [
    "QUICK_OPT",
    "TIER",
    "CompileHelper",
    "CompileWatch",
    "cache_root",
    "count_compile_time",
    "njit",
    "register_jitable",
    "source_stamp",
    "start_warm_up",
    "tier_folder",
]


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
            _compiled_quick()


_LISTENER = _Listener()
event.register("numba:compile", _LISTENER)


def count_compile_time(seconds: float) -> None:
    """Count ``seconds`` spent waiting for another process's compile as this thread's compiling.

    For :mod:`ct_pin.sim.precompile`: the run waits for its compile helper, and the wait is
    part of the first run's compile time (``summary.json: compile_time_s``), not of its flight.
    """
    for watch in list(getattr(_LISTENER.local, "watches", ())):
        watch._started()
        watch.seconds += seconds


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


# ------------------------------------------------------------------------ compile helpers
class CompileHelper:
    """A running compile helper, ``python -m MODULE FILE``, and its input file.

    Args:
        module: the helper's module (:mod:`ct_pin.sim.precompile`).
        payload: what it is given, pickled into FILE (there: kernel names and argument types).
    """

    #: The helpers this process started that still run (:meth:`running`).
    _live: ClassVar[list[CompileHelper]] = []

    def __init__(self, module: str, payload: Any) -> None:
        fd, name = tempfile.mkstemp(prefix="ct-pin-precompile-", suffix=".pickle")
        self.path = Path(name)
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(payload, fh)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, str(self.path)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        CompileHelper._live.append(self)

    @classmethod
    def running(cls) -> int:
        """How many helpers this process started are still compiling."""
        cls._live[:] = [h for h in cls._live if h.proc.poll() is None]
        return len(cls._live)

    def wait(self, timeout: float = 900.0) -> bool:
        """Wait for the child (at most ``timeout`` s, then stop it); True if it compiled all."""
        try:
            return self.proc.wait(timeout) == 0
        except subprocess.TimeoutExpired:  # a stuck helper must not hang the run
            return False
        finally:
            self.close()

    def close(self) -> None:
        """Stop the child if it still runs (an interrupted run) and remove the input file."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.path.unlink(missing_ok=True)


# ------------------------------------------------------------------------ the full tier
_WARM_UP_REGISTERED = False


def _compiled_quick() -> None:
    """After a quick-tier compile: build the full tier when this process exits (once)."""
    global _WARM_UP_REGISTERED
    if TIER != "quick" or _WARM_UP_REGISTERED or os.environ.get("CT_PIN_JIT") == "quick":
        return
    _WARM_UP_REGISTERED = True
    import atexit

    atexit.register(start_warm_up)


def start_warm_up() -> subprocess.Popen[bytes] | None:
    """Start the detached full-tier build (``python -m ct_pin.sim.warm``) unless one runs.

    Low priority, its output in ``<cache>/numba/warm-up.log``; returns the process (None when
    another build holds the lock or there is no cache folder).
    """
    root = cache_root()
    if root is None:
        return None
    folder = root / "numba"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock = folder / "warm-up.lock"
        if lock.exists() and time.time() - lock.stat().st_mtime < 900:
            return None  # another build started less than 15 min ago
        lock.write_text(str(os.getpid()))
        log = open(folder / "warm-up.log", "wb")  # the child keeps it open
    except OSError:
        return None
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_OPT", "NUMBA_CACHE_DIR")}
    env["CT_PIN_JIT"] = "full"
    return subprocess.Popen(
        [sys.executable, "-m", "ct_pin.sim.warm"],
        env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        start_new_session=True, preexec_fn=lambda: os.nice(10),
    )  # fmt: skip
