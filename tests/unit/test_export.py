"""Export reads a session through SessionReader alone: records held in memory, no database."""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rehabarm.errors import InputError
from rehabarm.session.records import EventRecord, RoundRecord, SessionInfo
from rehabarm.store import SessionReader
from rehabarm.store.export import export_session
from storedata import PROTOCOL, event, round_record, sample_table


class MemoryReader:
    """A session held in lists: the members of SessionReader and nothing else."""

    __slots__ = ("_events", "_info", "_rounds", "_samples")

    def __init__(
        self,
        info: SessionInfo,
        rounds: list[RoundRecord],
        events: list[EventRecord],
        samples: list[pa.Table],
    ) -> None:
        self._info, self._rounds, self._events, self._samples = info, rounds, events, samples

    @property
    def url(self) -> str:
        return "memory://test"

    def session(self, session_id: int) -> SessionInfo:
        if session_id != self._info.id:
            raise InputError(f"memory://test: no session with id {session_id}")
        return self._info

    def protocol_text(self, session_id: int) -> str:
        return PROTOCOL

    def rounds(self, session_id: int) -> list[RoundRecord]:
        return list(self._rounds)

    def events(self, session_id: int) -> list[EventRecord]:
        return list(self._events)

    def iter_samples(self, session_id: int) -> Iterator[pa.Table]:
        yield from self._samples


def _reader() -> MemoryReader:
    info = SessionInfo(
        id=4,
        subject="S07",
        protocol="reach",
        status="finished",
        started_at=dt.datetime(2024, 5, 6, 9, 30, tzinfo=dt.UTC),
        finished_at=dt.datetime(2024, 5, 6, 9, 45, tzinfo=dt.UTC),
        software_version="0.0.0",
        seed=7,
        config={"gain": 2.0},
        rounds=2,
    )
    samples = [sample_table(0, 30), sample_table(1, 20, first_tick=30)]
    return MemoryReader(info, [round_record(0), round_record(1)], [event(0), event(1)], samples)


def test_export_needs_only_the_reader_protocol(tmp_path: Path) -> None:
    reader: SessionReader = _reader()
    paths = export_session(reader, 4, tmp_path, "parquet")
    assert [p.name for p in paths] == [
        "session.json", "rounds.parquet", "events.parquet", "samples.parquet"]  # fmt: skip
    meta = json.loads(paths[0].read_text())
    assert (meta["id"], meta["subject"], meta["rounds"], meta["database"]) == (
        4, "S07", 2, "memory://test")  # fmt: skip
    assert meta["protocol_text"] == PROTOCOL
    rounds = pq.read_table(paths[1]).to_pylist()
    assert [(r["round"], r["side"]) for r in rounds] == [
        (0, "left"), (0, "right"), (1, "left"), (1, "right")]  # fmt: skip
    assert [e["cause"] for e in pq.read_table(paths[2]).to_pylist()] == ["Pause", "ForceLimit"]
    assert pq.read_table(paths[3]).equals(pa.concat_tables(_reader()._samples))


def test_export_of_an_unknown_session_is_the_readers_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no session with id 5"):
        export_session(_reader(), 5, tmp_path, "csv")
