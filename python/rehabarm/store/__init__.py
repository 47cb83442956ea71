"""The session database: subjects, setups, sessions, rounds, events and the 1 kHz samples.

One schema on SQLite (a file, the default) and PostgreSQL (a clinic's server), kept by
SQLAlchemy Core and migrated by Alembic at open (:mod:`rehabarm.store.migrations`). The records are
those of :mod:`rehabarm.session.records`. A crash, even SIGKILL, loses at most the samples of the
last ``flush_interval_s`` (50 ms by default) and never a finished round; docs/guide/storage.md says
how, and where the guarantee ends.

Example
-------
>>> from rehabarm.store import open_store
>>> with open_store("sqlite:///rehabarm.db") as store:  # doctest: +SKIP
...     for info in store.sessions():
...         print(info.id, info.subject, info.status, info.rounds)
"""

from rehabarm.store.connect import DEFAULT_URL
from rehabarm.store.core import ABORT_REASON, Store, config_hash
from rehabarm.store.opening import open_store
from rehabarm.store.reader import SessionReader
from rehabarm.store.samples import SampleWriter
from rehabarm.store.subjects import StoredSubject

__all__ = [
    "ABORT_REASON",
    "DEFAULT_URL",
    "SampleWriter",
    "SessionReader",
    "Store",
    "StoredSubject",
    "config_hash",
    "open_store",
]
