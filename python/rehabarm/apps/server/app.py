"""The dashboard's routes: the REST API, the live WebSocket and the page.

docs/guide/dashboard.md lists them; :mod:`rehabarm.apps.server.messages` is their schema. Routes
that touch the database or build workspaces are plain functions (FastAPI runs them in its
thread pool), so the event loop is left to the live stream.
"""

from __future__ import annotations

import asyncio
import re
import shutil
import tempfile
import zipfile
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi import Path as PathParam
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.background import BackgroundTask
from starlette.exceptions import HTTPException as StarletteHTTPException

from rehabarm import __version__
from rehabarm.apps.server import messages as m
from rehabarm.apps.server.context import Context
from rehabarm.apps.server.display_routes import display_routes
from rehabarm.apps.server.live import event_message, round_row, send_all
from rehabarm.apps.server.openapi import answers, describe, file_answer, methods
from rehabarm.errors import (
    CommandRefusedError,
    ConfigError,
    InputError,
    SessionError,
    StoreError,
    WorkspaceError,
)
from rehabarm.session.protocol import ProtocolSource
from rehabarm.store.schema import MAX_ID

__all__ = ["build_app"]

STATIC = Path(__file__).parent / "static"
_FILE_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,127}$")
COMMANDS = ("pause", "resume", "stop", "reset")
ECHO_CHARS = 60  #: the longest part of a value that an error message echoes
#: Why FastAPI read no JSON from a body (its 400 "There was an error parsing the body")
_UNREADABLE = {UnicodeDecodeError: "expected UTF-8 text", RecursionError: "nested too deeply"}
# lt, not le: FastAPI's schema writes bounds as floats, in which 2^63 - 1 is 2^63
SubjectId = Annotated[int, PathParam(ge=1, lt=MAX_ID + 1, description="a subject's id")]
SessionId = Annotated[int, PathParam(ge=1, lt=MAX_ID + 1, description="a session's id")]


def build_app(ctx: Context) -> FastAPI:
    """The FastAPI app over a server context (see rehabarm.apps.server.create_app)."""

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await ctx.hub.start()
        await ctx.display.start()
        try:
            yield
        finally:
            await asyncio.to_thread(ctx.shutdown)
            await ctx.display.stop()
            await ctx.hub.stop()

    app = FastAPI(
        title="rehabarm dashboard",
        version=__version__,
        lifespan=lifespan,
        responses=answers(401, 403, 413),  # the guard and the body limit, before any route
    )
    app.state.ctx = ctx
    _errors(app)
    describe(app, ctx.protocols, COMMANDS)
    _subject_routes(app, ctx)
    _session_routes(app, ctx)
    _live_routes(app, ctx)
    display_routes(app, ctx.display, ctx.known_session)

    @app.get("/api/health", response_model=m.Health)
    def health() -> m.Health:
        return m.Health(
            version=__version__,
            device=ctx.device,
            db=ctx.store.url,
            session_running=ctx.manager.running,
        )

    @app.get("/api/protocols", response_model=list[m.ProtocolInfo])
    def protocols() -> list[m.ProtocolInfo]:
        return [_protocol_info(s) for s in ctx.protocols.values()]

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        page = STATIC / "index.html"
        if not page.is_file():
            raise HTTPException(404, "the dashboard page (static/index.html) is not installed")
        return FileResponse(page, headers={"cache-control": "no-store"})

    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app


# -- errors -------------------------------------------------------------------------------


def _errors(app: FastAPI) -> None:
    @app.exception_handler(StarletteHTTPException)
    async def http(request: Request, exc: StarletteHTTPException) -> Response:
        if exc.status_code == 400 and exc.__cause__ is not None:  # FastAPI read no JSON
            why = _UNREADABLE.get(type(exc.__cause__), type(exc.__cause__).__name__)
            return JSONResponse({"detail": f"the body is not valid JSON ({why})"}, 422)
        response = await http_exception_handler(request, exc)
        if exc.status_code == 405:  # Starlette names the methods of one route of the path
            response.headers["allow"] = ", ".join(methods(app, request.scope["path"]))
        return response

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": validation_message(exc.errors())}, status_code=422)

    @app.exception_handler(ConfigError)
    async def config(_: Request, exc: ConfigError) -> JSONResponse:
        return JSONResponse({"detail": config_message(exc)}, status_code=422)

    @app.exception_handler(WorkspaceError)
    async def workspace(_: Request, exc: WorkspaceError) -> JSONResponse:
        return JSONResponse({"detail": f"no workspace for this subject: {exc}"}, status_code=409)

    @app.exception_handler(StoreError)
    async def store(_: Request, exc: StoreError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=503)


def validation_message(errors: Any) -> str:
    """pydantic's errors as one line naming each field, what came and what was expected."""
    parts = []
    for err in errors:
        loc = [str(p) for p in err.get("loc", ()) if p not in ("body", "query", "path")]
        where = ".".join(loc) or "body"
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        msg = msg.replace("<= value <=", f"<= {loc[-1]} <=") if loc else msg
        if err.get("type") == "missing":
            parts.append(f"{where}: required field is missing")
        elif err.get("type") == "json_invalid":
            parts.append("the body is not valid JSON")
        elif err.get("type") == "extra_forbidden":
            parts.append(f"{where}: unknown field")
        else:
            parts.append(f"{where} = {echo(err.get('input'))}: {msg}")
    return "; ".join(parts) or "invalid request"


