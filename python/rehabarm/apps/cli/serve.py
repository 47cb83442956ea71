"""``rehabarm serve``: the therapist's dashboard."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rehabarm.apps.cli.common import (
    DbOpt,
    SetupOpt,
    app,
    database_url,
    load_setup,
)
from rehabarm.errors import InputError

# -- rehabarm serve: the therapist's dashboard (rehabarm.apps.server) ------------------------------


@app.command("serve")
def serve(
    host: Annotated[
        str, typer.Option("--host", help="Address to listen on; not local only with a token.")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="TCP port to listen on.")] = 8000,
    db: DbOpt = None,
    device: Annotated[
        str, typer.Option("--device", help="Default device: sim, or udp://HOST:PORT.")
    ] = "sim",
    setup_file: SetupOpt = None,
    protocols: Annotated[
        Path | None,
        typer.Option("--protocols", help="Directory of protocol TOML files to offer too."),
    ] = None,
    token: Annotated[
        str | None,
        typer.Option(
            "--token",
            envvar="REHABARM_TOKEN",
            help="Access token every request must carry (default: $REHABARM_TOKEN).",
            show_envvar=False,
        ),
    ] = None,
    display_hz: Annotated[
        float | None,
        typer.Option("--display-hz", help="Frames a second to the subject's display (60)."),
    ] = None,
) -> None:
    """Serve the dashboard (docs/guide/dashboard.md) and the subject's display
    (docs/guide/display.md) until Ctrl-C."""
    from rehabarm.apps.server import run
    from rehabarm.apps.server.security import check_bind
    from rehabarm.control.devices import parse_device

    if not 0 < port < 65536:
        raise InputError(f"--port {port}: expected 1..65535")
    check_bind(host, token)  # before the database is opened: exit 2 with the reason
    parse_device(device)
    setup = load_setup(setup_file)
    run(host, port, database_url(db), device=device, protocols=protocols, token=token, setup=setup,
        display_hz=display_hz)  # fmt: skip
