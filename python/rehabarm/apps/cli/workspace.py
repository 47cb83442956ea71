"""``rehabarm workspace``, ``field`` and ``calibrate``: the workspace, its field and the
learning of eta from recorded traces (Eq 1-11)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from rehabarm.apps.cli.common import (
    D0Opt,
    HeightOpt,
    JsonOpt,
    ResolutionOpt,
    SamplesOpt,
    SeedOpt,
    SetupOpt,
    SubjectOpt,
    app,
    check_plot_path,
    load_setup,
    load_subject,
)
from rehabarm.errors import InputError
from rehabarm.model.subject import SIDES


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
    from rehabarm.model.workspace import build_workspaces, workspaces_document

    check_plot_path(plot)
    subj = load_subject(subject, height_mm)
    stp = load_setup(setup)
    spaces = build_workspaces(subj, stp, samples=samples, seed=seed, resolution_mm=resolution_mm)
    if plot is not None:
        from rehabarm.report.plots import plot_workspaces, save

        save(plot_workspaces(spaces, labels=[f"{subj.height_mm:g} mm"]), plot)
    if as_json:
        typer.echo(json.dumps(workspaces_document(spaces)))
        return
    from rehabarm.session.protocol import PAPER_TARGETS_MM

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
    from rehabarm.field.repulsive import RepulsiveField, max_curvature_distance_m
    from rehabarm.model.subject import check_side
    from rehabarm.model.workspace import build_workspace
    from rehabarm.report.plots import plot_field, save

    check_plot_path(plot)
    subj = load_subject(subject, height_mm)
    space = build_workspace(subj, load_setup(setup), check_side(side), samples=samples, seed=seed)
    repulsive = RepulsiveField.from_workspace(space, eta, d0_m=d0_mm * 1e-3)
    save(plot_field(repulsive, workspace=space), plot)
    typer.echo(
        f"{side} field: eta = {repulsive.eta:g} 1/m^2, d0 = {d0_mm:g} mm, peak force "
        f"{repulsive.peak_force_n:.2f} N at "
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
    from rehabarm.assess.recordings import read_recording
    from rehabarm.field.calibration import calibrate as run
    from rehabarm.field.calibration import calibration_document
    from rehabarm.model.workspace import load_workspaces

    if rule not in ("paper", "signed"):
        raise InputError(f"--rule: {rule!r}: expected 'paper' or 'signed'")
    check_plot_path(plot)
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
        from rehabarm.report.plots import plot_eta_history, save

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
