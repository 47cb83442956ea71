"""The subject's display's routes: its page, its WebSocket and its status
(:mod:`rehabarm.apps.server.display`). The dashboard's server and ``rehabarm session run
--display`` serve them alike, behind the same guard (:mod:`rehabarm.apps.server.security`)."""

from __future__ import annotations

import asyncio
import statistics
from collections.abc import Callable
from pathlib import Path

from fastapi import FastAPI, HTTPException, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse

from rehabarm.apps.server import messages as m
from rehabarm.apps.server.display import DisplayHub
from rehabarm.apps.server.live import send_all
from rehabarm.errors import InputError
from rehabarm.session.display import DisplayBusyError

__all__ = ["display_routes"]

STATIC = Path(__file__).parent / "static"
#: The close code of a refused display (the application's range: 4000-4999)
REFUSED = 4409


def display_routes(app: FastAPI, hub: DisplayHub, known: Callable[[int], str | None]) -> None:
    """`hub`'s page at ``/display``, its socket at ``/ws/display``, its status at
    ``/api/display``; `known(id)` says why session `id` cannot be shown (None: it can)."""

    @app.get("/display", include_in_schema=False)
    def page() -> FileResponse:
        file = STATIC / "display.html"
        if not file.is_file():
            raise HTTPException(404, "the display page (static/display.html) is not installed")
        return FileResponse(file, headers={"cache-control": "no-store"})

    @app.get("/api/display", response_model=m.DisplayStatus)
    def status() -> m.DisplayStatus:
        lat = sorted(hub.latencies_s)
        p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None
        return m.DisplayStatus(
            connected=hub.link.connected,
            session_id=hub.session_id,
            status=hub.status,
            frames_drawn=len(lat),
            latency_median_ms=statistics.median(lat) * 1e3 if lat else None,
            latency_p99_ms=p99 * 1e3 if p99 is not None else None,
            rate_hz=hub.rate_hz,
        )

    @app.websocket("/ws/display")
    async def socket(ws: WebSocket) -> None:
        await ws.accept()
        raw = ws.query_params.get("session")
        try:
            session = None if raw in (None, "") else int(raw)
            if session is not None and session < 1:
                raise ValueError
        except ValueError:
            await _refuse(ws, f"session {raw!r}: expected a session's number (1 or more)")
            return
        try:
            client = hub.attach(session, known)
        except DisplayBusyError as exc:  # perhaps the page's own earlier socket, closing
            await _refuse(ws, str(exc), retry=True)
            return
        except InputError as exc:
            await _refuse(ws, str(exc))
            return
        sender = asyncio.create_task(send_all(ws, client))
        try:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    break
                text = message.get("text")
                if text is not None and len(text) <= 4096:
                    hub.receive(client, text)
        except WebSocketDisconnect:
            pass
        finally:
            hub.detach(client)
            sender.cancel()


async def _refuse(ws: WebSocket, reason: str, retry: bool = False) -> None:
    """A screen message, then the socket closed: the display shows the reason, no trace;
    `retry`: it tries again (a second display, which may be its own reload)."""
    await ws.send_json({"type": "refused", "reason": reason, "retry": retry})
    await ws.close(code=REFUSED, reason=reason[:120])
