"""The store's subjects as the dashboard edits them: add, list, read, update.

Each test runs on a fresh SQLite file and a fresh PostgreSQL database (tests/pg.py); the truth
is what was written.
"""

from __future__ import annotations

import math

import pytest

from rehabarm.errors import InputError
from rehabarm.store import open_store

CONFIG = {"height_mm": 1765.0, "affected_side": "left", "fm_ue": 40.0, "gain": math.nan}


def test_add_list_get_update_round_trip(store_url: str) -> None:
    with open_store(store_url) as store:
        a = store.add_subject("S01", CONFIG)
        b = store.add_subject("S02", {"height_mm": 1600.0})
        assert [(s.id, s.pseudonym) for s in store.subjects()] == [(a, "S01"), (b, "S02")]
        got = store.subject(a)
        assert got.config["height_mm"] == 1765.0
        assert got.config["fm_ue"] == 40.0
        assert math.isnan(got.config["gain"])  # NaN survives the JSON document
        assert got.created_at == got.updated_at
        assert got.created_at.tzinfo is not None
        store.update_subject(a, "S01b", {"height_mm": 1770.0})
        after = store.subject(a)
        assert (after.pseudonym, after.config) == ("S01b", {"height_mm": 1770.0})
        assert after.updated_at >= got.updated_at
        assert after.created_at == got.created_at
        assert store.subject(b).config == {"height_mm": 1600.0}  # the other untouched
    with open_store(store_url) as store:  # and kept
        assert store.subject(a).pseudonym == "S01b"
        assert store.ensure_subject("S01b", {"height_mm": 1770.0}) == a  # the same row


def test_unknown_ids_and_taken_pseudonyms_are_refused(store_url: str) -> None:
    with open_store(store_url) as store:
        a = store.add_subject("S01", CONFIG)
        store.add_subject("S02", CONFIG)
        with pytest.raises(InputError, match="no subject with id 99"):
            store.subject(99)
        with pytest.raises(InputError, match="no subject with id 99"):
            store.update_subject(99, "S09", CONFIG)
        with pytest.raises(InputError, match="pseudonym 'S01' is taken"):
            store.add_subject("S01", CONFIG)
        with pytest.raises(InputError, match="pseudonym 'S02' is taken"):
            store.update_subject(a, "S02", CONFIG)
        store.update_subject(a, "S01", {"height_mm": 1700.0})  # its own pseudonym is fine
        with pytest.raises(InputError, match="never a name"):
            store.add_subject("Jane Doe", CONFIG)
        with pytest.raises(InputError, match="never a name"):
            store.update_subject(a, "Jane Doe", CONFIG)
        with pytest.raises(InputError, match="expected a dict"):
            store.add_subject("S03", [1, 2])  # type: ignore[arg-type]
        assert [s.pseudonym for s in store.subjects()] == ["S01", "S02"]
        assert store.subject(a).config == {"height_mm": 1700.0}


def test_subject_edits_beside_a_running_session_in_another_store(store_url: str) -> None:
    """Two stores on one database (the dashboard's and its session thread's) write at once:
    every write waits its turn, none fails with "database is locked"."""
    import threading

    from storedata import PROTOCOL, SETUP, SUBJECT, round_record, sample_table

    with open_store(store_url) as server, open_store(store_url, recover=False) as session:
        subject = session.ensure_subject("S07", SUBJECT)
        session_id = session.start_session(
            subject, session.ensure_setup(SETUP), "reach-3", PROTOCOL, {}, "0.1.0", 1
        )
        failures: list[BaseException] = []

        def edit() -> None:
            try:
                for i in range(40):
                    new = server.add_subject(f"E{i}", {"height_mm": 1700.0 + i})
                    server.update_subject(new, f"E{i}x", {"height_mm": 1600.0})
            except BaseException as exc:  # reported below
                failures.append(exc)

        thread = threading.Thread(target=edit)
        thread.start()
        with session.sample_writer(session_id) as writer:
            for r in range(20):
                writer.append(r, sample_table(r, 50))
                session.finish_round(session_id, round_record(r))
        thread.join()
        session.finish_session(session_id, "finished")
        assert failures == []
        assert server.session(session_id).rounds == 20
        assert len(server.subjects()) == 41
