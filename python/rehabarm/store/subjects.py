"""The subjects of the store as the dashboard edits them: add, list, read, update.

The statements behind :meth:`Store.add_subject`, :meth:`Store.subjects`, :meth:`Store.subject`
and :meth:`Store.update_subject`; a subject is a pseudonym (never a name) and a config document.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa

from rehabarm.errors import InputError
from rehabarm.store import rows
from rehabarm.store.schema import subjects

__all__ = ["StoredSubject", "add", "get", "listing", "update"]


@dataclass(frozen=True)
class StoredSubject:
    """A subject as stored."""

    id: int
    pseudonym: str
    config: dict[str, Any]
    created_at: dt.datetime  #: UTC
    updated_at: dt.datetime  #: UTC


def _record(row: Any) -> StoredSubject:
    created, updated = rows.aware(row.created_utc), rows.aware(row.updated_utc)
    assert created is not None
    assert updated is not None
    return StoredSubject(int(row.id), row.pseudonym, dict(row.config), created, updated)


def _taken(conn: sa.Connection, url: str, pseudonym: str, other_than: int | None = None) -> None:
    query = sa.select(subjects.c.id).where(subjects.c.pseudonym == pseudonym)
    if other_than is not None:
        query = query.where(subjects.c.id != other_than)
    found = conn.execute(query).scalar()
    if found is not None:
        raise InputError(f"{url}: pseudonym {pseudonym!r} is taken (subject {found})")


def listing(conn: sa.Connection) -> list[StoredSubject]:
    return [_record(r) for r in conn.execute(sa.select(subjects).order_by(subjects.c.id))]


def get(conn: sa.Connection, url: str, subject_id: int) -> StoredSubject:
    key = rows.row_id(subject_id, url, "subject", conn.dialect.name)
    row = conn.execute(sa.select(subjects).where(subjects.c.id == key)).first()
    if row is None:
        raise InputError(f"{url}: no subject with id {key}")
    return _record(row)


def add(conn: sa.Connection, url: str, pseudonym: str, config: dict[str, Any]) -> int:
    _taken(conn, url, pseudonym)
    now = rows.utcnow()
    return int(
        conn.execute(
            sa.insert(subjects).returning(subjects.c.id),
            {"pseudonym": pseudonym, "config": config, "created_utc": now, "updated_utc": now},
        ).scalar_one()
    )


def update(
    conn: sa.Connection, url: str, subject_id: int, pseudonym: str, config: dict[str, Any]
) -> None:
    get(conn, url, subject_id)
    _taken(conn, url, pseudonym, other_than=subject_id)
    conn.execute(
        sa.update(subjects)
        .where(subjects.c.id == subject_id)
        .values(
            pseudonym=pseudonym,
            config=config,
            updated_utc=rows.utcnow(),
        )
    )
