"""``rehabarm simulate`` and rehabarm.control.tasks: the virtual subject on the simulated robot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rehabarm import Setup, Subject, build_workspaces, save_workspaces
from rehabarm.assess.indicators import measure_recording
from rehabarm.assess.recordings import read_recording
from rehabarm.errors import ConfigError
from rehabarm.session.plan import plan_rounds
from rehabarm.session.protocol import Phase, Protocol
from rehabarm.session.simulate import CSV_COLUMNS, simulate

EXE = str(Path(sys.executable).with_name("rehabarm"))


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=300, check=False)


@pytest.fixture(scope="module")
def spaces() -> dict:
    return build_workspaces(Subject(height_mm=1765), Setup(), samples=50_000)


def test_same_seed_same_samples(spaces: dict) -> None:
    a = simulate(Subject(height_mm=1765), Setup(), rounds=2, seed=3, workspaces=spaces)
    b = simulate(Subject(height_mm=1765), Setup(), rounds=2, seed=3, workspaces=spaces)
    c = simulate(Subject(height_mm=1765), Setup(), rounds=2, seed=4, workspaces=spaces)
    np.testing.assert_array_equal(a.position_m, b.position_m)
    np.testing.assert_array_equal(a.force_human_n, b.force_human_n)
    assert not np.array_equal(a.force_human_n, c.force_human_n)


def test_reaches_go_between_the_paper_targets(spaces: dict) -> None:
    r = simulate(Subject(height_mm=1765), Setup(), rounds=2, duration_s=2.5, workspaces=spaces)
    assert r.rounds == 2
    end_first = r.position_m[r.round == 0][-1] * 1e3
    np.testing.assert_allclose(end_first[0], [-230, 50], atol=15)
    np.testing.assert_allclose(end_first[1], [230, 50], atol=15)
    end_second = r.position_m[r.round == 1][-1] * 1e3
    np.testing.assert_allclose(end_second[0], [-400, 200], atol=15)
    assert r.inside.all()


def test_a_simulated_round_lasts_as_a_session_plans_it(spaces: dict) -> None:
    """A trace round is the tour's planned length and the rest, as a session's phase of the
    same task plans it (before, a trace round's length was guessed from its point count); a
    reach round is the desired duration and the rest."""
    trace = Phase(name="t", rounds=2, task="trace", k=0.08)
    reach = Phase(name="r", rounds=2, task="reach", k=0.08, duration_s=2.5, time_allowed=1.0)
    for phase, kwargs in ((trace, {"task": "trace"}), (reach, {"duration_s": 2.5})):
        planned = plan_rounds(Protocol(name="p", phases=[phase]), spaces)
        r = simulate(Subject(height_mm=1765), Setup(), rounds=2, workspaces=spaces, **kwargs)
        ticks = [round(p.duration_s * 1000) for p in planned]
        assert [int((r.round == i).sum()) for i in range(2)] == ticks
        if phase is trace:  # 0.2 s at rest, a tour of about 1.6 m at 100 mm/s, 0.5 s of rest
            assert 10_000 < ticks[0] < 25_000
    assert ticks == [3000, 3000]


def test_simulate_checks_its_values_with_the_phases_bounds(spaces: dict) -> None:
    subject, setup = Subject(height_mm=1765), Setup()
    for kwargs, field in [
        ({"rounds": 1001}, "rounds"),
        ({"k": 0.0}, "k"),
        ({"duration_s": 0.05}, "duration_s"),
        ({"task": "trace", "trace_inset_mm": 250.0}, "trace_inset_mm"),
        ({"eta": 0.5}, "eta0_per_m2"),
        ({"k": setup.limits.max_k * 2}, "phases.0.k"),
    ]:
        with pytest.raises(ConfigError) as caught:
            simulate(subject, setup, workspaces=spaces, **kwargs)
        assert caught.value.field == field, (kwargs, caught.value)
    # the phase's own range: a path outside the boundary, as a subject aiming at its edge
    r = simulate(subject, setup, task="trace", rounds=1, trace_inset_mm=-10.0, workspaces=spaces)
    assert r.rounds == 1


def test_an_impaired_subject_moves_slower(spaces: dict, tmp_path: Path) -> None:
    # k = 0.05: the 2.5 s reach takes a peak force of about 3.4 N, within the healthy
    # comfortable effort (3.5 N) and beyond the impaired one (1.8 N at Fugl-Meyer 20)
    speeds = []
    for score in (66.0, 20.0):
        r = simulate(
            Subject(height_mm=1765), Setup(), rounds=3, k=0.05, fm_ue=score, workspaces=spaces
        )
        path = tmp_path / f"fm{score:.0f}.csv"
        r.write_csv(path)
        m = measure_recording(read_recording(path, require=("round", "side")))
        speeds.append(np.mean([x.indicators.peak_speed_m_s for x in m]))
    assert speeds[1] < 0.8 * speeds[0], speeds  # measured 0.66 of it


def test_cli_writes_samples_that_indicators_and_calibrate_read(
    tmp_path: Path, spaces: dict
) -> None:
    out = tmp_path / "reach.csv"
    result = run(
        "simulate",
        "--height-mm",
        "1765",
        "--task",
        "reach",
        "--rounds",
        "3",
        "--k",
        "0.05",
        "--eta",
        "530",
        "--seed",
        "1",
        "--samples",
        "50000",
        "--out",
        str(out),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert set(doc) == {"rounds", "simulated_s", "sim_wall_s", "wall_s", "realtime_factor"}
    assert doc["rounds"] == 3
    assert doc["realtime_factor"] == pytest.approx(doc["simulated_s"] / doc["sim_wall_s"])
    assert doc["realtime_factor"] > 100
    header = out.read_text().splitlines()[0].split(",")
    assert tuple(header) == CSV_COLUMNS
    ind = json.loads(run("indicators", str(out), "--json").stdout)
    assert len(ind) == 6  # 3 rounds x 2 sides
    assert all(r["peak_speed_mm_s"] > 50 for r in ind)
    trace = tmp_path / "trace.csv"
    result = run(
        "simulate",
        "--height-mm",
        "1765",
        "--task",
        "trace",
        "--rounds",
        "2",
        "--eta",
        "400",
        "--samples",
        "50000",
        "--out",
        str(trace),
    )
    assert result.returncode == 0, result.stderr
    ws = tmp_path / "ws.json"
    save_workspaces(spaces, ws)
    cal = run("calibrate", str(trace), "--workspace", str(ws), "--json")
    assert cal.returncode == 0, cal.stderr
    assert len(json.loads(cal.stdout)["left"]["rounds"]) == 2


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--task", "swim"], "task = 'swim'"),
        (["--rounds", "0"], "rounds = 0"),
        (["--impairment", "80"], "--impairment 80"),
        (["--k", "-1"], "k = -1.0"),
    ],
)
def test_cli_bad_input(tmp_path: Path, args: list[str], fragment: str) -> None:
    result = run(
        "simulate",
        "--height-mm",
        "1765",
        "--samples",
        "20000",
        "--out",
        str(tmp_path / "x.csv"),
        *args,
    )
    assert result.returncode == 2
    assert fragment in result.stderr
