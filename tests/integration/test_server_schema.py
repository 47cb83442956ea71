"""The dashboard's OpenAPI schema describes what the server does: every answer a request gets
is declared for its operation, with the shape it has; and schemathesis, every one of its
checks on, finds no server error and no schema failure against ``rehabarm serve``.

The truth is the server's behaviour: requests that make each answer, sent in process; the
schemathesis run against the running server, whose stored sessions are read back after it.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from rehabarm.model.subject import JointRanges
from rehabarm.store import open_store
from serverkit import CSRF, add_subject, client, protocols_dir, serve

SCHEMATHESIS = str(Path(sys.executable).with_name("schemathesis"))
HOOKS = Path(__file__).resolve().parents[1] / "schemathesis_hooks.py"
TOKEN = "k3y-0f-the-op3rator-2024"
#: a subject whose joint ranges reach nothing: no workspace can be built for it
NO_REACH = {"left": {name: [0.0, 0.0] for name in JointRanges.model_fields}}


def _declared(doc: dict[str, Any], method: str, url: str) -> dict[str, Any]:
    """The responses the schema declares for the operation that serves `url`."""
    path = url.split("?")[0]
    for template, operations in doc["paths"].items():
        served = re.fullmatch(re.sub(r"\{[^}]+\}", "[^/]+", template), path)
        if served and method.lower() in operations:
            return operations[method.lower()]["responses"]
    raise AssertionError(f"{method} {url}: no operation of the schema serves it")


def test_every_answer_is_declared_with_its_shape(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        doc = c.get("/openapi.json").json()
        made = add_subject(c)
        stuck = add_subject(c, pseudonym="S02", rom=NO_REACH)
        sent: list[tuple[str, str, Any, int]] = []

        def send(method: str, url: str, want: int, **kwargs: Any) -> Any:
            r = c.request(method, url, follow_redirects=False, **kwargs)
            assert r.status_code == want, (method, url, r.text[:300])
            sent.append((method, url, r, want))
            return r

        send("GET", "/api/health", 200)
        send("GET", "/api/subjects", 200)
        send("POST", "/api/subjects", 403, json={"pseudonym": "S03", "height_mm": 1765.0})
        send("POST", "/api/subjects", 409, json={"pseudonym": "S01", "height_mm": 1765.0},
             headers=CSRF)  # fmt: skip
        send("POST", "/api/subjects", 413, content=b" " * (2**20 + 1), headers=CSRF)
        send("POST", "/api/subjects", 422, json={"pseudonym": "S03"}, headers=CSRF)
        send("PUT", f"/api/subjects/{made['id']}", 422, json={"pseudonym": "S01",
             "height_mm": 1765.0, "fm_ue": 40.0}, headers=CSRF)  # fmt: skip
        send("GET", "/api/subjects/99", 404)
        send("GET", f"/api/subjects/{stuck['id']}/workspace", 409)
        send("POST", "/api/sessions", 409, json={"subject_id": stuck["id"], "protocol": "tiny"},
             headers=CSRF)  # fmt: skip
        send("POST", "/api/sessions", 404, json={"subject_id": 99, "protocol": "tiny"},
             headers=CSRF)  # fmt: skip
        send("POST", "/api/sessions/current/pause", 409, headers=CSRF)
        send("POST", "/api/sessions/current/explode", 404, headers=CSRF)
        send("POST", "/api/estop", 409, headers=CSRF)
        send("GET", "/api/live/latest", 204)
        send("GET", "/api/sessions/7", 404)
        send("GET", "/api/sessions/0/export", 422)
        send("GET", "/api/sessions/7/export?format=xml", 422)
        send("GET", "/api/sessions/7/report", 404)
        send("GET", "/api/sessions/7/report/index.html", 404)
        assert c.get("/api/sessions").json() == []  # the refused starts stored nothing
    (tmp_path / "token").mkdir()
    with client(tmp_path / "token", token=TOKEN) as c:
        r = c.get("/api/health")
        assert r.status_code == 401
        sent.append(("GET", "/api/health", r, 401))
    for method, url, r, status in sent:
        declared = _declared(doc, method, url)
        assert str(status) in declared, (method, url, status, sorted(declared))
        content = declared[str(status)].get("content", {})
        if status == 204:
            assert (content, r.content) == ({}, b"")
        elif status >= 400:
            assert content["application/json"]["schema"] == {"$ref": "#/components/schemas/Error"}
            assert set(r.json()) == {"detail"}
            assert isinstance(r.json()["detail"], str)
    assert "HTTPValidationError" not in doc["components"]["schemas"]  # FastAPI's list of dicts
    assert doc["components"]["schemas"]["Error"]["properties"] == {
        "detail": {"type": "string", "title": "Detail"}
    }


def test_the_schema_states_the_bounds_the_server_checks(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        text = c.get("/openapi.json").text
        names = sorted(p["name"] for p in c.get("/api/protocols").json())
    doc = json.loads(text)
    assert "9223372036854775808" in text  # 2^63 as an integer, not a float rounded to it
    assert "e+18" not in text
    schemas = doc["components"]["schemas"]
    start = schemas["SessionStart"]["properties"]
    assert start["protocol"]["enum"] == names
    subject = schemas["SubjectIn"]
    fields = subject["properties"]
    bounds = {k: (fields[k]["minimum"], fields[k]["maximum"]) for k in ("height_mm", "fm_ue")}
    assert bounds == {"height_mm": (1000, 2300), "fm_ue": (0, 66)}
    assert subject["if"] == {"properties": {"affected_side": {"const": "none"}}}
    assert subject["then"] == {"properties": {"fm_ue": {"const": 66}}}
    rom = subject["properties"]["rom"]["anyOf"][0]["properties"]["left"]
    assert rom["additionalProperties"] is False
    assert set(rom["properties"]) == set(JointRanges.model_fields)
    elbow = rom["properties"]["elbow_flexion_deg"]
    assert (elbow["minItems"], elbow["maxItems"]) == (2, 2)
    assert [(i["minimum"], i["maximum"]) for i in elbow["prefixItems"]] == [(-30, 170)] * 2
    export = doc["paths"]["/api/sessions/{session_id}/export"]["get"]
    assert export["parameters"][1]["schema"]["enum"] == ["parquet", "csv"]
    assert "application/zip" in export["responses"]["200"]["content"]


def test_defects_the_schemathesis_run_found(tmp_path: Path) -> None:
    """Each was a 500, a session stored then aborted, or an answer its schema did not say."""
    with client(tmp_path) as c:
        made = add_subject(c)
        for device in ("udp://127.0.0.1:99999", "udp://[::1:9870", "tcp://x"):
            body = {"subject_id": made["id"], "protocol": "tiny", "device": device}
            r = c.post("/api/sessions", json=body, headers=CSRF)
            assert r.status_code == 422, (device, r.text)
            assert r.json()["detail"].startswith(f"device = {device!r}: expected sim or udp://")
        assert c.get("/api/sessions").json() == []  # refused before a session was stored
        r = c.post("/api/sessions", json={"subject_id": 4242.0, "protocol": "tiny"}, headers=CSRF)
        assert r.status_code == 404
        assert r.json()["detail"].endswith(": no subject with id 4242")
        stuck = add_subject(c, pseudonym="S02", rom=NO_REACH)
        r = c.get(f"/api/subjects/{stuck['id']}/workspace")
        assert r.status_code == 409
        assert r.json()["detail"].startswith("no workspace for this subject: left arm: ")
        for body, why in (
            (b"\xff\xfe{", "expected UTF-8 text"),
            (b"[" * 100_000, "nested too deeply"),
        ):
            r = c.post(
                "/api/subjects", content=body, headers={**CSRF, "content-type": "application/json"}
            )
            assert (r.status_code, r.json()) == (
                422,
                {"detail": f"the body is not valid JSON ({why})"},
            )
        for path, allowed in (
            ("/api/subjects", "GET, POST"),
            ("/api/subjects/1", "GET, PUT"),
            ("/api/sessions", "GET, POST"),
            ("/api/estop", "POST"),
        ):
            r = c.options(path)
            assert (r.status_code, r.headers["allow"]) == (405, allowed), path


@pytest.mark.slow
def test_schemathesis_finds_no_server_error_and_no_schema_failure(tmp_path: Path) -> None:
    """Every check, every phase (examples, coverage, fuzzing, stateful), positive and negative
    data, deterministic generation; sessions it starts run on the simulator until the server
    stops (tests/schemathesis_hooks.py)."""
    with serve(tmp_path, "--protocols", str(protocols_dir(tmp_path))) as server:
        conn = server.connection()
        body = json.dumps({"pseudonym": "S01", "height_mm": 1765.0})
        conn.request("POST", "/api/subjects", body=body, headers={**CSRF, "content-type":
                     "application/json"})  # fmt: skip
        assert conn.getresponse().status == 201  # subject 1: sessions can start
        conn.close()
        env = {**os.environ, "SCHEMATHESIS_HOOKS": str(HOOKS)}
        run = subprocess.run(
            [SCHEMATHESIS, "run", f"http://127.0.0.1:{server.port}/openapi.json",
             "--checks", "all", "--max-examples", "30", "--generation-deterministic",
             "--workers", "1", "--request-timeout", "60", "--no-color",
             "--header", "X-Rehabarm-Request: 1"],
            capture_output=True, text=True, cwd=tmp_path, env=env, timeout=1200, check=False,
        )  # fmt: skip
    report = run.stdout[-12000:] + run.stderr[-4000:]
    assert run.returncode == 0, report
    found = re.search(r"(\d+) generated, (\d+) passed", run.stdout)
    assert found is not None, report
    generated, passed = map(int, found.groups())
    assert generated == passed >= 500, report
    assert "Traceback" not in server.stderr, server.stderr[-4000:]  # no exception logged
    assert "ERROR" not in server.stderr, server.stderr[-4000:]
    with open_store(tmp_path / "serve.db") as store:
        sessions = store.sessions()
    assert sessions, "the run started no session: the running-session routes went untested"
    assert {s.config["device"] for s in sessions} == {"sim"}
    assert all(s.status != "running" for s in sessions)  # stopping the server stopped them
