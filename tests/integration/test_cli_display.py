"""``rehabarm session run --display``: the subject's display of a session run from the command
line, its messages in order, and the session's end on it; a robot session waits for it."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from websockets.sync.client import connect

from emulator import start_emulator, stop_emulator
from pg import free_port

EXE = str(Path(sys.executable).with_name("rehabarm"))
#: The emulator's bench: a process without real-time priority on a shared test machine
BENCH = """\
[limits]
device_timeout_ms = 250.0
max_sample_age_ms = 100.0
"""
PROTOCOL = """
name = "cli-display"
[field]
d0_mm = 50.0    # the emulator's handles rest 90 mm inside the boundary: out of the field's range
[display]
countdown_s = 0.5
feedback_s = 0.5
[[phases]]
name = "reach"
rounds = 2
task = "reach"
k = 0.08
duration_s = 1.0
rest_s = 0.3
"""


def _start(tmp_path: Path, port: int, *args: str) -> subprocess.Popen[str]:
    (tmp_path / "p.toml").write_text(PROTOCOL, encoding="utf-8")
    command = [EXE, "session", "run", "--protocol", "p.toml", "--height-mm", "1750", "--db",
               f"sqlite:///{tmp_path / 's.db'}", "--display", "--display-port", str(port),
               "--json", *args]  # fmt: skip
    return subprocess.Popen(
        command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _show(port: int, until_s: float) -> list[dict]:
    """A display on `port`: acknowledges every frame, keeps every other message."""
    deadline = time.monotonic() + until_s
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}/ws/display", open_timeout=2)
            break
        except OSError:
            assert time.monotonic() < deadline, "the display never listened"
            time.sleep(0.1)
    seen: list[dict] = []
    with ws:
        ws.send(json.dumps({"type": "size", "width_px": 1280, "height_px": 800}))
        while time.monotonic() < deadline:
            try:
                message = json.loads(ws.recv(timeout=0.1))
            except TimeoutError:  # drawing with no new frame: the page says so every 100 ms
                ws.send(json.dumps({"type": "ack", "seq": 0, "drawn_unix_s": time.time()}))
                continue
            except Exception:  # the command ended: the server went
                break
            if message["type"] == "frame":
                ws.send(json.dumps({"type": "ack", "seq": message["seq"],
                                    "drawn_unix_s": time.time()}))  # fmt: skip
            else:
                seen.append(message)
            if message["type"] == "status" and message["status"] in ("finished", "aborted"):
                break
    return seen


def test_a_command_line_session_has_its_display(tmp_path: Path) -> None:
    port = free_port()
    proc = _start(tmp_path, port)
    try:
        seen = _show(port, 60.0)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert f"http://127.0.0.1:{port}/display" in err
    assert json.loads(out)["rounds"] == 2
    kinds = [m["type"] for m in seen]
    assert kinds[0] == "status"
    assert "calibration" in kinds
    # each round: its scene and countdown; after the first its knowledge of results
    order = [k for k in kinds if k in ("scene", "countdown", "result")]
    assert order == ["scene", "countdown", "result", "scene", "countdown", "result"], order
    assert seen[-1] == {"type": "status", "status": "finished", "session_id": 1, "reason": ""}


def test_a_robot_session_starts_once_its_display_draws(tmp_path: Path) -> None:
    (tmp_path / "bench.toml").write_text(BENCH, encoding="utf-8")
    port = free_port()
    emulator, udp, _ = start_emulator(60)
    try:
        proc = _start(tmp_path, port, "--device", f"udp://127.0.0.1:{udp}", "--setup", "bench.toml")
        time.sleep(1.0)  # the command waits for the display, the robot idle
        assert proc.poll() is None
        assert not (tmp_path / "s.db").exists()
        seen = _show(port, 60.0)
        out, err = proc.communicate(timeout=120)
    finally:
        stop_emulator(emulator)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert json.loads(out)["rounds"] == 2
    assert [m["type"] for m in seen if m["type"] == "countdown"] == ["countdown"] * 2


def test_a_robot_session_waits_for_its_display_and_ends_without_it(tmp_path: Path) -> None:
    port = free_port()
    emulator, udp, _ = start_emulator(30)
    try:
        proc = _start(tmp_path, port, "--device", f"udp://127.0.0.1:{udp}", "--display-wait-s", "1")
        _out, err = proc.communicate(timeout=60)
    finally:
        stop_emulator(emulator)
    assert proc.returncode == 2, err
    assert "no subject's display connected within 1 s" in err
    assert not (tmp_path / "s.db").exists(), "refused before the database"
    assert f"http://127.0.0.1:{port}/display" in err
    assert "Traceback" not in err
