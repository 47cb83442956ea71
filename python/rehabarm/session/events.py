"""What a running session tells its listener, as typed events: the session starts, a round
starts, samples arrive, a round finishes, an event is recorded, the session ends.

A listener (``SessionRunner(listener=...)``) is called on the session's thread; the dashboard's
server subscribes to them (:mod:`rehabarm.apps.server.sessions`), the demo shows its progress
with them. A listener must not block: the robot's loop waits for nobody, but the session's
thread drains its telemetry between calls.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rehabarm.session.plan import PlannedRound
from rehabarm.session.records import EventRecord, RoundRecord

__all__ = [
    "Countdown",
    "EventRecorded",
    "Listener",
    "RoundFinished",
    "RoundStarted",
    "SamplesArrived",
    "SessionEnded",
    "SessionEvent",
    "SessionStarted",
]


@dataclass(frozen=True)
class SessionStarted:
    """The session is stored (when a store was given) and its rounds planned."""

    session_id: int | None
    rounds: Sequence[PlannedRound]


@dataclass(frozen=True)
class RoundStarted:
    """Planned round `round` (of `of`, in `phase`) starts."""

    round: int
    of: int
    phase: str


@dataclass(frozen=True)
class Countdown:
    """Planned round `round` starts in `seconds` (the subject's display counts down)."""

    round: int
    seconds: float


@dataclass(frozen=True)
class SamplesArrived:
    """A part of a round's telemetry (columns of SAMPLE_SCHEMA without round), or of a wait
    between rounds (`round` None)."""

    round: int | None
    columns: Mapping[str, Any]


@dataclass(frozen=True)
class RoundFinished:
    """A round (an attempt of a planned round) is over and stored; `done` planned rounds of
    `of` are finished."""

    record: RoundRecord
    done: int
    of: int


@dataclass(frozen=True)
class EventRecorded:
    """A fault, an operator's command or a session event, recorded."""

    event: EventRecord


@dataclass(frozen=True)
class SessionEnded:
    """The session finished or was aborted (with its reason)."""

    session_id: int | None
    status: str
    reason: str


SessionEvent = (
    SessionStarted
    | RoundStarted
    | Countdown
    | SamplesArrived
    | RoundFinished
    | EventRecorded
    | SessionEnded
)
#: What a session tells as it runs.
Listener = Callable[[SessionEvent], None]
