"""The dashboard in real Chromium: what a therapist does, through the page only.

``rehabarm serve`` runs in a subprocess on a free port with a fresh SQLite file and a tiny
protocol (short reaches, simulated robot, real time). Playwright drives Debian's
``/usr/bin/chromium`` (never ``playwright install``). The truth the page is held to is the
server's own API, read beside it with urllib. Screenshots go to tests/artifacts/.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import Browser, Page, expect

pytestmark = pytest.mark.slow  # a real browser and sessions in real time: about a minute

#: Four rounds of 1.2 s reaches and 0.3 s rests: about 6 s of simulated robot in real time.
TINY_PROTOCOL = """
name = "tiny"
description = "browser tests: four short reaches between the paper's targets"

[display]
required = false  # the emulated robot of test_device_lost_is_shown has no subject to see one

[[phases]]
name = "reach"
rounds = 4
task = "reach"
learner = "none"
k = 0.08
duration_s = 1.2
rest_s = 0.3
"""
ROUNDS = 4


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """The running ``rehabarm serve``, with a small JSON client for the tests' truth."""

    def __init__(self, base: str, process: subprocess.Popen[str]) -> None:
        self.base = base
        self.process = process

    def call(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.base + path, data=data, method=method)
        request.add_header("Content-Type", "application/json")
        request.add_header("X-Rehabarm-Request", "1")
        try:
            with urllib.request.urlopen(request, timeout=30) as answer:
                text = answer.read().decode()
                return answer.status, json.loads(text) if text else None
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read().decode() or "null")

    def get(self, path: str) -> Any:
        status, data = self.call("GET", path)
        assert status == 200, (path, status, data)
        return data

    def wait_idle(self, timeout_s: float = 60.0) -> None:
        """Until no session runs (stopping the current one, if any)."""
        if self.get("/api/sessions/current")["running"]:
            self.call("POST", "/api/sessions/current/stop")
        until = time.monotonic() + timeout_s
        while self.get("/api/sessions/current")["running"]:
            assert time.monotonic() < until, "the session did not end"
            time.sleep(0.2)


def _start_server(root: Path, port: int) -> Server:
    """``rehabarm serve`` on `port` with the tiny protocol and a database in `root`."""
    (root / "protocols").mkdir(exist_ok=True)
    (root / "protocols" / "tiny.toml").write_text(TINY_PROTOCOL, encoding="utf-8")
    command = [sys.executable, "-c", "from rehabarm.apps.cli import main; main()", "serve"]
    command += ["--port", str(port), "--db", f"sqlite:///{root / 'dash.db'}", "--device", "sim"]
    command += ["--protocols", str(root / "protocols")]
    with (root / "server.log").open("a") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, text=True)
    base = f"http://127.0.0.1:{port}"
    until = time.monotonic() + 60
    while True:
        if process.poll() is not None:
            log_text = (root / "server.log").read_text()
            pytest.fail(f"rehabarm serve exited {process.returncode}:\n{log_text}")
        try:
            with urllib.request.urlopen(base + "/api/health", timeout=2) as answer:
                if answer.status == 200:
                    return Server(base, process)
        except OSError:
            pass
        if time.monotonic() > until:
            process.kill()
            pytest.fail(f"rehabarm serve did not answer:\n{(root / 'server.log').read_text()}")
        time.sleep(0.2)


def _stop_server(server: Server) -> None:
    server.process.terminate()
    try:
        server.process.wait(timeout=15)
    except subprocess.TimeoutExpired:
        server.process.kill()
        server.process.wait()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    running = _start_server(tmp_path_factory.mktemp("dashboard"), _free_port())
    yield running
    _stop_server(running)


@pytest.fixture
def page(browser: Browser, server: Server) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(server.base + "/")
    expect(page.locator("#link-status")).to_have_text("live", timeout=10_000)
    yield page
    context.close()
    assert not errors, f"JavaScript errors in the page: {errors}"


def _subject(server: Server, pseudonym: str, height_mm: float = 1765) -> dict[str, Any]:
    """The subject `pseudonym`, created through the API when the page has not made it."""
    for s in server.get("/api/subjects"):
        if s["pseudonym"] == pseudonym:
            return s
    status, s = server.call(
        "POST", "/api/subjects", {"pseudonym": pseudonym, "height_mm": height_mm}
    )
    assert status == 201, s
    return s


