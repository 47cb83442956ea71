"""The dashboard's one running session: a SessionRunner in a thread, and the operator's
commands to it.

One robot, so one session at a time. The runner is made in the request's thread (so that
anything it refuses is the request's answer), runs in its own thread in real time with an
operator (after a fault that needs one it waits for the operator's reset and resume, or stop:
see :mod:`rehabarm.session.recovery`), and writes through its own
:class:`~rehabarm.store.Store` on the server's database (SQLAlchemy's engine is shared by no
thread but the session's; SQLite in WAL mode lets the server read meanwhile). The
:class:`~rehabarm.apps.server.live.LiveHub` listens to its events
(:mod:`rehabarm.session.events`).

The subject's row is the dashboard's (its config also holds ``fm_ue``): the runner is given its
id. The operator's commands are events of the runner's own (:class:`rehabarm.session.recovery.
Operator`), stored and streamed by the session's thread.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping
from typing import Literal

from rehabarm.apps.server.display import DisplayHub
from rehabarm.apps.server.live import LiveHub
from rehabarm.control.devices import VirtualSubject, parse_device
from rehabarm.errors import SessionError
from rehabarm.model.bench import Setup
from rehabarm.model.subject import Subject
from rehabarm.model.workspace import Workspace
from rehabarm.session.events import SessionEvent, SessionStarted
from rehabarm.session.protocol import ProtocolSource
from rehabarm.session.runner import RunOptions, SessionRunner
from rehabarm.store import open_store

__all__ = ["SessionManager"]

log = logging.getLogger("rehabarm.server")
START_TIMEOUT_S = 60.0


class SessionManager:
    """Starts sessions (one at a time), forwards commands, knows the latest one's status."""

    def __init__(
        self,
        db_url: str,
        hub: LiveHub,
        setup: Setup | None = None,
        display: DisplayHub | None = None,
    ) -> None:
        self.db_url = db_url
        self.hub = hub
        self.display = display
        self.setup = setup or Setup()
        self.runner: SessionRunner | None = None
        self.thread: threading.Thread | None = None
        self.session_id: int | None = None
        #: running, finished or aborted (the latest session)
        self.status: Literal["running", "finished", "aborted"] | None = None
        self.reason = ""
        self._lock = threading.Lock()

    @property
    def running(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def start(
        self,
        *,
        subject_id: int,
        pseudonym: str,
        subject: Subject,
        fm_ue: float,
        source: ProtocolSource,
        device: str,
        workspaces: Mapping[str, Workspace],
    ) -> int:
        """Start a session in its thread; its id once stored. SessionError if one runs;
        InputError (or ConfigError) for what the runner refuses."""
        with self._lock:
            if self.running:
                raise SessionError(f"session {self.session_id} is running: stop it first")
            virtual = VirtualSubject.impaired(subject.affected_side, fm_ue)
            started = threading.Event()

            display = self.display

            def listen(event: SessionEvent) -> None:
                if isinstance(event, SessionStarted):
                    assert event.session_id is not None  # the runner has a store
                    self.session_id = event.session_id
                    self.hub.begin(event.session_id, list(event.rounds), subject_id, workspaces)
                    if display is not None:
                        display.begin(event.session_id, source.protocol, workspaces)
                    started.set()
                else:
                    self.hub.on_event(event)
                    if display is not None:
                        display.on_event(event)

            runner = SessionRunner(
                source,
                subject,
                self.setup,
                device=parse_device(device, virtual),
                workspaces=workspaces,
                options=RunOptions(
                    sweep_subject=virtual,
                    realtime=True,
                    operator=True,
                    subject_name=pseudonym,
                    subject_id=subject_id,
                    display=None if display is None else display.link,
                ),
                listener=listen,
            )
            failed: list[BaseException] = []
            thread = threading.Thread(
                target=self._run, args=(runner, started, failed), name="rehabarm-session",
                daemon=True,
            )  # fmt: skip
            self.runner, self.thread = runner, thread
            self.session_id, self.status, self.reason = None, "running", ""
            thread.start()
            started.wait(START_TIMEOUT_S)
            if self.session_id is None:
                why = f"{failed[0]}" if failed else f"not started within {START_TIMEOUT_S:g} s"
                raise SessionError(f"the session could not start: {why}")
            return self.session_id  # type: ignore[unreachable]  # _run sets it, on the session's thread

    def _run(
        self, runner: SessionRunner, started: threading.Event, failed: list[BaseException]
    ) -> None:
        """The session thread: its own store, the runner, the end told to the hub."""
        status: Literal["running", "finished", "aborted"]
        status, reason, store = "aborted", "", None
        try:
            store = open_store(self.db_url, recover=False)
            runner.run(store)
            status = "finished"
        except SessionError as exc:  # aborted: stored as such by the runner, with its reason
            reason = str(exc).removeprefix("session aborted: ")
        except BaseException as exc:  # anything else: the operator must see it
            reason = f"{type(exc).__name__}: {exc}"
            failed.append(exc)
            log.exception("session thread failed")
        finally:
            self.status, self.reason = status, reason
            started.set()
            self.hub.end(self.session_id, status, reason)
            if self.display is not None:
                self.display.end(status, reason)
            if store is not None:
                store.close()

    def command(self, name: str) -> tuple[str, float | None]:
        """pause, resume, reset, estop or stop to the running session: the state after it, and
        when it took effect on the loop's clock (None: no loop yet, or a stop).

        SessionError when none runs; CommandRefusedError when the supervisor refuses (a reset
        while its cause is there names the cause).
        """
        runner = self.runner
        if runner is None or not self.running:
            raise SessionError("no session is running")
        try:
            return runner.command(name, "dashboard")
        except SessionError as exc:  # no loop yet, or it ended between the check and now
            raise SessionError(f"{name}: {exc}") from None

    def join(self, timeout_s: float | None = None) -> None:
        """Wait for the session thread (tests, shutdown)."""
        if self.thread is not None:
            self.thread.join(timeout_s)
