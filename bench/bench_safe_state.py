"""Time to the safe state from the Python side, measured (docs/safety.md, "Campaigns").

The Rust campaigns measure every hazard through the controller's tick
(``crates/rehabarm-core/tests/safe_state.rs``) and end to end over UDP with the emulator
(``crates/rehabarm-sim/tests/safe_state_udp.rs``). This script measures what Python adds:

* **the software e-stop** through :class:`rehabarm.control.loop.ControlLoop` in real time, on the
  simulated robot and over UDP to ``rehabarm emulate``: ticks from the time the e-stop took
  effect (``command_timed``) to the first row in fault with a zero command, and the wall time
  of the call; then reset, arm and start, and again.
* **the dashboard's e-stop**: ``POST /api/estop`` (FastAPI's TestClient against
  :func:`rehabarm.apps.server.create_app`, a session on the simulated robot in real time): the
  request's wall time until its answer "fault" (the loop had applied it: the next tick holds);
  then reset and resume, and again. Each e-stop's operator event must carry the time of its
  fault event.
* **the emulator's own faults** (``rehabarm emulate --estop``, ``--silence``,
  ``--clock-fault freeze``) against ControlLoop over UDP: the fault's cause, the first row in
  fault holding, and for the cut link the silence at the fault (the watchdog: 20 ms).

Run: ``make fuzz`` (``python bench/bench_safe_state.py [--reps N]``). Figures go to stdout.
"""

from __future__ import annotations

import argparse
import random
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rehabarm import Setup, Subject, build_workspaces
from rehabarm.control.devices import UdpDevice
from rehabarm.control.loop import ControlLoop
from rehabarm.errors import CommandRefusedError

TESTS = Path(__file__).resolve().parents[1] / "tests"
EXE = str(Path(sys.executable).with_name("rehabarm"))
FAULT, RUNNING = 4, 2


def figures(values: list[float]) -> str:
    return f"median {statistics.median(values):.2f}, max {max(values):.2f}"


def udp(port: int) -> UdpDevice:
    """The emulator on this machine at `port`."""
    return UdpDevice(f"udp://127.0.0.1:{port}")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def holds(rows: dict[str, Any], j: int) -> bool:
    """Row `j` is in fault with a zero command on both sides."""
    cmd = [rows[f"{side}_{axis}_cmd_m_s"][j] for side in ("left", "right") for axis in ("vx", "vy")]
    return int(rows["state"][j]) == FAULT and all(v == 0.0 for v in cmd)


def run_until_running(loop: ControlLoop) -> None:
    """Reset if faulted, arm and start once the small-force check passes."""
    for _ in range(100):
        loop.heartbeat()
        loop.drain()
        loop.faults()
        state = loop.command("status")
        try:
            if state == "fault":
                loop.command("reset")
            elif state == "idle":
                loop.command("arm")
            elif state == "ready":
                loop.command("start")
            else:
                return
        except CommandRefusedError:  # while the cause goes, or a hand pushes: try again
            pass
        time.sleep(0.02)
    raise RuntimeError("the loop did not run again")


def software_estops(loop: ControlLoop, reps: int, rng: random.Random) -> tuple[list, list]:
    """`reps` e-stops at random moments: ticks to the safe state, wall ms of the call."""
    ticks, wall = [], []
    while len(ticks) < reps:
        run_until_running(loop)
        until = time.monotonic() + rng.uniform(0.05, 0.2)
        while time.monotonic() < until:
            loop.heartbeat()
            time.sleep(0.01)
        loop.drain()
        began = time.perf_counter()
        state, effect_s = loop.command_timed("estop")
        wall.append((time.perf_counter() - began) * 1e3)
        time.sleep(0.02)
        rows = loop.drain()
        loop.faults()
        assert state == "fault", state
        t = rows["t_s"]
        before = np.flatnonzero(np.isclose(t, effect_s, atol=1e-7))
        assert before.size, "the tick the e-stop took effect after"
        assert int(rows["state"][before[0]]) == RUNNING, "running until then"
        after = np.flatnonzero(t > effect_s + 1e-7)
        first = next(j for j in after if holds(rows, j))
        assert all(int(rows["state"][j]) == FAULT for j in after if j >= first)
        ticks.append(round((t[first] - effect_s) * loop.rate_hz))
    return ticks, wall