def _painted_pixels(page: Page, selector: str) -> int:
    """Pixels of a canvas that are not transparent (the canvas's own drawing)."""
    return page.eval_on_selector(
        selector,
        """c => { const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
                  let n = 0;
                  for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
                  return n; }""",
    )


def _start_in_page(page: Page, subject_id: int) -> None:
    page.click("nav a[data-view=session]")
    form = page.locator("#session-form")
    expect(form.locator("select[name=protocol] option[value=tiny]")).to_have_count(1)
    form.locator("select[name=subject_id]").select_option(str(subject_id))
    form.locator("select[name=protocol]").select_option("tiny")
    form.locator("select[name=device_kind]").select_option("sim")
    page.click("#session-start")
    expect(page.locator("#session-error")).to_be_hidden()


def _round_shown(page: Page) -> int:
    """The page's round counter "x of y" as x (0 before the first frame)."""
    text = page.locator("#live-round").inner_text()
    return int(text.split(" of ")[0]) if " of " in text else 0


def test_invalid_height_shows_the_servers_message(page: Page, server: Server, artifacts: Path):
    form = page.locator("#subject-form")
    form.locator("input[name=pseudonym]").fill("S-tall")
    form.locator("input[name=height_mm]").fill("3000")
    form.locator("button[type=submit]").click()
    error = page.locator("#subject-error")
    expect(error).to_be_visible()
    status, answer = server.call(
        "POST",
        "/api/subjects",
        {"pseudonym": "S-tall", "height_mm": 3000, "affected_side": "none", "fm_ue": 66},
    )
    assert status == 422
    detail = answer["detail"]
    shown = error.inner_text()
    assert "height_mm" in shown
    assert (detail if isinstance(detail, str) else detail[0]["msg"]) in shown
    expect(form.locator("input[name=height_mm]")).to_have_attribute("aria-invalid", "true")
    page.screenshot(path=artifacts / "dashboard_invalid_height.png", full_page=True)
    assert all(s["pseudonym"] != "S-tall" for s in server.get("/api/subjects"))


def test_create_subject_draws_its_workspaces(page: Page, server: Server, artifacts: Path):
    form = page.locator("#subject-form")
    form.locator("input[name=pseudonym]").fill("S01")
    form.locator("input[name=height_mm]").fill("1765")
    form.locator("select[name=affected_side]").select_option("left")
    form.locator("input[name=fm_ue]").fill("40")
    form.locator("button[type=submit]").click()
    expect(page.locator("#subject-saved")).to_contain_text("S01")
    stored = next(s for s in server.get("/api/subjects") if s["pseudonym"] == "S01")
    assert (stored["height_mm"], stored["affected_side"], stored["fm_ue"]) == (1765, "left", 40)
    expect(page.locator("#subject-list tbody tr", has_text="S01")).to_have_count(1)
    canvas = page.locator("#ws-canvas")
    expect(canvas).to_have_attribute("data-drawn", "1", timeout=30_000)
    expect(canvas).to_have_attribute("data-subject", str(stored["id"]))
    workspace = server.get(f"/api/subjects/{stored['id']}/workspace")
    points = len(workspace["left"]["boundary_mm"]) + len(workspace["right"]["boundary_mm"])
    assert canvas.get_attribute("data-points") == str(points)
    # the two filled workspaces cover a good part of the canvas, far more than the axes alone
    assert _painted_pixels(page, "#ws-canvas") > 0.1 * 900 * 460
    page.screenshot(path=artifacts / "dashboard_subject_workspace.png", full_page=True)


