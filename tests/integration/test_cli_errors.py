"""Options every command shares, refused before any work: ``--seed`` and ``--plot``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from serverkit import TINY

EXE = str(Path(sys.executable).with_name("rehabarm"))
MAX_SEED = 2**63 - 1


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    environ = {k: v for k, v in os.environ.items() if k != "REHABARM_DB"}
    return subprocess.run(
        [EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd, env=environ,
        check=False,
    )  # fmt: skip


def one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("rehabarm: error: ")
    assert result.stdout == ""
    return lines[0]


COMMANDS = {
    "workspace": ["workspace", "--height-mm", "1765", "--samples", "1000"],
    "simulate": ["simulate", "--height-mm", "1765", "--out", "x.csv", "--samples", "20000"],
    "session run": [
        *("session", "run", "--protocol", "tiny.toml", "--height-mm", "1765"),
        *("--db", "sqlite:///s.db"),
    ],
    "emulate": ["emulate", "--port", "9879", "--duration-s", "0.1"],
}


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    ("seed", "expected"),
    [
        ("-1", "greater than or equal to 0"),
        (str(MAX_SEED + 1), f"less than or equal to {MAX_SEED}"),
    ],
)
def test_a_seed_outside_0_to_2_63_is_a_usage_error(
    tmp_path: Path, command: str, seed: str, expected: str
) -> None:
    """Refused while the options are parsed: nothing is written, no robot moves."""
    (tmp_path / "tiny.toml").write_text(TINY)
    line = one_error_line(run(*COMMANDS[command], "--seed", seed, cwd=tmp_path))
    assert "Invalid value for '--seed'" in line
    assert expected in line
    assert not (tmp_path / "s.db").exists()
    assert not (tmp_path / "x.csv").exists()


def test_the_largest_seed_reaches_the_core_and_the_store(tmp_path: Path) -> None:
    """2**63 - 1: the store's signed 64-bit column, and seed + 1 still a u64 in the core."""
    (tmp_path / "tiny.toml").write_text(TINY)
    seed = str(MAX_SEED)
    ran = run(*COMMANDS["simulate"], "--rounds", "1", "--seed", seed, cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    ran = run(*COMMANDS["session run"], "--seed", seed, "--json", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    listed = run("session", "list", "--db", "sqlite:///s.db", "--json", cwd=tmp_path)
    assert f'"seed": {MAX_SEED}' in listed.stdout


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        # an invalid subject (3000 mm) comes after: the figure path is checked first
        (["workspace", "--height-mm", "3000", "--plot", "x.xyz"], "--plot x.xyz: format 'xyz'"),
        (["field", "--height-mm", "3000", "--eta", "400", "--plot", "f.jpeg"], "format 'jpeg'"),
        (["workspace", "--height-mm", "1765", "--plot", "figure"], "--plot figure: no extension"),
        (
            ["calibrate", "absent.csv", "--workspace", "absent.json", "--plot", "eta.gif"],
            "--plot eta.gif: format 'gif'",
        ),
        (
            ["workspace", "--height-mm", "3000", "--plot", "no/such/dir/ws.png"],
            "--plot no/such/dir/ws.png: directory 'no/such/dir' does not exist",
        ),
    ],
)
def test_a_figure_that_cannot_be_written_is_refused_first(
    tmp_path: Path, args: list[str], fragment: str
) -> None:
    line = one_error_line(run(*args, cwd=tmp_path))
    assert fragment in line
    if "format" in fragment or "extension" in fragment:
        assert "expected a file name ending in .png, .svg or .pdf" in line


def test_a_figure_format_in_capitals(tmp_path: Path) -> None:
    result = run(*COMMANDS["workspace"], "--samples", "20000", "--plot", "WS.SVG", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "WS.SVG").read_text().lstrip().startswith("<?xml")
