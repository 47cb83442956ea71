"""What a running session records, in one place: its events (faults, the operator's commands,
the session's own), its rounds and their samples, each kept in the result, stored at once when
there is a store (a crash loses at most the samples the writer had not flushed) and told to the
listener (:mod:`rehabarm.session.events`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pyarrow as pa

from rehabarm import __version__
from rehabarm.model.bench import Setup
from rehabarm.model.subject import Subject
from rehabarm.session.driver import Columns, Faults, Timings
from rehabarm.session.events import (
    EventRecorded,
    Listener,
    RoundFinished,
    SamplesArrived,
    SessionEnded,
)
from rehabarm.session.options import SessionResult
from rehabarm.session.records import EventRecord, RoundRecord
from rehabarm.session.recovery import Operator
from rehabarm.session.rounds import samples_table

__all__ = ["Journal", "open_session"]


class Journal:
    """The record of one session as it runs.

    Parameters
    ----------
    store : rehabarm.store.Store or None
        Where it is stored (None: kept in the result only).
    session_id : int or None
        The store's session (:meth:`rehabarm.store.Store.start_session`).
    listener : callable(event) or None
    operator : Operator
        Whose commands are recorded, each at the time it took effect.
    clock : callable() -> float
        The session's time: the loop's clock at the latest sample [s].
    timings : Timings
        Counts the time spent storing (``store_s``).
    keep_samples : bool
        Keep the samples in the result too.
    """

    def __init__(
        self,
        store: Any,
        session_id: int | None,
        listener: Listener | None,
        operator: Operator,
        clock: Callable[[], float],
        timings: Timings,
        keep_samples: bool = False,
    ) -> None:
        self.store = store if session_id is not None else None
        self.result = SessionResult(rounds=[], events=[], status="finished", session_id=session_id)
        self._tell = listener or (lambda event: None)
        self._operator = operator
        self._clock = clock
        self._timings = timings
        self._keep = keep_samples
        self._kept: list[pa.Table] = []
        self._writer = self.store.sample_writer(session_id) if self.store is not None else None
        self._samples_round: int | None = None  #: the stored round whose samples came last

    @property
    def session_id(self) -> int | None:
        return self.result.session_id

    # -- events ---------------------------------------------------------------------------------
    def event(self, event: EventRecord) -> None:
        """Record `event`."""
        self.result.events.append(event)
        self._tell(EventRecorded(event))
        if self.store is not None:
            self.store.add_event(self.session_id, event)

    def session_event(self, cause: str, values: dict[str, Any], round_index: int | None) -> None:
        """A session event (kind ``session``) now, about round `round_index`."""
        self.event(EventRecord(self._clock(), round_index, "session", cause, values))

    def round_event(self, cause: str, values: dict[str, Any]) -> None:
        """A session event about the round being measured (the next to be stored)."""
        self.session_event(cause, values, len(self.result.rounds))

    def faults(self, faults: Faults, round_index: int) -> None:
        """Each fault as an event of round `round_index`, at the time it took effect."""
        for f in faults:
            values = {key: v for key, v in f.items() if key not in ("time_s", "cause")}
            self.event(EventRecord(f["time_s"], round_index, "fault", f["cause"], values))

    def operator_events(self) -> None:
        """The operator's commands since the last call (each at the time it took effect, or
        now), in the round whose samples came last."""
        for event in self._operator.take_events(self._clock(), self._samples_round):
            self.event(event)

    # -- samples and rounds ---------------------------------------------------------------------
    def sink(self, round_index: int) -> Callable[[Columns], None]:
        """Where round `round_index`'s samples go as they arrive: the store's writer, the
        result (when kept), the listener; the operator's commands meanwhile are recorded."""
        first: list[float] = []

        def sink(part: Columns) -> None:
            if not first:
                first.append(float(part["t_s"][0]))
                self._samples_round = round_index
            table = samples_table(part, round_index, first[0])
            if self._writer is not None:
                with self._timings.timed("store_s"):
                    self._writer.append(round_index, table)
            if self._keep:
                self._kept.append(table)
            self._tell(SamplesArrived(round_index, part))
            self.operator_events()

        return sink

    def between_rounds(self, part: Columns) -> None:
        """Samples while the robot holds between rounds: told, never stored."""
        if len(part["t_s"]):
            self._tell(SamplesArrived(None, part))

    def round(self, record: RoundRecord, done: int, of: int) -> None:
        """A round is over: kept, stored at once with its samples, told (`done` planned rounds
        of `of` finished)."""
        self.result.rounds.append(record)
        if self.store is not None:
            with self._timings.timed("store_s"):
                assert self._writer is not None
                self._writer.flush()
                self.store.finish_round(self.session_id, record)
        self._tell(RoundFinished(record, done, of))

    def close(self) -> None:
        """The session is over (the result's status and reason say how): the operator's last
        commands recorded, the samples flushed, the session closed in the store, the end told.
        Each step runs whatever the one before did."""
        result = self.result
        try:
            self.operator_events()
            if self._writer is not None:
                self._writer.close()
        finally:
            if self.store is not None:
                self.store.finish_session(self.session_id, result.status, result.reason)
            self._tell(SessionEnded(self.session_id, result.status, result.reason))
        result.samples = pa.concat_tables(self._kept) if self._kept else None


def open_session(
    store: Any,
    name: str,
    subject: Subject,
    subject_id: int | None,
    setup: Setup,
    protocol: str,
    protocol_text: str,
    config: dict[str, Any],
    seed: int,
) -> int | None:
    """The session started in `store` (None without one) for the subject (its row `subject_id`,
    or one ensured under `name`), on the bench `setup`, with its resolved `config`."""
    if store is None:
        return None
    if subject_id is None:
        subject_id = store.ensure_subject(name, subject.model_dump(mode="json"))
    setup_id = store.ensure_setup(setup.model_dump(mode="json"))
    return int(store.start_session(
        subject_id, setup_id, protocol, protocol_text, config, __version__, seed
    ))  # fmt: skip
