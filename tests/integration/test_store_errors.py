"""A database that cannot be used is a StoreError at open, naming the URL, before any write.

Read-only and full file systems are real ones: small tmpfs mounts when the tests run as root
(as CI does), a read-only directory by its mode otherwise (root ignores modes). A database
that fills during a session is made with SQLite's ``PRAGMA max_page_count``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
import sqlalchemy as sa

from pg import free_port
from rehabarm.errors import StoreError
from rehabarm.store import open_store
from storedata import SETUP, SUBJECT, sample_table

ROOT = os.geteuid() == 0


@contextlib.contextmanager
def tmpfs(path: Path, size: str) -> Iterator[Path]:
    path.mkdir()
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if result.returncode != 0:
        pytest.fail(f"running as root but cannot mount a tmpfs: {result.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def remount_read_only(path: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True)


def open_dead_session(url: str) -> int:
    """A session left "running" by a process that ended (this pid, another start time)."""
    with open_store(url) as store:
        session = store.start_session(
            store.ensure_subject("S01", SUBJECT), store.ensure_setup(SETUP), "p", "", {}, "0", None
        )
        with store.engine.begin() as conn:
            conn.execute(sa.text("UPDATE sessions SET process_start = 1 WHERE id = :i"),
                         {"i": session})  # fmt: skip
    return session


def test_unreachable_postgres_names_the_url_without_its_password() -> None:
    url = f"postgresql+psycopg://rehab:s3cret@127.0.0.1:{free_port()}/clinic"
    with pytest.raises(StoreError) as info:
        open_store(url)
    message = str(info.value)
    assert message.startswith(f"postgresql+psycopg://rehab:***@127.0.0.1:{url.split(':')[3]}")
    assert "cannot connect to the server" in message
    assert "s3cret" not in message


def test_missing_directory(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path}/nowhere/sessions.db"
    with pytest.raises(StoreError, match=r"nowhere does not exist: create it"):
        open_store(url)
    assert not (tmp_path / "nowhere").exists()


def test_read_only_directory(tmp_path: Path) -> None:
    if ROOT:
        with tmpfs(tmp_path / "ro", "1m") as where:
            open_store(where / "old.db", min_free_mb=0).close()  # existing, then read-only
            remount_read_only(where)
            for name in ("new.db", "old.db"):
                with pytest.raises(StoreError, match=r"is not writable"):
                    open_store(where / name, min_free_mb=0)
            assert not (where / "new.db").exists()
    else:
        where = tmp_path / "ro"
        where.mkdir()
        open_store(where / "old.db").close()
        where.chmod(0o555)
        try:
            for name in ("new.db", "old.db"):
                with pytest.raises(StoreError, match=r"is not writable"):
                    open_store(where / name)
        finally:
            where.chmod(0o755)


FULL_AT_OPEN = (
    r"opening the database: the disk or the database is full \(database or disk is full\)"
)


def test_full_disk(tmp_path: Path) -> None:
    if not ROOT:  # no mount: the free-space check against more than there is, and a tiny file
        free_mb = shutil.disk_usage(tmp_path).free / 1e6
        with pytest.raises(StoreError, match=r"MB free .* free disk space"):
            open_store(tmp_path / "a.db", min_free_mb=free_mb * 2)

        def tiny(dbapi_connection: sqlite3.Connection, _record: object) -> None:
            dbapi_connection.execute("PRAGMA max_page_count = 3")

        sa.event.listen(sa.Engine, "connect", tiny)
        try:
            with pytest.raises(StoreError, match=FULL_AT_OPEN):
                open_store(tmp_path / "b.db", min_free_mb=0.0)
        finally:
            sa.event.remove(sa.Engine, "connect", tiny)
        return
    with tmpfs(tmp_path / "full", "64k") as where:
        with pytest.raises(StoreError, match=r"only 0\.1 MB free .* free disk space"):
            open_store(where / "a.db")
        assert not (where / "a.db").exists()
        # without the free-space check, SQLite itself fills the disk creating the schema
        with pytest.raises(StoreError, match=FULL_AT_OPEN):
            open_store(where / "b.db", min_free_mb=0.0)


def test_database_that_fills_during_a_session(tmp_path: Path) -> None:
    """SQLITE_FULL at a commit of samples is a StoreError; what was committed stays."""
    store = open_store(tmp_path / "s.db")
    session = store.start_session(
        store.ensure_subject("S01", SUBJECT), store.ensure_setup(SETUP), "p", "", {}, "0", None
    )
    with store.engine.connect() as conn:
        pages = conn.exec_driver_sql("PRAGMA page_count").scalar()

    @sa.event.listens_for(store.engine, "connect")
    def _limit(dbapi_connection: sqlite3.Connection, _record: object) -> None:
        dbapi_connection.execute(f"PRAGMA max_page_count = {pages + 40}")

    store.engine.dispose()  # new connections, each with the limit
    writer = store.sample_writer(session, flush_interval_s=0.0)
    written = 0
    with pytest.raises(StoreError) as info:  # noqa: PT012  (the loop is the point)
        for first in range(0, 100_000, 50):
            writer.append(0, sample_table(0, 50, first))
            written += 50
    assert "writing samples of session 1: the disk or the database is full" in str(info.value)
    assert "free disk space" in str(info.value)
    assert written > 0
    assert store.samples(session).num_rows == written
    with pytest.raises(StoreError, match="full"):  # the buffered rows still cannot be written
        store.close()
    assert writer.closed


def test_newer_schema_is_refused_before_any_write(store_url: str) -> None:
    open_dead_session(store_url)
    engine = sa.create_engine(store_url)
    with engine.begin() as conn:
        conn.execute(sa.text("UPDATE alembic_version SET version_num = '9999_future'"))
    with pytest.raises(StoreError, match=r"schema is revision '9999_future', which rehabarm "
                       r"\S+ does not know \(it knows up to 0001\).*upgrade rehabarm"):  # fmt: skip
        open_store(store_url)
    with engine.connect() as conn:  # not even the dead session was marked aborted
        assert conn.execute(sa.text("SELECT status FROM sessions")).scalar_one() == "running"
        assert conn.execute(sa.text("SELECT count(*) FROM events")).scalar_one() == 0
    engine.dispose()


def test_not_a_rehabarm_database(tmp_path: Path) -> None:
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as conn:
        conn.execute("CREATE TABLE patients (name TEXT)")
    conn.close()
    with pytest.raises(StoreError, match=r"holds tables \(patients\) but no rehabarm schema"):
        open_store(other)
    garbage = tmp_path / "garbage.db"
    garbage.write_bytes(b"not a database" * 100)
    with pytest.raises(StoreError, match=r"the file is not a SQLite database"):
        open_store(garbage)


@pytest.mark.parametrize(
    ("url", "fragment"),
    [
        ("mysql://u@h/db", "unsupported database 'mysql'"),
        ("sqlite://", "a session database must be a file"),
        ("sqlite:///:memory:", "a session database must be a file"),
        ("  ", "empty database URL"),
    ],
)
def test_unusable_urls(url: str, fragment: str) -> None:
    with pytest.raises(StoreError, match=fragment):
        open_store(url)


def test_missing_file_without_create(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="no database at"):
        open_store(tmp_path / "none.db", create=False)
    assert not (tmp_path / "none.db").exists()
