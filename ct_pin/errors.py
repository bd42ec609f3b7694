"""One exception hierarchy for ct-pin.

Every error a user can cause derives from :class:`CtPinError`; the CLI turns these into a
one-line message and the error's :attr:`~CtPinError.exit_status` (2, bad input, unless the
class says otherwise). Input errors also subclass :class:`ValueError` so that library users can
catch them the usual way.

Also here: the command line's exit statuses (``docs/reliability.md``), :class:`Terminated`,
the exception SIGTERM raises in the command line (like ``KeyboardInterrupt`` for Ctrl-C), and
the record of a stop signal the command line's handlers raised (:func:`note_stop`).
"""

from __future__ import annotations

EXIT_COMPLETED = 0
"""Exit status: the run completed (``compare``, ``sweep``: every run was carried out)."""
EXIT_FAILED = 1
"""Exit status: the run diverged, or failed after writing what it could of its results."""
EXIT_BAD_INPUT = 2
"""Exit status: bad input (a file, a field, an option, an output path); nothing was run."""
EXIT_INTERRUPTED = 130
"""Exit status: interrupted by Ctrl-C (SIGINT); the results so far are written."""
EXIT_TERMINATED = 143
"""Exit status: terminated by SIGTERM (a batch scheduler, ``timeout``); results written."""

EXIT_STATUS_TEXT = f"""\
exit status:
  {EXIT_COMPLETED}    completed (compare, sweep: every run was carried out, whatever its verdict)
  {EXIT_FAILED}    the run diverged, or failed after writing what it could of its results
  {EXIT_BAD_INPUT}    bad input (a file, a field, an option or an output path); nothing was run
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); the results so far are written
  {EXIT_TERMINATED}  terminated (SIGTERM); the results so far are written

run directories are built aside (a hidden .NAME.part-* beside them) and moved into place when
complete; one that could not be completed holds a file INCOMPLETE saying why. A non-empty --out
is refused unless --force is given (docs/reliability.md)."""


def run_exit_status(exit_status: str) -> int:
    """The command line's exit status for a run's ``summary.json: exit_status``."""
    if exit_status == "completed":
        return EXIT_COMPLETED
    if exit_status == "interrupted":
        return EXIT_INTERRUPTED
    if exit_status == "terminated":
        return EXIT_TERMINATED
    return EXIT_FAILED  # diverged: ..., error: ...


class CtPinError(Exception):
    """Base class of every error ct-pin raises on purpose.

    Attributes:
        exit_status: the command line's exit status for this error (:data:`EXIT_BAD_INPUT`
            unless a subclass says otherwise).
    """

    exit_status: int = EXIT_BAD_INPUT


class ConfigError(CtPinError, ValueError):
    """A scenario, sweep or rule-table file is invalid.

    Args:
        message: what is wrong and what would be valid.
        path: the file, when known.
        field: dotted name of the offending field, when known (``controller.gains.kp``).
    """

    def __init__(self, message: str, path: str | None = None, field: str | None = None) -> None:
        self.path = path
        self.field = field
        self.detail = message
        where = ""
        if path is not None:
            where += f"{path}: "
        if field is not None:
            where += f"{field}: "
        super().__init__(where + message)


class UrdfError(CtPinError, ValueError):
    """A URDF cannot be loaded or breaks the ct-pin convention (``docs/urdf.md``).

    Args:
        message: what is wrong and what was expected.
        path: the URDF file, when known.
        element: the offending element (``link 'drone_2'``), when known.
    """

    def __init__(self, message: str, path: str | None = None, element: str | None = None) -> None:
        self.path = path
        self.element = element
        self.detail = message
        where = ""
        if path is not None:
            where += f"{path}: "
        if element is not None:
            where += f"{element}: "
        super().__init__(where + message)


class AllocationError(CtPinError):
    """An allocator cannot be built (unknown solver, bad weights, rank-deficient grasp)."""


class SimulationError(CtPinError):
    """A simulation could not be started or continued for a reason the user can fix."""


class RunFailedError(SimulationError):
    """A run failed after it started: an exception in the loop, or results it could not write.

    Whatever could be written is in the run directory (marked incomplete when a file is
    missing); the command line exits with :data:`EXIT_FAILED`.

    Args:
        message: what failed, in one line.
        summary: the run's summary (``summary.json``), when there is one.
        out_dir: the run directory, when one was written.
    """

    exit_status = EXIT_FAILED

    def __init__(
        self, message: str, summary: dict[str, object] | None = None, out_dir: object = None
    ) -> None:
        super().__init__(message)
        self.summary = summary
        self.out_dir = out_dir


class OutputError(CtPinError):
    """An output file or directory cannot be written.

    A path under a file, a read-only or full disk, a directory in use by another ct-pin
    process, a non-empty ``--out`` without ``--force``.

    Args:
        message: what is wrong, naming the path.
        path: the file or directory, when known.
    """

    def __init__(self, message: str, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised by the command line's handler: stops a run like Ctrl-C does.

    Not a :class:`CtPinError`: like ``KeyboardInterrupt`` it is a request to stop, and code that
    catches ``KeyboardInterrupt`` to save its results handles it the same way.
    """


# ---------------------------------------------------------------------------- stop signals
_STOP: list[type[KeyboardInterrupt]] = []


def note_stop(kind: type[KeyboardInterrupt]) -> None:
    """Record that a stop signal's exception is being raised (the command line's handlers).

    The exception can be lost: raised inside a ctypes callback (llvmlite's object-code hook
    while numba compiles), it is printed and swallowed, and the library fails later for want
    of what the callback would have stored. :func:`stop_noted` lets a run still stop, as
    interrupted or terminated, and not report that failure as its own.
    """
    if kind not in _STOP:
        _STOP.append(kind)


def stop_noted() -> type[KeyboardInterrupt] | None:
    """The first stop signal's exception class noted since :func:`clear_stop`, or None."""
    return _STOP[0] if _STOP else None


def clear_stop() -> None:
    """Forget the stop signals noted (the command line, at the start of a command)."""
    _STOP.clear()
