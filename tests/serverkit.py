"""Helpers of the dashboard server's tests: a tiny protocol, an app, a subject, and
``rehabarm serve`` itself in a process of its own."""

from __future__ import annotations

import http.client
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from pg import free_port
from rehabarm.apps.server import create_app

EXE = str(Path(sys.executable).with_name("rehabarm"))

BASE = "http://127.0.0.1:8000"
WS = "ws://127.0.0.1:8000/ws/live"
CSRF = {"X-Rehabarm-Request": "1"}
SAMPLES = 50_000  #: workspace samples per side: coarser than the default, quicker

#: 2 reaches of 1 s (1.5 s allowed) + 0.3 s rest: a session of 3.6 s
TINY = """
name = "tiny"
description = "two short reaches (tests)"

[[phases]]
name = "reach"
rounds = 2
task = "reach"
k = 0.08
duration_s = 1.0
rest_s = 0.3
"""
#: 6 reaches of 2 s (3 s allowed) + 0.5 s rest: long enough to pause, e-stop, reset and stop
LONG = TINY.replace('"tiny"', '"long"').replace("rounds = 2", "rounds = 6")
LONG = LONG.replace("duration_s = 1.0", "duration_s = 2.0").replace("rest_s = 0.3", "rest_s = 0.5")


def protocols_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "protocols"
    folder.mkdir(exist_ok=True)
    (folder / "tiny.toml").write_text(TINY, encoding="utf-8")
    (folder / "long.toml").write_text(LONG, encoding="utf-8")
    return folder


@contextmanager
def client(tmp_path: Path, **kwargs: Any) -> Iterator[TestClient]:
    """A TestClient (lifespan running) of an app on a fresh database in `tmp_path`."""
    kwargs.setdefault("protocols", protocols_dir(tmp_path))
    kwargs.setdefault("workspace_samples", SAMPLES)
    app = create_app(f"sqlite:///{tmp_path / 'dash.db'}", **kwargs)
    with TestClient(app, base_url=BASE) as c:
        yield c


def add_subject(c: TestClient, **fields: Any) -> dict[str, Any]:
    body = {"pseudonym": "S01", "height_mm": 1765.0, **fields}
    r = c.post("/api/subjects", json=body, headers=CSRF)
    assert r.status_code == 201, r.text
    return r.json()


def start(c: TestClient, subject_id: int, protocol: str = "tiny") -> int:
    r = c.post("/api/sessions", json={"subject_id": subject_id, "protocol": protocol}, headers=CSRF)
    assert r.status_code == 202, r.text
    return int(r.json()["session_id"])


def wait_until(c: TestClient, test: Any, timeout_s: float = 30.0) -> dict[str, Any]:
    """Poll /api/sessions/current until `test(current)` holds; the last answer."""
    until = time.monotonic() + timeout_s
    while True:
        now = c.get("/api/sessions/current").json()
        if test(now):
            return now
        if time.monotonic() > until:
            raise AssertionError(f"timed out waiting; last /api/sessions/current: {now}")
        time.sleep(0.05)


def wait_ended(c: TestClient, timeout_s: float = 30.0) -> dict[str, Any]:
    return wait_until(c, lambda now: not now["running"], timeout_s)


@dataclass
class Served:
    """A ``rehabarm serve`` process; its output once it has stopped."""

    port: int
    process: subprocess.Popen[bytes]
    stdout: str = ""
    stderr: str = ""

    def connection(self, timeout_s: float = 60.0) -> http.client.HTTPConnection:
        return http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout_s)


@contextmanager
def serve(tmp_path: Path, *args: str, start_timeout_s: float = 60.0) -> Iterator[Served]:
    """``rehabarm serve ARGS`` on 127.0.0.1, a free port and a database in `tmp_path`, once it
    answers; stopped at the end by its pid (SIGINT, uvicorn's graceful shutdown; SIGKILL and a
    failure if it has not ended within a minute). Its output goes to files (a pipe left unread
    would block a server that logs much)."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("REHABARM_TOKEN", "REHABARM_DB")}
    env["PYTHONUNBUFFERED"] = "1"
    out, err = tmp_path / "serve.stdout", tmp_path / "serve.stderr"
    db = f"sqlite:///{tmp_path / 'serve.db'}"
    with out.open("wb") as stdout, err.open("wb") as stderr:
        process = subprocess.Popen(
            [EXE, "serve", "--host", "127.0.0.1", "--port", str(port), "--db", db, *args],
            stdout=stdout, stderr=stderr, cwd=tmp_path, env=env,
        )  # fmt: skip
    served = Served(port, process)
    try:
        _wait_listening(served, start_timeout_s, err)
        yield served
    finally:
        stopped = True
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=60.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
                stopped = False
        served.stdout = out.read_text(encoding="utf-8", errors="replace")
        served.stderr = err.read_text(encoding="utf-8", errors="replace")
        assert stopped, f"rehabarm serve did not stop on SIGINT:\n{served.stderr[-2000:]}"


def _wait_listening(served: Served, timeout_s: float, stderr: Path) -> None:
    until = time.monotonic() + timeout_s
    while True:
        if served.process.poll() is not None:
            raise AssertionError(
                f"rehabarm serve ended with status {served.process.returncode}:\n"
                + stderr.read_text(encoding="utf-8", errors="replace")[-2000:]
            )
        try:
            conn = served.connection(timeout_s=5.0)
            conn.request("GET", "/api/health")
            conn.getresponse().read()  # any answer (401 with a token) means it listens
            conn.close()
            return
        except OSError:
            if time.monotonic() > until:
                raise AssertionError(f"not listening after {timeout_s:g} s") from None
            time.sleep(0.1)
