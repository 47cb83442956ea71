"""The dashboard's live stream: latency from a tick to the browser, beside HTTP polling.

``rehabarm serve`` runs a simulated session in real time (both handles reaching); the dashboard
page is open on its live view in real headless Chromium (Debian's ``/usr/bin/chromium``), so the
browser draws as a therapist's does while it measures. In that page, for each frame:

* **WebSocket** ``/ws/live`` (the dashboard's way): ``Date.now()`` at the message's receipt
  minus the frame's ``tick_unix_s`` (the wall time of the tick it shows, both clocks this
  machine's), for >= 20 s;
* **HTTP polling** (the peer): the same page fetching ``GET /api/live/latest`` every 33 ms
  (30 Hz) for as long; each frame counted once, at its first receipt.

Median and p99 of each, the frames per second that arrived, and the ratio. The goal: under
100 ms at 30 Hz. Run: ``make bench`` (or ``python bench/bench_live.py [--seconds S]``).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
from playwright.sync_api import sync_playwright

import benchlib

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]
#: Long enough for both measurements and the warm-up: 30 reaches of 2.5 s with 0.5 s rests.
PROTOCOL = """
name = "benchlive"
description = "bench_live: 30 reaches between the paper's targets, both handles"

[[phases]]
name = "reach"
rounds = 30
task = "reach"
learner = "none"
k = 0.08
duration_s = 2.5
rest_s = 0.5
"""

#: Runs in the page: collect each frame's latency [ms] from the WebSocket for `seconds`.
WEBSOCKET_JS = """
(seconds) => new Promise((done, fail) => {
  const out = { latency_ms: [], server_ms: [], seq: [] };
  const ws = new WebSocket(`ws://${location.host}/ws/live`);
  ws.onerror = () => fail(new Error("the WebSocket failed"));
  ws.onmessage = (ev) => {
    const now = Date.now();
    const msg = checkMessage(JSON.parse(ev.data));
    if (msg.type !== "frame") return;
    out.latency_ms.push(now - 1000 * msg.tick_unix_s);
    out.server_ms.push(1000 * (msg.sent_unix_s - msg.tick_unix_s));
    out.seq.push(msg.seq);
  };
  setTimeout(() => { ws.close(); done(out); }, 1000 * seconds);
})
"""

#: Runs in the page: poll GET /api/live/latest at 30 Hz for `seconds`; first receipt per frame.
POLLING_JS = """
(seconds) => new Promise((done) => {
  const out = { latency_ms: [], server_ms: [], seq: [], requests: 0, empty: 0 };
  const seen = new Set();
  let busy = false;
  const poll = async () => {
    if (busy) return;  // one request at a time, as a polling page would
    busy = true;
    out.requests += 1;
    try {
      const res = await fetch("/api/live/latest", { headers: { Accept: "application/json" } });
      const now = Date.now();
      if (res.status === 204) { out.empty += 1; return; }
      const msg = checkMessage(await res.json());
      if (seen.has(msg.seq)) return;
      seen.add(msg.seq);
      out.latency_ms.push(now - 1000 * msg.tick_unix_s);
      out.server_ms.push(1000 * (msg.sent_unix_s - msg.tick_unix_s));
      out.seq.push(msg.seq);
    } finally { busy = false; }
  };
  const timer = setInterval(poll, 1000 / 30);
  setTimeout(() => { clearInterval(timer); done(out); }, 1000 * seconds);
})
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def call(base: str, method: str, path: str, body: Any = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(base + path, data=data, method=method)
    request.add_header("Content-Type", "application/json")
    request.add_header("X-Rehabarm-Request", "1")
    with urllib.request.urlopen(request, timeout=30) as answer:
        text = answer.read().decode()
        return json.loads(text) if text else None


def serve(root: Path) -> tuple[subprocess.Popen[bytes], str]:
    """``rehabarm serve`` on a free port with a fresh database and the bench's protocol."""
    (root / "protocols").mkdir()
    (root / "protocols" / "benchlive.toml").write_text(PROTOCOL, encoding="utf-8")
    port = free_port()
    command = [sys.executable, "-c", "from rehabarm.apps.cli import main; main()", "serve"]
    command += ["--port", str(port), "--db", f"sqlite:///{root / 'bench.db'}", "--device", "sim"]
    command += ["--protocols", str(root / "protocols")]
    log = (root / "server.log").open("wb")
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    until = time.monotonic() + 60
    while time.monotonic() < until:
        if process.poll() is not None:
            break
        try:
            call(base, "GET", "/api/health")
            return process, base
        except OSError:
            time.sleep(0.2)
    process.kill()
    raise SystemExit(f"rehabarm serve did not start:\n{(root / 'server.log').read_text()}")


def process_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of process `pid` so far (/proc; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def latency_stats(latency_ms: Any, seconds: float, what: str = "arrived") -> dict[str, float]:
    """Frames, frames a second, median, p99, max and min [ms] of `latency_ms` over `seconds`."""
    lat = np.asarray(latency_ms, dtype=float)
    if lat.size < 10:
        raise SystemExit(f"only {lat.size} frames {what} in {seconds:g} s: is the session live?")
    return {
        "frames": int(lat.size),
        "frames_per_s": lat.size / seconds,
        "median_ms": float(np.median(lat)),
        "p99_ms": float(np.percentile(lat, 99)),
        "max_ms": float(lat.max()),
        "min_ms": float(lat.min()),
    }


def summary(samples: dict[str, Any], seconds: float) -> dict[str, float]:
    server = np.asarray(samples["server_ms"], dtype=float)
    return {
        **latency_stats(samples["latency_ms"], seconds),
        "server_median_ms": float(np.median(server)),  # tick -> sent, inside the server
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="each measurement [s]")
    args = parser.parse_args()
    if args.seconds < 20:
        raise SystemExit(f"--seconds {args.seconds:g}: expected at least 20 [s]")
    with tempfile.TemporaryDirectory() as tmp:
        process, base = serve(Path(tmp))
        try:
            record = run(base, args.seconds, process.pid)
        finally:
            process.terminate()
            process.wait(timeout=30)
    path = benchlib.write_results("bench_live", record)
    ws, poll = record["websocket"], record["polling"]
    print(f"{'peer':<22}{'frames/s':>9}{'median ms':>11}{'p99 ms':>9}{'max ms':>9}")
    for name, r in (("WebSocket /ws/live", ws), ("polling 30 Hz (peer)", poll)):
        print(
            f"{name:<22}{r['frames_per_s']:>9.1f}{r['median_ms']:>11.1f}"
            f"{r['p99_ms']:>9.1f}{r['max_ms']:>9.1f}"
        )
    print(
        f"polling / WebSocket: median {record['ratio_median']:.2f}, p99 {record['ratio_p99']:.2f}"
        f"; goal < 100 ms: {'met' if ws['p99_ms'] < 100 else 'NOT met'} (p99); "
        f"machine CPU {100 * record['machine_busy_share']:.0f} % busy, the server's part "
        f"{100 * record['server_cpu_share']:.0f} %; {path}"
    )


def run(base: str, seconds: float, server_pid: int) -> dict[str, Any]:
    subject = call(base, "POST", "/api/subjects", {"pseudonym": "bench", "height_mm": 1765})
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(base + "/#session")
        page.wait_for_function("document.getElementById('link-status').textContent === 'live'")
        call(base, "POST", "/api/sessions", {"subject_id": subject["id"], "protocol": "benchlive"})
        page.wait_for_function(
            "document.getElementById('state-badge').textContent === 'running'", timeout=60_000
        )
        page.wait_for_timeout(2000)  # past the first round's start
        machine0, server0 = benchlib.cpu_seconds()[0], process_cpu_s(server_pid)
        began = time.monotonic()
        ws = page.evaluate(WEBSOCKET_JS, seconds)
        poll = page.evaluate(POLLING_JS, seconds)
        wall_s = time.monotonic() - began
        machine_s = benchlib.cpu_seconds()[0] - machine0
        server_s = process_cpu_s(server_pid) - server0
        drawn = int(page.locator("#live-canvas").get_attribute("data-frames") or 0)
        state = call(base, "GET", "/api/sessions/current")
        version = browser.version
        browser.close()
    if not state["running"]:
        raise SystemExit("the session ended before the measurement did: lengthen PROTOCOL")
    call(base, "POST", "/api/sessions/current/stop")
    record: dict[str, Any] = {
        "environment": benchlib.environment(chromium=version),
        "seconds_each": seconds,
        "websocket": summary(ws, seconds),
        "polling": summary(poll, seconds),
        "polling_requests": poll["requests"],
        "polling_empty": poll["empty"],
        "dashboard_frames_drawn_by_page": drawn,
        # shares of the machine's CPU (all cores) during the measurements: all of it busy, and
        # the server's part (its simulated robot at 1 kHz included); the rest is Chromium,
        # this script and whatever else ran
        "machine_busy_share": machine_s / (wall_s * (os.cpu_count() or 1)),
        "server_cpu_share": server_s / (wall_s * (os.cpu_count() or 1)),
    }
    record["ratio_median"] = record["polling"]["median_ms"] / record["websocket"]["median_ms"]
    record["ratio_p99"] = record["polling"]["p99_ms"] / record["websocket"]["p99_ms"]
    return record


if __name__ == "__main__":
    main()
