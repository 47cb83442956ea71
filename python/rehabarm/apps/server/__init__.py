"""The therapist's dashboard: a web page that runs and watches a session.

``rehabarm serve`` (:func:`run`) serves the API, the live WebSocket and the page from
:func:`create_app`; docs/guide/dashboard.md says how to start it, the security model, the API
and the message schema (:mod:`rehabarm.apps.server.messages`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from rehabarm.apps.server.security import check_bind, check_token
from rehabarm.store import DEFAULT_URL

if TYPE_CHECKING:
    from fastapi import FastAPI

    from rehabarm.model.bench import Setup

__all__ = ["create_app", "run"]


def create_app(
    db: str | os.PathLike[str] = DEFAULT_URL,
    *,
    device: str = "sim",
    protocols: str | os.PathLike[str] | None = None,
    token: str | None = None,
    setup: Setup | None = None,
    workspace_samples: int = 1_000_000,
    display_hz: float | None = None,
) -> FastAPI:
    """The dashboard's app on the database `db` (opened now: StoreError before serving).

    Parameters
    ----------
    db : the session database URL or path (rehabarm.store.open_store)
    device : "sim" or "udp://HOST:PORT", the default device of new sessions
    protocols : a directory whose ``*.toml`` are offered beside the builtin protocols
    token : the access token every request must carry (rehabarm.apps.server.security); None: none;
        InputError (before the database is opened) unless printable ASCII without spaces
    workspace_samples : joint configurations per side for a subject's workspace
    display_hz : frames a second to the subject's display (None: the display's default)
    """
    from rehabarm.apps.server.app import build_app
    from rehabarm.apps.server.context import Context, load_protocols
    from rehabarm.apps.server.security import BodyLimit, Guard
    from rehabarm.store import open_store

    check_token(token)
    sources = load_protocols(None if protocols is None else Path(protocols))
    store = open_store(db)
    ctx = Context(store, str(db), device, sources, setup, workspace_samples, display_hz)
    app = build_app(ctx)
    app.add_middleware(BodyLimit)  # inside the guard: a refused request's body is never read
    app.add_middleware(Guard, token=token)
    return app


def run(
    host: str = "127.0.0.1",
    port: int = 8000,
    db: str | os.PathLike[str] = DEFAULT_URL,
    *,
    device: str = "sim",
    protocols: str | os.PathLike[str] | None = None,
    token: str | None = None,
    setup: Setup | None = None,
    display_hz: float | None = None,
) -> None:
    """Serve the dashboard until interrupted; InputError (before anything starts) for a
    non-local `host` without a `token`, or a token that check_token refuses. No log line shows
    the token (rehabarm.apps.server.logs). `setup` is the bench (its limits cap every protocol)."""
    import uvicorn

    from rehabarm.apps.server.logs import log_config

    check_bind(host, token)
    app = create_app(
        db, device=device, protocols=protocols, token=token, setup=setup, display_hz=display_hz
    )
    uvicorn.run(
        app, host=host, port=port, log_level="info", log_config=log_config(token), ws="websockets"
    )
