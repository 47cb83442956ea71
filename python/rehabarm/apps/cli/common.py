"""What the command line's commands share: the typer app, the options and the loading of a
subject, a bench and a database URL."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from rehabarm.errors import InputError
from rehabarm.model.bench import Setup
from rehabarm.model.subject import Subject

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


def check_plot_path(plot: Path | None) -> None:
    """Refuse a --plot file that cannot be written, before the computation."""
    if plot is not None:
        from rehabarm.report.plots import figure_path

        figure_path(plot, "--plot")
