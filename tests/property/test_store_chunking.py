"""Any split of a session's samples into appends, flushes and rounds reads back equal.

The appends go through the real writer (its flush interval either 0, a commit per append, or
an hour, commits only at flush, at a change of round and at close); rounds are finished (their
chunks merged) as a session does; on SQLite and on PostgreSQL.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rehabarm.session.records import SAMPLE_SCHEMA
from rehabarm.store import Store, open_store
from storedata import SETUP, SUBJECT, round_record, sample_table

pieces = st.lists(
    st.tuples(st.integers(0, 60), st.booleans(), st.booleans()),  # rows, next round?, flush?
    max_size=25,
)


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def store(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Store]:
    if request.param == "sqlite":
        url = f"sqlite:///{Path(tmp_path_factory.mktemp('chunks')) / 's.db'}"
    else:
        url = request.getfixturevalue("pg_server").create_database("chunks")
    with open_store(url) as opened:
        yield opened


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],  # one store, a session each
)
@given(pieces=pieces, eager=st.booleans(), finish=st.booleans())
def test_any_split_reads_back_equal(
    store: Store, pieces: list[tuple[int, bool, bool]], eager: bool, finish: bool
) -> None:
    subject = store.ensure_subject("P1", SUBJECT)
    session = store.start_session(subject, store.ensure_setup(SETUP), "p", "", {}, "0", None)
    writer = store.sample_writer(session, flush_interval_s=0.0 if eager else 3600.0)
    round_index, tick, written = 0, 0, []
    for rows, next_round, flush in pieces:
        if next_round:
            if finish:
                store.finish_round(session, round_record(round_index))
            round_index, tick = round_index + 1, 0
        table = sample_table(round_index, rows, tick)
        writer.append(round_index, table)
        written.append(table)
        tick += rows
        if flush:
            writer.flush()
    if finish:
        store.finish_round(session, round_record(round_index))
    writer.close()
    expected = pa.concat_tables(written) if written else SAMPLE_SCHEMA.empty_table()
    assert store.samples(session).equals(expected)
    for r in range(round_index + 1):
        assert store.samples(session, round=r).equals(
            expected.filter(pc.equal(expected["round"], r))
        )
    store.finish_session(session, "finished")
