"""The dashboard's live stream: /ws/live during a real-time simulated session, and the
hub's queues under a client that does not read.

Truth: the session's stored rounds and the subject's workspace (the API's, itself checked
against the builder), the minimum-jerk closed form for the desired profile (Eq 16-17: peak
1.875 L / D at half time), wall-clock timing measured here.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rehabarm.apps.server.live import LiveHub
from rehabarm.apps.server.messages import MESSAGES
from rehabarm.session.events import SamplesArrived
from rehabarm.session.records import SAMPLE_SCHEMA
from serverkit import CSRF, WS, add_subject, client, start

L_M = math.dist((-400.0, 200.0), (-230.0, 50.0)) * 1e-3  #: the tiny protocol's reach


def _collect(ws: Any, until_status: str = "finished", limit: int = 5000) -> list[dict]:
    got = []
    for _ in range(limit):
        msg = ws.receive_json()
        got.append(msg)
        if msg["type"] == "session" and msg["status"] != "running":
            break
    assert got[-1] == {**got[-1], "type": "session", "status": until_status}, got[-1]
    return got


@pytest.mark.slow
def test_a_session_streams_frames_profiles_rounds_and_its_end(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        made = add_subject(c)
        workspace = c.get(f"/api/subjects/{made['id']}/workspace").json()
        with c.websocket_connect(WS) as ws:
            hello = ws.receive_json()
            assert hello == {"type": "hello", "version": hello["version"], "device": "sim"}
            session_id = start(c, made["id"])
            got = _collect(ws)
        rounds = c.get(f"/api/sessions/{session_id}").json()["rounds"]
    for msg in got:  # every message has its model's fields, and only those
        assert set(msg) == set(MESSAGES[msg["type"]].model_fields), msg["type"]
    kinds = [m["type"] for m in got]
    assert kinds[:2] == ["session", "workspace"]
    assert got[0] == {
        "type": "session",
        "session_id": session_id,
        "status": "running",
        "reason": "",
    }
    assert got[1]["subject_id"] == made["id"]
    for side in ("left", "right"):
        assert got[1][side]["boundary_mm"] == workspace[side]["boundary_mm"]

    frames = [m for m in got if m["type"] == "frame"]
    sent = np.array([f["sent_unix_s"] for f in frames])
    rate_hz = (len(frames) - 1) / (sent[-1] - sent[0])
    assert rate_hz >= 30.0, rate_hz
    # steady, no long gaps: 0.25 s was seen once in a full suite on 2 loaded cores (the session's
    # 1 kHz thread and the test's own client share them); a stall of seconds is the defect
    assert np.diff(sent).max() < 0.5
    seqs = [f["seq"] for f in frames]
    assert seqs == sorted(seqs)
    assert len(set(seqs)) == len(seqs)
    assert {f["session_id"] for f in frames} == {session_id}
    assert {f["of"] for f in frames} == {2}
    assert [r for r in dict.fromkeys(f["round"] for f in frames)] == [0, 1]  # counters advance
    assert {f["state"] for f in frames} <= {"ready", "running"}
    t = [f["t_s"] for f in frames]
    assert t == sorted(t)
    assert t[-1] - t[0] > 2.0  # the whole session (3.6 s) is shown
    for side in ("left", "right"):
        x = np.array([f["sides"][side]["x_mm"] for f in frames])
        assert np.ptp(x) > 100.0  # the reach of 170 mm in x is seen moving
        assert len(np.unique(x)) > 0.8 * len(x)
    reach = [f for f in frames if f["round"] == 0 and f["state"] == "running"]
    assert reach[0]["sides"]["left"]["target_mm"] == [-230.0, 50.0]
    assert reach[0]["sides"]["right"]["target_mm"] == [230.0, 50.0]
    back = [f for f in frames if f["round"] == 1]
    assert back[-1]["sides"]["left"]["target_mm"] == [-400.0, 200.0]
    latency = np.array([f["sent_unix_s"] - f["tick_unix_s"] for f in frames])
    assert latency.min() >= -1e-3
    assert np.median(latency) < 0.1, np.median(latency)

    profiles = [m for m in got if m["type"] == "profile"]
    assert {p["side"] for p in profiles} == {"left", "right"}
    assert {p["round"] for p in profiles} == {0, 1}
    for p in profiles:
        assert len(p["t_s"]) == len(p["speed_mm_s"]) == len(p["desired_mm_s"]) <= 300
        tau = np.clip(np.asarray(p["t_s"]) / 1.0, 0.0, 1.0)
        want = L_M / 1.0 * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) * 1e3
        np.testing.assert_allclose(p["desired_mm_s"], want, atol=1e-9)
    last = [p for p in profiles if p["round"] == 0][-1]
    assert max(last["desired_mm_s"]) == pytest.approx(1.875 * L_M * 1e3, rel=0.02)
    assert max(last["speed_mm_s"]) > 100.0  # the hand moved

    streamed = [m for m in got if m["type"] == "round"]
    assert [r["index"] for r in streamed] == [0, 1]
    assert [{k: v for k, v in r.items() if k != "type"} for r in streamed] == rounds
    assert kinds.index("round") < len(kinds) - 1  # before the end
    assert got[-1] == {
        "type": "session",
        "session_id": session_id,
        "status": "finished",
        "reason": "",
    }


@pytest.mark.slow
def test_an_estop_is_streamed_as_events_and_the_end_as_aborted(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        made = add_subject(c)
        with c.websocket_connect(WS) as ws:
            assert ws.receive_json()["type"] == "hello"
            start(c, made["id"], "long")
            while True:  # wait for the reach to run
                msg = ws.receive_json()
                if msg["type"] == "frame" and msg["state"] == "running":
                    break
            assert c.post("/api/estop", headers=CSRF).json() == {"ok": True, "state": "fault"}
            events, states, rounds = [], [], []
            while len(events) < 2 or "fault" not in states:  # the frames say fault too
                msg = ws.receive_json()
                if msg["type"] == "event":
                    events.append(msg)
                elif msg["type"] == "frame":
                    states.append(msg["state"])
                elif msg["type"] == "round":  # the faulted round ends at its fault
                    rounds.append(msg)
            assert (events[0]["kind"], events[0]["cause"]) == ("operator", "EStop")
            assert (events[1]["kind"], events[1]["cause"]) == ("fault", "EStop")
            assert events[1]["round"] == 0
            assert "fault" in states
            assert c.post("/api/sessions/current/stop", headers=CSRF).status_code == 200
            got = _collect(ws, until_status="aborted")
    assert "stopped by the operator" in got[-1]["reason"]
    faulted = rounds + [m for m in got if m["type"] == "round"]
    assert faulted[0]["status"] == "faulted"


def _part(t0: float, n: int = 20) -> dict[str, np.ndarray]:
    part = {name: np.zeros(n) for name in SAMPLE_SCHEMA.names if name != "round"}
    part["t_s"] = t0 + np.arange(1, n + 1) * 1e-3
    part["state"] = np.full(n, 2, dtype=np.uint8)
    part["left_x_m"] = part["t_s"] * 0.1
    return part


class _Round:
    phase = type("Phase", (), {"is_reach": False})()
    tasks = (("trace", [], 0.1, 0.0), ("trace", [], 0.1, 0.0))


def test_a_client_that_does_not_read_loses_old_frames_and_slows_nobody() -> None:
    async def scenario() -> tuple[list[Any], Any, float, int]:
        hub = LiveHub("test", "sim", rate_hz=40.0, queue_size=8)
        await hub.start()
        stuck = hub.register()  # never read
        reader = hub.register()
        hub.active = True
        with hub._lock:
            hub._now.plan = [_Round()]
            hub._now.round = 0
        stop = threading.Event()
        calls: list[float] = []

        def session_thread() -> None:  # the runner's events at 50 Hz, as in real time
            t = 0.0
            while not stop.is_set():
                began = time.perf_counter()
                hub.on_event(SamplesArrived(0, _part(t)))
                calls.append(time.perf_counter() - began)
                t += 0.02
                time.sleep(0.02)

        thread = threading.Thread(target=session_thread)
        thread.start()
        got = []
        began = time.monotonic()
        while time.monotonic() - began < 1.5:
            got.append(await reader.get())
        hub.publish_soon('{"type": "event"}')  # a control message reaches the stuck one too
        await asyncio.sleep(0.05)
        stop.set()
        thread.join()
        await hub.stop()
        return got, stuck, max(calls), hub.callback_errors

    got, stuck, slowest_s, errors = asyncio.run(scenario())
    frames = [g for g in got if '"frame"' in g]
    assert len(frames) >= 30 * 1.5 * 0.9  # the reader got its 40 Hz
    assert slowest_s < 0.005  # the session thread never waited on a client
    assert len(stuck.items) == 8  # bounded
    assert stuck.dropped > 40
    texts = [text for _, text in stuck.items]
    assert '{"type": "event"}' in texts
    assert '"hello"' in texts[0]  # kept: only frames and profiles are dropped
    seqs = [int(t.split('"seq":')[1].split(",")[0]) for t in texts if '"frame"' in t]
    assert seqs == sorted(seqs)
    assert seqs[-1] > 40  # the newest frames kept, the oldest dropped
    assert errors == 0
