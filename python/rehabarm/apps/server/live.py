"""The dashboard's live stream: the runner's events -> frames -> WebSocket clients.

The session thread calls :meth:`LiveHub.on_event` with the runner's events
(:mod:`rehabarm.session.events`): samples go
into a latest-value slot under a lock (never a wait on the event loop), rounds, events and the
session's start and end are serialised there and handed to the loop with
``call_soon_threadsafe``. On the loop, one task sends a ``frame`` at a steady ``rate_hz``
(40 Hz) while a session runs, and a ``profile`` per side at ``profile_hz`` (5 Hz) while a
round runs. Each client has its own bounded queue and sender task: a slow client loses its
oldest frames and profiles (rounds, events and session messages are kept while any frame can
go instead), never slowing the session or the other clients.

``tick_unix_s`` (the wall time of the tick a frame shows): the runner drains the loop every
20 ms, so a part's last tick happened just before it arrived; the offset from loop time to wall
time is the smallest (arrival - last tick time) of the last 5 s of parts, and a frame's
``tick_unix_s`` is its ``t_s`` plus that offset. It errs early by at most the fastest drain's
delay, so a latency measured from it errs low by as much.
"""

from __future__ import annotations

import abc
import asyncio
import collections
import contextlib
import logging
import math
import threading
import time
from collections.abc import AsyncIterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from fastapi import WebSocket, WebSocketDisconnect

from rehabarm.apps.server.messages import (
    STATE_NAMES,
    BoundaryOnly,
    EventMsg,
    Frame,
    Hello,
    Profile,
    RoundMsg,
    SessionMsg,
    Side,
    WorkspaceMsg,
)
from rehabarm.assess.desired import minimum_jerk
from rehabarm.control.tasks import Reach
from rehabarm.model.subject import SIDES
from rehabarm.session.events import (
    EventRecorded,
    RoundFinished,
    RoundStarted,
    SamplesArrived,
    SessionEvent,
)
from rehabarm.session.records import EventRecord, RoundRecord

__all__ = ["Broadcaster", "Client", "LiveHub", "paced", "round_row", "send_all"]

log = logging.getLogger("rehabarm.server")
PROFILE_POINTS = 300  #: the most points of a profile message
PROFILE_EVERY = 10  #: keep every 10th sample of a round's speed (1 kHz -> 100 Hz)
OFFSET_WINDOW_S = 5.0


def _num(x: Any) -> float | None:
    """A finite float, or None (JSON has no NaN)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def round_row(record: RoundRecord) -> dict[str, Any]:
    """A RoundRecord as the fields of messages.RoundRow."""

    def indicators(d: dict[str, Any] | None) -> dict[str, Any] | None:
        if d is None:
            return None
        return {k: _num(d.get(k)) for k in ("peak_speed_m_s", "smoothness", "duration_s")}

    return {
        "index": record.index,
        "phase": record.phase,
        "task": record.task,
        "level": record.level,
        "status": record.status,
        "started_s": record.started_s,
        "duration_s": record.duration_s,
        "sides": {
            s: {
                "k": _num(r.k),
                "eta_per_m2": _num(r.eta_per_m2),
                "desired": indicators(r.desired),
                "measured": indicators(r.measured),
                "mean_force_human_n": _num(r.mean_force_human_n),
                "deviation_m": _num(r.deviation_m),
            }
            for s, r in record.sides.items()
        },
    }


async def paced(rate_hz: float) -> AsyncIterator[None]:
    """Yield at `rate_hz` on the event loop's clock; after a stall, go on from now (no burst
    to catch up)."""
    loop = asyncio.get_running_loop()
    period = 1.0 / rate_hz
    next_at = loop.time()
    while True:
        next_at += period
        delay = next_at - loop.time()
        if delay < -period:
            next_at = loop.time()
        await asyncio.sleep(max(0.0, delay))
        yield


class Broadcaster(abc.ABC):
    """A task on the server's event loop (:meth:`run`), started and stopped with the app."""

    _loop: asyncio.AbstractEventLoop | None = None
    _task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        """Start :meth:`run` on the running loop."""
        self._loop = asyncio.get_running_loop()
        self._task = asyncio.create_task(self.run())

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        self._task = None

    @abc.abstractmethod
    async def run(self) -> None:
        """What runs on the loop until stopped."""


class Client:
    """One WebSocket client's queue: bounded, dropping its oldest frame or profile first."""

    def __init__(self, size: int = 64) -> None:
        self.size = size
        self.items: collections.deque[tuple[bool, str]] = collections.deque()
        self.ready = asyncio.Event()
        self.dropped = 0

    def put(self, text: str, droppable: bool) -> None:
        if len(self.items) >= self.size:
            for i, (can_drop, _) in enumerate(self.items):
                if can_drop:
                    del self.items[i]
                    break
            else:
                self.items.popleft()
            self.dropped += 1
        self.items.append((droppable, text))
        self.ready.set()

    async def get(self) -> str:
        while not self.items:
            self.ready.clear()
            await self.ready.wait()
        return self.items.popleft()[1]


