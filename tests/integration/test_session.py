"""The session runner end to end in simulation: stored round trips, faults, an impaired
subject, mirror coupling, pre-training from stored sessions and broken reaches
(test_session_udp.py holds the sessions over UDP and in real time).

Protocols are small TOML files written here (a few short rounds, a small pre-training); the
truth is what the store gives back against what the runner returned, the protocol's own
numbers (round lengths at 1 kHz, limits, the coupling's spring-damper in closed form), and the
physics of the virtual subject (a weaker arm needs more admittance for the same speed).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rehabarm import Setup, Subject, build_workspaces
from rehabarm.control.devices import SimDevice, VirtualSubject
from rehabarm.errors import InputError, SessionError
from rehabarm.field.repulsive import RepulsiveField
from rehabarm.session.runner import RunOptions, SessionRunner
from rehabarm.store import open_store
from sessionkit import write_protocol

EXE = str(Path(sys.executable).with_name("rehabarm"))
SIDES = ("left", "right")

ROUND_TRIP = """\
name = "round-trip"
[difficulty]
pretrain_rounds = 40
[[phases]]
name = "reach"
rounds = 2
task = "reach"
k = 0.08
duration_s = 1.5
rest_s = 0.3
[[phases]]
name = "trace"
rounds = 2
task = "trace"
learner = "eta"
k = 0.08
trace_speed_mm_s = 200.0
rest_s = 0.3
[[phases]]
name = "level1"
rounds = 3
task = "reach"
learner = "difficulty"
duration_s = 1.5
rest_s = 0.3
"""


def as_json(rounds: list) -> str:
    """Rounds as JSON text: exact, NaN equal to NaN, numpy floats as floats, keys sorted (jsonb
    keeps its own order)."""
    return json.dumps([r.to_dict() for r in rounds], sort_keys=True)


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject(height_mm=1750.0)


@pytest.fixture(scope="module")
def spaces(subject: Subject) -> dict:
    return build_workspaces(subject, Setup(), samples=200_000, seed=0)


def test_stored_round_trip(store_url: str, tmp_path: Path, subject: Subject, spaces) -> None:
    source = write_protocol(tmp_path, ROUND_TRIP)
    with open_store(store_url) as store:
        result = SessionRunner(
            source, subject, workspaces=spaces, options=RunOptions(seed=0, subject_name="S01")
        ).run(store)
    assert result.status == "finished"
    assert [r.phase for r in result.rounds] == ["reach"] * 2 + ["trace"] * 2 + ["level1"] * 3
    assert all(r.status == "done" for r in result.rounds)
    with open_store(store_url) as store:  # read back by a new connection
        session = result.session_id
        assert session is not None
        info = store.session(session)
        assert (info.subject, info.protocol, info.status, info.reason, info.rounds) == (
            "S01", "round-trip", "finished", "", 7)  # fmt: skip
        assert info.seed == 0
        assert info.config["protocol"] == source.protocol.resolved()
        assert info.config["subject"] == subject.model_dump(mode="json")
        assert info.config["device"] == "sim"
        assert store.protocol_text(session) == source.text
        stored = store.rounds(session)
        assert as_json(stored) == as_json(result.rounds)
        assert [e.cause for e in store.events(session)] == ["Pretrained"]
        values = dict(store.events(session)[0].values)
        start = values.pop("start_k")
        # the sweep starts at k = 0.005, where reaches break into pieces (plan.one_movement)
        assert values == {"rounds": 40, "source": "in silico", "sides_without_movement": 1,
                          "broken_reaches": 13}  # fmt: skip
        # the networks chose each side's first level1 round, and it ran at their choice
        (first_level,) = [r for r in stored if r.phase == "level1"][:1]
        assert start == {f"0/{s}": pytest.approx(first_level.sides[s].k) for s in SIDES}
        for r in stored:
            samples = store.samples(session, round=r.index)
            assert abs(samples.num_rows - r.duration_s * 1000) <= 1, (r.index, samples.num_rows)
            t = samples["t_s"].to_numpy()
            assert t[0] == pytest.approx(0.0, abs=1e-9)
            assert np.allclose(np.diff(t), 1e-3, atol=1e-9)
            assert set(samples["round"].to_pylist()) == {r.index}
            for side in SIDES:  # at the round's end the k and eta in force are the record's
                assert samples[f"{side}_k"][-1].as_py() == pytest.approx(r.sides[side].k)
                assert samples[f"{side}_eta_per_m2"][-1].as_py() == pytest.approx(
                    r.sides[side].eta_per_m2
                )
        assert store.samples(session).num_rows == sum(
            store.samples(session, round=r.index).num_rows for r in stored
        )
    # the learners' decisions carry over: eta from trace to trace, k from level round to round
    for side in SIDES:
        assert stored[3].sides[side].eta_per_m2 == stored[2].sides[side].decision["eta_next"]
        assert stored[4].sides[side].eta_per_m2 == stored[3].sides[side].decision["eta_next"]
        assert result.eta_final[side] == stored[3].sides[side].decision["eta_next"]
        assert stored[4].sides[side].k == start[f"0/{side}"]  # the networks' choice, not k0
        for a, b in ((4, 5), (5, 6)):
            assert stored[b].sides[side].k == pytest.approx(
                stored[a].sides[side].decision["k_next"]
            )
        assert stored[2].sides[side].deviation_m is not None
        assert stored[0].sides[side].measured is not None


FAULTS = """\
name = "faults"
[limits]
max_speed_mm_s = 20.0    # a reach at ~150 mm/s passes this within tens of milliseconds
[[phases]]
name = "reach"
rounds = 3
task = "reach"
k = 0.08
duration_s = 1.0
rest_s = 0.3
"""


def test_an_eta0_out_of_range_is_refused_before_anything_is_stored(
    tmp_path: Path, subject: Subject, spaces
) -> None:
    source = write_protocol(tmp_path, ROUND_TRIP)
    url = f"sqlite:///{tmp_path / 'eta0.db'}"
    with open_store(url) as store:
        with pytest.raises(InputError, match=r"eta0 = 6000.0: expected eta_min <= eta0 <= eta_max"):
            SessionRunner(
                source,
                subject,
                workspaces=spaces,
                options=RunOptions(seed=0, eta0={"left": 530.0, "right": 6000.0}),
            )
        assert store.sessions() == []


def test_a_round_faulted_twice_aborts_the_session(tmp_path: Path, subject: Subject, spaces) -> None:
    source = write_protocol(tmp_path, FAULTS)
    url = f"sqlite:///{tmp_path / 'faults.db'}"
    with open_store(url) as store, pytest.raises(SessionError, match="SpeedLimit") as caught:
        SessionRunner(source, subject, workspaces=spaces, options=RunOptions(seed=0)).run(store)
    result = caught.value.result  # type: ignore[attr-defined]
    assert result.status == "aborted"
    assert "SpeedLimit" in result.reason
    assert "faulted twice" in result.reason
    with open_store(url) as store:
        info = store.session(result.session_id)
        assert (info.status, info.reason) == ("aborted", result.reason)
        stored = store.rounds(result.session_id)
        assert [(r.index, r.phase, r.status) for r in stored] == [
            (0, "reach", "faulted"), (1, "reach", "faulted")]  # fmt: skip
        assert as_json(stored) == as_json(result.rounds)
        events = store.events(result.session_id)
        faults = [e for e in events if e.kind == "fault"]
        assert [(e.round, e.cause) for e in faults] == [(0, "SpeedLimit"), (1, "SpeedLimit")]
        for e in faults:
            assert e.values["side"] in SIDES
            assert e.values["speed_m_s"] > 0.020  # the limit, in SI
        assert (events[-1].kind, events[-1].cause) == ("session", "Aborted")
        assert events[-1].values["reason"] == result.reason
        for r in stored:  # the samples show the supervisor in fault (4) after a fast hand
            samples = store.samples(result.session_id, round=r.index)
            assert abs(samples.num_rows - r.duration_s * 1000) <= 1
            state = samples["state"].to_numpy()
            assert state[0] == 2
            assert state[-1] == 4
            first = int(np.argmax(state == 4))
            side = faults[r.index].values["side"]
            speed = np.hypot(samples[f"{side}_vx_m_s"], samples[f"{side}_vy_m_s"])
            assert speed[first - 1 : first + 1].max() > 0.020
            assert speed[: first - 1].max() <= 0.020


IMPAIRED = """\
name = "impaired"
[difficulty]
pretrain_rounds = 40
[difficulty.controller]
k_range = [0.0, 0.12]
tie_break = "least_assistance"
[indicators]
segmentation = "speed"
[[phases]]
name = "level"
rounds = 8
task = "reach"
learner = "difficulty"
duration_s = 2.5
rest_s = 0.5
"""
#: Reduced ranges of the right arm (elbow, shoulder abduction and rotation): a smaller right
#: workspace that still holds the paper's (mirrored) targets.
RIGHT_ROM = {
    "elbow_flexion_deg": [40.0, 120.0],
    "shoulder_abduction_deg": [0.0, 45.0],
    "shoulder_rotation_deg": [-30.0, 40.0],
}


def test_the_impaired_side_gets_more_assistance_and_stays_in_its_workspace(
    tmp_path: Path,
) -> None:
    """fm_ue left 66, right 30, and a right arm of reduced range: the right side ends with a
    larger k than the left.

    k is the velocity admittance (``LevelMapping::Compliance``, the core's default: handle
    speed = k x hand force): a weaker arm (the virtual subject's effort at fm_ue 30 is 0.62 of a
    healthy one's) needs a larger k to reach the same speed. The issue says "lower k": that is
    the stiffness reading (``LevelMapping::Stiffness``, c = k), under which it would be the
    other way round.
    """
    subject = Subject.from_mapping(
        {"height_mm": 1750.0, "affected_side": "right", "rom": {"right": RIGHT_ROM}}
    )
    spaces = build_workspaces(subject, Setup(), samples=200_000, seed=0)
    healthy = build_workspaces(Subject(height_mm=1750.0), Setup(), samples=200_000, seed=0)
    assert spaces["right"].area_mm2 < 0.85 * healthy["right"].area_mm2  # smaller, as meant
    assert spaces["left"].area_mm2 == pytest.approx(healthy["left"].area_mm2)
    source = write_protocol(tmp_path, IMPAIRED)
    result = SessionRunner(
        source.protocol,
        subject,
        workspaces=spaces,
        device=SimDevice(VirtualSubject(fm_ue={"left": 66.0, "right": 30.0}, seed=0)),
        options=RunOptions(seed=0, keep_samples=True),
    ).run()
    assert result.status == "finished"
    assert not [e for e in result.events if e.kind == "fault"]  # no WallCrossed, no fault
    assert all(r.status == "done" for r in result.rounds)
    k = {s: np.array([r.sides[s].k for r in result.rounds]) for s in SIDES}
    final = {s: result.rounds[-1].sides[s].decision["k_next"] for s in SIDES}
    assert final["right"] > 1.3 * final["left"], final
    # from the first round on (the networks' start): measured 0.112 against 0.067
    assert k["right"].mean() > 1.3 * k["left"].mean(), k
    for side in SIDES:  # both reached speeds near the desired one, by different k
        speeds = [r.sides[side].measured["peak_speed_m_s"] for r in result.rounds[-3:]]
        desired = result.rounds[-1].sides[side].desired["peak_speed_m_s"]
        assert np.mean(speeds) == pytest.approx(desired, rel=0.25), (side, speeds)
    # the right hand stays inside its smaller workspace, round by round and sample by sample
    for r in result.rounds:
        assert r.sides["right"].left_workspace_s <= 0.05, r
    samples = result.samples
    assert samples is not None
    p = np.column_stack([samples["right_x_m"], samples["right_y_m"]])
    distance = RepulsiveField.from_workspace(spaces["right"], eta=400.0).signed_distance(p)
    assert np.mean(distance < 0.0) <= 0.01
    assert distance.min() > -0.03  # never near the hard wall (30 mm beyond the boundary)


def mirror_protocol(leader: str) -> str:
    return f"""\
name = "mirror"
[coupling]
leader = "{leader}"
[[phases]]
name = "mirror"
rounds = 2
task = "mirror_reach"
k = 0.08
duration_s = 1.0
rest_s = 0.3
"""


@pytest.mark.parametrize(
    ("leader", "lead", "follow"), [("unaffected", "left", "right"), ("right", "right", "left")]
)
def test_mirror_coupling_pulls_only_the_follower(
    tmp_path: Path, subject: Subject, spaces, leader: str, lead: str, follow: str
) -> None:
    """The right side impaired (fm_ue 40): the unaffected left leads, unless the protocol
    names the right. The follower's coupling force is the spring-damper towards the leader's
    mirror image, F = K (M p_l - p_f) + B (M v_l - v_f), M = diag(-1, 1), once ramped in."""
    source = write_protocol(tmp_path, mirror_protocol(leader))
    impaired = subject.model_copy(update={"affected_side": "right"})
    url = f"sqlite:///{tmp_path / 'mirror.db'}"
    with open_store(url) as store:
        result = SessionRunner(
            source,
            impaired,
            workspaces=spaces,
            device=SimDevice(VirtualSubject(fm_ue={"left": 66.0, "right": 40.0}, seed=0)),
            options=RunOptions(seed=0),
        ).run(store)
        samples = store.samples(result.session_id)
    assert result.status == "finished"
    assert samples.num_rows == 2 * 1800  # 1.5 desired durations and the rest, twice
    c = {name: samples[name].to_numpy() for name in samples.column_names}
    lead_force = np.hypot(c[f"{lead}_fx_coupling_n"], c[f"{lead}_fy_coupling_n"])
    follow_force = np.hypot(c[f"{follow}_fx_coupling_n"], c[f"{follow}_fy_coupling_n"])
    assert (lead_force == 0.0).all()
    assert np.mean(follow_force > 0.1) > 0.5
    assert follow_force.max() > 1.0
    coupling = source.protocol.coupling
    k_s, b = coupling.stiffness_n_m, coupling.damping_ns_m
    fx = k_s * (-c[f"{lead}_x_m"] - c[f"{follow}_x_m"]) + b * (
        -c[f"{lead}_vx_m_s"] - c[f"{follow}_vx_m_s"]
    )
    fy = k_s * (c[f"{lead}_y_m"] - c[f"{follow}_y_m"]) + b * (
        c[f"{lead}_vy_m_s"] - c[f"{follow}_vy_m_s"]
    )
    ramped = (c["round"] > 0) | (c["t_s"] > source.protocol.field.ramp_s + 0.01)
    assert np.hypot(fx, fy)[ramped].max() < coupling.max_force_n  # the cap is not in play
    np.testing.assert_allclose(c[f"{follow}_fx_coupling_n"][ramped], fx[ramped], atol=1e-9)
    np.testing.assert_allclose(c[f"{follow}_fy_coupling_n"][ramped], fy[ramped], atol=1e-9)


LEVELS = """\
name = "levels"
[difficulty]
pretrain_rounds = 40
[difficulty.controller]
tie_break = "least_assistance"
[indicators]
segmentation = "speed"
onset_fraction = 0.05
[[phases]]
name = "fast"
rounds = 6
task = "reach"
learner = "difficulty"
duration_s = 2.5
"""


def test_stored_rounds_pretrain_a_later_session(tmp_path: Path, subject: Subject, spaces) -> None:
    """The paper's "1,200 groups from earlier sessions": the reach rounds of a stored session
    pre-train the next one's networks, level by level; rounds of another level are not used."""
    url = f"sqlite:///{tmp_path / 'history.db'}"
    first = write_protocol(tmp_path, LEVELS, "first.toml")
    other = write_protocol(
        tmp_path, LEVELS.replace("duration_s = 2.5", "duration_s = 3.5"), "o.toml"
    )
    with open_store(url) as store:
        a = SessionRunner(
            first.protocol, subject, workspaces=spaces, options=RunOptions(seed=0)
        ).run(store)
        b = SessionRunner(
            other.protocol, subject, workspaces=spaces, options=RunOptions(seed=1)
        ).run(store)
        history = store.rounds(a.session_id) + store.rounds(b.session_id)
        later = SessionRunner(
            first.protocol,
            subject,
            workspaces=spaces,
            options=RunOptions(seed=2, pretrain=False, history=history),
        ).run(store)
        events = store.events(later.session_id)
        assert store.session(later.session_id).config["history_rounds"] == 12
    (pretrained,) = [e for e in events if e.cause == "Pretrained"]
    # the 6 rounds of the same level, per side; the 6 of the 3.5 s level are another level's
    values = dict(pretrained.values)
    start = values.pop("start_k")
    assert values == {"rounds": 12, "source": "stored", "groups": {"0/left": 6, "0/right": 6}}
    # the first session's networks chose its level at once, so its six rounds ran within less
    # than min_spread of one k: too little to choose from before a round, which runs at k0;
    # with it, the history is informative
    assert start == {}
    assert later.rounds[0].sides["left"].k == 0.1
    first_decision = later.rounds[0].sides["left"].decision
    assert first_decision["round"] == 7  # the six stored rounds and this one
    assert first_decision["mode"] == "topsis"  # informative at once: no cold start
    cold = SessionRunner(
        first.protocol, subject, workspaces=spaces, options=RunOptions(seed=2, pretrain=False)
    ).run()
    assert cold.rounds[0].sides["left"].decision["mode"] == "explore"
    assert [e.cause for e in cold.events if e.cause == "Pretrained"] == []


def test_cli_pretrains_from_a_stored_session(tmp_path: Path) -> None:
    (tmp_path / "levels.toml").write_text(LEVELS, encoding="utf-8")
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    run = [EXE, "session", "run", "--protocol", str(tmp_path / "levels.toml"), "--height-mm",
           "1750", "--db", url, "--json"]  # fmt: skip
    done = subprocess.run(run, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    earlier = json.loads(done.stdout)["session"]
    done = subprocess.run(
        [*run, "--pretrain-from", str(earlier), "--no-sweep"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with open_store(url) as store:
        events = store.events(json.loads(done.stdout)["session"])
    assert [(e.cause, e.values["source"]) for e in events if e.cause == "Pretrained"] == [
        ("Pretrained", "stored")
    ]
    missing = subprocess.run(
        [*run, "--pretrain-from", "99"], capture_output=True, text=True, timeout=300, check=False
    )
    assert missing.returncode == 2
    assert "no session with id 99" in missing.stderr


STIFF = """\
name = "stiff"
[difficulty]
k0 = 0.003
pretrain_rounds = 0
[indicators]
segmentation = "speed"
[[phases]]
name = "level"
rounds = 2
task = "reach"
learner = "difficulty"
duration_s = 4.5
rest_s = 0.5
"""


def test_a_reach_broken_into_pieces_is_read_as_too_slow(
    tmp_path: Path, subject: Subject, spaces: dict
) -> None:
    """At k = 0.003 the subject crawls stop-and-go; the speed segmentation measures one piece,
    which can read as too fast. The controller is told each such reach took all the time
    allowed, and a BrokenReach event says so."""
    result = SessionRunner(
        write_protocol(tmp_path, STIFF).protocol,
        subject,
        workspaces=spaces,
        options=RunOptions(seed=0),
    ).run()
    broken = [e for e in result.events if e.cause == "BrokenReach"]
    assert len(broken) >= 2, [e.cause for e in result.events]  # measured: 3 of the 4
    pieces = []
    for event in broken:
        side = result.rounds[event.round].sides[event.values["side"]]
        assert event.values["measured_fraction"] < 0.8
        errors = side.decision["errors"]
        assert errors["duration_s"] == pytest.approx(side.desired["duration_s"] - 1.5 * 4.5)
        assert errors["duration_s"] == event.values["duration_error_s"]
        assert side.decision["k_next"] > side.k  # more assistance, not less
        pieces.append(side.measured["duration_s"] < side.desired["duration_s"])
    assert any(pieces)  # one piece read shorter than desired: "too fast" without the reading


def test_the_mirror_leader_is_the_side_the_subject_is_not_affected_on(
    tmp_path: Path, subject: Subject, spaces
) -> None:
    """The affected side comes from the subject, not from the scores: a subject affected on the
    left with the default (healthy) scores follows with the left, the right leading. Scores that
    disagree with it are refused."""
    source = write_protocol(tmp_path, mirror_protocol("unaffected"))
    left = subject.model_copy(update={"affected_side": "left"})
    result = SessionRunner(
        source.protocol, left, workspaces=spaces, options=RunOptions(seed=0, keep_samples=True)
    ).run()
    samples = result.samples
    assert samples is not None
    force = {
        s: np.hypot(samples[f"{s}_fx_coupling_n"], samples[f"{s}_fy_coupling_n"]) for s in SIDES
    }
    assert (force["right"] == 0.0).all()  # the leader feels none
    assert force["left"].max() > 0.5  # the follower is pulled to the mirror image
    assert np.mean(force["left"] > 0.01) > 0.5
    with pytest.raises(InputError, match="the right side scores lower"):
        SessionRunner(
            source.protocol,
            left,
            workspaces=spaces,
            device=SimDevice(VirtualSubject(fm_ue={"left": 66, "right": 30})),
        )
