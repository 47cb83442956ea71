"""The 1 kHz samples in the database: chunks of Arrow IPC and the crash-safe writer.

A chunk is one Arrow IPC stream (schema and one or more record batches), one row of
``sample_chunks``. While a round runs, :class:`SampleWriter` commits a small chunk
(uncompressed) every ``flush_interval_s`` of wall time; when the round is finished its chunks
are merged into one (Zstandard, several times smaller) in the same transaction as the round's
record, so a crash leaves either the small chunks or the merged one, never neither.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager
from typing import Literal, cast

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.ipc as ipc
import sqlalchemy as sa

from rehabarm.errors import InputError, StoreError
from rehabarm.session.records import SAMPLE_SCHEMA
from rehabarm.store.schema import sample_chunks

__all__ = ["SampleWriter", "compact_round", "decode_chunk", "encode_chunk"]

#: Compression of the live chunks: none. On 50 rows LZ4 saved a quarter of the bytes and
#: doubled the writer's CPU time (bench/bench_store.py); the chunks live only until the round
#: is finished and merged into one chunk compressed with Zstandard (LZ4 without zstd), 6 times
#: smaller than its live chunks.
LIVE_CODEC = None
ROUND_CODEC: Literal["zstd", "lz4"] | None = next(
    (c for c in ("zstd", "lz4") if pa.Codec.is_available(c)), None
)
#: A writer commits at least every this many rows, whatever the interval (bounded memory).
MAX_BUFFER_ROWS = 60_000


def encode_chunk(table: pa.Table, codec: Literal["zstd", "lz4"] | None = LIVE_CODEC) -> bytes:
    """`table` as the bytes of an Arrow IPC stream, buffers compressed with `codec`."""
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, table.schema, options=ipc.IpcWriteOptions(compression=codec)) as w:
        w.write_table(table)
    return sink.getvalue().to_pybytes()


def decode_chunk(data: bytes) -> pa.Table:
    """The table of one chunk."""
    table = ipc.open_stream(pa.py_buffer(data)).read_all()
    if not table.schema.equals(SAMPLE_SCHEMA):
        raise StoreError(
            f"a sample chunk has the schema {table.schema}, not rehabarm's SAMPLE_SCHEMA: the "
            "database was written by another version of rehabarm"
        )
    return table


def check_samples(round_index: int, table: pa.Table) -> None:
    """InputError unless `table` has :data:`SAMPLE_SCHEMA` and belongs to round `round_index`."""
    if not isinstance(table, pa.Table):
        raise InputError(f"samples: expected a pyarrow.Table, got {type(table).__name__}")
    if not table.schema.equals(SAMPLE_SCHEMA):
        names = set(SAMPLE_SCHEMA.names)
        missing = [n for n in SAMPLE_SCHEMA.names if n not in table.schema.names]
        extra = [n for n in table.schema.names if n not in names]
        typed = [
            f"{f.name}: {f.type} (expected {SAMPLE_SCHEMA.field(f.name).type})"
            for f in table.schema
            if f.name in names and f.type != SAMPLE_SCHEMA.field(f.name).type
        ]
        raise InputError(
            "samples: the table does not have records.SAMPLE_SCHEMA: "
            + "; ".join(
                part
                for part in (
                    f"missing {missing}" if missing else "",
                    f"unexpected {extra}" if extra else "",
                    f"wrong types {typed}" if typed else "",
                    "" if missing or extra or typed else "columns out of order or nullability",
                )
                if part
            )
        )
    if table.num_rows and not pc.all(pc.equal(table["round"], round_index)).as_py():  # type: ignore[call-overload]  # pyarrow-stubs leave out the Python int pc.equal takes
        rounds = sorted(set(cast("list[int]", pc.unique(table["round"]).to_pylist())))  # int32
        raise InputError(f"samples: appended for round {round_index} but hold rounds {rounds}")


class SampleWriter:
    """Buffers appended samples and commits them as chunks (see :meth:`Store.sample_writer`).

    A chunk is committed when `flush_interval_s` of wall time has passed since the last commit
    (checked at each :meth:`append`), when the round changes, and at :meth:`flush`,
    :meth:`close` and :meth:`Store.finish_round`. A crash (even SIGKILL) therefore loses the
    rows appended since the last commit: at most `flush_interval_s` plus the time between two
    appends. Thread-safe.

    The writer holds a connection of `engine` of its own; `errors` is the store's context in
    which a database error becomes a StoreError (given what is being done), `on_close` is called
    once the writer is closed.
    """

    def __init__(
        self,
        engine: sa.Engine,
        errors: Callable[[str], AbstractContextManager[None]],
        session_id: int,
        flush_interval_s: float,
        on_close: Callable[[SampleWriter], None],
    ) -> None:
        if not flush_interval_s >= 0.0:
            raise InputError(f"flush_interval_s {flush_interval_s!r}: expected a time >= 0 [s]")
        self.session_id = session_id
        self.flush_interval_s = float(flush_interval_s)
        self._errors = errors
        self._on_close = on_close
        self._lock = threading.Lock()
        self._buffer: list[pa.Table] = []
        self._rows = 0
        self._round: int | None = None
        self._closed = False
        with errors(f"opening the sample writer of session {session_id}"):
            self._conn = engine.connect()
            top = self._conn.execute(
                sa.select(sa.func.max(sample_chunks.c.seq)).where(
                    sample_chunks.c.session_id == session_id
                )
            ).scalar()
            self._conn.commit()
        self._seq = 0 if top is None else top + 1
        self._last_commit = time.monotonic()
        self.chunks_written = 0

    def append(self, round_index: int, table: pa.Table) -> None:
        """Add the rows of `table` (:data:`SAMPLE_SCHEMA`, all of round `round_index`)."""
        check_samples(round_index, table)
        with self._lock:
            self._check_open()
            if table.num_rows == 0:
                return
            if self._round is not None and round_index != self._round:
                self._commit()
            self._buffer.append(table)
            self._rows += table.num_rows
            self._round = round_index
            now = time.monotonic()
            if now - self._last_commit >= self.flush_interval_s or self._rows >= MAX_BUFFER_ROWS:
                self._commit()

    def flush(self) -> None:
        """Commit what is buffered now."""
        with self._lock:
            self._check_open()
            self._commit()

    def close(self) -> None:
        """Flush and release the connection; a closed writer refuses appends."""
        with self._lock:
            if self._closed:
                return
            try:
                self._commit()
            finally:
                self._closed = True
                self._conn.close()
                self._on_close(self)

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> SampleWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise InputError(f"the sample writer of session {self.session_id} is closed")

    def _commit(self) -> None:
        self._last_commit = time.monotonic()
        if not self._buffer:
            return
        table = self._buffer[0] if len(self._buffer) == 1 else pa.concat_tables(self._buffer)
        row = {
            "session_id": self.session_id,
            "round": self._round,
            "seq": self._seq,
            "first_t_s": table["t_s"][0].as_py(),
            "rows": table.num_rows,
            "data": encode_chunk(table),
        }
        with self._errors(f"writing samples of session {self.session_id}"):
            try:
                self._conn.execute(sa.insert(sample_chunks), row)
                self._conn.commit()
            except BaseException:
                self._conn.rollback()
                raise
        self._buffer.clear()
        self._rows = 0
        self._seq += 1
        self.chunks_written += 1


def compact_round(conn: sa.Connection, session_id: int, round_index: int) -> None:
    """Merge the chunks of one round into one, compressed (inside the caller's transaction).

    A round that came as one chunk (a simulated round arrives whole) is compressed too: the
    live chunks are not, to keep the writer cheap.
    """
    c = sample_chunks.c
    found = conn.execute(
        sa.select(c.id, c.seq, c.first_t_s, c.data)
        .where(c.session_id == session_id, c.round == round_index)
        .order_by(c.seq)
    ).all()
    if not found:
        return
    table = pa.concat_tables(decode_chunk(r.data) for r in found)
    conn.execute(sa.delete(sample_chunks).where(c.id.in_([r.id for r in found])))
    conn.execute(
        sa.insert(sample_chunks),
        {
            "session_id": session_id,
            "round": round_index,
            "seq": found[0].seq,
            "first_t_s": found[0].first_t_s,
            "rows": table.num_rows,
            "data": encode_chunk(table.combine_chunks(), ROUND_CODEC),
        },
    )


def read_chunks(rows: Iterable[sa.Row[tuple[bytes]]]) -> pa.Table:
    """The samples of chunk rows (each with a ``data`` field), in the given order."""
    tables = [decode_chunk(r.data) for r in rows]
    return pa.concat_tables(tables) if tables else SAMPLE_SCHEMA.empty_table()
