"""The dashboard's one running session: a SessionRunner in a thread, and the operator's
commands to it.

One robot, so one session at a time. The runner runs in real time with an operator (after a
fault that needs one it waits for the operator's reset and resume, or stop: see
:mod:`rehabarm.session.recovery`), tells the :class:`~rehabarm.apps.server.live.
LiveHub` as it goes, and writes through its own :class:`~rehabarm.store.Store` on the server's
database (SQLAlchemy's engine is shared by no thread but the session's; SQLite in WAL mode lets
the server read meanwhile).

The subject's row is the dashboard's (its config also holds ``fm_ue``): the runner's
``ensure_subject`` is answered with that row's id rather than overwriting it. The operator's
commands are stored as events by the session thread too (at its next live callback, and before
the session is closed), so that the session's writes never wait on the server's.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Mapping
from typing import Any

from rehabarm.apps.server.live import LiveHub
from rehabarm.errors import RehabarmError, SessionError
from rehabarm.model.bench import Setup
from rehabarm.model.subject import Subject, fm_ue_per_side
from rehabarm.model.workspace import Workspace
from rehabarm.session.protocol import ProtocolSource
from rehabarm.session.records import EventRecord
from rehabarm.session.runner import SessionRunner
from rehabarm.store import open_store

__all__ = ["SessionManager", "fm_ue_per_side"]

log = logging.getLogger("rehabarm.server")
START_TIMEOUT_S = 60.0


class _SessionStore:
    """The session thread's store, with the subject already chosen and the new session's id
    reported to the manager once the runner has opened it."""

    def __init__(self, store: Any, subject_id: int, started: threading.Event) -> None:
        self._store = store
        self._subject_id = subject_id
        self._started = started
        self.session_id: int | None = None
        self.pending: queue.SimpleQueue[EventRecord] = queue.SimpleQueue()

    def store_pending(self) -> None:
        """Store the operator's events queued so far (the session thread)."""
        while self.session_id is not None:
            try:
                event = self.pending.get_nowait()
            except queue.Empty:
                return
            self._store.add_event(self.session_id, event)

    def finish_session(self, *args: Any, **kwargs: Any) -> None:
        self.store_pending()
        self._store.finish_session(*args, **kwargs)

    def ensure_subject(self, pseudonym: str, config: dict[str, Any]) -> int:
        return self._subject_id

    def start_session(self, *args: Any, **kwargs: Any) -> int:
        self.session_id = self._store.start_session(*args, **kwargs)
        self._started.set()
        return self.session_id

    def __getattr__(self, name: str) -> Any:
        return getattr(self._store, name)


class SessionManager:
    """Starts sessions (one at a time), forwards commands, knows the latest one's status."""

    def __init__(self, db_url: str, hub: LiveHub, setup: Setup | None = None) -> None:
        self.db_url = db_url
        self.hub = hub
        self.setup = setup or Setup()
        self.runner: SessionRunner | None = None
        self.thread: threading.Thread | None = None
        self.session_id: int | None = None
        self.status: str | None = None  #: running, finished or aborted (the latest session)
        self.reason = ""
        self._lock = threading.Lock()
        self._store: _SessionStore | None = None

    def _live(self, kind: str, data: Any) -> None:
        """The runner's live callback: the hub, then the operator's events to store."""
        self.hub.on_live(kind, data)
        store = self._store
        if store is not None:
            try:
                store.store_pending()
            except RehabarmError as exc:  # never the session's end: logged
                log.warning("operator event not stored: %s", exc)

    def operator_event(self, event: EventRecord) -> None:
        """Queue an operator's event for the session thread to store."""
        store = self._store
        if store is not None:
            store.pending.put(event)

    @property
    def running(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def start(
        self,
        *,
        subject_id: int,
        pseudonym: str,
        subject: Subject,
        fm_ue: Mapping[str, float],
        source: ProtocolSource,
        device: str,
        workspaces: Mapping[str, Workspace],
    ) -> int:
        """Start a session in its thread; its id once stored. SessionError if one runs."""
        with self._lock:
            if self.running:
                raise SessionError(f"session {self.session_id} is running: stop it first")
            runner = SessionRunner(
                source.protocol,
                subject,
                self.setup,
                device=device,
                protocol_text=source.text,
                subject_name=pseudonym,
                fm_ue=dict(fm_ue),
                workspaces=workspaces,
                realtime=True,
                live=self._live,
                operator=True,
            )
            started = threading.Event()
            failed: list[BaseException] = []
            thread = threading.Thread(
                target=self._run,
                args=(runner, subject_id, workspaces, started, failed),
                name="rehabarm-session",
                daemon=True,
            )
            self.runner, self.thread = runner, thread
            self.session_id, self.status, self.reason = None, "running", ""
            thread.start()
            started.wait(START_TIMEOUT_S)
            if self.session_id is None:
                why = f"{failed[0]}" if failed else f"not started within {START_TIMEOUT_S:g} s"
                raise SessionError(f"the session could not start: {why}")
            return self.session_id

    def _run(
        self,
        runner: SessionRunner,
        subject_id: int,
        workspaces: Mapping[str, Workspace],
        started: threading.Event,
        failed: list[BaseException],
    ) -> None:
        """The session thread: its own store, the runner, the end told to the hub."""
        status, reason, store = "aborted", "", None
        try:
            store = open_store(self.db_url, recover=False)
            wrapped = _SessionStore(store, subject_id, started)
            runner.store = self._store = wrapped
            original = wrapped.start_session

            def start_session(*args: Any, **kwargs: Any) -> int:
                session_id = original(*args, **kwargs)
                self.session_id = session_id
                self.hub.begin(session_id, runner.rounds, subject_id, workspaces)
                return session_id

            wrapped.start_session = start_session  # type: ignore[method-assign]
            runner.run()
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
            self._store = None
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
        if name == "stop":
            runner.stop()
            return "stopping", None
        try:
            return runner.operator.command(name)
        except SessionError as exc:  # no loop yet, or it ended between the check and now
            raise SessionError(f"{name}: {exc}") from None

    def join(self, timeout_s: float | None = None) -> None:
        """Wait for the session thread (tests, shutdown)."""
        if self.thread is not None:
            self.thread.join(timeout_s)
