"""``rehabarm indicators`` and ``rehabarm desired`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rehabarm.assess.desired import PAPER_DURATIONS_S, minimum_jerk

EXE = str(Path(sys.executable).with_name("rehabarm"))
START, END = np.array([-400.0, 200.0]), np.array([-230.0, 50.0])
L_MM = float(np.linalg.norm(END - START))


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=120, check=False)


def recording(path: Path) -> Path:
    """Four rounds per side at the paper's four speeds, with a force column to be ignored."""
    lines = ["round,side,t_s,x_mm,y_mm,fx_human_n"]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        for r, duration in enumerate(PAPER_DURATIONS_S, start=1):
            t = np.arange(0.0, duration + 5e-4, 1e-3)
            s, _ = minimum_jerk(t, L_MM, duration)
            p = START + np.outer(s / L_MM, END - START)
            lines += [
                f"{r},{side},{ti:.4f},{sign * x:.5f},{y:.5f},1.0"
                for ti, (x, y) in zip(t, p, strict=True)
            ]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_indicators_json_per_round_and_side(tmp_path: Path) -> None:
    result = run("indicators", str(recording(tmp_path / "rec.csv")), "--json")
    assert result.returncode == 0, result.stderr
    rounds = json.loads(result.stdout)
    assert [(r["side"], r["round"]) for r in rounds] == [
        (s, k) for s in ("left", "right") for k in (1, 2, 3, 4)
    ]
    expected = [94.46, 121.45, 170.04, 283.39]
    for r in rounds:
        assert r["peak_speed_mm_s"] == pytest.approx(expected[r["round"] - 1], rel=0.005)
        assert r["smoothness"] == pytest.approx(0.533, rel=0.005)
        assert r["duration_s"] == pytest.approx(PAPER_DURATIONS_S[r["round"] - 1], rel=1e-3)
        assert {"sparc", "speed_peaks", "normalized_jerk", "path_length_ratio"} <= set(r)


def test_indicators_raw_and_text(tmp_path: Path) -> None:
    path = recording(tmp_path / "rec.csv")
    raw = run("indicators", str(path), "--filter", "none", "--json")
    assert raw.returncode == 0, raw.stderr
    assert json.loads(raw.stdout)[0]["peak_speed_mm_s"] == pytest.approx(94.46, rel=0.001)
    text = run("indicators", str(path), "--cutoff-hz", "6")
    assert "left round 1: peak speed 94." in text.stdout


def test_segmentation_by_targets(tmp_path: Path) -> None:
    path = recording(tmp_path / "rec.csv")
    result = run(
        "indicators",
        str(path),
        "--segmentation",
        "targets",
        "--start-mm",
        "-400,200",
        "--end-mm",
        "-230,50",
        "--radius-mm",
        "5",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    for r in json.loads(result.stdout):
        full = PAPER_DURATIONS_S[r["round"] - 1]
        assert 0.5 * full < r["duration_s"] < full  # the time inside the targets is cut off
    missing = run("indicators", str(path), "--segmentation", "targets")
    assert "needs --start-mm" in missing.stderr
    bad = run(
        "indicators", str(path), "--segmentation", "targets", "--start-mm", "1", "--end-mm", "2,3"
    )
    assert "--start-mm: '1': expected two numbers" in bad.stderr


def test_a_plain_recording_without_rounds(tmp_path: Path) -> None:
    t = np.arange(0.0, 2.0, 0.01)
    s, _ = minimum_jerk(t, 200.0, 2.0)
    path = tmp_path / "plain.csv"
    path.write_text("t_s,x_mm,y_mm\n" + "\n".join(f"{a},{b},0" for a, b in zip(t, s, strict=True)))
    result = run("indicators", str(path), "--json")
    assert result.returncode == 0, result.stderr
    (only,) = json.loads(result.stdout)
    assert "round" not in only
    assert "side" not in only


@pytest.mark.parametrize(
    ("content", "extra", "fragment"),
    [
        ("t_s,x_mm\n0,1\n", [], "missing column 'y_mm'"),
        (
            "t_s,x_mm,y_mm\n0,0,0\n0.1,1,1\n0.1,2,2\n0.3,3,3\n",
            ["--filter", "none"],
            "rec.csv:4: t_s = 0.1 repeats",
        ),
        (
            "t_s,x_mm,y_mm\n0,0,0\n0.2,1,1\n0.1,2,2\n0.3,3,3\n",
            ["--filter", "none"],
            "rec.csv:4: t_s = 0.1 comes before",
        ),
        ("t_s,x_mm,y_mm\n0,0,0\n0.1,nan,1\n0.2,2,2\n", [], "rec.csv:3: column 'x_mm'"),
        ("t_s,x_mm,y_mm\n0,0,0\n0.1,1,1\n", [], "2 samples: expected at least 3"),
        ("t_s,x_mm,y_mm\n0,0,0\n0.1,0,0\n0.2,0,0\n", ["--filter", "none"], "never starts"),
        ("t_s,x_mm,y_mm\n0,0,0\n0.1,0,0\n0.2,0,0\n", ["--filter", "kalman"], "filter"),
    ],
)
def test_indicator_errors_name_the_row_or_column(
    tmp_path: Path, content: str, extra: list[str], fragment: str
) -> None:
    path = tmp_path / "rec.csv"
    path.write_text(content)
    result = run("indicators", str(path), *extra)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert fragment in result.stderr


def one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    """Exit status 2 and one line: no traceback, and no RuntimeWarning either."""
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("rehabarm: error: ")
    return lines[0]


def reach_rows(change: str = "") -> list[str]:
    """A 1 kHz reach of 1.5 s as 'round,side,t_s,x_mm,y_mm' rows; `change` replaces row 700."""
    t = np.arange(0.0, 1.5 + 5e-4, 1e-3)
    s, _ = minimum_jerk(t, L_MM, 1.5)
    p = START + np.outer(s / L_MM, END - START)
    rows = [f"1,left,{a:.4f},{x:.5f},{y:.5f}" for a, (x, y) in zip(t, p, strict=True)]
    if change:
        rows[700] = change
    return rows


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ("1,left,0.7,1e300,1e300", "rec.csv:702: column 'x_mm' = 1e+300: expected |x_mm| <= 2000"),
        ("1,left,1e300,-300,100", "rec.csv:702: column 't_s' = 1e+300: expected |t_s| <= 1e+10 s"),
        ("1,left,0.7000,-300,1e9", "rec.csv:702: column 'y_mm' = 1e+09: expected |y_mm| <= 2000"),
        ("1,left,3600.7,-300,100", "rec.csv:702: t_s = 3600.7 is 3600 s after the previous"),
        ("1,left,0.7,-300,100,0", "rec.csv:702: 6 fields: expected 5 as in the header"),
        ("-1,left,0.7,-300,100", "rec.csv:702: column 'round': '-1' is out of range"),
    ],
)
def test_values_no_recording_holds_are_one_line_errors(
    tmp_path: Path, change: str, fragment: str
) -> None:
    path = tmp_path / "rec.csv"
    path.write_text("round,side,t_s,x_mm,y_mm\n" + "\n".join(reach_rows(change)) + "\n")
    for extra in ([], ["--filter", "none"]):
        assert fragment in one_error_line(run("indicators", str(path), *extra))


