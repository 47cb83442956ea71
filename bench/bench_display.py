"""The subject's display: latency from a tick to the page drawing it, beside the dashboard's stream.

``rehabarm serve --display-hz HZ`` runs a simulated session in real time (both handles
reaching, the robot's loop at 1 kHz); one headless Chromium (Debian's ``/usr/bin/chromium``)
holds two pages at once, each in its own browser context (``--shared-context``: both in one,
where the display's redraws stall for about 1 s every few seconds, see docs/performance.md), as
a station's two screens would:

* **the display** ``/display`` (1280 x 800), drawing on ``requestAnimationFrame``: for each new
  frame it draws, the page itself records the wall time after drawing minus the frame's
  ``tick_unix_s`` (the wall time of the tick it shows, both clocks this machine's) in
  ``window.rehabarmDisplay.latencies``; the bench takes those of the measurement window, and
  (from a listener on the page's WebSocket) the frames' receipt, to split the latency;
* **the dashboard** ``/`` on its live view (the peer), measured as ``bench_live.py`` does:
  ``Date.now()`` at a ``/ws/live`` message's receipt minus its ``tick_unix_s``.

Both for >= 20 s at the same time after a 3 s warm-up, for a display at 60 Hz (the goal's
rate and the default) and at 120 Hz, one server each. Median, p99 and max of each, the frames a
second drawn or received, the ratio dashboard / display at the median, and ``GET /api/display``
(the server's latency figures from the page's acks) as a cross-check; the display's redraws a
second and its longest gap between two, and whether the session's display watch paused the
robot (a display silent for 0.5 s during a round). The goal: median under 20 ms and p99 under
50 ms at 60 Hz. Run: ``python bench/bench_display.py [--seconds S] [--shared-context]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from playwright.sync_api import Browser, sync_playwright

import bench_live
import benchlib
from bench_live import CHROMIUM, CHROMIUM_ARGS, WEBSOCKET_JS, call, free_port, process_cpu_s

RATES_HZ = (60.0, 120.0)  #: the display's rates: the goal's and the default, then twice it
WARM_UP_S = 3.0
GOAL_MEDIAN_MS, GOAL_P99_MS, GOAL_RATE_HZ = 20.0, 50.0, 60.0
#: 40 reaches of 2.5 s with 0.5 s rests, no countdown nor knowledge of results between them:
#: long enough for the warm-up and the measurement, and the display shows the task throughout.
PROTOCOL = """
name = "benchdisplay"
description = "bench_display: 40 reaches between the paper's targets, both handles"

[display]
countdown_s = 0.0
feedback_s = 0.0

