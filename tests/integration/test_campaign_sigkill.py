"""The SIGKILL campaign's bounded run (tools/campaign_sigkill.py): a real-time session of
``rehabarm session run`` killed twice per backend at seeded moments; the store marks it
aborted, keeps every finished round whole and loses at most 100 ms of the round in progress."""

from __future__ import annotations

import importlib.util
import random
import sys
from pathlib import Path

import pytest

from conftest import REPO

spec = importlib.util.spec_from_file_location(
    "campaign_sigkill", REPO / "tools/campaign_sigkill.py"
)
assert spec is not None
assert spec.loader is not None
campaign = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = campaign  # its dataclasses look their module up
spec.loader.exec_module(campaign)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [5, 6])
def test_a_killed_session_keeps_its_finished_rounds_whole(
    store_url: str, tmp_path: Path, seed: int
) -> None:
    delay = random.Random(seed).uniform(0.2, 3.0)
    kill = campaign.one_kill(store_url, store_url.split(":")[0], delay, tmp_path)
    assert kill.problems == [], kill
    assert kill.stored >= kill.finished
    assert kill.lost_ms <= campaign.LIMIT_MS
