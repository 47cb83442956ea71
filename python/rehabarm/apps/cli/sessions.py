"""``rehabarm demo``, ``session run`` and ``list``, ``report`` and ``export``: sessions run,
stored and read back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from rehabarm.apps.cli.common import (
    DbOpt,
    HeightOpt,
    JsonOpt,
    SamplesOpt,
    SeedOpt,
    SetupOpt,
    SubjectOpt,
    app,
    database_url,
    load_setup,
    load_subject,
)
from rehabarm.errors import InputError
from rehabarm.model.subject import SIDES, Subject


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("out/demo"),
    db: DbOpt = None,
    seed: SeedOpt = 0,
    samples: SamplesOpt = 1_000_000,
    as_json: JsonOpt = False,
) -> None:
    """The main job: the paper's two subjects through both experiments, stored and reported."""
    from rehabarm.apps.demo import run_demo

    summary = run_demo(out, db=database_url(db), seed=seed, samples=samples, progress=not as_json)
    if as_json:
        typer.echo(json.dumps(summary))


# --- rehabarm report: a stored session's report (rehabarm.report.html) ---------------------------


def report_command(store: Any, session_id: int, out_dir: Path) -> Path:
    """Write the report of session `session_id` from `store` into `out_dir`; return the page.

    `store` is anything with ``session(id)``, ``rounds(id)``, ``events(id)`` and
    ``samples(id)`` returning the shared records (:mod:`rehabarm.session.records`) and an Arrow
    table: :func:`rehabarm.store.open_store`'s store, or a stand-in in tests.
    """
    from rehabarm.report.html import write_report

    info = store.session(session_id)
    return write_report(
        info,
        store.rounds(session_id),
        store.events(session_id),
        store.samples(session_id),
        out_dir,
    )


@app.command("report")
def report_cli(
    session: Annotated[int, typer.Argument(metavar="SESSION", help="Session id (as stored).")],
    db: DbOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output directory; default out/reports/session-ID."),
    ] = None,
) -> None:
    """Write a session's report: index.html and its figures, offline (Figures 6-10)."""
    from rehabarm.store import open_store

    store = open_store(database_url(db), create=False)
    try:
        page = report_command(store, session, out or Path("out/reports") / f"session-{session}")
    finally:
        close = getattr(store, "close", None)
        if close is not None:
            close()
    typer.echo(f"report: {page}")


# -- stored sessions (rehabarm.store) ---------------------------------------------------------
# `rehabarm session ...` is a sub-app so that other commands on sessions (run) can join it.

session_app = typer.Typer(
    name="session",
    help="Stored training sessions.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
app.add_typer(session_app, name="session")


@session_app.command("list")
def session_list(db: DbOpt = None, as_json: JsonOpt = False) -> None:
    """List the stored sessions: id, subject, protocol, status, rounds, start (UTC)."""
    from rehabarm.store import open_store

    with open_store(database_url(db), create=False) as store:
        infos = store.sessions()
    if as_json:
        typer.echo(
            json.dumps(
                [
                    {
                        "id": i.id,
                        "subject": i.subject,
                        "protocol": i.protocol,
                        "status": i.status,
                        "reason": i.reason,
                        "rounds": i.rounds,
                        "started_at": i.started_at.isoformat(),
                        "finished_at": i.finished_at and i.finished_at.isoformat(),
                        "software_version": i.software_version,
                        "seed": i.seed,
                    }
                    for i in infos
                ]
            )
        )
        return
    from rich.console import Console
    from rich.table import Table

    table = Table("id", "subject", "protocol", "status", "rounds", "started (UTC)")
    for i in infos:  # the reason of an aborted session: --json
        started = i.started_at.strftime("%Y-%m-%d %H:%M:%S")
        table.add_row(str(i.id), i.subject, i.protocol, i.status, str(i.rounds), started)
    Console(markup=False, highlight=False).print(table)


@app.command("export")
def export_session(
    session: Annotated[int, typer.Argument(help="Id of the session (rehabarm session list).")],
    file_format: Annotated[str, typer.Option("--format", help="parquet or csv.")],
    db: DbOpt = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output directory (default: session-ID).")
    ] = None,
) -> None:
    """Export a stored session: session.json, rounds, events and samples (Parquet or CSV)."""
    from rehabarm.store import open_store
    from rehabarm.store.export import FORMATS

    if file_format not in FORMATS:
        raise InputError(f"--format {file_format!r}: expected one of {', '.join(FORMATS)}")
    with open_store(database_url(db), create=False) as store:
        paths = store.export(session, out or Path(f"session-{session}"), file_format)
    for path in paths:
        typer.echo(str(path))