def config_message(exc: ConfigError) -> str:
    """A ConfigError's message, its field and value cut as :func:`echo` cuts them."""
    where = f"{exc.source}: {_cut(exc.field)}" if exc.field else exc.source
    got = "" if exc.value is None else f" = {echo(exc.value)}"
    return f"{where}{got}: {exc.expected}"


def echo(value: Any) -> str:
    """`value` as an error message shows it: its repr, cut after ECHO_CHARS characters and
    followed by the value's size."""
    if isinstance(value, str):
        return _cut(repr(value), f"{len(value)} characters")
    if isinstance(value, list | tuple | dict):
        return _cut(repr(value), f"{len(value)} item{'s' if len(value) != 1 else ''}")
    return _cut(repr(value))


def _cut(text: str, size: str | None = None) -> str:
    """`text` as it is, or its first ECHO_CHARS characters and `size` (by default its own)."""
    if len(text) <= ECHO_CHARS:
        return text
    return f"{text[:ECHO_CHARS]}... ({size or f'{len(text)} characters'})"


def _not_found(exc: InputError) -> HTTPException:
    return HTTPException(404, str(exc))


# -- subjects -----------------------------------------------------------------------------


def _subject_routes(app: FastAPI, ctx: Context) -> None:
    @app.get("/api/subjects", response_model=list[m.Subject], responses=answers(503))
    def subjects() -> list[m.Subject]:
        return [ctx.subject_view(s) for s in ctx.store.subjects()]

    @app.post(
        "/api/subjects", response_model=m.Subject, status_code=201, responses=answers(409, 422, 503)
    )
    def create(body: m.SubjectIn) -> m.Subject:
        config = ctx.subject_config(body)
        try:
            new_id = ctx.store.add_subject(body.pseudonym, config)
        except InputError as exc:
            raise HTTPException(409, str(exc)) from None
        return ctx.subject_view(ctx.store.subject(new_id))

    @app.get(
        "/api/subjects/{subject_id}", response_model=m.Subject, responses=answers(404, 422, 503)
    )
    def subject(subject_id: SubjectId) -> m.Subject:
        return ctx.subject_view(ctx.stored_subject(subject_id))

    @app.put(
        "/api/subjects/{subject_id}",
        response_model=m.Subject,
        responses=answers(404, 409, 422, 503),
    )
    def update(subject_id: SubjectId, body: m.SubjectIn) -> m.Subject:
        old = ctx.stored_subject(subject_id)
        config = ctx.subject_config(body, keep=old.config)
        try:
            ctx.store.update_subject(subject_id, body.pseudonym, config)
        except InputError as exc:
            raise HTTPException(409, str(exc)) from None
        return ctx.subject_view(ctx.store.subject(subject_id))

    @app.get(
        "/api/subjects/{subject_id}/workspace",
        response_model=m.WorkspaceOut,
        responses=answers(404, 409, 422, 503),
    )
    def workspace(subject_id: SubjectId) -> m.WorkspaceOut:
        stored = ctx.stored_subject(subject_id)
        spaces = ctx.workspaces(stored)
        return m.WorkspaceOut(
            left=_side_workspace(spaces["left"]),
            right=_side_workspace(spaces["right"]),
            targets_mm=ctx.targets_mm(),
        )


def _side_workspace(ws: Any) -> m.SideWorkspace:
    return m.SideWorkspace(
        boundary_mm=ws.boundary_mm.tolist(),
        area_mm2=ws.area_mm2,
        centroid_mm=ws.centroid_mm.tolist(),
    )


def _protocol_info(source: ProtocolSource) -> m.ProtocolInfo:
    p = source.protocol
    return m.ProtocolInfo(
        name=p.name,
        description=p.description,
        phases=[
            m.PhaseInfo(name=ph.name, task=ph.task, rounds=ph.rounds, learner=ph.learner)
            for ph in p.phases
        ],
    )


# -- sessions -----------------------------------------------------------------------------


def _summary(info: Any) -> dict[str, Any]:
    return {
        "id": info.id,
        "subject": info.subject,
        "protocol": info.protocol,
        "status": info.status,
        "reason": info.reason,
        "rounds": info.rounds,
        "started_at": info.started_at.isoformat(),
        "finished_at": None if info.finished_at is None else info.finished_at.isoformat(),
    }


