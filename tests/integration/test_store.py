"""The session database on SQLite and PostgreSQL: round trips, export, crash safety.

Every test that takes ``store_url`` runs twice, on a fresh SQLite file and on a fresh database
of a real PostgreSQL server (tests/pg.py). The truth is what was written: records compare
equal field by field (NaN equal to NaN), tables with ``pyarrow.Table.equals``.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from rehabarm.assess.indicators import INDICATOR_KEYS
from rehabarm.errors import InputError
from rehabarm.session.records import SAMPLE_SCHEMA
from rehabarm.store import ABORT_REASON, open_store
from rehabarm.store.schema import metadata
from storedata import PROTOCOL, SETUP, SUBJECT, event, round_record, same, sample_table

TESTS = Path(__file__).resolve().parents[1]


def new_session(store, seed: int | None = 3) -> int:  # type: ignore[no-untyped-def]
    subject = store.ensure_subject("S07", SUBJECT)
    setup = store.ensure_setup(SETUP)
    config = {"subject": SUBJECT, "setup": SETUP, "protocol": {"rounds": 3}, "gain": float("nan")}
    return store.start_session(subject, setup, "reach-3", PROTOCOL, config, "0.1.0", seed)


def write_session(store) -> tuple[int, list, list, pa.Table]:  # type: ignore[no-untyped-def]
    """A finished session of 3 rounds (one a trace), 2 events, 2.5 s of samples."""
    session = new_session(store)
    records = [round_record(0), round_record(1), round_record(2, task="trace")]
    events = [event(0), event(1, round_index=None)]
    written = []
    with store.sample_writer(session, flush_interval_s=0.0) as writer:
        for r in records:
            for first in range(0, 800 if r.index < 2 else 900, 100):
                table = sample_table(r.index, 100, first)
                writer.append(r.index, table)
                written.append(table)
            store.finish_round(session, r)
        store.add_event(session, events[0])
    store.add_event(session, events[1])
    store.finish_session(session, "finished")
    return session, records, events, pa.concat_tables(written)


def test_round_trip(store_url: str) -> None:
    before = dt.datetime.now(dt.UTC)
    with open_store(store_url) as store:
        session, records, events, samples = write_session(store)
    with open_store(store_url) as store:  # read back by a new connection
        info = store.session(session)
        assert (info.subject, info.protocol, info.status, info.reason) == (
            "S07", "reach-3", "finished", "")  # fmt: skip
        assert (info.software_version, info.seed, info.rounds) == ("0.1.0", 3, 3)
        assert same(info.config["gain"], float("nan"))
        assert info.config["subject"] == SUBJECT
        assert before <= info.started_at <= info.finished_at <= dt.datetime.now(dt.UTC)
        assert store.protocol_text(session) == PROTOCOL
        got = store.rounds(session)
        assert len(got) == 3
        assert all(same(a, b) for a, b in zip(got, records, strict=True))
        assert got[2].sides["left"].deviation_m is not None
        assert got[0].sides["left"].deviation_m is None
        assert store.events(session) == events
        assert store.samples(session).equals(samples)
        assert store.samples(session, round=1).equals(samples.filter(pa.compute.equal(
            samples["round"], 1)))  # fmt: skip
        assert store.samples(session, round=9).equals(SAMPLE_SCHEMA.empty_table())
        assert [s.id for s in store.sessions()] == [session]


def test_records_without_nan_are_equal(store_url: str) -> None:
    from dataclasses import replace

    record = round_record(0)
    sides = {
        s: replace(v, measured={k: v.measured[k] for k in INDICATOR_KEYS}, decision=None)
        for s, v in record.sides.items()
    }
    record = replace(record, sides=sides)
    with open_store(store_url) as store:
        session = new_session(store)
        store.finish_round(session, record)
        assert store.rounds(session) == [record]  # plain dataclass equality


def test_ensure_subject_and_setup_are_idempotent(store_url: str) -> None:
    with open_store(store_url) as store:
        a = store.ensure_subject("S01", SUBJECT)
        assert store.ensure_subject("S01", SUBJECT) == a
        b = store.ensure_subject("S02", SUBJECT)
        assert b != a
        assert store.ensure_subject("S01", {**SUBJECT, "height_mm": 1770.0}) == a  # re-measured
        s = store.ensure_setup(SETUP)
        assert store.ensure_setup(dict(reversed(list(SETUP.items())))) == s  # key order
        assert store.ensure_setup({**SETUP, "table_height_mm": 760.0}) != s
        first = store.start_session(a, s, "p", "", {}, "0.1.0", None)
        second = store.start_session(b, s, "q", "", {}, "0.1.0", 2**63 - 1)
        infos = store.sessions()
        assert [(i.id, i.subject, i.seed) for i in infos] == [
            (first, "S01", None), (second, "S02", 2**63 - 1)]  # fmt: skip
        assert all(i.status == "running" and i.finished_at is None for i in infos)


def test_researchers_sql(store_url: str) -> None:
    """k, eta and the three indicators are plain columns; NaN is NULL."""
    with open_store(store_url) as store:
        session, records, _, _ = write_session(store)
        query = sa.text(
            "SELECT r.round_index, s.side, s.k, s.eta_per_m2, s.measured_peak_speed_m_s,"
            " s.measured_smoothness, s.measured_duration_s, s.desired_duration_s, s.deviation_m"
            " FROM round_sides s JOIN rounds r ON r.id = s.round_id"
            " WHERE r.session_id = :id ORDER BY r.round_index, s.side"
        )
        with store.engine.connect() as conn:
            rows = conn.execute(query, {"id": session}).all()
    assert len(rows) == 6
    for row in rows:
        side = records[row.round_index].sides[row.side]
        assert (row.k, row.eta_per_m2) == (side.k, side.eta_per_m2)
        assert row.measured_peak_speed_m_s == side.measured["peak_speed_m_s"]
        assert row.measured_smoothness == side.measured["smoothness"]
        assert row.measured_duration_s == side.measured["duration_s"]
        assert row.desired_duration_s == 2.5
        assert row.deviation_m == side.deviation_m  # None (NULL) for a reach


def test_migrations_create_the_declared_schema(store_url: str) -> None:
    with open_store(store_url) as store, store.engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), metadata) == []


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_export(store_url: str, tmp_path: Path, fmt: str) -> None:
    with open_store(store_url) as store:
        session, records, events, samples = write_session(store)
        paths = store.export(session, tmp_path / "out", fmt)
        # the CSV columns are read as the Parquet export types them
        rounds_schema = pq.read_schema(store.export(session, tmp_path / "pq", "parquet")[1])
    assert [p.name for p in paths] == [
        "session.json", f"rounds.{fmt}", f"events.{fmt}", f"samples.{fmt}"]  # fmt: skip
    meta = json.loads(paths[0].read_text())
    assert (meta["id"], meta["subject"], meta["status"], meta["rounds"]) == (
        session, "S07", "finished", 3)  # fmt: skip
    assert meta["config"]["gain"] == "NaN"
    assert meta["protocol_text"] == PROTOCOL

    def read(path: Path, like: pa.Schema) -> pa.Table:
        if fmt == "parquet":
            return pq.read_table(path)
        return pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(
            column_types=like, null_values=[""], strings_can_be_null=True))  # fmt: skip

    assert read(paths[3], SAMPLE_SCHEMA).equals(samples)
    rounds = read(paths[1], rounds_schema).to_pylist()
    assert [(r["round"], r["side"]) for r in rounds] == [
        (i, s) for i in range(3) for s in ("left", "right")]  # fmt: skip
    for row in rounds:
        record = records[row["round"]]
        side = record.sides[row["side"]]
        assert (row["phase"], row["task"], row["level"], row["status"], row["pretrain"]) == (
            record.phase, record.task, record.level, record.status, record.pretrain)  # fmt: skip
        assert (row["k"], row["eta_per_m2"], row["deviation_m"]) == (
            side.k, side.eta_per_m2, side.deviation_m)  # fmt: skip
        for key, value in side.measured.items():
            assert same(row[f"measured_{key}"], value) or (
                row[f"measured_{key}"] is None and value != value)  # fmt: skip
        for key in INDICATOR_KEYS:
            assert row[f"desired_{key}"] == side.desired[key]
        assert row["mean_force_human_n"] == side.mean_force_human_n
        assert same(_nonfinite(json.loads(row["decision"])), side.decision)
    got = read(paths[2], pa.schema([("time_s", pa.float64()), ("round", pa.int32()), (
        "kind", pa.string()), ("cause", pa.string()), ("values", pa.string())]))  # fmt: skip
    assert [(e["time_s"], e["round"], e["kind"], e["cause"], json.loads(e["values"]))
            for e in got.to_pylist()] == [
        (e.time_s, e.round, e.kind, e.cause, e.values) for e in events]  # fmt: skip


def _nonfinite(value):  # type: ignore[no-untyped-def]
    from rehabarm.store.schema import from_document

    return from_document(value)


def test_writer_commits_on_interval_and_flush(store_url: str) -> None:
    """What another connection sees: nothing before the interval or a flush, all after."""
    with open_store(store_url) as store, open_store(store_url) as reader:
        session = new_session(store)
        writer = store.sample_writer(session, flush_interval_s=3600.0)
        first = sample_table(0, 50)
        writer.append(0, first)  # the first append after the writer opened: not yet due
        writer.append(0, sample_table(0, 50, 50))
        assert reader.samples(session).num_rows == 0
        writer.flush()
        assert reader.samples(session).num_rows == 100
        writer.append(1, sample_table(1, 30))  # a new round commits the last one's rows first
        writer.close()
        assert reader.samples(session).num_rows == 130
        eager = store.sample_writer(session, flush_interval_s=0.0)
        eager.append(2, sample_table(2, 10))
        assert reader.samples(session, round=2).num_rows == 10
        with pytest.raises(InputError, match="already has an open sample writer"):
            store.sample_writer(session)
        store.finish_session(session, "aborted", "operator stop")
        assert eager.closed
        with pytest.raises(InputError, match="closed"):
            eager.append(2, sample_table(2, 10))
        info = reader.session(session)
        assert (info.status, info.reason) == ("aborted", "operator stop")


def test_bad_input(store_url: str) -> None:
    with open_store(store_url) as store:
        session = new_session(store)
        with pytest.raises(InputError, match="never a name"):
            store.ensure_subject("Jane Doe", SUBJECT)
        with pytest.raises(InputError, match="no subject with id 99"):
            store.start_session(99, 1, "p", "", {}, "0.1.0", None)
        writer = store.sample_writer(session)
        with pytest.raises(InputError, match="missing"):
            writer.append(0, sample_table(0, 5).drop_columns(["t_s"]))
        with pytest.raises(InputError, match=r"hold rounds \[0\]"):
            writer.append(1, sample_table(0, 5))
        with pytest.raises(InputError, match="reserved for a non-finite float"):
            store.add_event(session, event(0).__class__(0.0, 0, "fault", "X", {"v": "NaN"}))
        store.finish_round(session, round_record(0))
        with pytest.raises(InputError, match="already stored"):
            store.finish_round(session, round_record(0))
        with pytest.raises(InputError, match="no session with id 12345"):
            store.rounds(12345)
        store.finish_session(session, "finished")
        with pytest.raises(InputError, match="is finished, not running"):
            store.finish_round(session, round_record(1))
        with pytest.raises(InputError, match="expected 'finished' or 'aborted'"):
            store.finish_session(session, "done")  # type: ignore[arg-type]


# -- recovery after a crash --------------------------------------------------------------

STARTER = """
import sys
from rehabarm.store import open_store
store = open_store(sys.argv[1])
s = store.start_session(store.ensure_subject("S09", {}), store.ensure_setup({}), "p", "", {},
                        "0.1.0", None)
