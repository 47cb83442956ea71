"""The session store: :class:`Store`, made by :func:`rehabarm.store.opening.open_store`."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import pyarrow as pa
import sqlalchemy as sa

from rehabarm.errors import InputError, StoreError
from rehabarm.session.records import EventRecord, RoundRecord, SessionInfo, SideRound
from rehabarm.store import connect, rows
from rehabarm.store import subjects as subjects_sql
from rehabarm.store.samples import SampleWriter, compact_round, read_chunks
from rehabarm.store.schema import (
    events,
    round_sides,
    rounds,
    sample_chunks,
    sessions,
    setups,
    subjects,
    to_document,
)
from rehabarm.store.subjects import StoredSubject

__all__ = ["ABORT_REASON", "Store", "config_hash"]

#: The reason given to a session whose process died while it ran.
ABORT_REASON = "process ended without finishing the session"
_PSEUDONYM = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def _check_pseudonym(pseudonym: Any) -> None:
    if not isinstance(pseudonym, str) or not _PSEUDONYM.fullmatch(pseudonym):
        raise InputError(
            f"pseudonym {pseudonym!r}: expected a code of 1-64 letters, digits, '_', '.', "
            "'-' (no spaces: a pseudonym, never a name)"
        )


def config_hash(config: dict[str, Any]) -> str:
    """SHA-256 of `config` as canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(to_document(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class Store:
    """A session database (made by :func:`open_store`); also a context manager."""

    def __init__(self, engine: sa.Engine, shown: str, password: str | None = None) -> None:
        self.engine = engine
        self.url = shown  #: the URL as shown to people (password masked)
        self._password = password
        self._writers: dict[int, SampleWriter] = {}

    # -- writing -------------------------------------------------------------------------

    def ensure_subject(self, pseudonym: str, config: dict[str, Any]) -> int:
        """The id of the subject `pseudonym` (created if new; its config updated if changed).

        The pseudonym is a code such as ``S07``: letters, digits, ``_.-``, no spaces, so that
        no name is stored. Each session keeps the config it ran with.
        """
        _check_pseudonym(pseudonym)
        rows.check_dict(config, "subject config")
        doc = to_document(config, "subject config")
        now = rows.utcnow()
        with self._errors(f"storing subject {pseudonym}"), self._write() as conn:
            row = conn.execute(
                sa.select(subjects.c.id, subjects.c.config).where(subjects.c.pseudonym == pseudonym)
            ).first()
            if row is None:
                new_id: int = conn.execute(
                    sa.insert(subjects).returning(subjects.c.id),
                    {"pseudonym": pseudonym, "config": doc, "created_utc": now, "updated_utc": now},
                ).scalar_one()
                return new_id
            if to_document(row.config) != doc:
                conn.execute(
                    sa.update(subjects)
                    .where(subjects.c.id == row.id)
                    .values(config=doc, updated_utc=now)
                )
            return int(row.id)

    def add_subject(self, pseudonym: str, config: dict[str, Any]) -> int:
        """Store a new subject; its id. InputError if the pseudonym is taken or not a code."""
        _check_pseudonym(pseudonym)
        rows.check_dict(config, "subject config")
        with self._errors(f"storing subject {pseudonym}"), self._write() as conn:
            return subjects_sql.add(conn, self.url, pseudonym, config)

    def update_subject(self, subject_id: int, pseudonym: str, config: dict[str, Any]) -> None:
        """Replace a subject's pseudonym and config (sessions keep the config they ran with).

        InputError if there is no such subject or the pseudonym is another subject's.
        """
        _check_pseudonym(pseudonym)
        rows.check_dict(config, "subject config")
        with self._errors(f"updating subject {subject_id}"), self._write() as conn:
            subjects_sql.update(conn, self.url, subject_id, pseudonym, config)

    def ensure_setup(self, config: dict[str, Any]) -> int:
        """The id of the setup with this config (same config hash, same row)."""
        rows.check_dict(config, "setup config")
        digest = config_hash(config)
        with self._errors("storing the setup"), self._write() as conn:
            found = conn.execute(
                sa.select(setups.c.id).where(setups.c.config_hash == digest)
            ).scalar()
            if found is not None:
                return int(found)
            new_id: int = conn.execute(
                sa.insert(setups).returning(setups.c.id),
                {"config_hash": digest, "config": config, "created_utc": rows.utcnow()},
            ).scalar_one()
            return new_id

    def start_session(
        self,
        subject_id: int,
        setup_id: int,
        protocol_name: str,
        protocol_text: str,
        config: dict[str, Any],
        software_version: str,
        seed: int | None,
    ) -> int:
        """Record a new session as "running" (with this process's pid and host); its id."""
        if not protocol_name or not isinstance(protocol_name, str):
            raise InputError(f"protocol_name {protocol_name!r}: expected a non-empty name")
        if not isinstance(protocol_text, str):
            raise InputError("protocol_text: expected the protocol file's text")
        rows.check_dict(config, "session config")
        if seed is not None and not (isinstance(seed, int) and -(2**63) <= seed < 2**63):
            raise InputError(f"seed {seed!r}: expected None or an integer of 64 bits")
        pid = os.getpid()
        with self._errors("starting a session"), self._write() as conn:
            for table, value in ((subjects, subject_id), (setups, setup_id)):
                rows.require_row(conn, table, value, self.url)
            new_id: int = conn.execute(
                sa.insert(sessions).returning(sessions.c.id),
                {
                    "subject_id": subject_id,
                    "setup_id": setup_id,
                    "protocol_name": protocol_name,
                    "protocol_text": protocol_text,
                    "config": config,
                    "config_hash": config_hash(config),
                    "software_version": software_version,
                    "seed": seed,
                    "status": "running",
                    "reason": "",
                    "started_utc": rows.utcnow(),
                    "pid": pid,
                    "hostname": socket.gethostname(),
                    "process_start": rows.process_start(pid),
                },
            ).scalar_one()
            return new_id

    def sample_writer(self, session_id: int, flush_interval_s: float = 0.05) -> SampleWriter:
        """The writer of a running session's samples (one open writer per session)."""
        self._running(session_id)
        if session_id in self._writers:
            raise InputError(f"session {session_id} already has an open sample writer")
        writer = SampleWriter(self.engine, self._errors, session_id, flush_interval_s, self._forget)
        self._writers[session_id] = writer
        return writer

    def finish_round(self, session_id: int, record: RoundRecord) -> None:
        """Store a finished round (and commit the round's samples first); commits at once."""
        rows.check_round(record)
        self._running(session_id)
        if session_id in self._writers:
            self._writers[session_id].flush()
        what = f"storing round {record.index} of session {session_id}"
        with self._errors(what), self._write() as conn:
            exists = conn.execute(
                sa.select(rounds.c.id).where(
                    rounds.c.session_id == session_id, rounds.c.round_index == record.index
                )
            ).first()
            if exists is not None:
                raise InputError(
                    f"{self.url}: round {record.index} of session {session_id} is already stored"
                )
            round_id = conn.execute(
                sa.insert(rounds).returning(rounds.c.id),
                {
                    "session_id": session_id,
                    "round_index": record.index,
                    "phase": record.phase,
                    "task": record.task,
                    "level": record.level,
                    "started_s": record.started_s,
                    "duration_s": record.duration_s,
                    "status": record.status,
                    "pretrain": record.pretrain,
                },
            ).scalar_one()
            conn.execute(
                sa.insert(round_sides),
                [rows.side_row(round_id, side, s) for side, s in record.sides.items()],
            )
            compact_round(conn, session_id, record.index)

    def add_event(self, session_id: int, event: EventRecord) -> None:
        """Store an event of a running session; commits at once."""
        if event.kind not in ("fault", "operator", "session"):
            raise InputError(f"event kind {event.kind!r}: expected fault, operator or session")
        rows.check_dict(event.values, "event values")
        self._running(session_id)
        with self._errors(f"storing an event of session {session_id}"), self._write() as conn:
            self._insert_event(conn, session_id, event)

    def finish_session(
        self, session_id: int, status: Literal["finished", "aborted"], reason: str = ""
    ) -> None:
        """Close a running session as "finished" or "aborted" (with `reason`)."""
        if status not in ("finished", "aborted"):
            raise InputError(f"status {status!r}: expected 'finished' or 'aborted'")
        self._running(session_id)
        if session_id in self._writers:
            self._writers[session_id].close()
        with self._errors(f"finishing session {session_id}"), self._write() as conn:
            conn.execute(
                sa.update(sessions)
                .where(sessions.c.id == session_id)
                .values(status=status, reason=reason, finished_utc=rows.utcnow())
            )

    def recover(self) -> list[int]:
        """Abort the sessions left "running" by a process of this host that has ended.

        Each gets the reason :data:`ABORT_REASON` and a ``session``/``Aborted`` event; its
        stored rounds and samples stay. Returns their ids.
        """
        host = socket.gethostname()
        found = []
        with self._errors("recovering sessions of ended processes"), self._write() as conn:
            stale = conn.execute(
                sa.select(sessions.c.id, sessions.c.pid, sessions.c.process_start).where(
                    sessions.c.status == "running", sessions.c.hostname == host
                )
            ).all()
            for row in stale:
                if rows.alive(row.pid, row.process_start):
                    continue
                event = rows.abort_event(conn, row.id, row.pid, host)
                self._insert_event(conn, row.id, event)
                conn.execute(
                    sa.update(sessions)
                    .where(sessions.c.id == row.id)
                    .values(status="aborted", reason=ABORT_REASON)
                )
                found.append(row.id)
        return found

    # -- reading -------------------------------------------------------------------------

    def subjects(self) -> list[StoredSubject]:
        """Every stored subject, by id."""
        with self._errors("listing subjects"), self.engine.connect() as conn:
            return subjects_sql.listing(conn)

    def subject(self, subject_id: int) -> StoredSubject:
        """One subject; InputError if there is none with this id."""
        with self._errors(f"reading subject {subject_id}"), self.engine.connect() as conn:
            return subjects_sql.get(conn, self.url, subject_id)

    def sessions(self) -> list[SessionInfo]:
        """Every stored session, oldest first."""
        with self._errors("listing sessions"), self.engine.connect() as conn:
            return [rows.session_info(r) for r in conn.execute(rows.session_query())]

    def session(self, session_id: int) -> SessionInfo:
        """One session; InputError if there is none with this id."""
        key = rows.row_id(session_id, self.url, "session", self.engine.dialect.name)
        with self._errors(f"reading session {key}"), self.engine.connect() as conn:
            row = conn.execute(rows.session_query().where(sessions.c.id == key)).first()
        if row is None:
            raise InputError(f"{self.url}: no session with id {key}")
        return rows.session_info(row)

    def protocol_text(self, session_id: int) -> str:
        """The full text of the protocol a session ran."""
        self.session(session_id)
        with self._errors(f"reading session {session_id}"), self.engine.connect() as conn:
            text: str = conn.execute(
                sa.select(sessions.c.protocol_text).where(sessions.c.id == session_id)
            ).scalar_one()
            return text

    def rounds(self, session_id: int) -> list[RoundRecord]:
        """The stored rounds of a session, by index."""
        self.session(session_id)
        with self._errors(f"reading rounds of session {session_id}"), self.engine.connect() as c:
            found = c.execute(
                sa.select(rounds)
                .where(rounds.c.session_id == session_id)
                .order_by(rounds.c.round_index)
            ).all()
            sides = c.execute(
                sa.select(round_sides)
                .join(rounds, rounds.c.id == round_sides.c.round_id)
                .where(rounds.c.session_id == session_id)
                .order_by(round_sides.c.round_id, round_sides.c.side)
            ).all()
        by_round: dict[int, dict[str, SideRound]] = {}
        for s in sides:
            by_round.setdefault(s.round_id, {})[s.side] = rows.side_record(s)
        return [
            RoundRecord(
                index=r.round_index,
                phase=r.phase,
                task=r.task,
                level=r.level,
                started_s=rows.as_float(r.started_s),
                duration_s=rows.as_float(r.duration_s),
                status=r.status,
                sides=by_round.get(r.id, {}),
                pretrain=bool(r.pretrain),
            )
            for r in found
        ]

    def events(self, session_id: int) -> list[EventRecord]:
        """The events of a session, in the order they were stored."""
        self.session(session_id)
        with self._errors(f"reading events of session {session_id}"), self.engine.connect() as c:
            found = c.execute(
                sa.select(events).where(events.c.session_id == session_id).order_by(events.c.id)
            ).all()
        return [
            EventRecord(
                time_s=rows.as_float(e.time_s),
                round=e.round,
                kind=e.kind,
                cause=e.cause,
                values=e.event_values,
            )
            for e in found
        ]

    def samples(self, session_id: int, round: int | None = None) -> pa.Table:
        """The stored samples of a session (or of one round), in the order they were written."""
        self.session(session_id)
        with self._errors(f"reading samples of session {session_id}"), self.engine.connect() as c:
            return read_chunks(c.execute(self._chunk_query(session_id, round)))

    def iter_samples(self, session_id: int) -> Iterator[pa.Table]:
        """The samples of a session chunk by chunk (for sessions too large for memory)."""
        from rehabarm.store.samples import decode_chunk

        self.session(session_id)
        with self._errors(f"reading samples of session {session_id}"), self.engine.connect() as c:
            result = c.execution_options(yield_per=16).execute(self._chunk_query(session_id))
            for row in result:
                yield decode_chunk(row.data)

    def export(
        self, session_id: int, out_dir: str | os.PathLike[str], format: str = "parquet"
    ) -> list[Path]:
        """Write a session's files to `out_dir` (docs/guide/storage.md); their paths."""
        from rehabarm.store.export import export_session

        return export_session(self, session_id, Path(out_dir), format)

    def close(self) -> None:
        """Flush and close the open sample writers, release the connections.

        A writer whose rows cannot be committed raises its StoreError after all are closed.
        """
        failed: StoreError | None = None
        for writer in list(self._writers.values()):
            try:
                writer.close()
            except StoreError as exc:
                failed = failed or exc
        self.engine.dispose()
        if failed is not None:
            raise failed

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Store({self.url!r})"

    # -- helpers -------------------------------------------------------------------------

    @contextlib.contextmanager
    def _write(self) -> Iterator[sa.Connection]:
        """A write transaction. On SQLite it begins IMMEDIATE: one that reads before it writes
        then waits for another connection's write (busy_timeout) instead of failing at once
        with "database is locked" (a deferred one cannot upgrade past a newer commit)."""
        with self.engine.connect() as conn:
            if conn.dialect.name == "sqlite":
                conn.execution_options(sqlite_begin="BEGIN IMMEDIATE")
            with conn.begin():
                yield conn

    @contextlib.contextmanager
    def _errors(self, doing: str) -> Iterator[None]:
        with connect.database_errors(self.url, doing, self._password):
            yield

    def _forget(self, writer: SampleWriter) -> None:
        if self._writers.get(writer.session_id) is writer:
            del self._writers[writer.session_id]

    def _running(self, session_id: int) -> None:
        info = self.session(session_id)
        if info.status != "running":
            raise InputError(f"{self.url}: session {session_id} is {info.status}, not running")

    def _chunk_query(self, session_id: int, round: int | None = None) -> sa.Select[Any]:
        query = sa.select(sample_chunks.c.data).where(sample_chunks.c.session_id == session_id)
        if round is not None:
            query = query.where(sample_chunks.c.round == round)
        return query.order_by(sample_chunks.c.seq)

    @staticmethod
    def _insert_event(conn: sa.Connection, session_id: int, event: EventRecord) -> None:
        conn.execute(
            sa.insert(events),
            {
                "session_id": session_id,
                "time_s": event.time_s,
                "round": event.round,
                "kind": event.kind,
                "cause": event.cause,
                "event_values": dict(event.values),
                "recorded_utc": rows.utcnow(),
            },
        )
