"""One exception hierarchy for ct-pin.

Every error a user can cause derives from :class:`CtPinError`; the CLI turns these into a
one-line message and exit status 2. Input errors also subclass :class:`ValueError` so that
library users can catch them the usual way.
"""

from __future__ import annotations


class CtPinError(Exception):
    """Base class of every error ct-pin raises on purpose."""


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
