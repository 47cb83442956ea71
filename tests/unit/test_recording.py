"""Reading recorded trajectories: the format and every documented bad input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rehabarm.assess.recordings import Recording, read_recording
from rehabarm.errors import InputError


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
        (
            "round,side,t_s,x_mm,y_mm\n1,left,0,1,2\n1,left,0.1,1,2,7\n",
            ":3: 6 fields: expected 5 as in the header (an extra field '7'",
        ),
        (
            "round,side,t_s,x_mm,y_mm,x_mm\n1,left,0,1,2,3\n",
            ":1: column 'x_mm' appears twice (fields 4 and 6): expected each column once",
        ),
        (
            "round,side,t_s,x_mm,y_mm\n-1,left,0,1,2\n",
            ":2: column 'round': '-1' is out of range: expected an integer from 0 to",
        ),
        ("round,side,t_s,x_mm,y_mm\n--1,left,0,1,2\n", "'--1' is not an integer"),
        ("round,side,t_s,x_mm,y_mm\n\u00b2,left,0,1,2\n", "'\u00b2' is not an integer"),
        ("round,side,t_s,x_mm,y_mm\n99999999999999999999,left,0,1,2\n", "is out of range"),
        (
            'round,side,t_s,x_mm,y_mm\n1,left,0,1,"2\n' + "3\n" * 70_000,
            ":2: field larger than field limit (131072): expected a CSV row (a quote opened here",
        ),
    ],
)
def test_bad_files_name_the_line_and_column(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(InputError, match=re.escape(message)):
        read_recording(write(tmp_path, text), require=("round", "side"))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_recording(tmp_path / "absent.csv")


def test_recording_arrays_are_read_only(tmp_path: Path) -> None:
    rec: Recording = read_recording(write(tmp_path, "t_s,x_mm,y_mm\n0,1,2\n"))
    assert not rec.p_m.flags.writeable


def write_bytes(tmp_path: Path, data: bytes) -> Path:
    path = tmp_path / "trace.csv"
    path.write_bytes(data)
    return path


GOOD = "t_s,x_mm,y_mm\n0,1,2\n0.001,1,2\n"


def test_a_utf8_byte_order_mark_is_skipped(tmp_path: Path) -> None:
    rec = read_recording(write_bytes(tmp_path, b"\xef\xbb\xbf" + GOOD.encode()))
    np.testing.assert_allclose(rec.p_m, [[0.001, 0.002], [0.001, 0.002]])


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (  # Latin-1: the byte and where it is
            b"t_s,x_mm,y_mm,note\n0,1,2,ok\n0.001,1,2,dur\xe9e\n",
            r"trace.csv:3: byte 14 of the line \(0xe9\) is not UTF-8: expected a UTF-8 CSV "
            r"text \(Latin-1 or Windows-1252\?",
        ),
        (b"\xe9t_s,x_mm,y_mm\n", r"trace.csv:1: byte 1 of the line \(0xe9\)"),
        (  # a BOM shifts nothing: the byte is counted in the file's line
            b"\xef\xbb\xbft_s\xe9,x_mm,y_mm\n",
            r"trace.csv:1: byte 7 of the line \(0xe9\)",
        ),
        (
            bytes(range(256)) * 4,
            r"trace.csv:1: a NUL byte \(byte 1 of the line\): expected a UTF-8 CSV text, not a "
            "binary file",
        ),
        (GOOD.encode() + b"\0" * 64, r"trace.csv:4: a NUL byte .*cut short by a crash"),
        ("t_s,x_mm\n".encode("utf-16"), "trace.csv: UTF-16 text .*expected a UTF-8 CSV text"),
        (b"PK\x03\x04\x14\x00", r"trace.csv: a zip archive \(an .xlsx workbook\?"),
        (b"PAR1\x15\x04", "trace.csv: a Parquet file .*expected a UTF-8 CSV text"),
    ],
)
def test_what_is_not_utf8_text_is_named(tmp_path: Path, data: bytes, message: str) -> None:
    with pytest.raises(InputError, match=message):
        read_recording(write_bytes(tmp_path, data))


def test_a_position_beyond_any_handle_travel_is_refused(tmp_path: Path) -> None:
    text = "t_s,x_mm,y_mm,z_mm\n0,1,2,0\n0.001,1,2,0\n0.002,1,1e9,0\n0.003,1,2,0\n"
    with pytest.raises(InputError, match=r":4: column 'y_mm' = 1e\+09: expected \|y_mm\| <= 2000"):
        read_recording(write(tmp_path, text))
    text = "t_s,x_mm,y_mm,z_mm\n0,1,2,0\n0.001,1,2,-2000.5\n"
    with pytest.raises(InputError, match=r":3: column 'z_mm' = -2000\.5"):
        read_recording(write(tmp_path, text))
    edge = read_recording(write(tmp_path, "t_s,x_mm,y_mm\n0,-2000,2000\n0.001,0,0\n"))
    assert edge.p_m[0].tolist() == [-2.0, 2.0]


def test_a_time_beyond_the_range_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r":3: column 't_s' = 1e\+300: expected \|t_s\| <= 1e\+10"):
        read_recording(write(tmp_path, "t_s,x_mm,y_mm\n0,1,2\n1e300,1,2\n"))
    unix = read_recording(write(tmp_path, "t_s,x_mm,y_mm\n1.7e9,1,2\n1700000000.001,1,2\n"))
    assert unix.t_s[1] - unix.t_s[0] == pytest.approx(1e-3, abs=1e-6)


def rows_1khz(n: int, start_s: float = 0.0) -> list[str]:
    return [f"{start_s + i * 1e-3:.6f},{i * 0.1:.3f},0" for i in range(n)]


def test_an_hour_gap_within_a_round_is_refused(tmp_path: Path) -> None:
    rows = rows_1khz(100) + rows_1khz(100, start_s=3600.0)
    with pytest.raises(
        InputError,
        match=r":102: t_s = 3600 is 3599.9 s after the previous sample's: expected at most "
        r"0.05 s between the samples of a round \(a lost stretch, or two recordings",
    ):
        read_recording(write(tmp_path, "t_s,x_mm,y_mm\n" + "\n".join(rows) + "\n"))


def test_the_same_samples_as_two_rounds_are_read(tmp_path: Path) -> None:
    lines = [f"1,{r}" for r in rows_1khz(100)] + [f"2,{r}" for r in rows_1khz(100, 3600.0)]
    rec = read_recording(write(tmp_path, "round,t_s,x_mm,y_mm\n" + "\n".join(lines) + "\n"))
    assert [r for _, r, _ in rec.groups()] == [1, 2]


def test_rounds_that_restart_at_zero_need_their_round_numbers(tmp_path: Path) -> None:
    rows = rows_1khz(50) + rows_1khz(50)
    with pytest.raises(InputError, match=r":52: t_s = 0 comes before .*its own 'round'"):
        read_recording(write(tmp_path, "t_s,x_mm,y_mm\n" + "\n".join(rows) + "\n"))


def test_time_is_checked_per_side_and_round(tmp_path: Path) -> None:
    """Both handles interleaved in time, each round from t = 0: no gap, no reordering."""
    lines = [
        f"{r},{side},{i * 1e-3:.3f},{sign * 400},200"
        for r in (1, 2)
        for i in range(30)
        for side, sign in (("left", -1), ("right", 1))
    ]
    rec = read_recording(
        write(tmp_path, "round,side,t_s,x_mm,y_mm\n" + "\n".join(lines) + "\n"),
        require=("round", "side"),
    )
    assert [len(rows) for _, _, rows in rec.groups()] == [30, 30, 30, 30]


@pytest.mark.parametrize(
    ("step_ms", "gap_ms", "refused"),
    [
        (1.0, 49.0, False),  # 1 kHz: a lost stretch up to 50 ms is interpolated
        (1.0, 51.0, True),
        (10.0, 99.0, False),  # 100 Hz: ten of its steps
        (10.0, 101.0, True),
        (100.0, 990.0, False),  # 10 Hz: ten of its steps, 1 s
        (100.0, 1010.0, True),
    ],
)
def test_the_gap_threshold(tmp_path: Path, step_ms: float, gap_ms: float, refused: bool) -> None:
    t = np.concatenate([np.arange(20) * step_ms, 19 * step_ms + gap_ms + np.arange(20) * step_ms])
    text = "t_s,x_mm,y_mm\n" + "".join(f"{v * 1e-3:.6f},0,0\n" for v in t)
    if refused:
        with pytest.raises(InputError, match=r":22: t_s = .* s after the previous sample's"):
            read_recording(write(tmp_path, text))
    else:
        assert len(read_recording(write(tmp_path, text))) == 40


def test_a_step_shorter_than_a_microsecond_is_refused(tmp_path: Path) -> None:
    text = "t_s,x_mm,y_mm\n0,0,0\n0.001,1,0\n0.0010001,2,0\n"
    message = r":4: t_s = 0\.0010001 is 1e-07 s after .* at least 1e-06 s apart"
    with pytest.raises(InputError, match=message):
        read_recording(write(tmp_path, text))