def test_live_session_updates_then_results(page: Page, server: Server, artifacts: Path):
    server.wait_idle()
    subject = _subject(server, "S02")
    _start_in_page(page, subject["id"])
    expect(page.locator("#state-badge")).to_have_text("running", timeout=30_000)
    expect(page.locator("#live-round")).to_have_text(f"1 of {ROUNDS}", timeout=10_000)
    frames = int(page.locator("#live-canvas").get_attribute("data-frames") or 0)
    first = page.locator("#left-pos").inner_text(), page.locator("#right-pos").inner_text()
    page.wait_for_timeout(500)
    later = page.locator("#left-pos").inner_text(), page.locator("#right-pos").inner_text()
    assert first[0] != later[0], (first, later)
    assert first[1] != later[1], (first, later)
    # 0.5 s at 30 Hz: about 15 frames drawn (at least 8 counted, for a loaded machine)
    assert int(page.locator("#live-canvas").get_attribute("data-frames") or 0) - frames >= 8
    assert _painted_pixels(page, "#live-canvas") > 0.05 * 900 * 460
    page.screenshot(path=artifacts / "dashboard_live.png", full_page=True)
    expect(page.locator("#live-round")).to_have_text(f"2 of {ROUNDS}", timeout=10_000)
    assert _painted_pixels(page, "#profile-canvas") > 1000  # the speed profile of a round
    page.screenshot(path=artifacts / "dashboard_live_round2.png", full_page=True)
    expect(page.locator("#session-status")).to_contain_text("finished", timeout=30_000)

    session_id = server.get("/api/sessions/current")["session_id"]
    detail = server.get(f"/api/sessions/{session_id}")
    assert detail["status"] == "finished"
    page.click("nav a[data-view=results]")
    page.locator(f"#session-list tbody tr[data-id='{session_id}']").click()
    rows = page.locator("#round-table tbody tr")
    expect(rows).to_have_count(len(detail["rounds"]))
    assert len(detail["rounds"]) >= ROUNDS
    charts = page.locator("#result-charts")
    expect(charts).to_have_attribute("data-rounds", str(len(detail["rounds"])))
    assert _painted_pixels(page, "#chart-speed") > 1000
    page.screenshot(path=artifacts / "dashboard_results.png", full_page=True)
    with page.context.expect_page() as report_tab:
        page.click("#report-link")
    report = report_tab.value
    report.wait_for_load_state()
    assert report.url.endswith(f"/api/sessions/{session_id}/report/index.html")
    assert "tiny" in report.content()
    report.screenshot(path=artifacts / "dashboard_report.png", full_page=True)
    for fmt in ("parquet", "csv"):
        href = page.locator(f"#export-{fmt}").get_attribute("href")
        answer = page.request.get(server.base + href)
        assert answer.status == 200
        assert answer.body()[:2] == b"PK"  # a zip archive


def test_estop_latches_a_fault_reset_holds_and_resume_goes_on(
    page: Page, server: Server, artifacts: Path
):
    server.wait_idle()
    subject = _subject(server, "S03", 1700)
    _start_in_page(page, subject["id"])
    expect(page.locator("#state-badge")).to_have_text("running", timeout=30_000)
    page.click("#estop")
    badge = page.locator("#state-badge")
    expect(badge).to_have_text("fault", timeout=2_000)
    expect(page.locator("#banners")).to_contain_text("Fault latched")
    assert server.get("/api/sessions/current")["state"] == "fault"
    page.wait_for_timeout(300)
    expect(badge).to_have_text("fault")  # the fault holds: frames keep saying so
    expect(page.locator("#cmd-resume")).to_be_disabled()  # reset first
    stalled = page.locator("#left-pos").inner_text()
    round_at_fault = _round_shown(page)
    page.screenshot(path=artifacts / "dashboard_estop.png", full_page=True)
    page.click("#cmd-reset")  # applied at once: the robot holds, it does not start
    expect(badge).to_have_text("idle", timeout=5_000)
    expect(page.locator("#events")).to_contain_text("faulted", timeout=10_000)
    expect(page.locator("#banners")).not_to_contain_text("Fault latched")
    expect(page.locator("#banners")).to_contain_text("Press Resume")
    page.wait_for_timeout(1_000)
    expect(badge).to_have_text("idle")  # nothing moves until the resume
    assert page.locator("#left-pos").inner_text() == stalled
    page.screenshot(path=artifacts / "dashboard_after_reset.png", full_page=True)
    page.click("#cmd-resume")
    expect(badge).to_have_text("running", timeout=10_000)
    expect(page.locator("#banners")).not_to_contain_text("Press Resume")
    page.wait_for_function(
        f"document.getElementById('left-pos').textContent !== {json.dumps(stalled)}"
    )
    page.wait_for_function(
        "n => { const t = document.getElementById('live-round').textContent;"
        " return t.includes(' of ') && parseInt(t) > n; }",
        arg=round_at_fault,
        timeout=20_000,
    )
    expect(page.locator("#events")).to_contain_text("EStop")
    page.screenshot(path=artifacts / "dashboard_after_resume.png", full_page=True)
    server.wait_idle()


