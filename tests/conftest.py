"""Shared test set-up.

Under ``CI=true`` a skipped test is a failure: a suite that cannot run must not pass silently.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pg import pg_server, store_url  # noqa: F401  (PostgreSQL for the storage tests)

ARTIFACTS = Path(__file__).parent / "artifacts"
REPO = Path(__file__).resolve().parents[1]


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = len(reporter.stats.get("skipped", [])) if reporter else 0
    if os.environ.get("CI") == "true" and skipped and exitstatus == 0:
        if reporter:
            reporter.write_line(f"CI=true: {skipped} test(s) skipped; that is a failure here")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(scope="session")
def artifacts() -> Path:
    """A directory for files a test leaves for people to look at (figures, screenshots)."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def examples() -> Path:
    """The repository's examples/ directory."""
    return REPO / "examples"
