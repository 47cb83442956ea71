"""The real-time core's tick and a simulated session, beside a numpy step-by-step peer and
cyclictest.

* **tick**: one controller tick for both handles on the simulated robot (read, safety, field,
  admittance, write, telemetry; the virtual subject included), median and p99 over 120,000
  ticks, and a 40-round session (2 minutes simulated) as fast as possible, the median of 5 runs
  with a checksum of its samples (equal checksums: bit-identical samples, to compare builds):
  the Rust benchmark ``crates/rehabarm-sim/benches/tick.rs`` (``cargo bench``), which prints
  its figures as JSON.
* **the peer**: the same closed loop written step by step with numpy (the virtual subject's
  intent, feedforward, delayed feedback, Hill limit, noise and tremor; the supervisor's force,
  speed and wall checks; the repulsive field over the boundary's edges; the backward-Euler
  admittance), run for 2 rounds and timed per tick. Not bit-identical (its own random
  numbers), the same work.
* **rehabarm simulate** end to end (workspace build, simulation, CSV) for 40 rounds.
* **the 1 kHz loop's period error** (the Rust loop thread, 5,000 ticks) beside ``cyclictest``
  (Debian's rt-tests) at the same interval, in the same run; skipped with a note when
  cyclictest is not installed (``apt-get install rt-tests``).

Run: ``make bench``. Figures go to stdout and ``bench/results/tick.json``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import benchlib
from rehabarm.assess.desired import minimum_jerk

DT = 0.001


def rust_figures() -> dict:
    out = subprocess.run(
        ["cargo", "bench", "-q", "-p", "rehabarm-sim", "--bench", "tick"],
        cwd=benchlib.REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


class NumpyLoop:
    """The closed loop, one tick at a time, in numpy (the peer)."""

    def __init__(self, seed: int) -> None:
        angles = np.linspace(0, 2 * np.pi, 90, endpoint=False)
        self.centres = np.array([[-0.33, 0.1], [0.33, 0.1]])
        self.field = [
            c + 0.30 * np.column_stack([np.cos(angles), np.sin(angles)]) for c in self.centres
        ]
        self.wall = [
            c + 0.33 * np.column_stack([np.cos(angles), np.sin(angles)]) for c in self.centres
        ]
        self.rng = np.random.default_rng(seed)
        self.x = np.array([[-0.4, 0.2], [0.4, 0.2]])
        self.v = np.zeros((2, 2))
        self.q = self.x.copy()
        self.qv = np.zeros((2, 2))
        self.history: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self.applied = np.zeros((2, 2))
        self.k_hat = np.full(2, 0.05)
        self.noise = np.zeros((2, 2))
        self.phase = self.rng.normal(size=(2, 2)) * np.pi
        self.k, self.eta, self.mass = 0.05, 530.0, 0.5

    @staticmethod
    def obstacle(poly: np.ndarray, c: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, bool]:
        a, b = poly, np.roll(poly, -1, axis=0)
        u = p - c
        n = np.hypot(*u)
        u = u / n if n > 0 else np.array([1.0, 0.0])
        sa = u[0] * (a[:, 1] - c[1]) - u[1] * (a[:, 0] - c[0])
        sb = u[0] * (b[:, 1] - c[1]) - u[1] * (b[:, 0] - c[0])
        hit = (sa > 0) != (sb > 0)
        t = sa[hit] / (sa[hit] - sb[hit])
        x = a[hit] + t[:, None] * (b[hit] - a[hit])
        s = (x - c) @ u
        k = int(np.argmin(np.abs(s - n)))
        return x[k], bool(np.count_nonzero(s > n) % 2)

    def tick(self, t: float, start: np.ndarray, end: np.ndarray, t0: float) -> None:
        # the device: robot follows the command, the subject pushes
        self.x = self.x + self.v * DT
        self.history.append((t, self.x.copy(), self.v.copy(), self.applied.copy()))
        past = [h for h in self.history[-200:] if h[0] <= t - 0.1]
        seen = past[-1] if past else self.history[0]
        force = np.zeros((2, 2))
        for h in range(2):
            pos, spd = minimum_jerk(t - t0, 1.0, 2.5)
            xd = start[h] + pos * (end[h] - start[h])
            vd = spd * (end[h] - start[h])
            push, speed = np.hypot(*seen[3][h]), np.hypot(*seen[2][h])
            if push > 0.5 and speed > 0.005:
                self.k_hat[h] += DT / 0.5 * (speed / push - self.k_hat[h])
            stiffness = min(300.0, 0.3 / (self.k_hat[h] * 0.1))
            f = vd / self.k_hat[h] + stiffness * (xd - seen[1][h]) - 10.0 * self.v[h]
            limit_v = min(np.hypot(*self.v[h]) / 1.5, 1.0)
            limit = 8.0 * (1 - limit_v) / (1 + limit_v / 0.25)
            m = np.hypot(*f)
            if m > limit:
                f = f * limit / m
            a = np.exp(-DT / 0.05)
            self.noise[h] = a * self.noise[h] + np.sqrt(1 - a * a) * self.rng.normal(size=2)
            f = (
                f
                + 0.1 * np.abs(f) * self.noise[h]
                + 0.1 * np.sin(2 * np.pi * 9 * t + self.phase[h])
            )
            force[h] = f
        self.applied = force
        # safety: force, speed, wall
        for h in range(2):
            if np.hypot(*force[h]) > 80 or np.hypot(*self.v[h]) > 1.0:
                raise RuntimeError("safety fault")
            _, inside = self.obstacle(self.wall[h], self.centres[h], self.x[h])
            if not inside:
                raise RuntimeError("wall crossed")
        # field and admittance (backward Euler, b = 1/k)
        for h in range(2):
            o, inside = self.obstacle(self.field[h], self.centres[h], self.x[h])
            d = np.hypot(*(self.x[h] - o))
            mag = 2 * self.eta * d * np.exp(-self.eta * d * d) if d <= 0.1 else 0.0
            f_rep = mag * (self.x[h] - o) / d if d > 0 else np.zeros(2)
            total = force[h] + f_rep
            b = 1.0 / self.k
            self.qv[h] = (self.mass * self.qv[h] + DT * total) / (self.mass + DT * b)
            self.v[h] = self.qv[h]


def numpy_ns_per_tick(rounds: int = 2) -> float:
    loop = NumpyLoop(seed=1)
    a = np.array([[-0.4, 0.2], [0.4, 0.2]])
    b = np.array([[-0.23, 0.05], [0.23, 0.05]])
    ticks = 0
    began = time.perf_counter()
    t = 0.0
    for r in range(rounds):
        start, end = (a, b) if r % 2 == 0 else (b, a)
        t0 = t
        for _ in range(3000):
            t += DT
            loop.tick(t, start, end, t0)
            ticks += 1
    return (time.perf_counter() - began) / ticks * 1e9


def simulate_end_to_end() -> dict:
    exe = str(Path(sys.executable).with_name("rehabarm"))
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            [
                exe,
                "simulate",
                "--height-mm",
                "1765",
                "--rounds",
                "40",
                "--k",
                "0.05",
                "--out",
                f"{tmp}/s.csv",
                "--json",
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    doc = json.loads(out)
    doc["end_to_end_factor"] = doc["simulated_s"] / doc["wall_s"]
    return doc


def cyclictest(loops: int = 5000) -> dict | None:
    if shutil.which("cyclictest") is None:
        return None
    out = subprocess.run(
        ["cyclictest", "-q", "-m", "-p", "80", "-i", "1000", "-l", str(loops), "-h", "2000"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    hist = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].isdigit():
            hist += [int(parts[0])] * int(parts[1])
    if not hist:
        return None
    lat = np.array(hist, dtype=float)
    return {"median_us": float(np.median(lat)), "p99_us": float(np.percentile(lat, 99))}


def main() -> None:
    rust = rust_figures()
    peer_ns = numpy_ns_per_tick()
    e2e = simulate_end_to_end()
    cyc = cyclictest()
    record = {
        **benchlib.environment(),
        "rust": rust,
        "numpy_ns_per_tick": peer_ns,
        "ratio_numpy_over_rust_per_tick": peer_ns / rust["session_ns_per_tick"],
        "simulate_40_rounds": e2e,
        "cyclictest": cyc,
        "goals": {
            "tick_median_under_1_us": rust["tick_median_ns"] < 1000,
            "tick_p99_under_5_us": rust["tick_p99_ns"] < 5000,
            "session_at_least_2000x": rust["session_realtime_factor"] >= 2000,
            "at_least_100x_numpy": peer_ns / rust["session_ns_per_tick"] >= 100,
            "simulate_csv_above_200x": e2e["end_to_end_factor"] > 200,
        },
    }
    benchlib.write_results("tick", record)
    print(
        f"tick (both handles, subject included): median {rust['tick_median_ns']:.0f} ns, "
        f"p99 {rust['tick_p99_ns']:.0f} ns (the clock itself: {rust['clock_ns']:.0f} ns)"
    )
    print(
        f"40-round session: {rust['session_realtime_factor']:.0f} x real time, "
        f"{rust['session_ns_per_tick']:.0f} ns a tick; numpy peer {peer_ns / 1e3:.1f} us a tick "
        f"({peer_ns / rust['session_ns_per_tick']:.0f} x slower); samples' checksum "
        f"{rust['session_rows_checksum']}"
    )
    print(
        f"rehabarm simulate, 40 rounds, CSV: {e2e['end_to_end_factor']:.0f} x real time end to "
        f"end (simulation alone {e2e['realtime_factor']:.0f} x)"
    )
    print(
        f"1 kHz loop: period median {rust['loop_period_median_us']:.1f} us, p99 "
        f"{rust['loop_period_p99_us']:.1f} us, {rust['loop_overruns']} overruns; wake-up "
        f"lateness median {rust['loop_lateness_median_us']:.1f} us, "
        f"p99 {rust['loop_lateness_p99_us']:.1f} us"
        f" (FIFO priority: {rust['loop_realtime_priority']})"
    )
    print(f"cyclictest (same run): {cyc if cyc else 'not installed (apt-get install rt-tests)'}")
    for goal, met in record["goals"].items():
        print(f"  {goal}: {'met' if met else 'MISSED'}")


if __name__ == "__main__":
    main()
