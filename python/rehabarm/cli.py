"""The ``rehabarm`` command line (typer).

Every command validates its input at the edge; an error prints one line on stderr,
``rehabarm: error: ...``, and exits with status 2 for a usage or input error, 1 otherwise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from rehabarm.errors import ConfigError, InputError, RehabarmError
from rehabarm.setup import Setup
from rehabarm.subject import SIDES, Subject

__all__ = ["app", "main"]

app = typer.Typer(
    name="rehabarm",
    help="Robot-assisted bilateral upper-limb rehabilitation (Miao et al. 2024).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts carry units in brackets, "[mm]": not markup
)

HeightOpt = Annotated[
    float | None,
    typer.Option("--height-mm", help="Body height [mm]; overrides the subject file's."),
]
SubjectOpt = Annotated[
    Path | None, typer.Option("--subject", help="Subject TOML file (examples/subject.toml).")
]
SetupOpt = Annotated[
    Path | None, typer.Option("--setup", help="Setup TOML file (examples/setup.toml).")
]
SamplesOpt = Annotated[int, typer.Option("--samples", help="Joint configurations per side.")]
#: Largest seed: the store keeps a seed in a signed 64-bit column (and the seeds a session
#: derives from it, such as seed + 1 for its in-silico loop, still fit the core's u64).
MAX_SEED = 2**63 - 1
SeedOpt = Annotated[
    int,
    typer.Option("--seed", min=0, max=MAX_SEED, help="Seed of the random generators, >= 0."),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]
D0Opt = Annotated[float, typer.Option("--d0-mm", help="Range of the field d0 [mm].")]
ResolutionOpt = Annotated[float, typer.Option("--resolution-mm", help="Boundary grid cell [mm].")]

DbOpt = Annotated[
    str | None,
    typer.Option(
        "--db",
        help="Session database: sqlite:///PATH, a path, or postgresql+psycopg://USER@HOST/DB "
        "(default: $REHABARM_DB, else sqlite:///rehabarm.db).",
    ),
]


def database_url(db: str | None) -> str:
    """The database of a command: --db, else $REHABARM_DB, else rehabarm.db here."""
    import os

    from rehabarm.store import DEFAULT_URL

    return db or os.environ.get("REHABARM_DB") or DEFAULT_URL


def load_subject(path: Path | None, height_mm: float | None) -> Subject:
    """The subject of a command: from `path`, with `height_mm` overriding its height."""
    if path is None and height_mm is None:
        raise InputError("give --height-mm or --subject FILE")
    if path is None:
        return Subject.from_mapping({"height_mm": height_mm}, source="--height-mm")
    subject = Subject.from_toml(path)
    if height_mm is None:
        return subject
    data = subject.model_dump(exclude_unset=True, mode="json")
    data["height_mm"] = height_mm
    return Subject.from_mapping(data, source=f"{path} with --height-mm")


def load_setup(path: Path | None) -> Setup:
    """The setup of a command: from `path`, or the defaults."""
    return Setup() if path is None else Setup.from_toml(path)


@app.command()
def workspace(
    height_mm: HeightOpt = None,
    subject: SubjectOpt = None,
    setup: SetupOpt = None,
    samples: SamplesOpt = 1_000_000,
    seed: SeedOpt = 0,
    resolution_mm: ResolutionOpt = 5.0,
    as_json: JsonOpt = False,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write a figure (PNG/SVG/PDF).")
    ] = None,
) -> None:
    """Compute the subject-specific workspace of each handle (Eq 1-4)."""
    from rehabarm.workspace import build_workspaces, workspaces_document

    _plot_path(plot)
    subj = load_subject(subject, height_mm)
    stp = load_setup(setup)
    spaces = build_workspaces(subj, stp, samples=samples, seed=seed, resolution_mm=resolution_mm)
    if plot is not None:
        from rehabarm.plots import plot_workspaces, save

        save(plot_workspaces(spaces, labels=[f"{subj.height_mm:g} mm"]), plot)
    if as_json:
        typer.echo(json.dumps(workspaces_document(spaces)))
        return
    from rehabarm.plots import PAPER_TARGETS_MM

    typer.echo(f"subject {subj.height_mm:g} mm, handle plane z = {stp.plane_z_m * 1e3:g} mm")
    for side in SIDES:
        ws = spaces[side]
        inside = ws.contains([[x * 1e-3, y * 1e-3] for x, y in PAPER_TARGETS_MM[side]])
        cx, cy = ws.centroid_mm
        typer.echo(
            f"{side:>5}: area {ws.area_mm2 / 100:.0f} cm^2, centre [{cx:.1f}, {cy:.1f}] mm, "
            f"{len(ws.boundary_m)} vertices, paper targets inside: "
            f"{'yes' if inside.all() else 'NO'}"
        )
    if plot is not None:
        typer.echo(f"figure: {plot}")


@app.command()
def field(
    eta: Annotated[float, typer.Option("--eta", help="eta of Eq 5-6 [1/m^2].")],
    plot: Annotated[Path, typer.Option("--plot", help="Write the figure (PNG/SVG/PDF).")],
    height_mm: HeightOpt = None,
    subject: SubjectOpt = None,
    setup: SetupOpt = None,
    d0_mm: D0Opt = 100.0,
    side: Annotated[str, typer.Option("--side", help="Which handle to draw.")] = "left",
    samples: SamplesOpt = 1_000_000,
    seed: SeedOpt = 0,
) -> None:
    """Draw the repulsive field on the subject's workspace (Eq 5-10, like Figure 4)."""
    from rehabarm.constraint import RepulsiveField, max_curvature_distance_m
    from rehabarm.plots import plot_field, save
    from rehabarm.subject import check_side
    from rehabarm.workspace import build_workspace

    _plot_path(plot)
    subj = load_subject(subject, height_mm)
    space = build_workspace(subj, load_setup(setup), check_side(side), samples=samples, seed=seed)
    repulsive = RepulsiveField.from_workspace(space, eta, d0_m=d0_mm * 1e-3)
    save(plot_field(repulsive, workspace=space), plot)
    typer.echo(
        f"{side} field: eta = {repulsive.eta:g} 1/m^2, d0 = {d0_mm:g} mm, peak force "
        f"{repulsive.gain_nm * np.sqrt(2 * repulsive.eta) * np.exp(-0.5):.2f} N at "
        f"{repulsive.peak_distance_m * 1e3:.1f} mm from the boundary; maximum force-line "
        f"curvature at {max_curvature_distance_m(repulsive) * 1e3:.1f} mm (Eq 10)"
    )
    typer.echo(f"figure: {plot}")