def test_an_excel_byte_order_mark_reads_like_plain_utf8(tmp_path: Path) -> None:
    text = "round,side,t_s,x_mm,y_mm\n" + "\n".join(reach_rows()) + "\n"
    plain, excel = tmp_path / "plain.csv", tmp_path / "excel.csv"
    plain.write_text(text)
    excel.write_bytes(b"\xef\xbb\xbf" + text.encode())
    a, b = run("indicators", str(plain), "--json"), run("indicators", str(excel), "--json")
    assert b.returncode == 0, b.stderr
    assert json.loads(a.stdout) == json.loads(b.stdout)


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        (b"round,side,t_s,x_mm,y_mm\n1,gauche \xe9,0,1,2\n", "rec.csv:2: byte 10 of the line"),
        (bytes(range(256)), "rec.csv:1: a NUL byte (byte 1 of the line): expected a UTF-8 CSV"),
    ],
)
def test_a_file_that_is_not_utf8_text(tmp_path: Path, data: bytes, fragment: str) -> None:
    path = tmp_path / "rec.csv"
    path.write_bytes(data)
    assert fragment in one_error_line(run("indicators", str(path)))


@pytest.mark.parametrize(
    ("option", "value", "fragment"),
    [
        ("--start-mm", "1e300,0", "--start-mm: '1e300,0': expected two numbers 'x,y' in mm, each"),
        ("--end-mm", "0,-2001", "--end-mm: '0,-2001': expected two numbers"),
        ("--radius-mm", "-1", "--radius-mm -1: expected a target radius in (0, 1000] mm"),
        ("--radius-mm", "1e300", "--radius-mm 1e+300: expected a target radius"),
    ],
)
def test_target_options_out_of_range(
    tmp_path: Path, option: str, value: str, fragment: str
) -> None:
    path = tmp_path / "rec.csv"
    path.write_text("round,side,t_s,x_mm,y_mm\n" + "\n".join(reach_rows()) + "\n")
    given = {"--start-mm": "-400,200", "--end-mm": "-230,50", "--radius-mm": "5"} | {option: value}
    args = [x for pair in given.items() for x in pair]
    result = run("indicators", str(path), "--segmentation", "targets", *args)
    assert fragment in one_error_line(result)


def test_desired_by_duration_and_by_fitts() -> None:
    result = run("desired", "--distance-mm", f"{L_MM}", "--duration-s", "1.5", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert set(doc) == {"peak_speed_mm_s", "smoothness", "duration_s"}
    assert doc["peak_speed_mm_s"] == pytest.approx(283.39, abs=0.01)
    assert doc["smoothness"] == pytest.approx(8 / 15)
    fitts = json.loads(
        run(
            "desired",
            "--distance-mm",
            "200",
            "--radius-mm",
            "20",
            "--fitts-a",
            "0.5",
            "--fitts-b",
            "1",
            "--json",
        ).stdout
    )
    assert fitts["duration_s"] == pytest.approx(0.5 + np.log2(11))


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--distance-mm", "200"], "give either --duration-s or --radius-mm"),
        (["--distance-mm", "200", "--duration-s", "1", "--radius-mm", "5"], "give either"),
        (["--distance-mm", "-200", "--duration-s", "1"], "distance_m"),
    ],
)
def test_desired_errors(args: list[str], fragment: str) -> None:
    result = run("desired", *args)
    assert result.returncode == 2
    assert fragment in result.stderr
