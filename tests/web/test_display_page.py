"""The subject's display in real Chromium: what the person at the robot sees.

``rehabarm serve`` runs in a subprocess (simulated robot in real time); Playwright drives
Debian's ``/usr/bin/chromium``. The truth the page is held to: the bench's screen map computed
in Python (rehabarm.model.display) and the protocol's targets (the pixel under a target, the
cursor where its handle is), the session's events and the loop's state read over the API.
Screenshots go to tests/artifacts/display-*.png.
"""

from __future__ import annotations

import json
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from playwright.sync_api import Browser, Page

from rehabarm.model.bench import Setup
from rehabarm.session.protocol import PAPER_TARGETS_MM
from serverkit import serve

pytestmark = pytest.mark.slow  # a real browser and a session in real time

TOKEN = "display-browser-token-0123"
WIDTH, HEIGHT = 1280, 800
GOAL_RGB = (0xF0, 0xE4, 0x42)  #: the goal's colour (display.js PALETTE.goal)
LEFT_RGB = (0xE6, 0x9F, 0x00)
TIMEOUT_S = 0.5
PROTOCOL = f"""
name = "shown"
[display]
timeout_s = {TIMEOUT_S}
countdown_s = 1.0
feedback_s = 1.5
show_workspace = true
[[phases]]
name = "reach"
rounds = 4
task = "reach"
k = 0.08
duration_s = 1.5
rest_s = 0.5
"""
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"