@app.command()
def calibrate(
    trace: Annotated[Path, typer.Argument(help="CSV: round,side,t_s,x_mm,y_mm.")],
    workspace_file: Annotated[
        Path, typer.Option("--workspace", help="Workspaces JSON (rehabarm workspace --json).")
    ],
    eta0: Annotated[float, typer.Option("--eta0", help="Starting eta [1/m^2].")] = 400.0,
    d_eta: Annotated[float, typer.Option("--d-eta", help="Step of eta, Eq 8 [1/m^2].")] = 30.0,
    rate: Annotated[float, typer.Option("--rate", help="Learning rate delta, Eq 8.")] = 0.5,
    epsilon_mm: Annotated[
        float, typer.Option("--epsilon-mm", help="Deviation threshold, Eq 11 [mm].")
    ] = 30.0,
    rule: Annotated[
        str, typer.Option("--rule", help="paper (grow until converged) or signed.")
    ] = "paper",
    d0_mm: D0Opt = 100.0,
    as_json: JsonOpt = False,
    plot: Annotated[Path | None, typer.Option("--plot", help="Figure like Figure 7.")] = None,
) -> None:
    """Replay recorded boundary-tracing rounds through the eta learner (Eq 8-11)."""
    from rehabarm.calibration import calibrate as run
    from rehabarm.calibration import calibration_document
    from rehabarm.recording import read_recording
    from rehabarm.workspace import load_workspaces

    if rule not in ("paper", "signed"):
        raise InputError(f"--rule: {rule!r}: expected 'paper' or 'signed'")
    _plot_path(plot)
    recording = read_recording(trace, require=("round", "side"))
    learners = run(
        recording,
        load_workspaces(workspace_file),
        d0_m=d0_mm * 1e-3,
        eta0=eta0,
        d_eta=d_eta,
        rate=rate,
        epsilon_m=epsilon_mm * 1e-3,
        rule=rule,
    )
    doc = calibration_document(learners, recording)
    if plot is not None:
        from rehabarm.plots import plot_eta_history, save

        histories = {s: learner.history_ for s, learner in learners.items()}
        save(plot_eta_history(histories, epsilon_m=epsilon_mm * 1e-3), plot)
    if as_json:
        typer.echo(json.dumps(doc))
        return
    for side, result in doc.items():
        typer.echo(f"{side}:")
        for r in result["rounds"]:
            mark = "converged" if r["converged"] else "not converged"
            typer.echo(
                f"  round {r['round']:>3}: eta {r['eta']:7.1f}, deviation "
                f"{r['deviation_mm']:6.1f} mm, {mark}"
            )
        typer.echo(f"  final eta: {result['eta_final']:g}")