records = __import__("rehabarm.session.records").session.records
store.add_event(s, records.EventRecord(4.5, 0, "fault", "X"))
print(s, __import__("os").getpid())
"""


def test_open_aborts_sessions_of_ended_processes(store_url: str) -> None:
    ended = subprocess.run(
        [sys.executable, "-c", STARTER, store_url], capture_output=True, text=True, check=True
    )
    dead, pid = (int(v) for v in ended.stdout.split())
    with open_store(store_url) as store:
        reused = new_session(store)
        with store.engine.begin() as conn:  # as if our pid had been another process's before
            conn.execute(sa.text("UPDATE sessions SET process_start = 1 WHERE id = :i"),
                         {"i": reused})  # fmt: skip
        alive = new_session(store)  # this process runs: left running
    with open_store(store_url) as store:
        status = {i.id: (i.status, i.reason) for i in store.sessions()}
        assert status[dead] == ("aborted", ABORT_REASON)
        assert status[reused] == ("aborted", ABORT_REASON)
        assert status[alive] == ("running", "")
        last = store.events(dead)[-1]
        assert (last.kind, last.cause, last.time_s, last.values["pid"]) == (
            "session", "Aborted", 4.5, pid)  # the time: the last event's  # fmt: skip
        assert store.recover() == []  # done once


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_sigkill_loses_at_most_100_ms(store_url: str, tmp_path: Path, seed: int) -> None:
    """SIGKILL at a seeded random moment: finished rounds intact, <= 100 ms of samples lost."""
    log = tmp_path / "writer.log"
    proc = subprocess.Popen([sys.executable, str(TESTS / "crash_writer.py"), store_url, str(log)])
    try:
        deadline = time.monotonic() + 60
        while not (log.exists() and log.read_text().startswith("session")):
            assert proc.poll() is None, "the writer ended before it started its session"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(random.Random(seed).uniform(0.3, 3.0))
        killed_at = time.time()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    lines = [line.split() for line in log.read_text().splitlines()]
    session = int(lines[0][1])
    batches = [(int(r), int(t), int(n), float(w)) for kind, r, t, n, w in
               (x for x in lines if x[0] == "batch")]  # fmt: skip
    finished = [int(x[1]) for x in lines if x[0] == "round"]
    with open_store(store_url) as store:
        info = store.session(session)
        assert (info.status, info.reason) == ("aborted", ABORT_REASON)
        assert store.events(session)[-1].cause == "Aborted"
        stored = store.rounds(session)
        # every round the writer saw finished is there; at most one more (killed before logging)
        assert [r.index for r in stored][: len(finished)] == finished
        assert len(stored) - len(finished) in (0, 1)
        assert all(same(r, round_record(r.index)) for r in stored)
        for r in stored:
            assert store.samples(session, round=r.index).equals(pa.concat_tables(
                sample_table(r.index, 50, t) for t in range(0, 1000, 50)))  # fmt: skip
        samples = store.samples(session)
    # what is stored is exactly the first batches appended, in order (batch k: round k // 20)
    n_batches, rest = divmod(samples.num_rows, 50)
    assert rest == 0
    assert n_batches <= len(batches) + 1  # one more if killed between append and its log line
    expected = [sample_table(k // 20, 50, k % 20 * 50) for k in range(n_batches)]
    assert samples.equals(pa.concat_tables(expected) if expected else SAMPLE_SCHEMA.empty_table())
    due = [i for i, b in enumerate(batches) if b[3] <= killed_at - 0.100]
    assert due, "killed too early to tell"
    assert n_batches >= due[-1] + 1, (
        f"lost samples appended {killed_at - batches[due[-1]][3]:.3f} s before the kill"
    )
