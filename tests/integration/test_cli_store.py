"""``rehabarm session list`` and ``rehabarm export``, as a user runs them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from rehabarm.store import open_store
from storedata import PROTOCOL, SETUP, SUBJECT, round_record, sample_table

EXE = str(Path(sys.executable).with_name("rehabarm"))


def run(
    *args: str, cwd: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    environ = {k: v for k, v in os.environ.items() if k != "REHABARM_DB"} | (env or {})
    return subprocess.run(
        [EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd, env=environ,
        check=False,
    )  # fmt: skip


def make_sessions(url: str) -> list[int]:
    with open_store(url) as store:
        subject = store.ensure_subject("S07", SUBJECT)
        setup = store.ensure_setup(SETUP)
        done = store.start_session(subject, setup, "reach-3", PROTOCOL, {}, "0.1.0", 1)
        with store.sample_writer(done) as writer:
            for r in range(2):
                writer.append(r, sample_table(r, 300))
                store.finish_round(done, round_record(r))
        store.finish_session(done, "finished")
        running = store.start_session(subject, setup, "trace-1", PROTOCOL, {}, "0.1.0", None)
    return [done, running]


def test_list_and_export(store_url: str, tmp_path: Path) -> None:
    done, running = make_sessions(store_url)
    listed = run("session", "list", "--db", store_url, "--json", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    doc = json.loads(listed.stdout)
    assert [(d["id"], d["subject"], d["protocol"], d["status"], d["rounds"]) for d in doc] == [
        (done, "S07", "reach-3", "finished", 2),
        (running, "S07", "trace-1", "running", 0),
    ]
    table = run("session", "list", "--db", store_url, cwd=tmp_path)
    assert table.returncode == 0, table.stderr
    lines = [line for line in table.stdout.splitlines() if "S07" in line]
    assert len(lines) == 2
    cells = [[c.strip() for c in line.split("│") if c.strip()] for line in lines]
    assert cells[0][:5] == [str(done), "S07", "reach-3", "finished", "2"]
    assert cells[1][:5] == [str(running), "S07", "trace-1", "running", "0"]
    out = run("export", str(done), "--db", store_url, "--format", "parquet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    files = [tmp_path / p for p in out.stdout.split()]
    assert out.stdout.split() == [
        f"session-{done}/{name}" for name in (
            "session.json", "rounds.parquet", "events.parquet", "samples.parquet")]  # fmt: skip
    assert pq.read_table(files[3]).num_rows == 600
    assert pq.read_table(files[1]).num_rows == 4  # 2 rounds x 2 sides


def test_default_database_and_environment(tmp_path: Path) -> None:
    make_sessions(f"sqlite:///{tmp_path / 'rehabarm.db'}")  # the default: ./rehabarm.db
    here = run("session", "list", "--json", cwd=tmp_path)
    assert here.returncode == 0, here.stderr
    assert len(json.loads(here.stdout)) == 2
    elsewhere = tmp_path / "other"
    elsewhere.mkdir()
    env = {"REHABARM_DB": str(tmp_path / "rehabarm.db")}
    assert len(json.loads(run("session", "list", "--json", cwd=elsewhere, env=env).stdout)) == 2
    out = run("export", "1", "--format", "csv", "--out", "x", cwd=elsewhere, env=env)
    assert out.returncode == 0, out.stderr
    assert (elsewhere / "x" / "samples.csv").read_text().startswith('"round","t_s"')


@pytest.mark.parametrize(
    ("args", "status", "fragment"),
    [
        (["export", "99", "--format", "csv"], 2, "no session with id 99"),
        (["export", "1", "--format", "xlsx"], 2, "--format 'xlsx': expected one of parquet, csv"),
        (["export", "1"], 2, "Missing option '--format'"),
        (["session", "list", "--db", "missing.db"], 1, "no database at"),
        (["session", "list", "--db", "mysql://u@h/d"], 1, "unsupported database 'mysql'"),
    ],
)
def test_errors(tmp_path: Path, args: list[str], status: int, fragment: str) -> None:
    make_sessions(f"sqlite:///{tmp_path / 'rehabarm.db'}")
    result = run(*args, cwd=tmp_path)
    assert result.returncode == status, result.stderr
    assert result.stderr.startswith("rehabarm: error: ")
    assert fragment in result.stderr