@app.command()
def indicators(
    recording_file: Annotated[Path, typer.Argument(help="CSV: t_s,x_mm,y_mm[,z_mm,round,side].")],
    filter_name: Annotated[
        str, typer.Option("--filter", help="butterworth (default) or none (Eq 12-14 raw).")
    ] = "butterworth",
    cutoff_hz: Annotated[float, typer.Option("--cutoff-hz", help="Butterworth cutoff [Hz].")] = 8.0,
    segmentation: Annotated[
        str, typer.Option("--segmentation", help="window (default), speed or targets.")
    ] = "window",
    start_mm: Annotated[
        str | None, typer.Option("--start-mm", help="Start target of the left handle, 'x,y'.")
    ] = None,
    end_mm: Annotated[
        str | None, typer.Option("--end-mm", help="End target of the left handle, 'x,y'.")
    ] = None,
    radius_mm: Annotated[float, typer.Option("--radius-mm", help="Target radius [mm].")] = 10.0,
    as_json: JsonOpt = False,
) -> None:
    """Performance indicators of each round and side of a recording (Eq 12-14 and extras).

    With --segmentation targets, --start-mm and --end-mm are the left handle's targets; the
    right handle's are their mirror images (x -> -x).
    """
    from rehabarm.indicators import IndicatorSettings, Targets, measure_recording
    from rehabarm.recording import read_recording

    settings = IndicatorSettings.from_mapping(
        {"filter": filter_name, "cutoff_hz": cutoff_hz, "segmentation": segmentation},
        source="options",
    )
    targets = None
    if segmentation == "targets":
        if start_mm is None or end_mm is None:
            raise InputError("--segmentation targets needs --start-mm X,Y and --end-mm X,Y")
        start, end = _point_mm(start_mm, "--start-mm"), _point_mm(end_mm, "--end-mm")
        if not 0.0 < radius_mm <= 1000.0:
            raise InputError(f"--radius-mm {radius_mm:g}: expected a target radius in (0, 1000] mm")
        mirror = np.array([-1.0, 1.0])
        targets = {
            "left": Targets(tuple(start), tuple(end), radius_mm * 1e-3),
            "right": Targets(tuple(start * mirror), tuple(end * mirror), radius_mm * 1e-3),
            "": Targets(tuple(start), tuple(end), radius_mm * 1e-3),
        }
    rounds = measure_recording(read_recording(recording_file), settings, targets)
    if as_json:
        typer.echo(json.dumps([r.to_dict() for r in rounds]))
        return
    for r in rounds:
        m = r.indicators
        label = " ".join(x for x in (r.side, None if r.round is None else f"round {r.round}") if x)
        typer.echo(
            f"{label or 'recording'}: peak speed {m.peak_speed_m_s * 1e3:.2f} mm/s, smoothness "
            f"{m.smoothness:.3f}, duration {m.duration_s:.3f} s; SPARC {m.sparc:.2f}, "
            f"{m.speed_peaks} speed peak(s)"
        )


