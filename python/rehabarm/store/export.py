"""Export of a session to files a researcher opens anywhere: JSON, Parquet or CSV.

``session.json`` holds the session's metadata, its resolved config and the protocol text;
``rounds.*`` has one row per round and side, ``events.*`` one per event, ``samples.*`` the
1 kHz samples (:data:`rehabarm.session.records.SAMPLE_SCHEMA`). Dict-valued fields that are not
flattened (a side's ``decision``, an event's ``values``) are JSON text in which non-finite
floats are the strings "NaN", "Infinity", "-Infinity".
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from rehabarm.assess.indicators import INDICATOR_KEYS
from rehabarm.errors import InputError
from rehabarm.session.records import SAMPLE_SCHEMA, EventRecord, RoundRecord
from rehabarm.store.reader import SessionReader
from rehabarm.store.schema import to_document

__all__ = ["FORMATS", "events_table", "export_session", "rounds_table"]

FORMATS = ("parquet", "csv")

_ROUND_FIELDS = [
    ("round", pa.int32()),
    ("phase", pa.string()),
    ("task", pa.string()),
    ("level", pa.int32()),
    ("started_s", pa.float64()),
    ("duration_s", pa.float64()),
    ("status", pa.string()),
    ("pretrain", pa.bool_()),
    ("side", pa.string()),
    ("k", pa.float64()),
    ("eta_per_m2", pa.float64()),
]
_SIDE_TAIL = [
    ("mean_force_human_n", pa.float64()),
    ("mean_force_rep_n", pa.float64()),
    ("max_force_rep_n", pa.float64()),
    ("deviation_m", pa.float64()),
    ("left_workspace_s", pa.float64()),
    ("decision", pa.string()),
]


def _json(value: Any) -> str | None:
    return None if value is None else json.dumps(to_document(value), sort_keys=True)


def _scalar(value: Any) -> Any:
    """A value for a flat column: numbers and strings as they are, the rest as JSON."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return _json(value)


def rounds_table(records: list[RoundRecord]) -> pa.Table:
    """One row per round and side; the indicators as ``desired_*`` and ``measured_*``.

    The three indicators of Eq 12-14 always have columns (null where a round has none); the
    other keys of ``desired`` and ``measured`` (SPARC, speed peaks...) get one column each.
    """
    extra: dict[str, list[str]] = {"desired": [], "measured": []}
    for r in records:
        for s in r.sides.values():
            for which in extra:
                for key in getattr(s, which) or {}:
                    if key not in INDICATOR_KEYS and key not in extra[which]:
                        extra[which].append(key)
    keys = {w: [*INDICATOR_KEYS, *extra[w]] for w in extra}
    rows: list[dict[str, Any]] = []
    for r in records:
        for side, s in sorted(r.sides.items()):
            row: dict[str, Any] = {
                "round": r.index,
                "phase": r.phase,
                "task": r.task,
                "level": r.level,
                "started_s": r.started_s,
                "duration_s": r.duration_s,
                "status": r.status,
                "pretrain": r.pretrain,
                "side": side,
                "k": s.k,
                "eta_per_m2": s.eta_per_m2,
            }
            for which, names in keys.items():
                values = getattr(s, which) or {}
                row.update({f"{which}_{k}": _scalar(values.get(k)) for k in names})
            row.update({name: getattr(s, name) for name, _ in _SIDE_TAIL[:-1]})
            row["decision"] = _json(s.decision)
            rows.append(row)
    fields = [pa.field(n, t) for n, t in _ROUND_FIELDS]
    for which, names in keys.items():
        for k in names:
            column = [row[f"{which}_{k}"] for row in rows]
            known = k in INDICATOR_KEYS or not any(v is not None for v in column)
            kind = pa.float64() if known else pa.array(column).type
            fields.append(pa.field(f"{which}_{k}", kind))
    fields += [pa.field(n, t) for n, t in _SIDE_TAIL]
    schema = pa.schema(fields)
    return pa.Table.from_pylist(rows, schema=schema) if rows else schema.empty_table()


def events_table(records: list[EventRecord]) -> pa.Table:
    """One row per event; its values as JSON text."""
    columns: list[tuple[str, pa.DataType]] = [  # typed: mypy joins these types to object
        ("time_s", pa.float64()),
        ("round", pa.int32()),
        ("kind", pa.string()),
        ("cause", pa.string()),
        ("values", pa.string()),
    ]
    schema = pa.schema(columns)
    rows = [
        {
            "time_s": e.time_s,
            "round": e.round,
            "kind": e.kind,
            "cause": e.cause,
            "values": _json(e.values),
        }
        for e in records
    ]
    return pa.Table.from_pylist(rows, schema=schema)


def _write(table: pa.Table, path: Path, fmt: str) -> None:
    if fmt == "parquet":
        pq.write_table(table, path)
    else:
        pacsv.write_csv(table, path)


def export_session(reader: SessionReader, session_id: int, out_dir: Path, fmt: str) -> list[Path]:
    """Write session.json, rounds, events and samples of a session to `out_dir`.

    `reader` is anything with the read methods of :class:`~rehabarm.store.reader.SessionReader`
    (a :class:`~rehabarm.store.Store`, or records held in memory).
    """
    if fmt not in FORMATS:
        raise InputError(f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
    info = reader.session(session_id)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {
        "id": info.id,
        "subject": info.subject,
        "protocol": info.protocol,
        "status": info.status,
        "reason": info.reason,
        "started_at": info.started_at.isoformat(),
        "finished_at": None if info.finished_at is None else info.finished_at.isoformat(),
        "software_version": info.software_version,
        "seed": info.seed,
        "rounds": info.rounds,
        "config": to_document(info.config),
        "protocol_text": reader.protocol_text(session_id),
        "database": reader.url,
    }
    paths = [out_dir / "session.json"]
    paths[0].write_text(json.dumps(meta, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    for name, table in (
        ("rounds", rounds_table(reader.rounds(session_id))),
        ("events", events_table(reader.events(session_id))),
    ):
        paths.append(out_dir / f"{name}.{fmt}")
        _write(table, paths[-1], fmt)
    paths.append(out_dir / f"samples.{fmt}")
    _write_samples(reader, session_id, paths[-1], fmt)
    return paths


def _write_samples(reader: SessionReader, session_id: int, path: Path, fmt: str) -> None:
    """The samples chunk by chunk, so a long session need not fit in memory."""
    writer: pq.ParquetWriter | pacsv.CSVWriter
    if fmt == "parquet":
        writer = pq.ParquetWriter(path, SAMPLE_SCHEMA)
    else:
        writer = pacsv.CSVWriter(path, SAMPLE_SCHEMA)
    pending: list[pa.Table] = []
    rows = 0
    with writer:
        for table in reader.iter_samples(session_id):
            pending.append(table)
            rows += table.num_rows
            if rows >= 65_536:  # row groups of a useful size, not one per live chunk
                writer.write_table(pa.concat_tables(pending))
                pending, rows = [], 0
        if pending:
            writer.write_table(pa.concat_tables(pending))
