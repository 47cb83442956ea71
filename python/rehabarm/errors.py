"""The one error tree of rehabarm.

Every error that rehabarm raises on purpose is a :class:`RehabarmError`. Each subclass also
inherits the builtin exception it resembles, so ``except ValueError`` keeps working for callers
that do not know rehabarm (the pattern of scikit-learn's ``NotFittedError(ValueError,
AttributeError)``). Messages say what was wrong, what was expected and, where it helps, a hint.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "BoundaryError",
    "CommandRefusedError",
    "ConfigError",
    "InputError",
    "RehabarmError",
    "SafetyFaultError",
    "SessionError",
    "StoreError",
    "WorkspaceError",
]


class RehabarmError(Exception):
    """Base class of every error raised by rehabarm."""


class ConfigError(RehabarmError, ValueError):
    """A configuration value or file is invalid.

    Attributes
    ----------
    source : str
        Where the configuration came from (a file path, or ``"<dict>"``).
    field : str
        Dotted path of the offending field (``"rom.left.elbow_flexion_deg"``), or ``""`` for
        a whole-file problem such as a TOML syntax error.
    value : Any
        The value that was given (``None`` when the field was missing).
    expected : str
        What would have been accepted, e.g. ``"1000 <= height_mm <= 2300"``.
    details : tuple of dict
        Every validation error found, in pydantic's form, when there was more than one.
    """

    def __init__(
        self, source: str, field: str, value: Any, expected: str, details: tuple[Any, ...] = ()
    ) -> None:
        self.source = source
        self.details = details
        self.field = field
        self.value = value
        self.expected = expected
        where = f"{source}: {field}" if field else source
        got = "" if value is None else f" = {value!r}"
        super().__init__(f"{where}{got}: {expected}")


class InputError(RehabarmError, ValueError):
    """An argument (an array, a joint vector, a side name) has the wrong shape or value."""


class WorkspaceError(RehabarmError, RuntimeError):
    """A workspace could not be built or read (no reachable section, malformed file)."""


class BoundaryError(RehabarmError, ValueError):
    """A boundary polygon is unusable (too few vertices, zero area, self-intersecting...).

    Attributes
    ----------
    kind : str
        The core's name for the problem (``"SelfIntersecting"``, ``"ZeroArea"``...).
    details : dict
        Its fields (``{"first": 3, "second": 7}`` for intersecting edges 3 and 7).
    """

    def __init__(self, message: str, kind: str = "", details: dict[str, Any] | None = None):
        super().__init__(message)
        self.kind = kind
        self.details = dict(details or {})


class CommandRefusedError(RehabarmError, RuntimeError):
    """The safety supervisor refused a command in its current state (the message says why)."""


class SafetyFaultError(RehabarmError, RuntimeError):
    """The safety supervisor faulted and the run stopped (the message gives time and cause)."""


class StoreError(RehabarmError, RuntimeError):
    """The session database cannot be used (unreachable, read-only, full, or a newer schema).

    Raised before anything is written, so before the robot moves.
    """


class SessionError(RehabarmError, RuntimeError):
    """A session could not run or was aborted (the message says why and in which round)."""