def _call(base: str, method: str, path: str, body: Any = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(base + path, data=data, method=method)
    request.add_header("Content-Type", "application/json")
    request.add_header("X-Rehabarm-Request", "1")
    with urllib.request.urlopen(request, timeout=60) as answer:
        text = answer.read().decode()
        return json.loads(text) if text else None


def _page(browser: Browser, url: str) -> tuple[Page, list[str]]:
    page = browser.new_context(viewport={"width": WIDTH, "height": HEIGHT}).new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(url)
    return page, errors


def _wait_screen(page: Page, screen: str, timeout_s: float = 30.0) -> None:
    page.wait_for_function(
        f"window.rehabarmDisplay && window.rehabarmDisplay.screen === {json.dumps(screen)}",
        timeout=timeout_s * 1000,
    )


def _pixel(png: Path, xy: np.ndarray) -> tuple[int, int, int]:
    from PIL import Image

    with Image.open(png) as image:
        r, g, b, *_ = image.convert("RGB").getpixel((round(xy[0]), round(xy[1])))
    return r, g, b


def _near(rgb: tuple[int, int, int], want: tuple[int, int, int], tol: int = 12) -> bool:
    return all(abs(a - b) <= tol for a, b in zip(rgb, want, strict=True))


def test_a_session_on_the_display_targets_cursor_order_and_loss(
    browser: Browser, tmp_path: Path
) -> None:
    (tmp_path / "protocols").mkdir()
    (tmp_path / "protocols" / "shown.toml").write_text(PROTOCOL, encoding="utf-8")
    ARTIFACTS.mkdir(exist_ok=True)
    with serve(tmp_path, "--protocols", str(tmp_path / "protocols")) as served:
        base = f"http://127.0.0.1:{served.port}"
        page, errors = _page(browser, base + "/display")
        _wait_screen(page, "waiting")
        page.screenshot(path=ARTIFACTS / "display-waiting.png")
        subject = _call(base, "POST", "/api/subjects", {"pseudonym": "D01", "height_mm": 1765})
        body = {"subject_id": subject["id"], "protocol": "shown"}
        session = _call(base, "POST", "/api/sessions", body)["session_id"]
        _wait_screen(page, "countdown")
        page.screenshot(path=ARTIFACTS / "display-countdown.png")
        _wait_screen(page, "task")
        shot = ARTIFACTS / "display-task.png"
        page.screenshot(path=shot)

        # the goal is drawn where the protocol and the bench's calibration put it
        screen = Setup().display.screen_map(Setup(), WIDTH, HEIGHT)
        for side, sign in (("left", 1.0), ("right", -1.0)):
            goal_px = screen.to_px_mm(np.asarray(PAPER_TARGETS_MM[side][1]))
            # inside the goal's disc (30 px), outside a cursor's (19 px) were it there
            assert _near(_pixel(shot, goal_px + np.array([sign * 24.0, 0.0])), GOAL_RGB), side
            assert _pixel(shot, goal_px + np.array([sign * 45.0, 0.0])) != GOAL_RGB  # the disc ends

        # the cursor follows the handle: every drawn cursor where the screen map puts its frame
        drawn = []
        until = time.monotonic() + 1.2
        while time.monotonic() < until:
            drawn.append(page.evaluate("window.rehabarmDisplay.cursor"))
            time.sleep(0.02)
        for cursor in drawn:
            for side in ("left", "right"):
                want = screen.to_px_mm(np.asarray(cursor[f"{side}_mm"]))
                np.testing.assert_allclose(cursor[f"{side}_px"], want, atol=1e-6)
        goal = np.asarray(PAPER_TARGETS_MM["left"][1])
        away = [np.linalg.norm(np.asarray(c["left_mm"]) - goal) for c in drawn]
        assert max(away) - min(away) > 30.0, "the left cursor did not move"
        assert away[-1] < 15.0, "the left cursor did not arrive at its goal"
        assert len({c["seq"] for c in drawn}) > 30, "frames did not arrive at the screen's rate"

        # after the round: its knowledge of results, then the next countdown, then the task
        _wait_screen(page, "result")
        page.screenshot(path=ARTIFACTS / "display-result.png")
        _wait_screen(page, "countdown")
        _wait_screen(page, "task")
        history = [h["screen"] for h in page.evaluate("window.rehabarmDisplay.history")]
        first = history.index("countdown")
        assert history[first : first + 5] == ["countdown", "task", "result", "countdown", "task"]

        # the display closes during a round: the session pauses within the protocol's limit
        time.sleep(0.3)
        closed_s = time.time()
        page.context.close()
        paused_at = None
        until = time.monotonic() + 5.0
        while time.monotonic() < until and paused_at is None:
            frame = _call(base, "GET", "/api/live/latest")
            if frame is not None and frame["state"] == "paused":
                paused_at = frame["tick_unix_s"]
            time.sleep(0.01)
        assert paused_at is not None, "the session did not pause"
        # the limit, two drains and the live stream's own error (its offset errs early)
        assert paused_at - closed_s < TIMEOUT_S + 0.1, paused_at - closed_s
        pauses = [e for e in _call(base, "GET", f"/api/sessions/{session}")["events"]
                  if e["cause"] == "Pause"]  # fmt: skip
        assert pauses[0]["values"]["source"] == "display"

        # a new display: the paused screen, with what happens next
        page, more = _page(browser, base + "/display")
        _wait_screen(page, "paused")
        page.screenshot(path=ARTIFACTS / "display-paused.png")
        _call(base, "POST", "/api/sessions/current/stop")
        _wait_screen(page, "aborted")
        page.screenshot(path=ARTIFACTS / "display-ended.png")
        page.context.close()
    assert not errors + more, f"JavaScript errors in the page: {errors + more}"


def test_the_display_needs_the_token_and_names_a_session_it_cannot_show(
    browser: Browser, tmp_path: Path
) -> None:
    with serve(tmp_path, "--token", TOKEN) as served:
        base = f"http://127.0.0.1:{served.port}"
        page, errors = _page(browser, base + "/display")
        assert "needs its access token" in page.content()
        page.goto(base + f"/display?session=999&token={TOKEN}")
        assert page.url == base + "/display?session=999"
        _wait_screen(page, "refused")
        assert page.evaluate("window.rehabarmDisplay.reason") == "session 999 does not exist"
        page.screenshot(path=ARTIFACTS / "display-refused.png")
        page.goto(base + "/display")  # the cookie is kept
        _wait_screen(page, "waiting")
        page.dblclick("canvas")  # full screen on the subject's monitor, and back
        page.wait_for_function("document.fullscreenElement !== null", timeout=5000)
        page.keyboard.press("f")
        page.wait_for_function("document.fullscreenElement === null", timeout=5000)
        page.context.close()
    assert not errors, f"JavaScript errors in the page: {errors}"


def test_a_second_display_is_told_why_and_takes_over_once_the_first_goes(
    browser: Browser, tmp_path: Path
) -> None:
    with serve(tmp_path) as served:
        base = f"http://127.0.0.1:{served.port}"
        first, errors = _page(browser, base + "/display")
        _wait_screen(first, "waiting")
        second, more = _page(browser, base + "/display")
        _wait_screen(second, "refused")
        assert "another display is already showing" in second.evaluate(
            "window.rehabarmDisplay.reason")  # fmt: skip
        first.context.close()  # (a reload's earlier page goes the same way)
        _wait_screen(second, "waiting", timeout_s=10.0)
        second.context.close()
    assert not errors + more, f"JavaScript errors in the page: {errors + more}"
