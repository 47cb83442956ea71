"""Driving one loop for a session: its ticks run (granted at once when stepped, or in real time
with the session's heartbeat, ending early at a fault), a reset once a fault's cause is gone,
and a start once the hands have let go. The runner drives the session's loop with one, the
pre-training sweep its own in-silico loop with another."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehabarm.control.loop import ControlLoop
from rehabarm.errors import CommandRefusedError, SessionError

__all__ = ["LET_GO_ROUND", "LoopDriver", "Timings"]

LET_GO_ROUND = 2**32 - 1  #: a round past any schedule: the simulated subject rests
DRAIN_S = 0.02  #: how often a real-time loop's telemetry is drained (and its heartbeat sent)
Columns = dict[str, NDArray[Any]]
Faults = list[dict[str, Any]]


class Timings:
    """Wall time [s] spent in named parts of a session (the loop, the store, pre-training)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def timed(self, key: str) -> Iterator[None]:
        began = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[key] = self.seconds.get(key, 0.0) + time.perf_counter() - began


class LoopDriver:
    """Runs `loop`'s ticks for a session (module docstring); `timings` counts the time in it."""

    def __init__(self, loop: ControlLoop, timings: Timings | None = None) -> None:
        self.loop = loop
        self._timed: Callable[[str], AbstractContextManager[None]] = (
            timings.timed if timings is not None else lambda _: nullcontext()
        )
        self.now_s = 0.0  #: the loop's clock at the latest sample
        #: called after each real-time drain (the runner watches the subject's display)
        self.watch: Callable[[], None] | None = None

    def run_ticks(
        self, ticks: int, sink: Callable[[Columns], None] | None = None
    ) -> tuple[Columns, Faults]:
        """Run `ticks` ticks: granted at once (stepped), or in real time, draining every 20 ms
        with a heartbeat and ending early at a fault. Each part goes to `sink` as it arrives
        (to the store: a crash loses at most what the writer had not flushed). The rows and the
        faults raised meanwhile."""
        loop = self.loop
        if loop.mode == "stepped":
            with self._timed("loop_s"):
                rows = loop.advance(ticks)
            if sink is not None:
                sink(rows)
            self._clock(rows)
            return rows, loop.faults()
        parts: list[Columns] = []
        faults: Faults = []
        got, until = 0, time.monotonic() + ticks / loop.rate_hz + 1.0
        while got < ticks and not faults and time.monotonic() < until:
            time.sleep(DRAIN_S)
            with self._timed("loop_s"):
                loop.heartbeat()
                part = loop.drain()
                faults = loop.faults()
            if self.watch is not None:
                self.watch()
            if len(part["t_s"]) == 0:
                continue
            got += len(part["t_s"])
            parts.append(part)
            if sink is not None:
                sink(part)
        if not parts:
            raise SessionError("the loop sent no telemetry: is the device talking?")
        rows = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        self._clock(rows)
        return rows, faults

    def idle(self) -> Columns:
        """While the robot holds between rounds: the heartbeat, and what came meanwhile (one
        tick of a stepped loop)."""
        loop = self.loop
        loop.heartbeat()
        part = loop.advance(1) if loop.mode == "stepped" else loop.drain()
        self._clock(part)
        return part

    def _clock(self, rows: Columns) -> None:
        if len(rows["t_s"]):
            self.now_s = float(rows["t_s"][-1])

    def reset_when_gone(
        self, why: str, stopped: Callable[[], bool], within_s: float = 3.0
    ) -> tuple[str, float]:
        """Reset once the fault's cause is gone, trying every 100 ms for `within_s`; the state
        after it and when it took effect."""
        waited = 0.0
        while True:
            try:
                return self.loop.command_timed("reset")
            except CommandRefusedError as exc:
                if waited >= within_s or stopped():
                    raise SessionError(f"{why}, and its cause did not go ({exc})") from None
            self.run_ticks(round(0.1 * self.loop.rate_hz))
            waited += 0.1

    def start_when_released(self, within_s: float = 3.0) -> None:
        """Start once the small-force check passes (the hands have let go), within `within_s`."""
        waited = 0.0
        while True:
            try:
                self.loop.command("start")
                return
            except CommandRefusedError:
                if waited >= within_s:
                    raise
            _, faults = self.run_ticks(round(0.1 * self.loop.rate_hz))
            if faults:  # a fault meanwhile (an e-stop): starting is refused from now on
                raise CommandRefusedError(f"start refused: fault {faults[0]['cause']}")
            waited += 0.1

    def restart(self, why: str, stopped: Callable[[], bool]) -> float:
        """In silico after a fault: the subject lets go, the reset once the cause is gone, a
        tick, the arm and the start. When the reset took effect [s]."""
        self.loop.begin_round(LET_GO_ROUND)
        _, time_s = self.reset_when_gone(why, stopped)
        self.run_ticks(1)
        try:
            self.loop.command("arm")
            self.start_when_released()
        except CommandRefusedError as exc:
            raise SessionError(f"{why}, and the supervisor refused to resume ({exc})") from None
        return time_s
