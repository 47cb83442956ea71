"""``rehabarm indicators`` and ``desired``: the indicators of recorded reaches and their desired
values (Eq 12-19)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from numpy.typing import NDArray

from rehabarm.apps.cli.common import (
    JsonOpt,
    app,
)
from rehabarm.errors import InputError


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
    from rehabarm.assess.indicators import IndicatorSettings, Targets, measure_recording
    from rehabarm.assess.recordings import read_recording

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
    from rehabarm.assess.recordings import MAX_POSITION_MM

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 2 or not (np.abs(values) <= MAX_POSITION_MM).all():
        raise InputError(
            f"{option}: {text!r}: expected two numbers 'x,y' in mm, each within "
            f"{MAX_POSITION_MM:g} mm of the device-frame origin"
        )
    point: NDArray[Any] = np.asarray(values) * 1e-3
    return point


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
    from rehabarm.assess.desired import desired_indicators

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
