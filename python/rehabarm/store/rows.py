"""Rows to records and back, the checks of what is written, and whether a process still runs.

The helpers of :mod:`rehabarm.store.core`: one place that knows how a record's fields map to
the columns of :mod:`rehabarm.store.schema`.
"""

from __future__ import annotations

import datetime as dt
import math
import operator
import os
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from rehabarm.errors import InputError
from rehabarm.session.records import TASKS, EventRecord, RoundRecord, SessionInfo, SideRound
from rehabarm.store.schema import (
    INDICATOR_COLUMNS,
    MAX_ID,
    MAX_IDS,
    events,
    rounds,
    sample_chunks,
    sessions,
    subjects,
    to_document,
)

SIDE_FLOATS = ("mean_force_human_n", "mean_force_rep_n", "max_force_rep_n", "left_workspace_s")


def utcnow() -> dt.datetime:
    """Now in UTC, naive (both backends store it as is; read back as aware UTC)."""
    return dt.datetime.now(dt.UTC).replace(tzinfo=None)


def aware(value: dt.datetime | None) -> dt.datetime | None:
    return None if value is None else value.replace(tzinfo=dt.UTC)


def as_float(value: float | None) -> float:
    return math.nan if value is None else float(value)


def row_id(value: Any, url: str, what: str, dialect: str) -> int:
    """`value` as the id of a `what` to look up on the backend `dialect`; the InputError of a
    missing one for an id outside 1 to the backend's MAX_IDS (no row has it, and the drivers
    cannot bind the larger ones)."""
    try:
        key = operator.index(value)
    except TypeError:
        raise InputError(f"{what} id {value!r}: expected an integer") from None
    if not 1 <= key <= MAX_IDS.get(dialect, MAX_ID):
        raise InputError(f"{url}: no {what} with id {key}")
    return key


def require_row(conn: sa.Connection, table: sa.Table, value: Any, url: str) -> int:
    """The id `value` of a row of `table` (``subjects``: a subject); InputError if there is
    none."""
    what = table.name[:-1]
    key = row_id(value, url, what, conn.dialect.name)
    if conn.execute(sa.select(table.c.id).where(table.c.id == key)).first() is None:
        raise InputError(f"{url}: no {what} with id {key}")
    return key


def check_dict(value: Any, what: str) -> None:
    if not isinstance(value, dict):
        raise InputError(f"{what}: expected a dict, got {type(value).__name__}")
    to_document(value, what)


def check_round(record: RoundRecord) -> None:
    if not isinstance(record, RoundRecord):
        raise InputError(f"expected a RoundRecord, got {type(record).__name__}")
    if record.task not in TASKS:
        raise InputError(f"round {record.index}: task {record.task!r}: expected one of {TASKS}")
    if record.status not in ("done", "faulted"):
        raise InputError(f"round {record.index}: status {record.status!r}: expected done/faulted")
    if not record.sides or set(record.sides) - {"left", "right"}:
        raise InputError(
            f"round {record.index}: sides {sorted(record.sides)}: expected 'left' and/or 'right'"
        )
    for side, s in record.sides.items():
        for name in ("desired", "measured", "decision"):
            value = getattr(s, name)
            if value is not None:
                check_dict(value, f"round {record.index} {side} {name}")


def side_row(round_id: int, side: str, s: SideRound) -> dict[str, Any]:
    row: dict[str, Any] = {
        "round_id": round_id,
        "side": side,
        "k": s.k,
        "eta_per_m2": s.eta_per_m2,
        "deviation_m": s.deviation_m,
        "desired": s.desired,
        "measured": s.measured,
        "decision": s.decision,
        **{name: getattr(s, name) for name in SIDE_FLOATS},
    }
    for which in ("desired", "measured"):
        values = getattr(s, which) or {}
        for key in INDICATOR_COLUMNS:
            value = values.get(key)
            row[f"{which}_{key}"] = value if isinstance(value, int | float) else None
    return row


def side_record(s: sa.Row[Any]) -> SideRound:
    return SideRound(
        k=as_float(s.k),
        eta_per_m2=as_float(s.eta_per_m2),
        desired=s.desired,
        measured=s.measured,
        deviation_m=None if s.deviation_m is None else float(s.deviation_m),
        decision=s.decision,
        **{name: as_float(getattr(s, name)) for name in SIDE_FLOATS},
    )


def session_query() -> sa.Select[Any]:
    count = (
        sa.select(sa.func.count(rounds.c.id))
        .where(rounds.c.session_id == sessions.c.id)
        .scalar_subquery()
    )
    return (
        sa.select(sessions, subjects.c.pseudonym, count.label("round_count"))
        .join(subjects, subjects.c.id == sessions.c.subject_id)
        .order_by(sessions.c.id)
    )


def session_info(r: sa.Row[Any]) -> SessionInfo:
    return SessionInfo(
        id=r.id,
        subject=r.pseudonym,
        protocol=r.protocol_name,
        status=r.status,
        started_at=aware(r.started_utc),  # type: ignore[arg-type]  # started_utc is NOT NULL
        finished_at=aware(r.finished_utc),
        software_version=r.software_version,
        seed=r.seed,
        config=r.config,
        reason=r.reason,
        rounds=r.round_count,
    )


def process_start(pid: int) -> int | None:
    """The start time of process `pid` in clock ticks since boot (Linux), else None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])


def alive(pid: int, started: int | None) -> bool:
    """Whether the process `pid` that started at `started` still runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, owned by another user
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True  # no /proc: trust kill(0)
    fields = stat.rsplit(")", 1)[1].split()
    if fields[0] == "Z":  # a zombie has ended
        return False
    return started is None or int(fields[19]) == started


def abort_event(conn: sa.Connection, session_id: int, pid: int, host: str) -> EventRecord:
    """The ``session``/``Aborted`` event of a session whose process ended: at the last known
    session time (the end of its last round or its last event), in the round of its newest
    samples."""
    ends = [
        conn.execute(
            sa.select(sa.func.max(rounds.c.started_s + rounds.c.duration_s)).where(
                rounds.c.session_id == session_id
            )
        ).scalar(),
        conn.execute(
            sa.select(sa.func.max(events.c.time_s)).where(events.c.session_id == session_id)
        ).scalar(),
    ]
    last_round = conn.execute(
        sa.select(sample_chunks.c.round)
        .where(sample_chunks.c.session_id == session_id)
        .order_by(sample_chunks.c.seq.desc())
        .limit(1)
    ).scalar()
    return EventRecord(
        time_s=max((e for e in ends if e is not None), default=0.0),
        round=last_round,
        kind="session",
        cause="Aborted",
        values={"pid": pid, "hostname": host, "detected_utc": utcnow().isoformat()},
    )
