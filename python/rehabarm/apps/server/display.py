"""The subject's display: what the person at the robot sees, pushed to ``/display``.

One display per station (:class:`~rehabarm.session.display.DisplayLink`): it connects to
``/ws/display`` (``?session=ID`` to check it shows that session), tells its canvas size
(``size``) and answers each frame it draws with an ``ack``. The hub sends:

* ``frame`` at ``rate_hz`` (60 Hz by default): both handles [mm] and the supervisor's state,
  read from the loop's latest tick (:meth:`rehabarm.control.loop.ControlLoop.latest`), so a
  frame waits for no telemetry drain; ``tick_unix_s`` is when that tick began (its monotonic
  time on the wall clock), so that the page can measure the latency to its drawing;
* ``calibration``: the bench's screen map for the canvas (:mod:`rehabarm.model.display`);
* ``scene`` at each round's start: its number, phase and each side's targets (start, goal; a
  trace's path), and, as the protocol's ``[display]`` says, the workspace and the field's zone;
* ``countdown`` before a round, ``result`` after it (knowledge of results: the speed profile
  against the minimum-jerk one and the indicators against the desired, as the protocol's
  ``display.feedback`` says, never after an assessment phase), and ``status`` (waiting,
  running, finished, aborted);
* ``refused`` (then the socket closes) for a session that does not exist or has ended, or a
  second display.
"""

from __future__ import annotations

import collections
import contextlib
import json
import logging
import math
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from typing import Any

from shapely.geometry import Polygon

from rehabarm.apps.server.live import Broadcaster, Client, LiveHub, paced
from rehabarm.apps.server.messages import STATE_NAMES
from rehabarm.control.tasks import Reach, Trace
from rehabarm.errors import InputError
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES
from rehabarm.model.workspace import Workspace
from rehabarm.session.display import DisplayLink, DisplaySettings
from rehabarm.session.events import Countdown, RoundFinished, RoundStarted, SessionEvent
from rehabarm.session.protocol import Protocol
from rehabarm.session.records import RoundRecord

__all__ = ["DisplayHub", "closeness"]

log = logging.getLogger("rehabarm.server")
INDICATORS = ("peak_speed_m_s", "smoothness", "duration_s")
#: Frames a second: a 60 Hz screen's. 120 Hz halves the worst age of the frame a redraw finds,
#: but measured no lower median and missed the latency goal on a loaded machine, where 60 Hz met
#: it (docs/performance.md, "The subject's display").
DEFAULT_RATE_HZ = 60.0
RATE_RANGE_HZ = (30.0, 500.0)
LATENCIES = 20_000  #: the most recent acknowledged frames whose latency is kept


def closeness(measured: float | None, desired: float | None) -> float | None:
    """How near an indicator came to its desired value, 0 to 100: ``100 (1 - |m/d - 1|)``,
    0 at or beyond twice (or none of) the desired; None without both values."""
    if measured is None or desired is None or not desired or not math.isfinite(measured):
        return None
    return 100.0 * max(0.0, 1.0 - abs(measured / desired - 1.0))


def _point_mm(x_m: float, y_m: float) -> list[float] | None:
    """A handle's position [mm], or None when the sensor gave no finite one (JSON has no NaN)."""
    if not (math.isfinite(x_m) and math.isfinite(y_m)):
        return None
    return [x_m * 1e3, y_m * 1e3]


def _mm(points_m: Any) -> list[list[float]]:
    return [[float(x) * 1e3, float(y) * 1e3] for x, y, *_ in points_m]


