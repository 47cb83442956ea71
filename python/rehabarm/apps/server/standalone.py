"""The subject's display for a session run from the command line (``rehabarm session run
--display``): the display's routes alone (:mod:`rehabarm.apps.server.display_routes`), behind
the dashboard's guard, served by uvicorn in a thread of the command's process while the session
runs in the command's own thread."""

from __future__ import annotations

import threading
import time
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from typing import Any

from rehabarm import __version__
from rehabarm.apps.server.display import DisplayHub
from rehabarm.apps.server.display_routes import STATIC, display_routes
from rehabarm.apps.server.live import LiveHub
from rehabarm.apps.server.security import BodyLimit, Guard, check_bind, check_token
from rehabarm.errors import InputError
from rehabarm.model.bench import Setup
from rehabarm.model.workspace import Workspace
from rehabarm.session.events import SessionEnded, SessionEvent, SessionStarted
from rehabarm.session.protocol import Protocol
from rehabarm.session.runner import SessionRunner

__all__ = ["DisplayServer"]

START_TIMEOUT_S = 10.0


class DisplayServer:
    """``/display`` on `host`:`port` for the one session of this process.

    Parameters
    ----------
    setup : Setup
        The bench (its display calibration).
    host, port : where to listen: this machine only unless a `token` is given
        (:func:`rehabarm.apps.server.security.check_bind`).
    token : the access token, or None.
    rate_hz : frames a second (None: the display's default).
    """

    def __init__(
        self,
        setup: Setup,
        host: str = "127.0.0.1",
        port: int = 8001,
        token: str | None = None,
        rate_hz: float | None = None,
    ) -> None:
        from fastapi import FastAPI
        from fastapi.staticfiles import StaticFiles

        check_token(token)
        check_bind(host, token)
        self.host, self.port = host, port
        self.runner: SessionRunner | None = None
        self.live = LiveHub(__version__, "command line")
        self.display = DisplayHub(setup, self.live, self._latest, rate_hz)

        @asynccontextmanager
        async def lifespan(_: FastAPI) -> AsyncIterator[None]:
            await self.live.start()
            await self.display.start()
            try:
                yield
            finally:
                await self.display.stop()
                await self.live.stop()

        app = FastAPI(title="rehabarm display", version=__version__, lifespan=lifespan)
        display_routes(app, self.display, self._known)
        app.mount("/static", StaticFiles(directory=STATIC), name="static")
        app.add_middleware(BodyLimit)
        app.add_middleware(Guard, token=token)
        import uvicorn

        config = uvicorn.Config(app, host=host, port=port, log_level="warning", ws="websockets")
        self._server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/display"

    def start(self) -> None:
        """Serve in a thread, once listening; InputError when it cannot (the port is taken)."""
        self._thread = threading.Thread(target=self._server.run, name="rehabarm-display")
        self._thread.daemon = True
        self._thread.start()
        until = time.monotonic() + START_TIMEOUT_S
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > until:
                raise InputError(
                    f"--display-port {self.port}: the display could not listen on "
                    f"{self.host}:{self.port} (is the port in use?)"
                )
            time.sleep(0.02)

    def stop(self) -> None:
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(10.0)

    def wait_for_display(self, timeout_s: float) -> None:
        """Until a display is connected and drawing; InputError after `timeout_s`."""
        until = time.monotonic() + timeout_s
        while self.display.link.absent() is not None:
            if time.monotonic() > until:
                raise InputError(
                    f"no subject's display connected within {timeout_s:g} s: open {self.url} "
                    "on the screen facing the subject"
                )
            time.sleep(0.05)

    def listener(self, protocol: Protocol, workspaces: Mapping[str, Workspace]) -> Any:
        """The runner's listener: its events to the live hub and the display."""

        def listen(event: SessionEvent) -> None:
            if isinstance(event, SessionStarted):
                self.live.begin(event.session_id or 0, list(event.rounds), 0, workspaces)
                self.display.begin(event.session_id, protocol, workspaces)
            elif isinstance(event, SessionEnded):
                self.live.end(event.session_id, "finished", event.reason)
                self.display.end(event.status, event.reason)
            else:
                self.live.on_event(event)
                self.display.on_event(event)

        return listen

    def _latest(self) -> Mapping[str, Any] | None:
        runner = self.runner
        loop = runner.loop if runner is not None else None
        return loop.latest() if loop is not None else None

    def _known(self, session_id: int) -> str | None:
        """Why session `session_id` cannot be shown: this command runs only its own."""
        return f"session {session_id} is not the one this command runs"
