"""``rehabarm session run`` as a user runs it: errors before the robot moves, a SIGKILL in the
middle of a session, and the chain run -> list -> report -> export."""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from rehabarm.store import ABORT_REASON, open_store
from serverkit import TINY

EXE = str(Path(sys.executable).with_name("rehabarm"))

#: Many short rounds: minutes of work for the runner, killed after the second.
MANY = """\
name = "many"
[[phases]]
name = "reach"
rounds = 400
task = "reach"
k = 0.08
duration_s = 1.0
rest_s = 0.2
"""


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    environ = {k: v for k, v in os.environ.items() if k != "REHABARM_DB"}
    return subprocess.run(
        [EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd, env=environ,
        check=False,
    )  # fmt: skip


@pytest.mark.slow
def test_an_unusable_database_fails_before_the_robot_moves(tmp_path: Path) -> None:
    """A robot (a UDP socket here) hears nothing: the database is opened first."""
    no_display = TINY + "\n[display]\nrequired = false  # the socket has no subject to see one\n"
    (tmp_path / "tiny.toml").write_text(no_display, encoding="utf-8")
    url = "postgresql+psycopg://nobody@127.0.0.1:1/x"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as robot:
        robot.bind(("127.0.0.1", 0))
        robot.setblocking(False)
        port = robot.getsockname()[1]
        began = time.monotonic()
        done = run(
            "session", "run", "--protocol", "tiny.toml", "--height-mm", "1750", "--db", url,
            "--device", f"udp://127.0.0.1:{port}", cwd=tmp_path,
        )  # fmt: skip
        took = time.monotonic() - began
        with pytest.raises(BlockingIOError):
            robot.recv(512)
    assert done.returncode == 1, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"rehabarm: error: {url}: opening the database: ")
    assert "cannot connect" in lines[0]
    assert took < 20.0  # the import of rehabarm, then one refused connection
    assert done.stdout == ""


@pytest.mark.slow
def test_a_protocol_error_names_file_line_and_field(tmp_path: Path) -> None:
    text = TINY.replace("rest_s = 0.3", "rest_s = -1.0")
    (tmp_path / "bad.toml").write_text(text, encoding="utf-8")
    line = text.splitlines().index("rest_s = -1.0") + 1
    done = run(
        "session", "run", "--protocol", "bad.toml", "--height-mm", "1750",
        "--db", f"sqlite:///{tmp_path / 'x.db'}", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        f"rehabarm: error: bad.toml:{line}: phases.0.rest_s = -1.0: expected 0 <= value <= 60 (s)"
    ]
    assert not (tmp_path / "x.db").exists()  # the protocol is read before the database opens


def stored_rounds(path: Path) -> int:
    """Rounds stored so far, read by a read-only connection beside the writer (0 if none)."""
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1.0)
    except sqlite3.OperationalError:  # not created yet
        return 0
    try:
        return int(conn.execute("SELECT count(*) FROM rounds").fetchone()[0])
    except sqlite3.OperationalError:  # the schema not migrated yet
        return 0
    finally:
        conn.close()


@pytest.mark.slow
def test_sigkill_leaves_every_stored_round_whole(tmp_path: Path) -> None:
    (tmp_path / "many.toml").write_text(MANY, encoding="utf-8")
    db = tmp_path / "killed.db"
    url = f"sqlite:///{db}"
    proc = subprocess.Popen(
        [EXE, "session", "run", "--protocol", "many.toml", "--height-mm", "1750", "--db", url],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90.0
        while not (db.exists() and stored_rounds(db) >= 2):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no two rounds stored within 90 s"
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    with open_store(url) as store:  # marks the dead process's session aborted
        [info] = store.sessions()
        assert (info.status, info.reason) == ("aborted", ABORT_REASON)
        assert store.events(info.id)[-1].cause == "Aborted"
        stored = store.rounds(info.id)
        assert len(stored) >= 2
        assert len(stored) < 400  # killed in the middle
        assert [r.index for r in stored] == list(range(len(stored)))
        for r in stored:
            assert (r.phase, r.status, r.duration_s) == ("reach", "done", pytest.approx(1.7))
            for side in ("left", "right"):
                assert r.sides[side].measured is not None
            samples = store.samples(info.id, round=r.index)
            assert abs(samples.num_rows - 1700) <= 1, (r.index, samples.num_rows)
            t = samples["t_s"].to_numpy()
            assert t[0] == 0.0
            assert np.allclose(np.diff(t), 1e-3, atol=1e-9)
        rows = store.samples(info.id)
        rounds = set(rows["round"].to_pylist())
        assert rounds - set(range(len(stored))) <= {len(stored)}  # at most one unfinished
        assert rows.num_rows <= 1700 * (len(stored) + 1)


@pytest.mark.slow
def test_run_list_report_export(tmp_path: Path) -> None:
    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    url = f"sqlite:///{tmp_path / 'chain.db'}"
    done = run(
        "session", "run", "--protocol", "tiny.toml", "--height-mm", "1750", "--db", url,
        "--json", "--name", "S07", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert set(doc) == {"session", "status", "rounds", "eta_final", "simulated_s", "wall_s"}
    assert (doc["status"], doc["rounds"], doc["simulated_s"]) == ("finished", 2, 3.6)
    assert doc["eta_final"] == {"left": 400.0, "right": 400.0}  # no eta learning here
    session = doc["session"]
    listed = run("session", "list", "--db", url, "--json", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    [entry] = json.loads(listed.stdout)
    assert (entry["id"], entry["subject"], entry["protocol"], entry["status"], entry["rounds"]) == (
        session, "S07", "tiny", "finished", 2)  # fmt: skip
    reported = run("report", str(session), "--db", url, "--out", "report", cwd=tmp_path)
    assert reported.returncode == 0, reported.stderr
    page = tmp_path / "report" / "index.html"
    assert page.is_file()
    assert "tiny" in page.read_text(encoding="utf-8")
    exported = run(
        "export", str(session), "--db", url, "--format", "parquet", "--out", "export",
        cwd=tmp_path,
    )  # fmt: skip
    assert exported.returncode == 0, exported.stderr
    files = {Path(p).name: tmp_path / p for p in exported.stdout.split()}
    assert set(files) == {"session.json", "rounds.parquet", "events.parquet", "samples.parquet"}
    with open_store(url) as store:
        truth = store.samples(session)
    samples = pq.read_table(files["samples.parquet"])
    assert samples.num_rows == truth.num_rows == 2 * 1800
    assert samples.select(truth.column_names).equals(truth)
    assert pq.read_table(files["rounds.parquet"]).num_rows == 4  # 2 rounds x 2 sides
    assert json.loads(files["session.json"].read_text())["status"] == "finished"
