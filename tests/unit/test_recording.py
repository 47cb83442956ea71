"""Reading recorded trajectories: the format and every documented bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rehabarm.errors import InputError
from rehabarm.recording import Recording, read_recording


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "trace.csv"
    path.write_text(text)
    return path


def test_reads_rounds_sides_and_ignores_other_columns(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "round,side,t_s,x_mm,y_mm,fx_human_n\n"
        "2,right,0.0,400,200,1.5\n1,left,0.0,-400,200,0\n1,left,0.001,-399,201,0\n"
        "2,right,0.001,401,199,1\n1,right,0.5,230,50,0\n",
    )
    rec = read_recording(path, require=("round", "side"))
    assert len(rec) == 5
    np.testing.assert_allclose(rec.p_m[0], [0.4, 0.2])
    assert rec.p_m.shape == (5, 2)
    groups = [(s, r, rows.tolist()) for s, r, rows in rec.groups()]
    assert groups == [("left", 1, [1, 2]), ("right", 1, [4]), ("right", 2, [0, 3])]


def test_optional_z_and_no_round_or_side(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path, "t_s,x_mm,y_mm,z_mm\n0,1,2,3\n0.1,1,2,4\n"))
    assert rec.p_m.shape == (2, 3)
    assert rec.round is None
    assert rec.side is None
    assert [(s, r) for s, r, _ in rec.groups()] == [(None, None)]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty file"),
        ("t_s,x_mm\n0,1\n", "missing column 'y_mm'"),
        ("t_s,x_mm,y_mm\n0,1,2\n", "missing column 'round'"),
        ("round,side,t_s,x_mm,y_mm\n1,left,0,abc,2\n", ":2: column 'x_mm': 'abc' is not a number"),
        ("round,side,t_s,x_mm,y_mm\n1,left,0,1,2\n1,left,0.1,nan,2\n", ":3: column 'x_mm' is not"),
        ("round,side,t_s,x_mm,y_mm\n1,middle,0,1,2\n", "'middle': expected 'left' or 'right'"),
        ("round,side,t_s,x_mm,y_mm\n1.5,left,0,1,2\n", "column 'round': '1.5' is not an integer"),
        ("round,side,t_s,x_mm,y_mm\n1,left,0\n", ":2: 3 fields: expected 5"),
        ("round,side,t_s,x_mm,y_mm\n", "no samples"),
    ],
)
def test_bad_files_name_the_line_and_column(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        read_recording(write(tmp_path, text), require=("round", "side"))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_recording(tmp_path / "absent.csv")


def test_recording_arrays_are_read_only(tmp_path: Path) -> None:
    rec: Recording = read_recording(write(tmp_path, "t_s,x_mm,y_mm\n0,1,2\n"))
    assert not rec.p_m.flags.writeable
