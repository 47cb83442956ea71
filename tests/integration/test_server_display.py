"""The subject's display's server side: its socket's refusals, the token, and the pause of a
session whose display goes, within the protocol's limit (the display's fault-injection test).

The truth is the display's own rule (rehabarm.session.display): the robot's loop holds within
``timeout_s`` and two drains of the display's last acknowledgement; the loop's latest tick
says when it took effect."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
from starlette.websockets import WebSocketDisconnect

from rehabarm.model.bench import Setup
from serverkit import CSRF, add_subject, client, protocols_dir, start, wait_ended, wait_until

TOKEN = "display-token-0123456789"
DISPLAY = "ws://127.0.0.1:8000/ws/display"
#: Reaches of 2 s with a short countdown and feedback: a round is on when the display goes.
WATCHED = """
name = "watched"
[display]
timeout_s = 0.3
countdown_s = 0.5
feedback_s = 0.5
[[phases]]
name = "reach"
rounds = 3
task = "reach"
k = 0.08
duration_s = 2.0
rest_s = 0.5
"""


def _protocols(tmp_path: Path) -> Path:
    folder = protocols_dir(tmp_path)
    (folder / "watched.toml").write_text(WATCHED, encoding="utf-8")
    return folder


def _refused(ws, retry: bool = False) -> str:  # type: ignore[no-untyped-def]
    message = ws.receive_json()
    assert message["type"] == "refused", message
    assert message["retry"] is retry, message  # a busy station only: it may be a reload
    with pytest.raises(WebSocketDisconnect) as closed:
        ws.receive_json()
    assert closed.value.code == 4409
    return str(message["reason"])


def test_a_display_of_no_session_or_a_second_display_is_told_why(tmp_path: Path) -> None:
    with client(tmp_path) as c:
        with c.websocket_connect(f"{DISPLAY}?session=999") as ws:
            assert _refused(ws) == "session 999 does not exist"
        with c.websocket_connect(f"{DISPLAY}?session=abc") as ws:
            assert "expected a session's number" in _refused(ws)
        with c.websocket_connect(DISPLAY) as first:
            waiting = {"type": "status", "status": "waiting", "session_id": None, "reason": ""}
            assert first.receive_json() == waiting
            first.send_text(json.dumps({"type": "size", "width_px": 1280, "height_px": 800}))
            calibration = first.receive_json()
            want = Setup().display.screen_map(Setup(), 1280, 800).as_json()
            assert calibration == {"type": "calibration", **want}
            for junk in ("{", "[]", '{"type": "ack", "seq": "x"}', '{"type": "size"}', "null"):
                first.send_text(junk)  # ignored: the display commands nothing
            with c.websocket_connect(DISPLAY) as second:
                assert "another display is already showing" in _refused(second, retry=True)
            assert c.get("/api/display").json()["connected"] is True
        page = c.get("/display")
        assert page.status_code == 200
        assert "display.js" in page.text


def test_the_display_needs_the_token_when_the_server_has_one(tmp_path: Path) -> None:
    with client(tmp_path, token=TOKEN) as c:
        assert c.get("/display").status_code == 401
        with pytest.raises(WebSocketDisconnect):
            c.websocket_connect(DISPLAY).__enter__()
        login = c.get(f"/display?session=3&token={TOKEN}", follow_redirects=False)
        assert login.status_code == 303
        assert login.headers["location"] == "/display?session=3"  # the token not left in it
        assert login.headers["set-cookie"].startswith(f"rehabarm_token={TOKEN};")
        assert c.get("/display?token=wrong", follow_redirects=False).status_code == 401
        with c.websocket_connect(DISPLAY, headers={"Authorization": f"Bearer {TOKEN}"}) as ws:
            assert ws.receive_json()["type"] == "status"


def test_a_display_that_goes_during_a_round_pauses_the_session_within_its_limit(
    tmp_path: Path,
) -> None:
    with client(tmp_path, protocols=_protocols(tmp_path)) as c:
        ctx = c.app.state.ctx  # type: ignore[attr-defined]
        subject = add_subject(c)
        drawing = threading.Event()
        drawing.set()
        types: list[str] = []

        with c.websocket_connect(DISPLAY) as ws:

            def draw() -> None:  # the page's acknowledgements at 60 Hz
                while drawing.is_set():
                    ws.send_text(json.dumps({"type": "ack", "seq": 0, "drawn_unix_s": time.time()}))
                    time.sleep(1 / 60)

            def read() -> None:
                try:
                    while True:
                        types.append(ws.receive_json()["type"])
                except Exception:  # closed
                    return

            acker = threading.Thread(target=draw, daemon=True)
            reader = threading.Thread(target=read, daemon=True)
            acker.start()
            reader.start()
            session_id = start(c, subject["id"], "watched")
            wait_until(c, lambda now: now["state"] == "running" and now["round"] == 1)
            time.sleep(1.0)  # round 1 moving
            drawing.clear()
            acker.join()
            stopped_s = time.monotonic()  # the last acknowledgement was sent before this
            loop = ctx.manager.runner.loop
            held = None
            while time.monotonic() < stopped_s + 3.0:
                row = loop.latest()
                if row is not None and row["state"] == 3:  # paused
                    held = row["tick_monotonic_s"]
                    break
                time.sleep(0.001)
        assert held is not None, "the session did not pause"
        # the limit (0.3 s) and two of the runner's 20 ms drains
        assert held - stopped_s <= 0.3 + 0.04 + 0.02, held - stopped_s
        assert {"scene", "countdown", "frame", "status"} <= set(types)
        assert types.index("countdown") < len(types) - 1
        # gone: a resume is refused with the reason, the session ends when stopped
        answer = c.post("/api/sessions/current/resume", headers=CSRF)
        assert answer.status_code == 409, answer.text
        assert "display" in answer.json()["detail"]
        # back and drawing: the therapist's resume goes on (the virtual subject let go)
        with c.websocket_connect(DISPLAY) as again:
            for _ in range(10):
                again.send_text(json.dumps({"type": "ack", "seq": 0, "drawn_unix_s": time.time()}))
                time.sleep(0.02)
            answer = c.post("/api/sessions/current/resume", headers=CSRF)
            assert answer.status_code == 200, answer.text
            assert answer.json()["state"] == "running"
            c.post("/api/sessions/current/stop", headers=CSRF)
            while c.get("/api/sessions/current").json()["running"]:
                again.send_text(json.dumps({"type": "ack", "seq": 0, "drawn_unix_s": time.time()}))
                time.sleep(0.02)
        wait_ended(c)
        events = c.get(f"/api/sessions/{session_id}").json()["events"]
        pauses = [e for e in events if e["cause"] == "Pause"]
        assert pauses
        assert pauses[0]["values"]["source"] == "display"
        assert "acknowledged no frame" in pauses[0]["values"]["reason"] or (
            "disconnected" in pauses[0]["values"]["reason"]
        )


def test_a_robot_session_without_the_display_its_protocol_requires_is_refused(
    tmp_path: Path,
) -> None:
    with client(tmp_path) as c:
        subject = add_subject(c)
        body = {"subject_id": subject["id"], "protocol": "tiny", "device": "udp://127.0.0.1:9"}
        answer = c.post("/api/sessions", json=body, headers=CSRF)
        assert answer.status_code == 422, answer.text
        assert "needs the subject's display on a robot (display.required)" in answer.json()[
            "detail"]  # fmt: skip
        assert c.get("/api/sessions").json() == []  # nothing stored, nothing moved