class DisplayHub(Broadcaster):
    """The station's display (module docstring).

    Parameters
    ----------
    setup : Setup
        The bench: its ``[display]`` calibration maps the device frame to the screen.
    live : LiveHub
        The dashboard's hub, whose buffers hold the current round's speed profile.
    latest : callable() -> dict or None
        The running session loop's latest tick (None: no loop).
    rate_hz : float or None
        Frames a second (None: DEFAULT_RATE_HZ); InputError outside RATE_RANGE_HZ.
    """

    def __init__(
        self,
        setup: Setup,
        live: LiveHub,
        latest: Callable[[], Mapping[str, Any] | None],
        rate_hz: float | None = None,
    ) -> None:
        rate_hz = DEFAULT_RATE_HZ if rate_hz is None else float(rate_hz)
        lo, hi = RATE_RANGE_HZ
        if not lo <= rate_hz <= hi:
            raise InputError(f"display rate {rate_hz:g} Hz: expected {lo:g} to {hi:g} Hz")
        self.setup, self.live, self.latest, self.rate_hz = setup, live, latest, rate_hz
        self.link = DisplayLink()
        self.settings = DisplaySettings()
        self.session_id: int | None = None
        self.status = "waiting"
        #: tick -> drawn [s] of the session's latest acknowledged frames
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=LATENCIES)
        self._lock = threading.Lock()
        self._client: Client | None = None
        self._client_id: str | None = None
        self._sent: dict[int, float] = {}  #: seq -> tick_unix_s of the frames in flight
        self._seq = 0
        self._scene: str | None = None
        self._workspaces: Mapping[str, Workspace] = {}
        self._d0_mm = 0.0
        self.errors = 0  #: frames and events that failed (logged)

    # -- the event loop side ----------------------------------------------------------------
    def attach(self, session: int | None, known: Callable[[int], str | None]) -> Client:
        """A display connects; `known(id)` says why a session cannot be shown (None: it can).
        InputError (its message for the screen) for a session it cannot show or a second
        display."""
        if session is not None and (session != self.session_id or self.status != "running"):
            why = known(session)
            if why is not None:
                raise InputError(why)
            if session != self.session_id:
                raise InputError(f"session {session} is not running on this station")
        client_id = uuid.uuid4().hex
        self.link.connect(client_id)  # DisplayBusyError for a second display
        client = Client(size=32)
        with self._lock:
            self._client, self._client_id = client, client_id
        client.put(self._status_message(), droppable=False)
        if self._scene is not None and self.status == "running":
            client.put(self._scene, droppable=False)
        return client

    def detach(self, client: Client) -> None:
        with self._lock:
            if self._client is not client:
                return
            client_id, self._client, self._client_id = self._client_id, None, None
        if client_id is not None:
            self.link.disconnect(client_id)

    def receive(self, client: Client, text: str) -> None:
        """A message from the display: ``size`` (its canvas) or ``ack`` (a frame drawn).
        Anything else, or a value out of range, is ignored: the display commands nothing."""
        with self._lock:
            if client is not self._client:
                return
            client_id = self._client_id
        try:
            message = json.loads(text)
            kind = message["type"]
            if kind == "ack":
                seq = int(message["seq"])
                drawn = float(message["drawn_unix_s"])
                assert client_id is not None
                self.link.ack(client_id)
                tick = self._sent.pop(seq, None)
                if tick is not None and math.isfinite(drawn):
                    self.latencies_s.append(drawn - tick)
            elif kind == "size":
                width, height = int(message["width_px"]), int(message["height_px"])
                screen = self.setup.display.screen_map(self.setup, width, height)
                client.put(json.dumps({"type": "calibration", **screen.as_json()}), False)
        except (KeyError, TypeError, ValueError, OverflowError, InputError):
            return

    async def run(self) -> None:
        """A frame of the latest tick at rate_hz while a display is connected. A failure is
        logged and counted, and the next frame tried: the frames never stop for good."""
        async for _ in paced(self.rate_hz):
            try:
                self._frame()
            except Exception:  # the display's trouble must not end its frames
                self.errors += 1
                log.exception("display frame failed")

    def _frame(self) -> None:
        """Send the display a frame of the loop's latest tick (none without both)."""
        client = self._client
        row = self.latest() if client is not None else None
        if client is None or row is None:
            return
        self._seq += 1
        tick_unix_s = float(row["tick_monotonic_s"]) + time.time() - time.monotonic()
        self._sent[self._seq] = tick_unix_s
        if len(self._sent) > 256:  # the oldest unacknowledged frame is forgotten (seq order)
            del self._sent[next(iter(self._sent))]
        code = int(row["state"])
        frame = {
            "type": "frame",
            "seq": self._seq,
            "tick_unix_s": tick_unix_s,
            "state": STATE_NAMES[code] if 0 <= code < len(STATE_NAMES) else "fault",
            "left_mm": _point_mm(row["left_x_m"], row["left_y_m"]),
            "right_mm": _point_mm(row["right_x_m"], row["right_y_m"]),
        }
        client.put(json.dumps(frame), droppable=True)

    def _publish(self, text: str) -> None:
        """Send `text` to the display from any thread, in order."""
        loop, client = self._loop, self._client
        if loop is None or loop.is_closed() or client is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(client.put, text, False)

    def _status_message(self, reason: str = "") -> str:
        return json.dumps(
            {"type": "status", "status": self.status, "session_id": self.session_id,
             "reason": reason}
        )  # fmt: skip

    # -- the session thread side -------------------------------------------------------------
    def begin(
        self, session_id: int | None, protocol: Protocol, workspaces: Mapping[str, Workspace]
    ) -> None:
        """A session starts: its protocol (its display settings, the field's d0) and the
        subject's workspaces."""
        self.session_id, self._workspaces = session_id, workspaces
        self.latencies_s.clear()
        self.settings, self._d0_mm = protocol.display, protocol.field.d0_mm
        self.status, self._scene = "running", None
        self._publish(self._status_message())

    def end(self, status: str, reason: str) -> None:
        self.status, self._scene = status, None
        self._publish(self._status_message(reason))

    def on_event(self, event: SessionEvent) -> None:
        """The runner's events (after the LiveHub's: its buffers hold the round's profile), on
        the session's thread. It never raises: the display's trouble must not end a session
        (a display that shows nothing is lost, and the session's watch pauses the robot)."""
        try:
            self._on_event(event)
        except Exception:
            self.errors += 1
            log.exception("display event %s failed", type(event).__name__)

    def _on_event(self, event: SessionEvent) -> None:
        if isinstance(event, RoundStarted):
            self._scene = json.dumps(self._scene_of(event))
            self._publish(self._scene)
        elif isinstance(event, Countdown):
            until = time.time() + event.seconds
            message = {"type": "countdown", "round": event.round, "seconds": event.seconds,
                       "until_unix_s": until}  # fmt: skip
            self._publish(json.dumps(message))
        elif isinstance(event, RoundFinished):
            result = self.result_of(event.record)
            if result is not None:
                self._publish(json.dumps(result))

    def _scene_of(self, event: RoundStarted) -> dict[str, Any]:
        planned = self.live.planned_now()
        sides: dict[str, Any] = {}
        for h, side in enumerate(SIDES):
            task = planned.tasks[h] if planned is not None else None
            sides[side] = {
                "start_mm": _mm([task.from_m])[0] if isinstance(task, Reach) else None,
                "goal_mm": _mm([task.to_m])[0] if isinstance(task, Reach) else None,
                "path_mm": _mm(task.path_m) if isinstance(task, Trace) else None,
            }
        scene: dict[str, Any] = {
            "type": "scene", "round": event.round, "of": event.of, "phase": event.phase,
            "task": planned.phase.task if planned is not None else None, "sides": sides,
        }  # fmt: skip
        s = self.settings
        for side in SIDES:
            ws = self._workspaces.get(side)
            if ws is None:
                continue
            if s.show_workspace:
                sides[side]["workspace_mm"] = ws.boundary_mm.tolist()
            if s.show_field:  # the zone where the field acts: within d0 of the boundary
                inner = Polygon(ws.boundary_mm).buffer(-self._d0_mm)
                sides[side]["field_mm"] = (
                    None if inner.is_empty or inner.geom_type != "Polygon"
                    else [list(p) for p in inner.exterior.coords]
                )  # fmt: skip
        return scene

    def result_of(self, record: RoundRecord) -> dict[str, Any] | None:
        """The knowledge of results of a finished round, as the protocol's display settings
        say (None: none after it: a fault, a trace, an assessment phase, or none asked)."""
        planned = self.live.planned_now()
        shown = set(self.settings.feedback)
        if planned is None or not self.settings.shows_feedback(
            planned.phase.task, planned.phase.assessment, record.status
        ):
            return None
        out: dict[str, Any] = {"type": "result", "round": record.index, "profile": None,
                               "indicators": None}  # fmt: skip
        if "profile" in shown:
            profiles = [p for p in self.live.profiles() if p.round == record.index]
            if profiles:
                out["profile"] = {
                    p.side: {"t_s": p.t_s, "speed_mm_s": p.speed_mm_s,
                             "desired_mm_s": p.desired_mm_s}
                    for p in profiles
                }  # fmt: skip
        if "indicators" in shown:
            out["indicators"] = {
                side: [
                    {
                        "name": key,
                        "measured": (r.measured or {}).get(key),
                        "desired": (r.desired or {}).get(key),
                        "closeness": closeness(
                            (r.measured or {}).get(key), (r.desired or {}).get(key)
                        ),
                    }
                    for key in INDICATORS
                ]
                for side, r in record.sides.items()
            }
        return out
