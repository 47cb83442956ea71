"""The command line refuses, before a database is created or the robot moves: a protocol that
loosens the robot's limits, a device address that cannot be a robot, scores that disagree with
the subject's affected side, emulator settings out of range; a robot whose e-stop is pressed
ends the session at once with the cause named."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from emulator import start_emulator, stop_emulator
from rehabarm.store import open_store

EXE = str(Path(sys.executable).with_name("rehabarm"))
REACH = """\
name = "r"
[display]
required = false  # the emulated robot has no subject to see one
[field]
d0_mm = 50.0
[[phases]]
name = "reach"
rounds = 2
task = "reach"
k = 0.08
duration_s = 0.5
rest_s = 0.2
"""
BENCH = """\
[limits]
device_timeout_ms = 250.0
max_sample_age_ms = 100.0
"""


def run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [EXE, *args], capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path
    )


def session(tmp_path: Path, protocol: str, *args: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "p.toml").write_text(protocol, encoding="utf-8")
    return run(
        tmp_path, "session", "run", "--protocol", "p.toml", "--height-mm", "1750",
        "--db", f"sqlite:///{tmp_path / 's.db'}", *args,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("limits", "message"),
    [
        ("max_force_n = 499.0", "limits.max_force_n = 499.0: at most the robot's cap, 80 N"),
        ("max_speed_mm_s = 5000.0", "limits.max_speed_mm_s = 5000.0: at most the robot's cap"),
        ("device_timeout_ms = 10000.0", "limits.device_timeout_ms = 10000.0: at most"),
        ("session_timeout_ms = 60000.0", "limits.session_timeout_ms = 60000.0: at most"),
        ("wall_margin_mm = 500.0", "limits.wall_margin_mm = 500.0: at most the robot's cap"),
    ],
)
def test_a_protocol_that_loosens_a_limit_is_refused_before_the_database(
    tmp_path: Path, limits: str, message: str
) -> None:
    done = session(tmp_path, REACH.replace("[[phases]]", f"[limits]\n{limits}\n[[phases]]"))
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert done.stderr.count("\n") == 1  # one line
    assert not (tmp_path / "s.db").exists()


def test_a_k_over_the_robots_is_refused_and_a_bench_may_allow_it(tmp_path: Path) -> None:
    fast = REACH.replace("k = 0.08", "k = 10.0")
    done = session(tmp_path, fast)
    assert done.returncode == 2
    assert "phases.0.k = 10.0: at most the robot's largest admittance" in done.stderr
    assert not (tmp_path / "s.db").exists()
    # the bench's own limits cap it: a setup file that allows less refuses the default k too
    (tmp_path / "slow.toml").write_text("[limits]\nmax_k = 0.05\n", encoding="utf-8")
    done = session(tmp_path, REACH, "--setup", "slow.toml")
    assert done.returncode == 2
    assert "limits.max_k = 0.05" in done.stderr


@pytest.mark.parametrize(
    ("device", "why"),
    [
        ("udp://[::1]:5000", "IPv6 addresses are not supported"),
        ("udp://127.0.0.1:0", "the port must be 1..65535"),
        ("udp://127.0.0.1:99999", "the port must be 1..65535"),
        ("udp://robot.invalid:5000", "does not resolve to an IPv4 address"),
        ("tcp://127.0.0.1:5000", "expected 'sim' or 'udp://HOST:PORT'"),
    ],
)
def test_a_bad_device_is_refused_before_the_database(tmp_path: Path, device: str, why: str) -> None:
    done = session(tmp_path, REACH, "--device", device)
    assert done.returncode == 2, done.stderr
    assert why in done.stderr
    assert not (tmp_path / "s.db").exists()
    served = run(tmp_path, "serve", "--device", device, "--db", f"sqlite:///{tmp_path / 'd.db'}")
    assert served.returncode == 2
    assert why in served.stderr
    assert not (tmp_path / "d.db").exists()


def test_the_impaired_side_comes_from_the_subject(tmp_path: Path) -> None:
    done = session(tmp_path, REACH, "--fm-ue", "30")
    assert done.returncode == 2
    assert "--affected-side" in done.stderr
    assert not (tmp_path / "s.db").exists()
    (tmp_path / "subject.toml").write_text(
        'height_mm = 1750\naffected_side = "left"\n', encoding="utf-8"
    )
    done = run(
        tmp_path, "session", "run", "--protocol", "p.toml", "--subject", "subject.toml",
        "--fm-ue", "30", "--db", f"sqlite:///{tmp_path / 's.db'}", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with open_store(f"sqlite:///{tmp_path / 's.db'}") as store:
        config = store.session(json.loads(done.stdout)["session"]).config
    assert config["fm_ue"] == {"left": 30.0, "right": 66.0}  # the affected side's score
    assert config["subject"]["affected_side"] == "left"
    assert config["limits"]["max_force_n"] == 80.0  # the limits the session ran with


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (("--duration-s", "-1"), "duration_s = -1: expected a finite time >= 0"),
        (("--duration-s", "nan"), "duration_s = NaN: expected a finite time >= 0"),
        (("--rate-hz", "0"), "rate_hz = 0: expected 0 < rate_hz <= 100000"),
        (("--loss", "2"), "loss = 2: expected a fraction in [0, 1]"),
        (("--estop", "1", "-1"), "estop = -1: expected a start >= 0 and a length > 0"),
        (("--clock-fault", "jump"), 'clock fault "jump": expected none, freeze, back or ahead'),
        (("--clock-fault", "back"), "clock step_s = 0: expected a finite step > 0"),
        (("--clock-drift-ppm", "inf"), "clock drift = inf: expected a finite rate"),
        (("--peer-timeout-s", "0"), "peer_timeout_s = 0: expected a finite time > 0"),
    ],
)
def test_emulator_settings_out_of_range_are_one_line_errors(
    tmp_path: Path, options: tuple[str, ...], message: str
) -> None:
    done = run(tmp_path, "emulate", "--port", "9", *options)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1  # no banner: nothing listened
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_a_robot_session_without_the_display_its_protocol_requires_is_refused(
    tmp_path: Path,
) -> None:
    (tmp_path / "bench.toml").write_text(BENCH, encoding="utf-8")
    proc, port, _ = start_emulator(60)
    try:
        done = session(
            tmp_path, REACH.replace("required = false", "required = true"),
            "--setup", "bench.toml", "--device", f"udp://127.0.0.1:{port}",
        )  # fmt: skip
        assert not (tmp_path / "s.db").exists(), "refused before the database"
        in_silico = session(tmp_path, REACH.replace("required = false", "required = true"))
    finally:
        stop_emulator(proc)
    assert done.returncode == 2, done.stderr
    assert "needs the subject's display on a robot (display.required)" in done.stderr
    assert "Traceback" not in done.stderr
    assert in_silico.returncode == 0, in_silico.stderr  # in silico a session may run without one


def test_a_pressed_estop_ends_a_robot_session_before_anything_moves(tmp_path: Path) -> None:
    (tmp_path / "bench.toml").write_text(BENCH, encoding="utf-8")
    proc, port, _ = start_emulator(60, "--estop", "0", "60")
    try:
        done = session(
            tmp_path, REACH, "--setup", "bench.toml", "--device", f"udp://127.0.0.1:{port}"
        )
    finally:
        stop_emulator(proc)
    assert done.returncode == 1, done.stderr
    assert "before the first round: fault EStop" in done.stderr
    assert "no operator" in done.stderr
    with open_store(f"sqlite:///{tmp_path / 's.db'}") as store:
        [info] = store.sessions()
        assert info.status == "aborted"
        assert store.rounds(info.id) == []  # no round ran
        assert [(e.kind, e.cause) for e in store.events(info.id)] == [
            ("fault", "EStop"), ("session", "Aborted")]  # fmt: skip
