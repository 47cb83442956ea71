"""``rehabarm field`` and ``rehabarm calibrate`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rehabarm import Setup, Subject, build_workspaces, save_workspaces
from rehabarm.field.repulsive import RepulsiveField

EXE = str(Path(sys.executable).with_name("rehabarm"))


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=300, check=False)


@pytest.fixture(scope="module")
def workspace_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ws") / "ws.json"
    save_workspaces(build_workspaces(Subject(height_mm=1765), Setup(), samples=50_000), path)
    return path


def trace_rows(path: Path, inset_mm: list[float]) -> list[str]:
    """Rounds tracing each side's boundary at a given depth inside it (one depth a round)."""
    from rehabarm import load_workspaces

    rows = []
    for side, ws in load_workspaces(path).items():
        field = RepulsiveField.from_workspace(ws, 400.0)
        angles = np.linspace(0, 2 * np.pi, 200, endpoint=False)
        edge = field.ray_exit(angles)
        inward = field.reference_m - edge
        inward /= np.linalg.norm(inward, axis=1, keepdims=True)
        for r, depth in enumerate(inset_mm, start=1):
            p = (edge + depth * 1e-3 * inward) * 1e3
            rows += [f"{r},{side},{k * 0.01:.2f},{x:.4f},{y:.4f}" for k, (x, y) in enumerate(p)]
    return rows


def test_field_figure_and_summary(artifacts: Path) -> None:
    plot = artifacts / "cli_field.png"
    result = run(
        "field",
        "--height-mm",
        "1765",
        "--eta",
        "400",
        "--d0-mm",
        "100",
        "--samples",
        "50000",
        "--plot",
        str(plot),
    )
    assert result.returncode == 0, result.stderr
    assert "peak force 17.16 N at 35.4 mm" in result.stdout
    assert "curvature at 35.4 mm" in result.stdout
    assert plot.stat().st_size > 20_000


def test_calibrate_reproduces_the_paper_arithmetic(
    tmp_path: Path, workspace_file: Path, artifacts: Path
) -> None:
    # four rounds hugging the boundary (2 mm in: more than 30 mm from ^C d = 1/sqrt(2 eta) for
    # eta <= 460), then a round at 32 mm, within 30 mm of ^C d: the paper's rule stops there
    depths = [2.0, 2.0, 2.0, 2.0, 32.0, 2.0]
    trace = tmp_path / "trace.csv"
    trace.write_text("round,side,t_s,x_mm,y_mm\n" + "\n".join(trace_rows(workspace_file, depths)))
    plot = artifacts / "cli_calibrate.png"
    result = run(
        "calibrate", str(trace), "--workspace", str(workspace_file), "--json", "--plot", str(plot)
    )
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    for side in ("left", "right"):
        rounds = doc[side]["rounds"]
        assert [r["round"] for r in rounds] == [1, 2, 3, 4, 5, 6]
        assert [r["eta"] for r in rounds] == [400, 415, 430, 445, 460, 460]
        assert [r["converged"] for r in rounds] == [False] * 4 + [True, False]
        assert doc[side]["eta_final"] == 460
        assert rounds[0]["deviation_mm"] == pytest.approx(1e3 / np.sqrt(800) - 2.0, abs=0.2)
    assert plot.stat().st_size > 10_000
    text = run("calibrate", str(trace), "--workspace", str(workspace_file))
    assert "final eta: 460" in text.stdout


def test_calibrate_signed_rule(tmp_path: Path, workspace_file: Path) -> None:
    trace = tmp_path / "trace.csv"
    trace.write_text("round,side,t_s,x_mm,y_mm\n" + "\n".join(trace_rows(workspace_file, [80.0])))
    result = run(
        "calibrate",
        str(trace),
        "--workspace",
        str(workspace_file),
        "--rule",
        "signed",
        "--epsilon-mm",
        "10",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["left"]["eta_final"] == 385  # further in: eta shrinks


@pytest.mark.parametrize(
    ("content", "extra", "fragment"),
    [
        ("round,side,t_s,x_mm\n1,left,0,1\n", [], "missing column 'y_mm'"),
        ("round,side,t_s,x_mm,y_mm\n1,left,0,x,1\n", [], "'x' is not a number"),
        ("round,side,t_s,x_mm,y_mm\n1,left,0,1,1\n", ["--rule", "other"], "--rule"),
        ("round,side,t_s,x_mm,y_mm\n1,left,0,1,1\n", ["--rate", "2"], "rate = 2.0"),
    ],
)
def test_calibrate_errors(
    tmp_path: Path, workspace_file: Path, content: str, extra: list[str], fragment: str
) -> None:
    trace = tmp_path / "bad.csv"
    trace.write_text(content)
    result = run("calibrate", str(trace), "--workspace", str(workspace_file), *extra)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert fragment in result.stderr


def test_calibrate_needs_a_workspace_file(tmp_path: Path) -> None:
    trace = tmp_path / "t.csv"
    trace.write_text("round,side,t_s,x_mm,y_mm\n1,left,0,1,1\n")
    result = run("calibrate", str(trace), "--workspace", str(tmp_path / "none.json"))
    assert result.returncode == 1
    assert "file not found" in result.stderr
