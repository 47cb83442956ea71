"""What every benchmark records beside its figures: the machine, the versions, the settings.

Benchmarks run as scripts (``python bench/NAME.py``), so this module is imported by name.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

import rehabarm

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo ("unknown" elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def git_state() -> str:
    """HEAD of the checkout, with "+local changes" when the tree is dirty."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        return "unknown"
    return f"{head or 'unknown'}{' +local changes' if dirty else ''}"


def cpu_seconds() -> tuple[float, float]:
    """Busy CPU seconds of the machine (/proc/stat; NaN elsewhere) and of this process."""
    own = os.times()
    try:
        jiffies = [int(v) for v in Path("/proc/stat").read_text().split()[1:9]]
        machine = (sum(jiffies) - jiffies[3] - jiffies[4]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        machine = float("nan")
    return machine, own.user + own.system + own.children_user + own.children_system


def other_cpu_share(start: tuple[float, float], wall_s: float) -> float:
    """Fraction of the machine's CPU time that other processes used since `start`."""
    machine, own = (end - begin for end, begin in zip(cpu_seconds(), start, strict=True))
    return max(0.0, machine - own) / (wall_s * (os.cpu_count() or 1))


def environment(**versions: str) -> dict[str, Any]:
    """Versions, machine and settings that the figures depend on (plus the peers' versions)."""
    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "rehabarm": rehabarm.__version__,
        "rehabarm_source": git_state(),
        **versions,
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", "not set"),
    }


def write_results(name: str, record: dict[str, Any]) -> Path:
    """Write a benchmark's record to bench/results/NAME.json (git-ignored)."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return path