def emulator(port: int, *options: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [EXE, "emulate", "--port", str(port), "--duration-s", "120", *options],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert "rehabarm emulator on" in line, line
    return proc


def end(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    proc.communicate(timeout=10)


def emulator_faults(spaces: dict, setup: Setup, reps: int) -> None:
    cases = [
        ("EStop (input)", ("--estop", "1.0", "5"), "EStop"),
        ("DeviceLinkLost (link cut)", ("--silence", "1.0", "5"), "DeviceLinkLost"),
        ("ClockFrozen", ("--clock-fault", "freeze", "--clock-fault-at-s", "1.0"), "ClockFrozen"),
    ]
    for name, options, cause in cases:
        silences, causes = [], []
        for _ in range(reps):
            port = free_udp_port()
            proc = emulator(port, *options)
            try:
                with ControlLoop(spaces, setup, k=0.08, device=udp(port)) as loop:
                    time.sleep(0.1)
                    run_until_running(loop)
                    parts, faults = [], []
                    until = time.monotonic() + 3.0
                    while not faults and time.monotonic() < until:
                        loop.heartbeat()
                        time.sleep(0.02)
                        parts.append(loop.drain())
                        faults = loop.faults()
                    time.sleep(0.02)
                    parts.append(loop.drain())
            finally:
                end(proc)
            rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
            assert faults, f"{name}: no fault"
            causes.append(faults[0]["cause"])
            j = int(np.flatnonzero(rows["state"] == FAULT)[0])
            assert holds(rows, j), f"{name}: the first fault row holds"
            assert j == 0 or int(rows["state"][j - 1]) == RUNNING
            assert rows["t_s"][j] == faults[0]["time_s"], "the event is the fault tick's"
            if cause == "DeviceLinkLost":
                silences.append(faults[0]["silent_s"] * 1e3)
        extra = f", silence at the fault {figures(silences)} ms" if silences else ""
        ok = causes.count(cause)
        print(
            f"emulator {name:<26} {ok} of {reps} faulted as {cause}, first fault row holds{extra}"
        )
        assert ok == reps, causes


def dashboard_estops(reps: int) -> None:
    sys.path.insert(0, str(TESTS))
    import tempfile

    from serverkit import CSRF, add_subject, client, start, wait_ended, wait_until

    wall = []
    with tempfile.TemporaryDirectory(prefix="rehabarm-dash-") as tmp, client(Path(tmp)) as c:
        made = add_subject(c)
        session_id = start(c, made["id"], "long")
        last = None  # the round of the last e-stop: its second attempt runs through
        for i in range(reps):
            if i:
                assert c.post("/api/sessions/current/reset", headers=CSRF).status_code == 200
            until = time.monotonic() + 30.0
            while True:
                now = c.get("/api/sessions/current").json()
                if now["state"] == "running" and now["round"] != last:
                    break
                if now["state"] != "running":
                    c.post("/api/sessions/current/resume", headers=CSRF)  # refused while pushed
                assert now["running"], f"the session ended: {now}"
                assert time.monotonic() < until, "the session did not run again"
                time.sleep(0.05)
            last = now["round"]
            time.sleep(0.1)
            began = time.perf_counter()
            r = c.post("/api/estop", headers=CSRF)
            wall.append((time.perf_counter() - began) * 1e3)
            assert r.json() == {"ok": True, "state": "fault"}, r.text
            wait_until(c, lambda n: n["state"] == "fault")
        c.post("/api/sessions/current/stop", headers=CSRF)
        wait_ended(c)
        info = c.get(f"/api/sessions/{session_id}").json()
    estops = [
        e["time_s"] for e in info["events"] if e["kind"] == "operator" and e["cause"] == "EStop"
    ]
    faults = [e["time_s"] for e in info["events"] if e["kind"] == "fault" and e["cause"] == "EStop"]
    assert estops == faults, (estops, faults)
    print(
        f"dashboard e-stop (POST /api/estop): {reps} e-stops, request to answer 'fault' "
        f"{figures(wall)} ms (the next tick holds); each operator event at its fault's tick"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20)
    args = parser.parse_args()
    rng = random.Random(0)
    setup = Setup()
    spaces = build_workspaces(Subject(height_mm=1765), setup, samples=100_000, seed=0)
    print(f"safe state from Python: {args.reps} repetitions, the loop in real time at 1 kHz")
    with ControlLoop(spaces, setup, k=0.05, eta=530.0) as loop:
        ticks, wall = software_estops(loop, args.reps, rng)
    print(
        f"software e-stop, simulated robot: ticks from its effect to the safe state "
        f"{figures(ticks)}; the call {figures(wall)} ms"
    )
    port = free_udp_port()
    proc = emulator(port)
    try:
        with ControlLoop(spaces, setup, k=0.05, eta=530.0, device=udp(port)) as loop:
            time.sleep(0.1)
            ticks, wall = software_estops(loop, args.reps, rng)
    finally:
        end(proc)
    print(
        f"software e-stop, over UDP to rehabarm emulate: ticks from its effect to the safe "
        f"state {figures(ticks)}; the call {figures(wall)} ms"
    )
    emulator_faults(spaces, setup, max(1, args.reps // 4))
    dashboard_estops(min(5, max(1, args.reps // 4)))  # the long protocol has 6 rounds


if __name__ == "__main__":
    main()
