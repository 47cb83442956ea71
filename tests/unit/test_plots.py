"""Figure files: the formats rehabarm writes, checked before anything is drawn."""

from __future__ import annotations

from pathlib import Path

import pytest
from matplotlib.figure import Figure

from rehabarm.errors import InputError
from rehabarm.report.plots import figure_path, save


@pytest.mark.parametrize("name", ["f.png", "f.svg", "f.pdf", "F.PDF"])
def test_the_documented_formats_are_written(tmp_path: Path, name: str) -> None:
    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    save(fig, tmp_path / name)
    assert (tmp_path / name).stat().st_size > 500


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("f.xyz", "format 'xyz': expected a file name ending in .png, .svg or .pdf"),
        ("f", "no extension: expected a file name ending in .png, .svg or .pdf"),
        ("absent/f.png", "directory '.*absent' does not exist"),
    ],
)
def test_other_paths_are_refused_without_writing(tmp_path: Path, name: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        save(Figure(), tmp_path / name)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match=f"^--plot {tmp_path / name}: "):
        figure_path(tmp_path / name, "--plot")
