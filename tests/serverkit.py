"""Helpers of the dashboard server's tests (issue 8): a tiny protocol, an app, a subject."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from rehabarm.server import create_app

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