def _point_mm(text: str, option: str) -> np.ndarray:
    """'x,y' in millimetres -> metres."""
    from rehabarm.recording import MAX_POSITION_MM

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 2 or not (np.abs(values) <= MAX_POSITION_MM).all():
        raise InputError(
            f"{option}: {text!r}: expected two numbers 'x,y' in mm, each within "
            f"{MAX_POSITION_MM:g} mm of the device-frame origin"
        )
    return np.asarray(values) * 1e-3


def _plot_path(plot: Path | None) -> None:
    """Refuse a --plot file that cannot be written, before the computation."""
    if plot is not None:
        from rehabarm.plots import figure_path

        figure_path(plot, "--plot")


@app.command()
def desired(
    distance_mm: Annotated[float, typer.Option("--distance-mm", help="Reach length L [mm].")],
    duration_s: Annotated[
        float | None, typer.Option("--duration-s", help="Desired duration D_d [s].")
    ] = None,
    radius_mm: Annotated[
        float | None, typer.Option("--radius-mm", help="Target radius R [mm] (Fitts' law).")
    ] = None,
    fitts_a: Annotated[float, typer.Option("--fitts-a", help="Fitts' a [s].")] = 1.0,
    fitts_b: Annotated[float, typer.Option("--fitts-b", help="Fitts' b [s].")] = 1.0,
    as_json: JsonOpt = False,
) -> None:
    """Desired indicators of a reach from Fitts' law and minimum jerk (Eq 15-19)."""
    from rehabarm.desired import desired_indicators

    if (duration_s is None) == (radius_mm is None):
        raise InputError("give either --duration-s or --radius-mm (with --fitts-a and --fitts-b)")
    result = desired_indicators(
        distance_mm * 1e-3,
        duration_s=duration_s,
        radius_m=None if radius_mm is None else radius_mm * 1e-3,
        fitts_a_s=fitts_a,
        fitts_b_s=fitts_b,
    ).to_dict()
    if as_json:
        typer.echo(json.dumps(result))
        return
    typer.echo(
        f"peak speed {result['peak_speed_mm_s']:.2f} mm/s, smoothness {result['smoothness']:.3f},"
        f" duration {result['duration_s']:.3f} s"
    )


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", help="Samples CSV to write.")],
    height_mm: HeightOpt = None,
    subject: SubjectOpt = None,
    setup: SetupOpt = None,
    task: Annotated[
        str, typer.Option("--task", help="reach (the paper's targets) or trace.")
    ] = "reach",
    rounds: Annotated[int, typer.Option("--rounds", help="Rounds to run.")] = 10,
    k: Annotated[float, typer.Option("--k", help="Difficulty level k [(m/s)/N].")] = 0.08,
    eta: Annotated[float, typer.Option("--eta", help="eta of the field [1/m^2].")] = 530.0,
    duration_s: Annotated[
        float, typer.Option("--duration-s", help="Desired duration of a reach [s].")
    ] = 2.5,
    impairment: Annotated[
        float, typer.Option("--impairment", help="Fugl-Meyer UE score, 0-66 (66 healthy).")
    ] = 66.0,
    seed: SeedOpt = 0,
    samples: SamplesOpt = 200_000,
    as_json: JsonOpt = False,
) -> None:
    """Run the virtual subject on the simulated robot at fixed k and eta; write the samples."""
    import time

    from rehabarm.sim import simulate as run

    started = time.perf_counter()
    if not 0.0 <= impairment <= 66.0:
        raise InputError(f"--impairment {impairment:g}: expected a Fugl-Meyer score in [0, 66]")
    result = run(
        load_subject(subject, height_mm),
        load_setup(setup),
        task=task,
        rounds=rounds,
        k=k,  # type: ignore[arg-type]
        eta=eta,
        seed=seed,
        duration_s=duration_s,
        fm_ue=impairment,
        samples=samples,
    )
    result.write_csv(out)
    wall = time.perf_counter() - started
    doc = {
        "rounds": result.rounds,
        "simulated_s": result.simulated_s,
        "sim_wall_s": result.sim_wall_s,
        "wall_s": wall,
        "realtime_factor": result.simulated_s / result.sim_wall_s,
    }
    if as_json:
        typer.echo(json.dumps(doc))
        return
    typer.echo(
        f"{doc['rounds']} {task} rounds, {doc['simulated_s']:.1f} s simulated in "
        f"{doc['sim_wall_s'] * 1e3:.1f} ms ({doc['realtime_factor']:.0f} x real time); "
        f"samples: {out}"
    )


