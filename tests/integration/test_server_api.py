"""The dashboard's REST API: every endpoint, good and bad input, a session run
through it in real time, and the operator's commands.

The truth is the library underneath: the store (read back with open_store), the workspace
builder, the protocol loader, the report and export functions.
"""

from __future__ import annotations

import io
import time
import zipfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from shapely.geometry import Polygon

from rehabarm import __version__
from rehabarm.model.bench import Setup
from rehabarm.model.subject import Subject
from rehabarm.model.workspace import build_workspaces
from rehabarm.session.protocol import builtin_protocols, load_protocol
from rehabarm.store import open_store
from serverkit import (
    CSRF,
    SAMPLES,
    TINY,
    add_subject,
    client,
    protocols_dir,
    start,
    wait_ended,
    wait_until,
)


def test_health_and_protocols(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        health = c.get("/api/health").json()
        assert health == {
            "version": __version__,
            "device": "sim",
            "db": f"sqlite:///{tmp_path / 'dash.db'}",
            "session_running": False,
        }
        protocols = {p["name"]: p for p in c.get("/api/protocols").json()}
        assert set(protocols) == {*builtin_protocols(), "tiny", "long"}
        want = load_protocol("experiment2")
        assert protocols["experiment2"]["description"] == want.description
        assert protocols["experiment2"]["phases"] == [
            {"name": p.name, "task": p.task, "rounds": p.rounds, "learner": p.learner}
            for p in want.phases
        ]
        assert protocols["tiny"]["phases"] == [
            {"name": "reach", "task": "reach", "rounds": 2, "learner": "none"}
        ]


def test_subjects_create_read_update(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        assert c.get("/api/subjects").json() == []
        rom = {"left": {"elbow_flexion_deg": [0.0, 120.0]}}
        made = add_subject(c, affected_side="left", fm_ue=40.0, rom=rom)
        assert made == {
            "id": made["id"],
            "pseudonym": "S01",
            "height_mm": 1765.0,
            "affected_side": "left",
            "fm_ue": 40.0,
            "rom": rom,
        }
        other = add_subject(c, pseudonym="S02", height_mm=1600)
        assert (other["affected_side"], other["fm_ue"], other["rom"]) == ("none", 66.0, None)
        assert c.get("/api/subjects").json() == [made, other]
        assert c.get(f"/api/subjects/{made['id']}").json() == made
        body = {"pseudonym": "S01", "height_mm": 1800.0, "affected_side": "right", "fm_ue": 30}
        r = c.put(f"/api/subjects/{made['id']}", json=body, headers=CSRF)
        assert r.status_code == 200, r.text
        assert r.json() == {"id": made["id"], **body, "fm_ue": 30.0, "rom": None}
        with open_store(tmp_path / "dash.db") as store:  # what the store holds
            stored = store.subject(made["id"])
        assert stored.pseudonym == "S01"
        assert stored.config == {
            "height_mm": 1800.0,
            "affected_side": "right",
            "fm_ue": 30.0,
        }


@pytest.mark.parametrize(
    ("body", "status", "words"),
    [
        ({"height_mm": 1765}, 422, ["pseudonym", "required"]),
        ({"pseudonym": "S09"}, 422, ["height_mm", "required"]),
        (
            {"pseudonym": "S09", "height_mm": 900},
            422,
            ["height_mm = 900", "1000 <= height_mm <= 2300"],
        ),
        ({"pseudonym": "S09", "height_mm": 2400}, 422, ["height_mm = 2400", "2300"]),
        ({"pseudonym": "S09", "height_mm": "1765"}, 422, ["height_mm = '1765'"]),
        (
            {"pseudonym": "S09", "height_mm": 1765, "fm_ue": 70},
            422,
            ["fm_ue = 70", "0 <= fm_ue <= 66"],
        ),
        ({"pseudonym": "S09", "height_mm": 1765, "affected_side": "up"}, 422, ["affected_side"]),
        ({"pseudonym": "Jane Doe", "height_mm": 1765}, 422, ["pseudonym = 'Jane Doe'"]),
        ({"pseudonym": "S09", "height_mm": 1765, "name": "Jane"}, 422, ["name: unknown field"]),
        (
            {"pseudonym": "S09", "height_mm": 1765, "fm_ue": 40},
            422,
            ["fm_ue = 40", "affected side"],
        ),
        (
            {
                "pseudonym": "S09",
                "height_mm": 1765,
                "rom": {"left": {"elbow_flexion_deg": [0, 200]}},
            },
            422,
            ["rom.left.elbow_flexion_deg", "170"],
        ),
        (
            {"pseudonym": "S09", "height_mm": 1765, "rom": {"left": {"elbow_deg": [0, 100]}}},
            422,
            ["rom.left.elbow_deg", "unknown key"],
        ),
        ({"pseudonym": "S01", "height_mm": 1765}, 409, ["'S01' is taken"]),
    ],
)
def test_bad_subjects_are_refused_with_the_field(
    tmp_path: Path, body: dict, status: int, words: list[str]
) -> None:
    with client(tmp_path) as c:
        first = add_subject(c)
        for method, url in (("post", "/api/subjects"), ("put", f"/api/subjects/{first['id']}")):
            if method == "put" and status == 409:
                continue  # its own pseudonym: fine on an update
            r = getattr(c, method)(url, json=body, headers=CSRF)
            assert r.status_code == status, (method, r.text)
            detail = r.json()["detail"]
            assert isinstance(detail, str)
            for word in words:
                assert word in detail, (method, detail)
        assert c.get("/api/subjects").json() == [first]  # nothing changed


def test_bad_bodies_and_unknown_subjects(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        made = add_subject(c)
        add_subject(c, pseudonym="S02")
        r = c.post(
            "/api/subjects",
            content=b"{not json",
            headers={**CSRF, "content-type": "application/json"},
        )
        assert (r.status_code, r.json()["detail"]) == (422, "the body is not valid JSON")
        r = c.put(
            f"/api/subjects/{made['id']}",
            json={"pseudonym": "S02", "height_mm": 1765},
            headers=CSRF,
        )
        assert r.status_code == 409
        assert "'S02' is taken" in r.json()["detail"]
        for url in ("/api/subjects/99", "/api/subjects/99/workspace"):
            r = c.get(url)
            assert r.status_code == 404
            assert "no subject with id 99" in r.json()["detail"]
        r = c.put("/api/subjects/99", json={"pseudonym": "S09", "height_mm": 1765}, headers=CSRF)
        assert r.status_code == 404
        r = c.get("/api/subjects/abc")
        assert r.status_code == 422
        assert "subject_id = 'abc'" in r.json()["detail"]


def test_workspace_is_the_builders_and_cached(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        made = add_subject(c, height_mm=1765.0)
        began = time.perf_counter()
        got = c.get(f"/api/subjects/{made['id']}/workspace").json()
        first_s = time.perf_counter() - began
        began = time.perf_counter()
        assert c.get(f"/api/subjects/{made['id']}/workspace").json() == got
        assert time.perf_counter() - began < first_s  # the cache, not a second build
    want = build_workspaces(Subject(height_mm=1765.0), Setup(), samples=SAMPLES, seed=0)
    for side in ("left", "right"):
        boundary = np.asarray(got[side]["boundary_mm"])
        np.testing.assert_allclose(boundary, want[side].boundary_mm)
        poly = Polygon(boundary)
        assert got[side]["area_mm2"] == pytest.approx(poly.area, rel=1e-9)
        np.testing.assert_allclose(got[side]["centroid_mm"], [poly.centroid.x, poly.centroid.y])
    assert got["targets_mm"] == {
        "left": [[-400.0, 200.0], [-230.0, 50.0]],
        "right": [[400.0, 200.0], [230.0, 50.0]],
    }


def test_a_protocol_looser_than_the_robot_is_refused_before_anything_is_stored(
    tmp_path: Path,
) -> None:
    """The robot's limits are the bench's (the server's setup): a protocol that asks for more,
    and every protocol on a robot that allows less, is refused (422) naming the limit."""
    folder = protocols_dir(tmp_path)
    loose = TINY.replace('"tiny"', '"loose"').replace(
        "[[phases]]", "[limits]\nmax_force_n = 499.0\n[[phases]]"
    )
    (folder / "loose.toml").write_text(loose, encoding="utf-8")
    slow = Setup.from_mapping({"limits": {"max_k": 0.05}})
    with client(tmp_path, protocols=folder, setup=slow) as c:
        made = add_subject(c)
        for name, words in [
            ("loose", "limits.max_force_n = 499.0: at most the robot's cap, 80 N"),
            ("tiny", "phases.0.k = 0.08: at most the robot's largest admittance, limits.max_k"),
        ]:
            r = c.post("/api/sessions", json={"subject_id": made["id"], "protocol": name},
                       headers=CSRF)  # fmt: skip
            assert r.status_code == 422, r.text
            assert words in r.json()["detail"]
        assert c.get("/api/sessions").json() == []


def test_bad_session_starts(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        made = add_subject(c)
        cases = [
            ({"subject_id": 99, "protocol": "tiny"}, 404, "no subject with id 99"),
            ({"subject_id": made["id"], "protocol": "nope"}, 404, "protocol 'nope' not found"),
            ({"subject_id": made["id"], "protocol": "tiny", "device": "tcp://x"}, 422, "device"),
            ({"protocol": "tiny"}, 422, "subject_id: required field is missing"),
            ({"subject_id": made["id"]}, 422, "protocol: required field is missing"),
        ]
        for body, status, words in cases:
            r = c.post("/api/sessions", json=body, headers=CSRF)
            assert r.status_code == status, r.text
            assert words in r.json()["detail"]
        assert c.get("/api/sessions").json() == []
        for url in ("/api/sessions/7", "/api/sessions/7/report", "/api/sessions/7/export"):
            r = c.get(url)
            assert r.status_code == 404, url
            assert "no session with id 7" in r.json()["detail"]
        for name in ("pause", "resume", "stop", "reset"):
            r = c.post(f"/api/sessions/current/{name}", headers=CSRF)
            assert r.status_code == 409
            assert r.json()["detail"] == f"{name}: no session is running"
        r = c.post("/api/estop", headers=CSRF)
        assert (r.status_code, r.json()["detail"]) == (409, "estop: no session is running")
        r = c.post("/api/sessions/current/explode", headers=CSRF)
        assert r.status_code == 404
        assert c.get("/api/live/latest").status_code == 204
        assert c.get("/api/sessions/current").json() == {
            "running": False,
            "session_id": None,
            "round": None,
            "of": None,
            "phase": None,
            "state": None,
            "status": None,
        }


@pytest.mark.slow
def test_a_session_runs_to_the_end_and_its_results_are_served(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        made = add_subject(c, affected_side="left", fm_ue=40.0)
        began = time.monotonic()
        session_id = start(c, made["id"])
        r = c.post(
            "/api/sessions", json={"subject_id": made["id"], "protocol": "tiny"}, headers=CSRF
        )
        assert r.status_code == 409
        assert f"session {session_id} is running" in r.json()["detail"]
        assert c.get("/api/health").json()["session_running"] is True
        now = wait_until(c, lambda n: n["state"] is not None)
        assert (now["running"], now["session_id"], now["of"], now["phase"]) == (
            True,
            session_id,
            2,
            "reach",
        )
        assert c.get("/api/live/latest").json()["session_id"] == session_id
        r = c.get(f"/api/sessions/{session_id}/report/index.html")
        assert r.status_code == 409  # no report while it runs
        done = wait_ended(c)
        wall_s = time.monotonic() - began
        assert wall_s >= 2.6  # real time: 2 x (1 + 0.3) s
        assert (done["status"], done["session_id"]) == ("finished", session_id)
        listed = c.get("/api/sessions").json()
        assert [(s["id"], s["status"], s["rounds"], s["subject"]) for s in listed] == [
            (session_id, "finished", 2, "S01")
        ]
        detail = c.get(f"/api/sessions/{session_id}").json()
        with open_store(tmp_path / "dash.db") as store:
            rounds = store.rounds(session_id)
            events = store.events(session_id)
            info = store.session(session_id)
            samples = store.samples(session_id)
        assert info.config["fm_ue"] == {"left": 40.0, "right": 66.0}
        assert info.subject == "S01"
        assert [r["index"] for r in detail["rounds"]] == [r.index for r in rounds] == [0, 1]
        for row, record in zip(detail["rounds"], rounds, strict=True):
            for side in ("left", "right"):
                want = record.sides[side]
                got = row["sides"][side]
                assert got["k"] == want.k
                assert got["measured"]["peak_speed_m_s"] == want.measured["peak_speed_m_s"]
                assert got["desired"]["duration_s"] == 1.0
                assert got["mean_force_human_n"] == pytest.approx(want.mean_force_human_n)
        assert [(e["kind"], e["cause"]) for e in detail["events"]] == [
            (e.kind, e.cause) for e in events
        ]

        r = c.get(f"/api/sessions/{session_id}/report", follow_redirects=False)
        assert r.status_code == 307
        assert r.headers["location"] == f"/api/sessions/{session_id}/report/index.html"
        page = c.get(r.headers["location"])
        assert page.status_code == 200
        assert "S01" in page.text
        figures = [w.split('"')[0] for w in page.text.split('src="')[1:]]
        assert figures, "the report shows figures"
        png = c.get(f"/api/sessions/{session_id}/report/{figures[0]}")
        assert (png.status_code, png.content[:8]) == (200, b"\x89PNG\r\n\x1a\n")
        assert c.get(f"/api/sessions/{session_id}/report/..%2Fx").status_code == 404

        r = c.get(f"/api/sessions/{session_id}/export?format=parquet")
        assert (r.status_code, r.headers["content-type"]) == (200, "application/zip")
        archive = zipfile.ZipFile(io.BytesIO(r.content))
        names = sorted(archive.namelist())
        assert names == [
            f"session-{session_id}/{n}"
            for n in ("events.parquet", "rounds.parquet", "samples.parquet", "session.json")
        ]
        table = pq.read_table(io.BytesIO(archive.read(f"session-{session_id}/samples.parquet")))
        assert table.equals(samples)
        r = c.get(f"/api/sessions/{session_id}/export?format=csv")
        assert (
            f"session-{session_id}/samples.csv" in zipfile.ZipFile(io.BytesIO(r.content)).namelist()
        )
        r = c.get(f"/api/sessions/{session_id}/export?format=xml")
        assert r.status_code == 422
        assert "format = 'xml'" in r.json()["detail"]


def _command(c, name: str, url: str | None = None) -> dict:  # type: ignore[no-untyped-def]
    r = c.post(url or f"/api/sessions/current/{name}", headers=CSRF)
    assert r.status_code == 200, (name, r.text)
    return r.json()


@pytest.mark.slow
def test_pause_resume_estop_reset_stop_of_a_running_session(tmp_path: Path) -> None:
    """A reset is applied at once or refused at once (409, with the supervisor's reason); it
    never starts motion: after it the robot holds until the operator's resume. Every operator
    event carries the time it took effect on the loop's clock."""
    with client(tmp_path) as c:
        made = add_subject(c)
        session_id = start(c, made["id"], "long")
        wait_until(c, lambda n: n["state"] == "running")
        r = c.post("/api/sessions/current/reset", headers=CSRF)
        assert r.status_code == 409  # nothing to reset
        assert "reset refused in state running: no fault to reset" in r.json()["detail"]
        # pause a round's end, its reach done: a virtual subject paused mid-reach pushes on
        # towards its target for as long as the robot holds it, and a resume waits for it
        wait_until(c, lambda n: (n["round"] or 0) >= 1)
        time.sleep(2.8)  # of the round's 3.5 s (a 2 s reach, 3 s allowed, 0.5 s rest)
        assert _command(c, "pause") == {"ok": True, "state": "paused"}
        wait_until(c, lambda n: n["state"] == "paused")
        resume_when_released(c)
        wait_until(c, lambda n: n["state"] == "running")
        assert _command(c, "estop", "/api/estop") == {"ok": True, "state": "fault"}
        fault = wait_until(c, lambda n: n["state"] == "fault")
        assert fault["running"] is True  # waiting for the operator
        r = c.post("/api/sessions/current/resume", headers=CSRF)
        assert r.status_code == 409  # a resume before the reset
        assert "reset it first" in r.json()["detail"]
        time.sleep(0.5)  # the operator looks before pressing reset
        assert _command(c, "reset") == {"ok": True, "state": "idle"}
        wait_until(c, lambda n: n["state"] == "idle")
        time.sleep(1.5)  # the robot holds: the session does not go on by itself
        assert c.get("/api/sessions/current").json()["state"] == "idle"
        resume_when_released(c)
        wait_until(c, lambda n: n["state"] == "running", timeout_s=10.0)
        assert _command(c, "stop") == {"ok": True, "state": "stopping"}
        done = wait_ended(c)
        assert done["status"] == "aborted"
        info = c.get(f"/api/sessions/{session_id}").json()
        assert info["status"] == "aborted"
        assert "stopped by the operator" in info["reason"]
        operator = [e for e in info["events"] if e["kind"] == "operator"]
        assert [e["cause"] for e in operator] == [
            "Pause", "Resume", "EStop", "Reset", "Resume", "Stop"]  # fmt: skip
        times = [e["time_s"] for e in operator[:-1]]  # the stop has no loop time of its own
        assert times == sorted(times)
        estop, reset = operator[2], operator[3]
        fault_event = next(e for e in info["events"] if e["kind"] == "fault")
        assert fault_event["cause"] == "EStop"
        assert estop["time_s"] == fault_event["time_s"]  # the e-stop took effect at that tick
        assert reset["time_s"] > estop["time_s"] + 0.45  # the loop's time when it took effect
        statuses = [r["status"] for r in info["rounds"]]
        assert "faulted" in statuses
        assert statuses.count("done") >= 1


def resume_when_released(c) -> None:  # type: ignore[no-untyped-def]
    """Resume; the supervisor refuses while a hand pushes (the small-force check)."""
    until = time.monotonic() + 5.0
    while True:
        r = c.post("/api/sessions/current/resume", headers=CSRF)
        if r.status_code == 200 or time.monotonic() > until:
            break
        assert r.status_code == 409, r.text
        assert "a handle is being pushed" in r.json()["detail"], r.text
        time.sleep(0.1)
    assert r.json() == {"ok": True, "state": "running"}
