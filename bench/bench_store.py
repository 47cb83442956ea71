"""Writing 1 kHz samples to the session database, beside plain sqlite3 and Parquet.

The job: 60 s of both handles' samples (:data:`rehabarm.session.records.SAMPLE_SCHEMA`, 27 columns),
handed over as a 1 kHz loop would, 50 rows every 50 ms. The real-time pacing is replaced by
calling at once: the rehabarm writer gets ``flush_interval_s=0`` so that it commits a chunk at
each call, as it does in real time when the calls come every 50 ms.

* **rehabarm** ``Store.sample_writer`` (a chunk of Arrow IPC per commit), a round finished
  every 10 s (its chunks merged into one, Zstandard), SQLite WAL with ``synchronous=FULL``
  (the default, durable on power loss) and ``NORMAL``, and PostgreSQL (a private server from
  tests/pg.py; the client's CPU only).
* **plain sqlite3** ``executemany`` of one row per sample, a commit per 50 rows, the same WAL
  file settings (FULL).
* **pyarrow Parquet** ``ParquetWriter``, a row group per 50 rows (not crash-safe: the file is
  unreadable until closed).

Before timing, each is read back and compared with what was written. Reported: CPU time per
second of samples as % of one core (goal < 5 %), the wall time of one call, the bytes of
samples per hour, the file after the 60 s, and the time to read the 60 s back. Median of 3
runs. Run: ``make bench``.
"""

from __future__ import annotations

import os
import sqlite3
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

import benchlib
from rehabarm.session.records import SAMPLE_SCHEMA
from rehabarm.store import open_store

sys.path.insert(0, str(benchlib.REPO / "tests"))
from pg import PostgresServer
from storedata import SETUP, SUBJECT, round_record

SECONDS = 60
BATCH = 50
ROUND_S = 10
REPEATS = 3


def round_samples(round_index: int, rng: np.random.Generator) -> pa.Table:
    """A 10 s round as sensors give it: smooth reaches at 0.01 mm resolution, forces at
    0.01 N with noise, the state and k and eta constant."""
    n = ROUND_S * 1000
    t = np.arange(n) * 1e-3
    columns: dict[str, object] = {
        "round": np.full(n, round_index, np.int32),
        "t_s": t,
        "state": np.full(n, 2, np.uint8),
        "output_scale": np.ones(n),
    }
    for side, sign in (("left", -1.0), ("right", 1.0)):
        phase = np.clip(t / 2.5 % 1.0, 0.0, 1.0)
        s = 10 * phase**3 - 15 * phase**4 + 6 * phase**5  # minimum jerk, a reach each 2.5 s
        x, y = sign * (0.4 - 0.17 * s), 0.2 - 0.15 * s
        vx, vy = np.gradient(x, t), np.gradient(y, t)
        fx, fy = 8 * vx + rng.normal(0, 0.3, n), 8 * vy + rng.normal(0, 0.3, n)
        values = {
            "x_m": x, "y_m": y, "vx_m_s": vx, "vy_m_s": vy, "fx_human_n": fx,
            "fy_human_n": fy, "fx_rep_n": np.zeros(n), "fy_rep_n": np.zeros(n),
            "vx_cmd_m_s": 0.05 * fx, "vy_cmd_m_s": 0.05 * fy,
        }  # fmt: skip
        for name, v in values.items():
            step = 1e-5 if name.endswith(("_m", "_m_s")) else 1e-2
            columns[f"{side}_{name}"] = np.round(v / step) * step
        columns[f"{side}_inside"] = np.ones(n, bool)
        columns[f"{side}_k"] = np.full(n, 0.05)
        columns[f"{side}_eta_per_m2"] = np.full(n, 530.0)
    return pa.table(columns, schema=SAMPLE_SCHEMA)


