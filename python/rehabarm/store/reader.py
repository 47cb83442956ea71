"""What reading a stored session takes: :class:`SessionReader`.

:class:`rehabarm.store.Store` is one; :func:`rehabarm.store.export.export_session` takes any
object with these members, so an export needs no database, only a session's records.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Protocol

import pyarrow as pa

from rehabarm.session.records import EventRecord, RoundRecord, SessionInfo

__all__ = ["SessionReader"]


class SessionReader(Protocol):
    """The read side of a session store, as :mod:`rehabarm.store.export` uses it."""

    @property
    def url(self) -> str:
        """Where the sessions are stored, as shown to people (a password masked)."""
        ...

    def session(self, session_id: int) -> SessionInfo:
        """One session's metadata; InputError if there is none with this id."""
        ...

    def protocol_text(self, session_id: int) -> str:
        """The full text of the protocol the session ran."""
        ...

    def rounds(self, session_id: int) -> list[RoundRecord]:
        """The session's rounds, by index."""
        ...

    def events(self, session_id: int) -> list[EventRecord]:
        """The session's events, in the order they were stored."""
        ...

    def iter_samples(self, session_id: int) -> Iterator[pa.Table]:
        """The session's samples (:data:`rehabarm.session.records.SAMPLE_SCHEMA`) in chunks."""
        ...