def _session_routes(app: FastAPI, ctx: Context) -> None:
    @app.post(
        "/api/sessions",
        response_model=m.SessionStarted,
        status_code=202,
        responses=answers(404, 409, 422, 503),
    )
    def start(body: m.SessionStart) -> m.SessionStarted:
        device = body.device or ctx.device
        source = ctx.protocols.get(body.protocol)
        if source is None:
            known = ", ".join(ctx.protocols)
            raise HTTPException(404, f"protocol {body.protocol!r} not found (known: {known})")
        stored = ctx.stored_subject(body.subject_id)
        if ctx.manager.running:
            raise HTTPException(409, f"session {ctx.manager.session_id} is running: stop it first")
        try:
            session_id = ctx.start_session(stored, source, device)
        except SessionError as exc:
            raise HTTPException(409, str(exc)) from None
        except InputError as exc:
            raise HTTPException(422, str(exc)) from None
        return m.SessionStarted(session_id=session_id)

    @app.get("/api/sessions", response_model=list[m.SessionSummary], responses=answers(503))
    def sessions() -> list[m.SessionSummary]:
        return [m.SessionSummary(**_summary(i)) for i in ctx.store.sessions()]

    @app.get("/api/sessions/current", response_model=m.CurrentSession)
    def current() -> m.CurrentSession:
        running = ctx.manager.running
        now = ctx.hub.state() if running else {}
        return m.CurrentSession(
            running=running,
            session_id=ctx.manager.session_id,
            round=now.get("round"),
            of=now.get("of"),
            phase=now.get("phase"),
            state=now.get("state"),
            status=ctx.manager.status,
        )

    @app.post(
        "/api/sessions/current/{command}",
        response_model=m.CommandResult,
        responses=answers(404, 409, 422),
    )
    def command(command: str) -> m.CommandResult:
        if command not in COMMANDS:
            raise HTTPException(404, f"command {command!r}: expected one of {', '.join(COMMANDS)}")
        return _command(ctx, command)

    @app.post("/api/estop", response_model=m.CommandResult, responses=answers(409))
    def estop() -> m.CommandResult:
        return _command(ctx, "estop")

    @app.get(
        "/api/sessions/{session_id}",
        response_model=m.SessionDetail,
        responses=answers(404, 422, 503),
    )
    def session(session_id: SessionId) -> m.SessionDetail:
        info = ctx.session_info(session_id)
        rounds = [m.RoundRow(**round_row(r)) for r in ctx.store.rounds(session_id)]
        events = [
            m.EventOut(**event_message(e).model_dump(exclude={"type"}))
            for e in ctx.store.events(session_id)
        ]
        return m.SessionDetail(**{**_summary(info), "rounds": rounds, "events": events})

    @app.get(
        "/api/sessions/{session_id}/report",
        response_class=RedirectResponse,
        status_code=307,
        responses=answers(404, 409, 422, 503),
    )
    def report(session_id: SessionId) -> RedirectResponse:
        ctx.session_info(session_id)
        return RedirectResponse(f"/api/sessions/{session_id}/report/index.html", 307)

    @app.get(
        "/api/sessions/{session_id}/report/{name}",
        response_class=FileResponse,
        responses={**file_answer("text/html", "image/png"), **answers(404, 409, 422, 503)},
    )
    def report_file(session_id: SessionId, name: str) -> FileResponse:
        if not _FILE_NAME.fullmatch(name):
            raise HTTPException(404, f"no report file {name!r}")
        folder = ctx.report(session_id)
        path = folder / name
        if not path.is_file():
            raise HTTPException(404, f"the report of session {session_id} has no file {name!r}")
        return FileResponse(path)

    @app.get(
        "/api/sessions/{session_id}/export",
        response_class=FileResponse,
        responses={**file_answer("application/zip"), **answers(404, 422, 503)},
    )
    def export(
        session_id: SessionId, format: Literal["parquet", "csv"] = "parquet"
    ) -> FileResponse:
        ctx.session_info(session_id)
        tmp = Path(tempfile.mkdtemp(prefix="rehabarm-export-"))
        files = ctx.store.export(session_id, tmp / f"session-{session_id}", format)
        archive = tmp / f"session-{session_id}-{format}.zip"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
            for f in files:
                z.write(f, f"session-{session_id}/{f.name}")
        return FileResponse(
            archive,
            media_type="application/zip",
            filename=archive.name,
            background=BackgroundTask(shutil.rmtree, tmp, True),
        )


def _command(ctx: Context, name: str) -> m.CommandResult:
    """An operator's command to the running session (the session stores and streams it as an
    event)."""
    try:
        state, _ = ctx.manager.command(name)
    except (SessionError, CommandRefusedError) as exc:
        raise HTTPException(409, f"{name}: {exc}") from None
    return m.CommandResult(ok=True, state=state)


# -- live -----------------------------------------------------------------------------------


def _live_routes(app: FastAPI, ctx: Context) -> None:
    @app.get("/api/live/latest", response_model=m.Frame, responses=answers(204))
    def latest() -> Any:
        frame = ctx.hub.frame() if ctx.manager.running else None
        if frame is None:
            return Response(status_code=204)
        return frame

    @app.websocket("/ws/live")
    async def live(ws: WebSocket) -> None:
        await ws.accept()
        client = ctx.hub.register()
        sender = asyncio.create_task(send_all(ws, client))
        try:
            while True:  # the client sends nothing that matters: wait for it to leave
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    break
        except WebSocketDisconnect:
            pass
        finally:
            ctx.hub.unregister(client)
            sender.cancel()