def batches() -> list[pa.Table]:
    """The 60 s cut into the 50-row calls of a 1 kHz loop."""
    rng = np.random.default_rng(0)
    rounds = [round_samples(r, rng) for r in range(SECONDS // ROUND_S)]
    return [r.slice(i, BATCH) for r in rounds for i in range(0, r.num_rows, BATCH)]


class Result:
    def __init__(
        self, cpu_s: float, calls_ms: list[float], size_b: int, read_s: float, file_b: int = -1
    ) -> None:
        self.cpu_pct = 100 * cpu_s / SECONDS
        self.call_median_ms = statistics.median(calls_ms)
        self.call_p99_ms = float(np.percentile(calls_ms, 99))
        self.mb_per_hour = size_b / 1e6 * 3600 / SECONDS
        self.file_mb = (size_b if file_b < 0 else file_b) / 1e6
        self.read_s = read_s


def timed(write: Callable[[pa.Table], None], data: list[pa.Table]) -> tuple[float, list[float]]:
    calls = []
    cpu0 = time.process_time()
    for table in data:
        t0 = time.perf_counter()
        write(table)
        calls.append((time.perf_counter() - t0) * 1e3)
    return time.process_time() - cpu0, calls


def rehabarm_writer(url: str, data: list[pa.Table], synchronous: str = "full") -> Result:
    per_round = ROUND_S * 1000 // BATCH
    with open_store(url, synchronous=synchronous, min_free_mb=0) as store:  # type: ignore[arg-type]
        session = store.start_session(
            store.ensure_subject("B1", SUBJECT), store.ensure_setup(SETUP), "bench", "", {}, "0",
            None,
        )  # fmt: skip
        writer = store.sample_writer(session, flush_interval_s=0.0)
        count = iter(range(len(data)))

        def write(table: pa.Table) -> None:
            k = next(count)
            writer.append(k // per_round, table)
            if k % per_round == per_round - 1:
                store.finish_round(session, round_record(k // per_round))

        cpu, calls = timed(write, data)
        writer.close()
        t0 = time.perf_counter()
        back = store.samples(session)
        read_s = time.perf_counter() - t0
        if not back.equals(pa.concat_tables(data)):
            raise SystemExit("rehabarm read back other samples than it wrote")
        size, on_disk = _size(store)
    return Result(cpu, calls, size, read_s, on_disk)


def _size(store) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """Bytes of the stored chunks, and on disk: the SQLite file and WAL, or the table.

    The difference is space freed by merging a round's live chunks (SQLite's free pages,
    PostgreSQL's dead rows until vacuum), reused by the next round: about one round's live
    chunks, whatever the session's length.
    """
    with store.engine.connect() as conn:
        data = int(conn.exec_driver_sql("SELECT sum(length(data)) FROM sample_chunks").scalar())
        if conn.dialect.name == "postgresql":
            query = "SELECT pg_total_relation_size('sample_chunks')"
            return data, int(conn.exec_driver_sql(query).scalar())
    path = Path(store.engine.url.database)
    return data, path.stat().st_size + _wal(path)


def plain_sqlite(path: Path, data: list[pa.Table]) -> Result:
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("PRAGMA synchronous=FULL")
    columns = ", ".join(f'"{n}"' for n in SAMPLE_SCHEMA.names)
    conn.execute(f"CREATE TABLE samples (session INTEGER, {columns})")
    insert = f"INSERT INTO samples VALUES (1, {', '.join('?' * len(SAMPLE_SCHEMA))})"

    def write(table: pa.Table) -> None:
        rows = zip(*(table[n].to_pylist() for n in SAMPLE_SCHEMA.names), strict=True)
        conn.execute("BEGIN")
        conn.executemany(insert, rows)
        conn.execute("COMMIT")

    cpu, calls = timed(write, data)
    t0 = time.perf_counter()
    rows = conn.execute(f"SELECT {columns} FROM samples ORDER BY rowid").fetchall()
    columns_back = zip(*rows, strict=True)  # SQLite gives back bools as integers
    back = pa.table(
        [pa.array(c).cast(f.type) for c, f in zip(columns_back, SAMPLE_SCHEMA, strict=True)],
        schema=SAMPLE_SCHEMA,
    )
    read_s = time.perf_counter() - t0
    conn.close()
    if not back.equals(pa.concat_tables(data)):
        raise SystemExit("plain sqlite3 read back other samples than it wrote")
    return Result(cpu, calls, path.stat().st_size + _wal(path), read_s)


def _wal(path: Path) -> int:
    wal = Path(f"{path}-wal")
    return wal.stat().st_size if wal.exists() else 0


def parquet(path: Path, data: list[pa.Table]) -> Result:
    writer = pq.ParquetWriter(path, SAMPLE_SCHEMA)
    cpu, calls = timed(writer.write_table, data)
    cpu0 = time.process_time()
    writer.close()
    cpu += time.process_time() - cpu0
    t0 = time.perf_counter()
    back = pq.read_table(path)
    read_s = time.perf_counter() - t0
    if not back.equals(pa.concat_tables(data)):
        raise SystemExit("Parquet read back other samples than it wrote")
    return Result(cpu, calls, path.stat().st_size, read_s)


def median_result(run: Callable[[int], Result]) -> Result:
    results = [run(i) for i in range(REPEATS)]
    return sorted(results, key=lambda r: r.cpu_pct)[REPEATS // 2]


def main() -> None:
    data = batches()
    start = benchlib.cpu_seconds()
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-store-", dir=benchlib.REPO / "bench") as tmp:
        root = Path(tmp)  # on the repository's disk, as a user's rehabarm.db would be
        cases: dict[str, Result | str] = {
            "rehabarm, SQLite FULL": median_result(
                lambda i: rehabarm_writer(f"sqlite:///{root}/full{i}.db", data)),
            "rehabarm, SQLite NORMAL": median_result(
                lambda i: rehabarm_writer(f"sqlite:///{root}/normal{i}.db", data, "normal")),
            "plain sqlite3 executemany, FULL": median_result(
                lambda i: plain_sqlite(root / f"plain{i}.db", data)),
            "pyarrow ParquetWriter, row group per call": median_result(
                lambda i: parquet(root / f"p{i}.parquet", data)),
        }  # fmt: skip
        server = PostgresServer()
        try:
            server.start()
            cases["rehabarm, PostgreSQL (client CPU)"] = median_result(
                lambda i: rehabarm_writer(server.create_database("bench"), data)
            )
        except RuntimeError as exc:
            cases["rehabarm, PostgreSQL (client CPU)"] = f"not run: {exc}".splitlines()[0]
        finally:
            server.stop()
    other = benchlib.other_cpu_share(start, time.perf_counter() - wall0)
    record = {
        **benchlib.environment(sqlite=sqlite3.sqlite_version, pyarrow=pa.__version__),
        "seconds_of_samples": SECONDS,
        "rows_per_call": BATCH,
        "other_cpu_share": other,
        "cases": {k: v if isinstance(v, str) else vars(v) for k, v in cases.items()},
    }
    path = benchlib.write_results("store", record)
    print(
        f"1 kHz samples, {SECONDS} s, {BATCH} rows per call ({record['date']}, sqlite "
        f"{sqlite3.sqlite_version}, pyarrow {pa.__version__}, OPENBLAS_CORETYPE "
        f"{record['openblas_coretype']}; other processes used {other:.0%} of the CPU)"
    )
    print(
        f"{'':44} {'CPU %':>7} {'call ms':>8} {'p99 ms':>7} {'MB/h':>7} {'file MB':>8} "
        f"{'read 60 s':>10}"
    )
    for name, r in cases.items():
        if isinstance(r, str):
            print(f"{name:44} {r}")
            continue
        print(
            f"{name:44} {r.cpu_pct:7.2f} {r.call_median_ms:8.3f} {r.call_p99_ms:7.2f} "
            f"{r.mb_per_hour:7.0f} {r.file_mb:8.1f} {r.read_s * 1e3:8.1f} ms"
        )
    ours = cases["rehabarm, SQLite FULL"]
    assert isinstance(ours, Result)
    print(f"goal < 5 % of a core (SQLite FULL): {'met' if ours.cpu_pct < 5 else 'MISSED'}")
    print(f"figures: {path.relative_to(benchlib.REPO)}")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
