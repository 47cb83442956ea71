"""The tables of the session database (SQLAlchemy Core), shared by SQLite and PostgreSQL.

The migrations in :mod:`rehabarm.store.migrations` create exactly these tables; a test compares the
two. Floats that are NaN are stored as NULL on both backends (SQLite has no NaN), and the
dict-valued fields are JSON in which non-finite floats are the strings ``"NaN"``,
``"Infinity"`` and ``"-Infinity"`` (strict JSON, which PostgreSQL's ``jsonb`` requires).
"""

from __future__ import annotations

import math
from typing import Any

import sqlalchemy as sa
from sqlalchemy.dialects.postgresql import JSONB
from sqlalchemy.types import TypeDecorator

from rehabarm.errors import InputError

__all__ = [
    "MAX_ID",
    "MAX_IDS",
    "NONFINITE",
    "Document",
    "Real",
    "from_document",
    "metadata",
    "to_document",
]

#: The largest id a row can have on each backend: the id columns are INTEGER, of 64 bits on
#: SQLite and 32 on PostgreSQL; ids start at 1.
MAX_IDS = {"sqlite": 2**63 - 1, "postgresql": 2**31 - 1}
#: The largest id on any backend (the dashboard's bound of an id).
MAX_ID = max(MAX_IDS.values())
#: How non-finite floats are written inside JSON documents.
NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def to_document(value: Any, where: str = "value") -> Any:
    """`value` with non-finite floats as strings; InputError for what JSON cannot keep."""
    if isinstance(value, bool) or value is None or isinstance(value, int):
        return value
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, str):
        if value in NONFINITE:
            raise InputError(f"{where}: the string {value!r} is reserved for a non-finite float")
        return value
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise InputError(f"{where}: key {k!r}: expected a string key (JSON has no other)")
            out[k] = to_document(v, f"{where}.{k}")
        return out
    if isinstance(value, list | tuple):
        return [to_document(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return to_document(value.item(), where)
    raise InputError(f"{where}: {type(value).__name__} {value!r} cannot be stored as JSON")


def from_document(value: Any) -> Any:
    """The inverse of :func:`to_document`."""
    if isinstance(value, str):
        return NONFINITE.get(value, value)
    if isinstance(value, dict):
        return {k: from_document(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_document(v) for v in value]
    return value


class Document(TypeDecorator[Any]):
    """A JSON document (``jsonb`` on PostgreSQL) holding a dict that may contain NaN."""

    impl = sa.JSON().with_variant(JSONB(), "postgresql")
    cache_ok = True

    def process_bind_param(self, value: Any, dialect: sa.Dialect) -> Any:
        return None if value is None else to_document(value)

    def process_result_value(self, value: Any, dialect: sa.Dialect) -> Any:
        return None if value is None else from_document(value)


class Real(TypeDecorator[float]):
    """A double-precision float stored as NULL when NaN (the same on both backends)."""

    impl = sa.Double()
    cache_ok = True

    def process_bind_param(self, value: Any, dialect: sa.Dialect) -> Any:
        if value is None:
            return None
        value = float(value)
        return None if math.isnan(value) else value


metadata = sa.MetaData()

subjects = sa.Table(
    "subjects",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("pseudonym", sa.String(64), nullable=False, unique=True),
    sa.Column("config", Document, nullable=False),
    sa.Column("created_utc", sa.DateTime, nullable=False),
    sa.Column("updated_utc", sa.DateTime, nullable=False),
)

setups = sa.Table(
    "setups",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("config_hash", sa.String(64), nullable=False, unique=True),
    sa.Column("config", Document, nullable=False),
    sa.Column("created_utc", sa.DateTime, nullable=False),
)

sessions = sa.Table(
    "sessions",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("subject_id", sa.Integer, sa.ForeignKey("subjects.id"), nullable=False, index=True),
    sa.Column("setup_id", sa.Integer, sa.ForeignKey("setups.id"), nullable=False),
    sa.Column("protocol_name", sa.String(200), nullable=False),
    sa.Column("protocol_text", sa.Text, nullable=False),
    sa.Column("config", Document, nullable=False),
    sa.Column("config_hash", sa.String(64), nullable=False),
    sa.Column("software_version", sa.String(64), nullable=False),
    sa.Column("seed", sa.BigInteger),
    sa.Column("status", sa.String(16), nullable=False),
    sa.Column("reason", sa.Text, nullable=False),
    sa.Column("started_utc", sa.DateTime, nullable=False),
    sa.Column("finished_utc", sa.DateTime),
    sa.Column("pid", sa.Integer, nullable=False),
    sa.Column("hostname", sa.String(255), nullable=False),
    sa.Column("process_start", sa.BigInteger),  # /proc start time: a reused pid is not alive
    sa.CheckConstraint("status IN ('running', 'finished', 'aborted')", name="ck_sessions_status"),
)

rounds = sa.Table(
    "rounds",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("session_id", sa.Integer, sa.ForeignKey("sessions.id"), nullable=False),
    sa.Column("round_index", sa.Integer, nullable=False),
    sa.Column("phase", sa.String(200), nullable=False),
    sa.Column("task", sa.String(32), nullable=False),
    sa.Column("level", sa.Integer),
    sa.Column("started_s", Real),
    sa.Column("duration_s", Real),
    sa.Column("status", sa.String(16), nullable=False),
    sa.Column("pretrain", sa.Boolean, nullable=False),
    sa.UniqueConstraint("session_id", "round_index", name="uq_rounds_session_round"),
    sa.CheckConstraint("status IN ('done', 'faulted')", name="ck_rounds_status"),
)

INDICATOR_COLUMNS = ("peak_speed_m_s", "smoothness", "duration_s")

round_sides = sa.Table(
    "round_sides",
    metadata,
    sa.Column("round_id", sa.Integer, sa.ForeignKey("rounds.id"), primary_key=True),
    sa.Column("side", sa.String(8), primary_key=True),
    sa.Column("k", Real),
    sa.Column("eta_per_m2", Real),
    *(sa.Column(f"desired_{name}", Real) for name in INDICATOR_COLUMNS),
    *(sa.Column(f"measured_{name}", Real) for name in INDICATOR_COLUMNS),
    sa.Column("mean_force_human_n", Real),
    sa.Column("mean_force_rep_n", Real),
    sa.Column("max_force_rep_n", Real),
    sa.Column("deviation_m", Real),
    sa.Column("left_workspace_s", Real),
    sa.Column("desired", Document),  # the whole dicts; the columns above copy three keys
    sa.Column("measured", Document),
    sa.Column("decision", Document),
    sa.CheckConstraint("side IN ('left', 'right')", name="ck_round_sides_side"),
)

events = sa.Table(
    "events",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("session_id", sa.Integer, sa.ForeignKey("sessions.id"), nullable=False, index=True),
    sa.Column("time_s", Real),
    sa.Column("round", sa.Integer),
    sa.Column("kind", sa.String(16), nullable=False),
    sa.Column("cause", sa.String(200), nullable=False),
    sa.Column("event_values", Document, nullable=False),  # "values" is an SQL keyword
    sa.Column("recorded_utc", sa.DateTime, nullable=False),
    sa.CheckConstraint("kind IN ('fault', 'operator', 'session')", name="ck_events_kind"),
)

sample_chunks = sa.Table(
    "sample_chunks",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("session_id", sa.Integer, sa.ForeignKey("sessions.id"), nullable=False),
    sa.Column("round", sa.Integer, nullable=False),
    sa.Column("seq", sa.Integer, nullable=False),
    sa.Column("first_t_s", Real),
    sa.Column("rows", sa.Integer, nullable=False),
    sa.Column("data", sa.LargeBinary, nullable=False),  # an Arrow IPC stream
    sa.UniqueConstraint("session_id", "seq", name="uq_sample_chunks_session_seq"),
    sa.Index("ix_sample_chunks_session_round", "session_id", "round", "seq"),
)