@dataclass
class _Now:
    """What the session thread last told (under LiveHub._lock)."""

    session_id: int | None = None
    plan: list[Any] = field(default_factory=list)  #: the runner's PlannedRounds
    round: int | None = None  #: planned round
    phase: str | None = None
    row: dict[str, float] | None = None  #: the latest sample
    samples_round: int | None = None  #: the stored round the buffers hold
    t0: float = 0.0  #: loop time of that round's first sample
    speed: dict[str, list[np.ndarray]] = field(default_factory=dict)
    times: list[np.ndarray] = field(default_factory=list)
    offsets: collections.deque[tuple[float, float]] = field(default_factory=collections.deque)


class LiveHub(Broadcaster):
    """Runner callbacks in, WebSocket messages out (module docstring)."""

    def __init__(
        self,
        version: str,
        device: str,
        rate_hz: float = 40.0,
        profile_hz: float = 5.0,
        queue_size: int = 64,
    ) -> None:
        self.version, self.device = version, device
        self.rate_hz, self.profile_hz, self.queue_size = rate_hz, profile_hz, queue_size
        self.clients: set[Client] = set()
        self.active = False  #: a session runs
        self.seq = 0
        self.callback_errors = 0
        self._lock = threading.Lock()
        self._now = _Now()
        self._greeting: list[str] = []  #: the session and workspace messages, for late clients

    # -- the event loop side ----------------------------------------------------------------
    def hello(self) -> list[str]:
        """The first messages of a new client: hello, then the running session's."""
        first = Hello(version=self.version, device=self.device).model_dump_json()
        return [first, *(self._greeting if self.active else [])]

    def register(self) -> Client:
        client = Client(self.queue_size)
        for text in self.hello():
            client.put(text, droppable=False)
        self.clients.add(client)
        return client

    def unregister(self, client: Client) -> None:
        self.clients.discard(client)

    def _publish(self, text: str, droppable: bool = False) -> None:
        for client in list(self.clients):
            client.put(text, droppable)

    async def run(self) -> None:
        """A frame at rate_hz while a session runs, profiles at profile_hz."""
        every = max(1, round(self.rate_hz / self.profile_hz))
        n = 0
        async for _ in paced(self.rate_hz):
            if not self.active:
                continue
            frame = self.frame(advance=True)
            if frame is not None:
                self._publish(frame.model_dump_json(), droppable=True)
            n += 1
            if n % every == 0:
                for profile in self.profiles():
                    self._publish(profile.model_dump_json(), droppable=True)

    # -- reading the latest values (any thread) ----------------------------------------------
    def frame(self, advance: bool = False) -> Frame | None:
        """The frame of the latest sample (None before any); `advance` numbers a new one."""
        with self._lock:
            now = self._now
            row = now.row
            if row is None:
                return None
            planned = now.plan[now.round] if now.round is not None else None
            offset = min(o for _, o in now.offsets) if now.offsets else 0.0
            session_id, rnd, phase = now.session_id, now.round, now.phase
            of = len(now.plan) or None
        if advance:
            self.seq += 1
        sides = {}
        for h, s in enumerate(SIDES):
            task = planned.tasks[h] if planned is not None else None
            target = [v * 1e3 for v in task.to_m] if isinstance(task, Reach) else None
            sides[s] = Side(
                x_mm=row[f"{s}_x_m"] * 1e3,
                y_mm=row[f"{s}_y_m"] * 1e3,
                speed_mm_s=math.hypot(row[f"{s}_vx_m_s"], row[f"{s}_vy_m_s"]) * 1e3,
                f_human_n=[row[f"{s}_fx_human_n"], row[f"{s}_fy_human_n"]],
                f_rep_n=[row[f"{s}_fx_rep_n"], row[f"{s}_fy_rep_n"]],
                k=row[f"{s}_k"],
                eta_per_m2=row[f"{s}_eta_per_m2"],
                inside=bool(row[f"{s}_inside"]),
                target_mm=target,
            )
        code = int(row["state"])
        return Frame(
            seq=self.seq,
            session_id=session_id,
            round=rnd,
            of=of,
            phase=phase,
            state=STATE_NAMES[code] if 0 <= code < len(STATE_NAMES) else "fault",
            t_s=row["t_s"],
            tick_unix_s=row["t_s"] + offset,
            sent_unix_s=time.time(),
            sides=sides,
        )

    def planned_now(self) -> Any | None:
        """The runner's PlannedRound that runs (or last ran), None before the first."""
        with self._lock:
            now = self._now
            return now.plan[now.round] if now.round is not None else None

    def state(self) -> dict[str, Any]:
        """{"session_id", "round", "of", "phase", "state"} now (state None before a sample)."""
        with self._lock:
            now = self._now
            code = None if now.row is None else int(now.row["state"])
            return {
                "session_id": now.session_id,
                "round": now.round,
                "of": len(now.plan) or None,
                "phase": now.phase,
                "state": None if code is None else STATE_NAMES[min(code, 4)],
                "t_s": None if now.row is None else now.row["t_s"],
                "stored_round": now.samples_round,
            }

    def profiles(self) -> list[Profile]:
        """The current round's speed so far per side, beside the desired minimum-jerk one."""
        with self._lock:
            now = self._now
            if now.samples_round is None or not now.times or now.round is None:
                return []
            t = np.concatenate(now.times)
            speeds = {s: np.concatenate(now.speed[s]) for s in SIDES}
            planned = now.plan[now.round]
            index = now.samples_round
        pick = np.unique(np.linspace(0, len(t) - 1, min(len(t), PROFILE_POINTS)).astype(int))
        t = t[pick]
        desired = None
        reach = planned.tasks[0]
        if isinstance(reach, Reach):
            duration = reach.duration_s
            distance = float(planned.phase.distance_m)
            desired = (minimum_jerk(t, distance, duration)[1] * 1e3).tolist()
        return [
            Profile(
                round=index,
                side=s,
                t_s=t.tolist(),
                speed_mm_s=(speeds[s][pick] * 1e3).tolist(),
                desired_mm_s=desired,
            )
            for s in SIDES
        ]

    # -- the session thread side -------------------------------------------------------------
    def begin(self, session_id: int, plan: list[Any], subject_id: int, workspaces: Any) -> None:
        """A session starts: its plan (the runner's rounds) and the subject's workspaces."""
        with self._lock:
            self._now = _Now(session_id=session_id, plan=list(plan))
        start = SessionMsg(session_id=session_id, status="running", reason="")
        ws = WorkspaceMsg(
            subject_id=subject_id,
            left=BoundaryOnly(boundary_mm=workspaces["left"].boundary_mm.tolist()),
            right=BoundaryOnly(boundary_mm=workspaces["right"].boundary_mm.tolist()),
        )
        self._greeting = [start.model_dump_json(), ws.model_dump_json()]
        self.active = True
        for text in self._greeting:
            self.publish_soon(text)

    def end(
        self, session_id: int | None, status: Literal["running", "finished", "aborted"], reason: str
    ) -> None:
        """The session ended (finished or aborted)."""
        self.active = False
        msg = SessionMsg(session_id=session_id, status=status, reason=reason)
        self.publish_soon(msg.model_dump_json())

    def on_event(self, event: SessionEvent) -> None:
        """The runner's events (the session thread). It never raises: a fault of the dashboard
        must not end a session, so a failure is logged and counted."""
        try:
            if isinstance(event, SamplesArrived):
                self._samples(event.round, event.columns)
            elif isinstance(event, RoundStarted):
                with self._lock:
                    self._now.round, self._now.phase = event.round, event.phase
            elif isinstance(event, RoundFinished):
                self.publish_soon(RoundMsg(**round_row(event.record)).model_dump_json())
            elif isinstance(event, EventRecorded):
                self.publish_soon(event_message(event.event).model_dump_json())
        except Exception:  # the session goes on whatever the dashboard's trouble (docstring)
            self.callback_errors += 1
            log.exception("live event %s failed", type(event).__name__)

    def _samples(self, round_index: int | None, part: Mapping[str, Any]) -> None:
        arrived = time.time()
        t = np.asarray(part["t_s"], dtype=float)
        if len(t) == 0:
            return
        last = {k: float(v[-1]) for k, v in part.items()}
        with self._lock:
            now = self._now
            now.row = last
            now.offsets.append((arrived, arrived - last["t_s"]))
            while now.offsets and now.offsets[0][0] < arrived - OFFSET_WINDOW_S:
                now.offsets.popleft()
            if round_index is None:  # between rounds (the robot holds): no round's profile
                return
            index = round_index
            if now.samples_round != index:
                now.samples_round, now.t0 = index, float(t[0])
                now.times, now.speed = [], {s: [] for s in SIDES}
            now.times.append(t[::PROFILE_EVERY] - now.t0)
            for s in SIDES:
                v = np.hypot(part[f"{s}_vx_m_s"], part[f"{s}_vy_m_s"])
                now.speed[s].append(v[::PROFILE_EVERY])

    def publish_soon(self, text: str) -> None:
        """Send `text` to every client from any thread (on the loop, in order)."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile (shutting down)
            loop.call_soon_threadsafe(self._publish, text, False)


async def send_all(ws: WebSocket, client: Client) -> None:
    """Send `client`'s queue on `ws` until the socket goes."""
    try:
        while True:
            await ws.send_text(await client.get())
    except (WebSocketDisconnect, RuntimeError, OSError):  # the client left mid-send
        return


def event_message(event: EventRecord) -> EventMsg:
    return EventMsg(
        time_s=_num(event.time_s),
        round=event.round,
        kind=event.kind,
        cause=event.cause,
        values=_jsonable(event.values),
    )


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float | np.floating):
        return _num(value)
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return value