def test_estop_is_on_every_view(page: Page):
    for view in ("subjects", "session", "results"):
        page.click(f"nav a[data-view={view}]")
        button = page.locator("#estop")
        expect(button).to_be_visible()
        expect(button).to_be_in_viewport()
        page.mouse.wheel(0, 2000)
        expect(button).to_be_in_viewport()


def test_the_subject_display_button_opens_the_display(page: Page, server: Server):
    with page.context.expect_page() as opened:
        page.click("#open-display")
    display = opened.value
    display.wait_for_function("window.rehabarmDisplay && window.rehabarmDisplay.screen")
    assert display.url == server.base + "/display"
    display.close()


def test_page_works_offline_and_sends_the_csrf_header(page: Page, server: Server):
    requests: list[Any] = []
    page.on("request", requests.append)
    page.reload()
    expect(page.locator("#link-status")).to_have_text("live", timeout=10_000)
    page.click("nav a[data-view=session]")
    page.click("#estop")
    page.wait_for_timeout(300)
    hosts = {r.url.split("/")[2] for r in requests}
    assert hosts == {server.base.split("/")[2]}, hosts  # nothing from any other host
    changing = [r for r in requests if r.method in ("POST", "PUT", "DELETE")]
    assert changing, "the e-stop sent no request"
    assert all(r.headers.get("x-rehabarm-request") == "1" for r in changing)


def test_connection_lost_then_reconnected(browser: Browser, tmp_path: Path, artifacts: Path):
    port = _free_port()
    first = _start_server(tmp_path, port)
    page = browser.new_page()
    try:
        page.goto(first.base + "/")
        expect(page.locator("#link-status")).to_have_text("live", timeout=10_000)
        _stop_server(first)
        expect(page.locator("#banners")).to_contain_text("Connection to the server lost")
        expect(page.locator("#link-status")).to_have_text("connection lost")
        page.screenshot(path=artifacts / "dashboard_connection_lost.png")
        second = _start_server(tmp_path, port)
        try:
            expect(page.locator("#link-status")).to_have_text("live", timeout=15_000)
            expect(page.locator("#banners")).not_to_contain_text("Connection to the server lost")
        finally:
            _stop_server(second)
    finally:
        page.close()


def test_device_lost_is_shown(page: Page, server: Server, tmp_path: Path, artifacts: Path):
    server.wait_idle()
    subject = _subject(server, "S04")
    port = _free_port()  # a free TCP port number is as good as any for UDP here
    command = [sys.executable, "-c", "from rehabarm.apps.cli import main; main()", "emulate"]
    command += ["--port", str(port)]
    with (tmp_path / "emulator.log").open("w") as log:
        emulator = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    try:
        until = time.monotonic() + 30
        while "rehabarm emulator on" not in (tmp_path / "emulator.log").read_text():
            assert emulator.poll() is None, (tmp_path / "emulator.log").read_text()
            assert time.monotonic() < until, "the emulator did not start"
            time.sleep(0.1)
        page.click("nav a[data-view=session]")
        form = page.locator("#session-form")
        expect(form.locator("select[name=protocol] option[value=tiny]")).to_have_count(1)
        form.locator("select[name=subject_id]").select_option(str(subject["id"]))
        form.locator("select[name=protocol]").select_option("tiny")
        form.locator("select[name=device_kind]").select_option("udp")
        form.locator("input[name=udp]").fill(f"udp://127.0.0.1:{port}")
        page.click("#session-start")
        expect(page.locator("#session-error")).to_be_hidden()
        expect(page.locator("#state-badge")).to_have_text("running", timeout=30_000)
        emulator.terminate()  # the robot goes silent mid-round
        banners = page.locator("#banners")
        expect(banners).to_contain_text("Device lost", timeout=30_000)
        expect(banners).to_contain_text("DeviceLinkLost")
        page.screenshot(path=artifacts / "dashboard_device_lost.png", full_page=True)
        server.wait_idle()
    finally:
        emulator.terminate()
        emulator.wait(timeout=30)