@app.command()
def emulate(
    port: Annotated[int, typer.Option("--port", help="UDP port to serve on.")] = 9870,
    host: Annotated[str, typer.Option("--host", help="Address to serve on.")] = "127.0.0.1",
    setup: SetupOpt = None,
    loss: Annotated[float, typer.Option("--loss", help="Fraction of samples to drop.")] = 0.0,
    rate_hz: Annotated[float, typer.Option("--rate-hz", help="Sample rate [Hz].")] = 1000.0,
    duration_s: Annotated[
        float, typer.Option("--duration-s", help="Stop after this long (0: until Ctrl-C).")
    ] = 0.0,
    seed: SeedOpt = 0,
    peer_timeout_s: Annotated[
        float,
        typer.Option("--peer-timeout-s", help="Silence of the peer served before another may."),
    ] = 1.0,
    clock_offset_s: Annotated[
        float, typer.Option("--clock-offset-s", help="The clock's reading at the start [s].")
    ] = 0.0,
    clock_drift_ppm: Annotated[
        float, typer.Option("--clock-drift-ppm", help="The clock's drift (negative: slow).")
    ] = 0.0,
    clock_fault: Annotated[
        str,
        typer.Option("--clock-fault", help="none, freeze, back (step back) or ahead (step ahead)."),
    ] = "none",
    clock_fault_at_s: Annotated[
        float, typer.Option("--clock-fault-at-s", help="When the clock fault starts [s].")
    ] = 0.0,
    clock_step_s: Annotated[
        float, typer.Option("--clock-step-s", help="The step of back or ahead [s].")
    ] = 0.0,
    estop: Annotated[
        tuple[float, float] | None,
        typer.Option("--estop", help="Press the e-stop input AT_S FOR_S after the start [s]."),
    ] = None,
    silence: Annotated[
        tuple[float, float] | None,
        typer.Option("--silence", help="Send nothing AT_S FOR_S after the start [s]."),
    ] = None,
) -> None:
    """Serve the UDP robot protocol (docs/protocol.md) from the simulated robot.

    The clock options make the samples' time offset, drifting, frozen or stepped, and
    --estop and --silence press the robot's e-stop or cut the link for a while, to try the
    supervisor's checks and a session's recovery (docs/safety.md).
    """
    from rehabarm import _core
    from rehabarm.protocol import PAPER_TARGETS_LEFT_MM

    if not 0 < port < 65536:
        raise InputError(f"--port {port}: expected 1..65535")
    if not 0.0 <= loss <= 1.0:
        raise InputError(f"--loss {loss:g}: expected a fraction in [0, 1]")
    stp = load_setup(setup)
    start = [
        [sign * x * 1e-3, y * 1e-3, stp.plane_z_m]
        for sign, (x, y) in ((1.0, PAPER_TARGETS_LEFT_MM[0]), (-1.0, PAPER_TARGETS_LEFT_MM[0]))
    ]
    travel = [stp.travel_m(s).tolist() for s in SIDES]

    def listening() -> None:  # the settings checked and the socket bound
        print(
            f"rehabarm emulator on udp://{host}:{port} ({rate_hz:g} Hz, loss {loss:g})",
            file=sys.stderr,
            flush=True,
        )

    stats = _core.emulate(
        host, port, start, travel, rate_hz=rate_hz, loss=loss, seed=seed, duration_s=duration_s,
        peer_timeout_s=peer_timeout_s, clock_offset_s=clock_offset_s,
        clock_drift_ppm=clock_drift_ppm, clock_fault=clock_fault,
        clock_fault_at_s=clock_fault_at_s, clock_step_s=clock_step_s, estop=estop,
        silence=silence, on_listen=listening,
    )  # fmt: skip
    typer.echo(json.dumps(stats))


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("out/demo"),
    db: DbOpt = None,
    seed: SeedOpt = 0,
    samples: SamplesOpt = 1_000_000,
    as_json: JsonOpt = False,
) -> None:
    """The main job: the paper's two subjects through both experiments, stored and reported."""
    from rehabarm.demo import run_demo

    summary = run_demo(out, db=database_url(db), seed=seed, samples=samples, progress=not as_json)
    if as_json:
        typer.echo(json.dumps(summary))