@session_app.command("run")
def session_run(
    protocol: Annotated[
        str, typer.Option("--protocol", help="Protocol TOML file, or a builtin: experiment1, 2.")
    ],
    subject_file: SubjectOpt = None,
    height_mm: HeightOpt = None,
    setup_file: SetupOpt = None,
    device: Annotated[
        str, typer.Option("--device", help="sim (the virtual subject), or udp://HOST:PORT.")
    ] = "sim",
    db: DbOpt = None,
    seed: SeedOpt = 0,
    fm_ue: Annotated[
        float,
        typer.Option(
            "--fm-ue", help="Fugl-Meyer UE score of the virtual subject's affected side [0-66]."
        ),
    ] = 66.0,
    affected_side: Annotated[
        str | None,
        typer.Option("--affected-side", help="left, right or none; overrides the subject file's."),
    ] = None,
    eta0: Annotated[
        float | None,
        typer.Option("--eta0", help="Start eta [1/m^2], e.g. learned in an earlier session."),
    ] = None,
    name: Annotated[str, typer.Option("--name", help="The subject's pseudonym.")] = "",
    pretrain_from: Annotated[
        list[int] | None,
        typer.Option(
            "--pretrain-from",
            help="An earlier session in the database whose reach rounds pre-train the RBF "
            "networks (repeatable).",
        ),
    ] = None,
    sweep: Annotated[
        bool,
        typer.Option(
            "--sweep/--no-sweep", help="Also pre-train on the protocol's in-silico sweep."
        ),
    ] = True,
    display: Annotated[
        bool,
        typer.Option(
            "--display/--no-display",
            help="Serve the subject's display (/display) while the session runs; in silico "
            "the session then runs in real time.",
        ),
    ] = False,
    display_port: Annotated[
        int, typer.Option("--display-port", help="TCP port of the subject's display.")
    ] = 8001,
    display_wait_s: Annotated[
        float,
        typer.Option(
            "--display-wait-s", help="How long to wait for the display to connect before starting."
        ),
    ] = 120.0,
    as_json: JsonOpt = False,
) -> None:
    """Run a protocol for a subject on a device; every round is stored as it finishes.

    On a robot a fault that needs the operator (an e-stop always) ends the session: resetting
    and resuming is the dashboard's (rehabarm serve); so does a pause when the subject's
    display is lost (docs/guide/display.md).
    """
    from rehabarm.control.devices import SimDevice, VirtualSubject, parse_device
    from rehabarm.session.protocol import read_protocol
    from rehabarm.session.runner import RunOptions

    subject = load_subject(subject_file, height_mm)
    if affected_side is not None:
        data = subject.model_dump(exclude_unset=True, mode="json")
        subject = Subject.from_mapping({**data, "affected_side": affected_side}, "--affected-side")
    setup = load_setup(setup_file)
    source = read_protocol(protocol)
    # everything that can be refused is, before the database is created or the robot moves
    if not 0.0 <= fm_ue <= 66.0:
        raise InputError(f"--fm-ue {fm_ue:g}: expected a Fugl-Meyer UE score in [0, 66]")
    if subject.affected_side == "none" and fm_ue != 66.0:
        raise InputError(
            f"--fm-ue {fm_ue:g} scores an impaired side: give the affected side (--affected-side "
            "left or right, or affected_side in the subject file)"
        )
    virtual = VirtualSubject.impaired(subject.affected_side, fm_ue, seed=seed)
    robot = parse_device(device, virtual)
    source.protocol.limits_on(setup.limits)
    if not 0 < display_port < 65536:
        raise InputError(f"--display-port {display_port}: expected 1..65535")
    if not 0.0 < display_wait_s <= 3600.0:
        raise InputError(f"--display-wait-s {display_wait_s:g}: expected more than 0, at most 3600")
    if not isinstance(robot, SimDevice) and source.protocol.display.required and not display:
        raise InputError(
            f"protocol {source.protocol.name!r} needs the subject's display on a robot "
            "(display.required): give --display, or set display.required = false"
        )
    screen = None
    if display:
        from rehabarm.apps.server.standalone import DisplayServer

        screen = DisplayServer(setup, port=display_port)
        screen.start()
        typer.echo(f"the subject's display: {screen.url}", err=True)
    try:
        result = _run_session(
            source, subject, setup, robot, db, screen, display_wait_s,
            RunOptions(
                seed=seed,
                eta0=None if eta0 is None else {s: eta0 for s in SIDES},
                pretrain=sweep,
                sweep_subject=virtual,
                subject_name=name,
                realtime=display,
            ),
            pretrain_from or [],
        )  # fmt: skip
    finally:
        if screen is not None:
            screen.stop()
    out = {
        "session": result.session_id,
        "status": result.status,
        "rounds": len(result.rounds),
        "eta_final": result.eta_final,
        "simulated_s": round(result.simulated_s, 3),
        "wall_s": round(result.wall_s, 3),
    }
    typer.echo(
        json.dumps(out)
        if as_json
        else f"session {out['session']}: {out['status']}, "
        f"{out['rounds']} rounds, eta {out['eta_final']}"
    )


def _run_session(
    source: Any,
    subject: Subject,
    setup: Any,
    robot: Any,
    db: str | None,
    screen: Any,
    display_wait_s: float,
    options: Any,
    pretrain_from: list[int],
) -> Any:
    """The session run: its store opened, its history read, its display awaited on a robot."""
    import dataclasses

    from rehabarm.control.devices import SimDevice
    from rehabarm.session.runner import SessionRunner
    from rehabarm.store import open_store

    if screen is not None:
        options = dataclasses.replace(options, display=screen.display.link)
        if not isinstance(robot, SimDevice):  # before the database is created
            screen.wait_for_display(display_wait_s)
    with open_store(database_url(db)) as store:
        for i in pretrain_from:
            store.session(i)  # an InputError naming a session that is not there
        options = dataclasses.replace(
            options, history=[r for i in pretrain_from for r in store.rounds(i)]
        )
        runner = SessionRunner(source, subject, setup, device=robot, options=options)
        if screen is not None:
            runner.listener = screen.listener(source.protocol, runner.workspaces)
            screen.runner = runner
        return runner.run(store)
