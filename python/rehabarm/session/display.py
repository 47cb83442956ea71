"""The subject's display as part of the session: what a protocol asks of it
(:class:`DisplaySettings`, its ``[display]`` table) and the link that tells the session whether
the display is there and drawing (:class:`DisplayLink`).

The display (``/display`` of ``rehabarm serve``, :mod:`rehabarm.apps.server.display`) answers
each frame it draws with an acknowledgement. The session's display is the one that is
connected when a round runs; if it disconnects or acknowledges nothing for ``timeout_s`` while a
round runs (or its countdown), the runner pauses the robot, with an event saying why, and a
resume is refused until the display is back (:meth:`DisplayLink.absent`). On a robot a protocol
whose ``required`` is true (the default) starts no session without a display; in silico a
session may always run without one. With a display, each round is preceded by a "get ready"
countdown of ``countdown_s``.
"""

from __future__ import annotations

import threading
import time
from typing import Annotated, Literal

from pydantic import Field, Strict

from rehabarm.config import ConfigModel, within
from rehabarm.errors import InputError

__all__ = ["FEEDBACK", "DisplayBusyError", "DisplayLink", "DisplaySettings"]

Feedback = Literal["profile", "indicators"]
#: What knowledge of results a display may show after a round.
FEEDBACK: tuple[Feedback, ...] = ("profile", "indicators")


class DisplaySettings(ConfigModel):
    """What the subject's display shows and how the session depends on it (module docstring)."""

    required: bool = Field(
        True,
        description="on a robot, no session starts without the subject's display (in silico "
        "a session may always run without one)",
    )
    timeout_s: Annotated[float, within(0.1, 5.0, "s")] = Field(
        0.5,
        description="a display silent this long during a round (no frame acknowledged) "
        "pauses the session",
    )
    countdown_s: Annotated[float, within(0.0, 10.0, "s")] = Field(
        3.0, description="the 'get ready' countdown before each round (0: none)"
    )
    feedback: Annotated[tuple[Feedback, ...], Strict(False)] = Field(
        FEEDBACK,
        description="knowledge of results after a reach round: its speed profile against the "
        "minimum-jerk one, its indicators against the desired; never after an assessment phase",
    )
    feedback_s: Annotated[float, within(0.0, 30.0, "s")] = Field(
        4.0, description="how long the knowledge of results stays before the next countdown"
    )
    show_workspace: bool = Field(False, description="draw the workspace boundary")
    show_field: bool = Field(
        False, description="draw the field's zone (the paper's subjects saw the task, not it)"
    )

    def shows_feedback(self, task: str, assessment: bool, status: str) -> bool:
        """Whether the knowledge of results follows a round: a finished reach (``task``) of a
        phase that is not an assessment, with some feedback asked for."""
        return bool(self.feedback) and status == "done" and "reach" in task and not assessment


class DisplayBusyError(InputError):
    """A second display for a session that has one."""


class DisplayLink:
    """Whether the station's display is connected and drawing; thread-safe (module docstring).

    The display's server calls :meth:`connect`, :meth:`ack` and :meth:`disconnect`; the
    session's thread asks :meth:`lost` while a round runs and :meth:`absent` before a resume.
    Times are :func:`time.monotonic` [s].
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._client: str | None = None
        self._last_ack_s: float | None = None
        self._connected_s: float | None = None

    def connect(self, client: str, now_s: float | None = None) -> None:
        """`client` becomes the display; DisplayBusyError if another one is."""
        with self._lock:
            if self._client is not None and self._client != client:
                raise DisplayBusyError(
                    "another display is already showing this station's session: close it first"
                )
            self._client = client
            self._connected_s = time.monotonic() if now_s is None else now_s
            self._last_ack_s = None

    def ack(self, client: str, now_s: float | None = None) -> None:
        """`client` drew a frame."""
        with self._lock:
            if self._client == client:
                self._last_ack_s = time.monotonic() if now_s is None else now_s

    def disconnect(self, client: str) -> None:
        with self._lock:
            if self._client == client:
                self._client, self._last_ack_s, self._connected_s = None, None, None

    @property
    def connected(self) -> bool:
        with self._lock:
            return self._client is not None

    def absent(self) -> str | None:
        """Why the display cannot be relied on now (not connected, or not drawing yet), or None."""
        with self._lock:
            if self._client is None:
                return "the subject's display is not connected"
            if self._last_ack_s is None:
                return "the subject's display has drawn nothing yet"
            return None

    def lost(self, timeout_s: float, now_s: float | None = None) -> str | None:
        """Why the display is lost (disconnected, or silent longer than `timeout_s`), or None.

        A display that connected but has not drawn yet is given `timeout_s` from its connection.
        """
        now = time.monotonic() if now_s is None else now_s
        with self._lock:
            if self._client is None:
                return "the subject's display disconnected"
            since = self._last_ack_s if self._last_ack_s is not None else self._connected_s
            assert since is not None  # set at connect
            silent = now - since
            if silent > timeout_s:
                return (
                    f"the subject's display acknowledged no frame for {silent * 1e3:.0f} ms "
                    f"(limit {timeout_s * 1e3:.0f} ms)"
                )
            return None