def _fail(message: str, status: int) -> None:
    print(f"rehabarm: error: {message}", file=sys.stderr)
    sys.exit(status)


def main(argv: list[str] | None = None) -> Any:
    """Entry point of the ``rehabarm`` command."""
    try:
        return app(args=argv, standalone_mode=False)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        _fail("interrupted", 130)
    except typer.TyperException as exc:  # usage errors: bad option, bad value
        _fail(exc.format_message().replace("\n", " "), exc.exit_code)
    except (ConfigError, InputError) as exc:
        _fail(str(exc), 2)
    except RehabarmError as exc:
        _fail(str(exc), 1)
    except OSError as exc:
        _fail(f"{exc.filename or ''}: {exc.strerror}" if exc.strerror else str(exc), 1)
    return None


# --- rehabarm report: a stored session's report (rehabarm.report) ---------------------------


def report_command(store: Any, session_id: int, out_dir: Path) -> Path:
    """Write the report of session `session_id` from `store` into `out_dir`; return the page.

    `store` is anything with ``session(id)``, ``rounds(id)``, ``events(id)`` and
    ``samples(id)`` returning the shared records (:mod:`rehabarm.records`) and an Arrow table:
    :func:`rehabarm.store.open_store`'s store, or a stand-in in tests.
    """
    from rehabarm.report import write_report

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
    from rehabarm.store import open_store  # type: ignore[import-not-found, unused-ignore]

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
    as_json: JsonOpt = False,
) -> None:
    """Run a protocol for a subject on a device; every round is stored as it finishes.

    On a robot a fault that needs the operator (an e-stop always) ends the session: resetting
    and resuming is the dashboard's (rehabarm serve).
    """
    from rehabarm.control import parse_device
    from rehabarm.protocol import read_protocol
    from rehabarm.session import SessionRunner
    from rehabarm.store import open_store

    subject = load_subject(subject_file, height_mm)
    if affected_side is not None:
        data = subject.model_dump(exclude_unset=True, mode="json")
        subject = Subject.from_mapping({**data, "affected_side": affected_side}, "--affected-side")
    setup = load_setup(setup_file)
    source = read_protocol(protocol)
    # everything that can be refused is, before the database is created or the robot moves
    parse_device(device)
    source.protocol.limits_on(setup.limits)
    if not 0.0 <= fm_ue <= 66.0:
        raise InputError(f"--fm-ue {fm_ue:g}: expected a Fugl-Meyer UE score in [0, 66]")
    if subject.affected_side == "none" and fm_ue != 66.0:
        raise InputError(
            f"--fm-ue {fm_ue:g} scores an impaired side: give the affected side (--affected-side "
            "left or right, or affected_side in the subject file)"
        )
    with open_store(database_url(db)) as store:
        for i in pretrain_from or []:
            store.session(i)  # an InputError naming a session that is not there
        history = [r for i in pretrain_from or [] for r in store.rounds(i)]
        result = SessionRunner(
            source.protocol,
            subject,
            setup,
            device=device,
            store=store,
            protocol_text=source.text,
            subject_name=name,
            fm_ue=fm_ue,
            eta0=None if eta0 is None else {s: eta0 for s in SIDES},
            seed=seed,
            pretrain=sweep,
            history=history,
        ).run()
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


# -- rehabarm serve: the therapist's dashboard (rehabarm.server, issue 8) ---------------------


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
) -> None:
    """Serve the dashboard (docs/guide/dashboard.md) until Ctrl-C."""
    from rehabarm.control import parse_device
    from rehabarm.server import run
    from rehabarm.server.security import check_bind

    if not 0 < port < 65536:
        raise InputError(f"--port {port}: expected 1..65535")
    check_bind(host, token)  # before the database is opened: exit 2 with the reason
    parse_device(device)
    setup = load_setup(setup_file)
    run(host, port, database_url(db), device=device, protocols=protocols, token=token, setup=setup)