[[phases]]
name = "reach"
rounds = 40
task = "reach"
learner = "none"
k = 0.08
duration_s = 2.5
rest_s = 0.5
"""

#: Before the display's scripts: note each frame's tick and receipt [ms] on its WebSocket.
RECEIPT_JS = """
(() => {
  window.benchReceipts = [];
  const Native = window.WebSocket;
  window.WebSocket = class extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (ev) => {  // before the page's own onmessage
        const now = Date.now();
        const msg = JSON.parse(ev.data);
        if (msg.type === "frame") window.benchReceipts.push([1000 * msg.tick_unix_s, now]);
      });
    }
  };
})();
"""

#: In the display: where its records stand, its redraws counted from now on, its clocks.
DISPLAY_START_JS = """
() => {
  const d = window.rehabarmDisplay;
  window.benchRedraws = 0;
  window.benchGapMs = 0;
  let last = performance.now();
  const count = () => {
    const now = performance.now();
    window.benchGapMs = Math.max(window.benchGapMs, now - last);
    last = now;
    window.benchRedraws += 1;
    requestAnimationFrame(count);
  };
  requestAnimationFrame(count);
  return { latencies: d.latencies.length, receipts: window.benchReceipts.length,
           frames: d.frames, t_ms: performance.now(), now_ms: Date.now(),
           visibility: document.visibilityState,
           skew_ms: Date.now() - (performance.timeOrigin + performance.now()) };
}
"""

#: In the display: the window's latencies [s] and receipts, its redraws, its screens.
DISPLAY_END_JS = """
(start) => {
  const d = window.rehabarmDisplay;
  return { latencies: d.latencies.slice(start.latencies), all_latencies: d.latencies.slice(),
           receipts: window.benchReceipts.slice(start.receipts), frames: d.frames,
           redraws: window.benchRedraws, gap_ms: window.benchGapMs, t_ms: performance.now(),
           visibility: document.visibilityState, screens: d.history.map((h) => [h.screen, h.at_ms]),
           skew_ms: Date.now() - (performance.timeOrigin + performance.now()) };
}
"""


def serve(root: Path, rate_hz: float) -> tuple[subprocess.Popen[bytes], str]:
    """``rehabarm serve --display-hz RATE`` on 127.0.0.1, a free port, a fresh database."""
    name = f"hz{rate_hz:g}"
    (root / name / "protocols").mkdir(parents=True)
    (root / name / "protocols" / "benchdisplay.toml").write_text(PROTOCOL, encoding="utf-8")
    port = free_port()
    command = [sys.executable, "-c", "from rehabarm.apps.cli import main; main()", "serve"]
    command += ["--host", "127.0.0.1", "--port", str(port), "--device", "sim"]
    command += ["--db", f"sqlite:///{root / name / 'd.db'}", "--display-hz", f"{rate_hz:g}"]
    command += ["--protocols", str(root / name / "protocols")]
    log_path = root / name / "server.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    until = time.monotonic() + 60
    while time.monotonic() < until and process.poll() is None:
        try:
            call(base, "GET", "/api/health")
            return process, base
        except OSError:
            time.sleep(0.2)
    stop(process)
    raise SystemExit(f"rehabarm serve did not start:\n{log_path.read_text()}")


def stop(process: subprocess.Popen[bytes]) -> None:
    """End the server we started, by its pid: terminate, then kill."""
    process.terminate()
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=30)


def stats(latency_ms: Any, seconds: float) -> dict[str, float]:
    return bench_live.latency_stats(latency_ms, seconds, "drawn")


def server_style(latency_ms: list[float]) -> tuple[float, float]:
    """Median and p99 as GET /api/display computes them (its p99: the int(0.99 n)-th)."""
    lat = sorted(latency_ms)
    return float(np.median(lat)), lat[min(len(lat) - 1, int(0.99 * len(lat)))]


def measure(
    browser: Browser, root: Path, rate_hz: float, seconds: float, shared: bool
) -> dict[str, Any]:
    """One server with the display at `rate_hz`: both pages, measured at once; `shared`: both
    in one browser context (else one each)."""
    process, base = serve(root, rate_hz)
    try:
        subject = call(base, "POST", "/api/subjects", {"pseudonym": "bench", "height_mm": 1765})
        context = browser.new_context()
        other = context if shared else browser.new_context()
        display = context.new_page()
        display.set_viewport_size({"width": 1280, "height": 800})
        display.add_init_script(RECEIPT_JS)
        display.goto(base + "/display")
        display.wait_for_function("window.rehabarmDisplay !== undefined")
        until = time.monotonic() + 30
        while not call(base, "GET", "/api/display")["connected"]:
            if time.monotonic() > until:
                raise SystemExit("the display page did not connect to /ws/display")
            time.sleep(0.1)
        dashboard = other.new_page()
        dashboard.set_viewport_size({"width": 1400, "height": 1000})
        dashboard.goto(base + "/#session")
        dashboard.wait_for_function("document.getElementById('link-status').textContent === 'live'")
        body = {"subject_id": subject["id"], "protocol": "benchdisplay"}
        session_id = call(base, "POST", "/api/sessions", body)["session_id"]
        dashboard.wait_for_function(
            "document.getElementById('state-badge').textContent === 'running'", timeout=60_000
        )
        display.wait_for_function("window.rehabarmDisplay.frames > 0", timeout=30_000)
        time.sleep(WARM_UP_S)
        machine0, server0 = benchlib.cpu_seconds()[0], process_cpu_s(process.pid)
        began = time.monotonic()
        start = display.evaluate(DISPLAY_START_JS)
        ws = dashboard.evaluate(WEBSOCKET_JS, seconds)  # blocks for `seconds`; the display draws
        end = display.evaluate(DISPLAY_END_JS, start)
        wall_s = time.monotonic() - began
        machine_s = benchlib.cpu_seconds()[0] - machine0
        server_s = process_cpu_s(process.pid) - server0
        status = call(base, "GET", "/api/display")
        state = call(base, "GET", "/api/sessions/current")
        if not state["running"]:
            raise SystemExit(f"the session ended during the measurement: {state}")
        events = call(base, "GET", f"/api/sessions/{session_id}")["events"]
        call(base, "POST", "/api/sessions/current/stop")
        context.close()
        other.close()
    finally:
        stop(process)
    window_s = (end["t_ms"] - start["t_ms"]) / 1e3
    receipts = np.asarray(end["receipts"], dtype=float).reshape(-1, 2)
    page_all_ms = [1e3 * v for v in end["all_latencies"]]
    median_all, p99_all = server_style(page_all_ms)
    cores = os.cpu_count() or 1
    return {
        "rate_hz": rate_hz,
        "window_s": window_s,
        "display": stats([1e3 * v for v in end["latencies"]], window_s),
        "display_received_per_s": len(receipts) / window_s,
        "display_tick_to_receipt_median_ms": float(np.median(receipts[:, 1] - receipts[:, 0])),
        "display_redraws_per_s": end["redraws"] / window_s,
        "display_longest_redraw_gap_ms": end["gap_ms"],
        "display_visibility": [start["visibility"], end["visibility"]],
        # the screens shown since the page opened [name, s from the window's start]; a pause
        # (the robot holding) still streams frames, but says the session did not run as planned
        "display_screens": [[n, (t - start["now_ms"]) / 1e3] for n, t in end["screens"]],
        "supervisor_state_after": state["state"],
        "events": events,
        "display_pauses": [
            e["values"].get("reason", "")
            for e in events
            if e["cause"] == "DisplayLost" or e["values"].get("source") == "display"
        ],
        "display_clock_skew_ms": [start["skew_ms"], end["skew_ms"]],
        "dashboard": bench_live.summary(ws, seconds),
        "api_display": status,
        "page_whole_run": {"frames": len(page_all_ms), "median_ms": median_all, "p99_ms": p99_all},
        "machine_busy_share": machine_s / (wall_s * cores),
        "server_cpu_share": server_s / (wall_s * cores),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="each measurement [s]")
    parser.add_argument(
        "--shared-context", action="store_true", help="both pages in one browser context"
    )
    args = parser.parse_args()
    if args.seconds < 20:
        raise SystemExit(f"--seconds {args.seconds:g}: expected at least 20 [s]")
    idle0, idle_t0 = benchlib.cpu_seconds(), time.monotonic()
    time.sleep(2.0)  # how busy the machine is before the bench starts anything
    idle_share = benchlib.other_cpu_share(idle0, time.monotonic() - idle_t0)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            for rate_hz in RATES_HZ:
                rows.append(measure(browser, Path(tmp), rate_hz, args.seconds, args.shared_context))
            version = browser.version
        finally:
            browser.close()
    record: dict[str, Any] = {
        "environment": benchlib.environment(chromium=version),
        "seconds_each": args.seconds,
        "browser_contexts": 1 if args.shared_context else 2,
        "machine_busy_share_before": idle_share,
        "runs": rows,
    }
    goal = next(r for r in rows if r["rate_hz"] == GOAL_RATE_HZ)["display"]
    record["goal_met"] = goal["median_ms"] < GOAL_MEDIAN_MS and goal["p99_ms"] < GOAL_P99_MS
    record["display_pauses"] = sum(len(r["display_pauses"]) for r in rows)
    path = benchlib.write_results("bench_display", record)
    report(record, path)


def report(record: dict[str, Any], path: Path) -> None:
    env = record["environment"]
    print(
        f"{env['date']} | {env['cpu']} x {env['cpu_count']} | Python {env['python']} | "
        f"rehabarm {env['rehabarm']} ({env['rehabarm_source']}) | Chromium {env['chromium']} | "
        f"OPENBLAS_CORETYPE {env['openblas_coretype']} | machine CPU before the bench "
        f"{100 * record['machine_busy_share_before']:.0f} % busy"
    )
    head = f"{'row':<30}{'frames/s':>9}{'median ms':>11}{'p99 ms':>9}{'max ms':>9}"
    print(head)
    for r in record["runs"]:
        hz = f"{r['rate_hz']:g} Hz"
        for name, s in ((f"display /display at {hz}", r["display"]),
                        (f"dashboard /ws/live (d. {hz})", r["dashboard"])):  # fmt: skip
            print(
                f"{name:<30}{s['frames_per_s']:>9.1f}{s['median_ms']:>11.1f}"
                f"{s['p99_ms']:>9.1f}{s['max_ms']:>9.1f}"
            )
    for r in record["runs"]:
        api, page = r["api_display"], r["page_whole_run"]
        print(
            f"display at {r['rate_hz']:g} Hz: dashboard / display median "
            f"{r['dashboard']['median_ms'] / r['display']['median_ms']:.2f}; received "
            f"{r['display_received_per_s']:.1f}/s, tick -> receipt median "
            f"{r['display_tick_to_receipt_median_ms']:.1f} ms; redraws "
            f"{r['display_redraws_per_s']:.1f}/s, longest gap "
            f"{r['display_longest_redraw_gap_ms']:.0f} ms ({'/'.join(r['display_visibility'])}); "
            f"clock skew {r['display_clock_skew_ms'][1]:.1f} ms; machine CPU "
            f"{100 * r['machine_busy_share']:.0f} % busy, the server's part "
            f"{100 * r['server_cpu_share']:.0f} %"
        )
        print(
            f"  GET /api/display (whole run, from acks): {api['frames_drawn']} frames, median "
            f"{api['latency_median_ms']:.1f} ms, p99 {api['latency_p99_ms']:.1f} ms, rate "
            f"{api['rate_hz']:g} Hz; the page's own, whole run: {page['frames']} frames, "
            f"median {page['median_ms']:.1f} ms, p99 {page['p99_ms']:.1f} ms"
        )
        for why in r["display_pauses"]:
            print(f"  the display watch paused the robot: {why}")
        screens = ", ".join(f"{n} {t:+.1f} s" for n, t in r["display_screens"])
        print(f"  screens (from the window's start): {screens}")
    verdict = "met" if record["goal_met"] else "NOT met"
    pauses = record["display_pauses"]
    print(
        f"goal at {GOAL_RATE_HZ:g} Hz (median < {GOAL_MEDIAN_MS:g} ms, p99 < {GOAL_P99_MS:g} ms):"
        f" {verdict}; the display paused the robot {pauses} time(s); "
        f"{record['browser_contexts']} browser context(s); {path}"
    )


if __name__ == "__main__":
    main()
