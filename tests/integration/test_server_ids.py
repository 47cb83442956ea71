"""Ids outside 1 to 2^63-1: refused by the dashboard's routes (422), the store and the CLI (a
missing row), never an OverflowError from the database driver.

The truth: SQLite's INTEGER is 64 bits signed (PostgreSQL's 32), so no row has an id of 2^63
or more, and ids start at 1; the largest id, 2^63-1, is looked up (and found missing), not
refused.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rehabarm.errors import InputError
from rehabarm.store import open_store
from serverkit import CSRF, add_subject, client

EXE = str(Path(sys.executable).with_name("rehabarm"))
LARGEST = 2**63 - 1
OUTSIDE = [0, -1, 2**63, 2**64, 10**30, -(2**63) - 1]
SUBJECT_ROUTES = ["/api/subjects/{}", "/api/subjects/{}/workspace"]
SESSION_ROUTES = [
    "/api/sessions/{}",
    "/api/sessions/{}/report",
    "/api/sessions/{}/report/index.html",
    "/api/sessions/{}/export",
]
BODY = {"pseudonym": "S09", "height_mm": 1765.0}


def test_every_id_route_refuses_an_id_out_of_range_and_looks_up_the_largest(
    tmp_path: Path,
) -> None:
    with client(tmp_path) as c:
        made = add_subject(c)
        for kind, routes in (("subject", SUBJECT_ROUTES), ("session", SESSION_ROUTES)):
            for route in routes:
                for value in OUTSIDE:
                    r = c.get(route.format(value))
                    assert r.status_code == 422, (route, value, r.text)
                    assert r.json()["detail"].startswith(f"{kind}_id = '{value}': "), r.text
                r = c.get(route.format(LARGEST))
                assert r.status_code == 404, (route, r.text)
                assert f"no {kind} with id {LARGEST}" in r.json()["detail"]
        for value in OUTSIDE:
            r = c.put(f"/api/subjects/{value}", json=BODY, headers=CSRF)
            assert r.status_code == 422, (value, r.text)
            start = {"subject_id": value, "protocol": "tiny"}
            r = c.post("/api/sessions", json=start, headers=CSRF)
            assert r.status_code == 422, (value, r.text)
            assert r.json()["detail"].startswith(f"subject_id = {value}: "), r.text
        r = c.put(f"/api/subjects/{LARGEST}", json=BODY, headers=CSRF)
        assert r.status_code == 404
        assert f"no subject with id {LARGEST}" in r.json()["detail"]
        r = c.post("/api/sessions", json={"subject_id": LARGEST, "protocol": "tiny"}, headers=CSRF)
        assert r.status_code == 404
        assert f"no subject with id {LARGEST}" in r.json()["detail"]
        assert c.get("/api/subjects").json() == [made]  # nothing changed
        assert c.get("/api/sessions").json() == []


def test_the_schema_shows_the_bounds_of_every_id(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        doc = c.get("/openapi.json").json()
    ids = []
    for path, operations in doc["paths"].items():
        for operation in operations.values():
            for param in operation.get("parameters", []):
                if param["name"].endswith("_id"):
                    ids.append(path)
                    assert _bounds(param["schema"]) == (1, LARGEST), (path, param)
    assert {"/api/subjects/{subject_id}", "/api/sessions/{session_id}"} <= set(ids)
    start = doc["components"]["schemas"]["SessionStart"]["properties"]["subject_id"]
    assert _bounds(start) == (1, LARGEST)


def _bounds(schema: dict) -> tuple[int, int]:
    """The smallest and the largest integer a JSON schema allows (its bounds may be floats)."""
    lo = math.ceil(schema["minimum"]) if "minimum" in schema else None
    if "exclusiveMinimum" in schema:
        lo = math.floor(schema["exclusiveMinimum"]) + 1
    hi = math.floor(schema["maximum"]) if "maximum" in schema else None
    if "exclusiveMaximum" in schema:
        hi = math.ceil(schema["exclusiveMaximum"]) - 1
    assert lo is not None, schema
    assert hi is not None, schema
    return lo, hi


def test_the_store_treats_an_id_out_of_range_as_missing(store_url: str) -> None:
    with open_store(store_url) as store:
        subject = store.add_subject("S01", {"height_mm": 1765.0})
        setup = store.ensure_setup({"bench": 1})
        for value in [*OUTSIDE, LARGEST, 2**31 - 1, 2**31]:  # PostgreSQL's ids are 32 bits
            with pytest.raises(InputError, match=f"no subject with id {value}$"):
                store.subject(value)
            with pytest.raises(InputError, match=f"no subject with id {value}$"):
                store.update_subject(value, "S02", {"height_mm": 1765.0})
            with pytest.raises(InputError, match=f"no session with id {value}$"):
                store.session(value)
            for read in (store.rounds, store.events, store.samples, store.protocol_text):
                with pytest.raises(InputError, match=f"no session with id {value}$"):
                    read(value)
            with pytest.raises(InputError, match=f"no subject with id {value}$"):
                store.start_session(value, setup, "p", "", {}, "0.1.0", None)
            with pytest.raises(InputError, match=f"no setup with id {value}$"):
                store.start_session(subject, value, "p", "", {}, "0.1.0", None)
        assert store.sessions() == []
        assert [s.pseudonym for s in store.subjects()] == ["S01"]


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "REHABARM_DB"}
    return subprocess.run(
        [EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd, env=env, check=False
    )


@pytest.mark.parametrize("value", ["0", "-1", str(2**63), str(2**64), str(LARGEST)])
@pytest.mark.parametrize("command", [["export", "--format", "csv"], ["report"]])
def test_the_cli_names_a_missing_session_in_one_line(
    tmp_path: Path, command: list[str], value: str
) -> None:
    open_store(f"sqlite:///{tmp_path / 'rehabarm.db'}").close()
    done = _cli(*command, "--", value, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"rehabarm: error: sqlite:///{tmp_path / 'rehabarm.db'}: no session " \
        f"with id {value}\n"  # fmt: skip
    assert done.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rehabarm.db"]  # nothing written
