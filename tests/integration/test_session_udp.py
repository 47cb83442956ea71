"""Sessions at the robot's pace: over UDP against ``rehabarm emulate`` (runner and CLI), and the
simulator in real time.

The truth is what the store gives back against what the runner returned, and the protocol's own
numbers (round lengths at 1 kHz, the drain of the telemetry every 20 ms).
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest

from emulator import start_emulator
from rehabarm import Setup, Subject, build_workspaces
from rehabarm.control.devices import UdpDevice
from rehabarm.session.runner import RunOptions, SessionRunner
from rehabarm.store import open_store
from sessionkit import write_protocol

EXE = str(Path(sys.executable).with_name("rehabarm"))
SIDES = ("left", "right")


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject(height_mm=1750.0)


@pytest.fixture(scope="module")
def spaces(subject: Subject) -> dict:
    return build_workspaces(subject, Setup(), samples=200_000, seed=0)


UDP = """\
name = "udp"
[display]
required = false  # the emulated robot has no subject to see one
[field]
d0_mm = 50.0    # the emulator's handles rest 90 mm inside the boundary: out of the field's range
[[phases]]
name = "reach"
rounds = 2
task = "reach"
k = 0.08
duration_s = 0.5
rest_s = 0.2
time_allowed = 1.0
"""
NO_PRIORITY = "ignore:the loop ran without real-time priority:RuntimeWarning"
#: The emulator's bench. The emulator is a process without real-time priority on a shared test
#: machine: it can be descheduled for longer than a robot's 20 ms (measured: DeviceLinkLost
#: after 20 ms here), so its robot's limits are those of a slower link.
EMULATED = """\
[limits]
device_timeout_ms = 250.0
max_sample_age_ms = 100.0
"""
LENIENT = Setup.from_toml_text(EMULATED, "emulated bench")


@pytest.fixture(scope="module")
def emulator() -> Iterator[int]:
    """``rehabarm emulate`` on a free UDP port (its virtual subjects rest); the port."""
    proc, port, banner = start_emulator(120)
    try:
        assert banner.startswith("rehabarm emulator on udp://127.0.0.1")
        yield port
    finally:
        proc.kill()
        proc.communicate(timeout=10)


def check_udp_rounds(store, session: int, rounds: list, events: list) -> None:  # type: ignore[no-untyped-def]
    assert [(r.index, r.status) for r in rounds] == [(0, "done"), (1, "done")]
    for r in rounds:
        samples = store.samples(session, round=r.index)
        # counted in telemetry rows, drained every 20 ms: a round ends within a drain of 700
        assert 700 <= samples.num_rows <= 800, samples.num_rows
        assert set(samples["state"].to_pylist()) == {2}  # running, nothing from between rounds
        t = samples["t_s"].to_numpy()
        assert t[0] == 0.0
        assert np.median(np.diff(t)) == pytest.approx(1e-3, rel=0.05)
    # the emulator's subjects rest: no movement to measure, an event instead of a crash
    no_movement = {(e.round, e.values["side"]) for e in events if e.cause == "NoMovement"}
    assert no_movement == {(r.index, side) for r in rounds for side in SIDES}
    assert all(r.sides[side].measured is None for r in rounds for side in SIDES)
    assert not [e for e in events if e.kind == "fault"]


@pytest.mark.slow
@pytest.mark.filterwarnings(NO_PRIORITY)
def test_session_over_udp(tmp_path: Path, subject: Subject, spaces, emulator: int) -> None:
    source = write_protocol(tmp_path, UDP)
    url = f"sqlite:///{tmp_path / 'udp.db'}"
    with open_store(url) as store:
        result = SessionRunner(
            source,
            subject,
            LENIENT,
            workspaces=spaces,
            device=UdpDevice(f"udp://127.0.0.1:{emulator}"),
            options=RunOptions(seed=0),
        ).run(store)
        assert result.status == "finished"
        assert result.simulated_s == pytest.approx(1.4)
        assert 1.4 <= result.wall_s <= 1.4 + 3.0  # real time, not as fast as possible
        check_udp_rounds(store, result.session_id, store.rounds(result.session_id), result.events)
        assert store.events(result.session_id) == result.events


@pytest.mark.filterwarnings(NO_PRIORITY)
def test_simulated_session_in_real_time(tmp_path: Path, subject: Subject, spaces) -> None:
    """The simulator at the robot's pace (``realtime=True``): each round's samples are its own,
    none from before it began, and the rounds take their length in wall time."""
    source = write_protocol(tmp_path, UDP)
    result = SessionRunner(
        source.protocol,
        subject,
        workspaces=spaces,
        options=RunOptions(seed=0, realtime=True, keep_samples=True),
    ).run()
    assert [(r.index, r.status) for r in result.rounds] == [(0, "done"), (1, "done")]
    assert 1.4 <= result.wall_s <= 1.4 + 3.0
    samples = result.samples
    assert samples is not None
    assert set(samples["state"].to_pylist()) == {2}
    for r in result.rounds:
        rows = samples.filter(pc.equal(samples["round"], r.index))
        assert 700 <= rows.num_rows <= 800, rows.num_rows
        assert rows["t_s"][0].as_py() == 0.0
        for side in SIDES:  # the subject took its task (how far it got depends on timing)
            assert r.sides[side].measured["path_length_mm"] > 50.0


@pytest.mark.slow
def test_cli_session_over_udp(tmp_path: Path, emulator: int) -> None:
    (tmp_path / "udp.toml").write_text(UDP, encoding="utf-8")
    (tmp_path / "bench.toml").write_text(EMULATED, encoding="utf-8")
    url = f"sqlite:///{tmp_path / 'udp.db'}"
    done = subprocess.run(
        [EXE, "session", "run", "--protocol", str(tmp_path / "udp.toml"), "--height-mm", "1750",
         "--setup", str(tmp_path / "bench.toml"),
         "--device", f"udp://127.0.0.1:{emulator}", "--db", url, "--json"],
        capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert (doc["status"], doc["rounds"], doc["simulated_s"]) == ("finished", 2, 1.4)
    assert 1.4 <= doc["wall_s"] <= 1.4 + 3.0
    with open_store(url) as store:
        session = doc["session"]
        assert store.session(session).config["device"] == f"udp://127.0.0.1:{emulator}"
        check_udp_rounds(store, session, store.rounds(session), store.events(session))
