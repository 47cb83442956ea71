"""The RBF networks' pre-training data: stored rounds grouped by level, the in-silico sweep."""

from __future__ import annotations

import numpy as np
import pytest

from rehabarm import Setup, Subject, build_workspaces
from rehabarm.assess.desired import desired_indicators
from rehabarm.session.plan import plan_rounds
from rehabarm.session.pretrain import stored_groups, sweep_plan
from rehabarm.session.protocol import load_protocol
from rehabarm.session.records import RoundRecord, SideRound

SLOW = desired_indicators(0.22672, duration_s=4.5)
FAST = desired_indicators(0.22672, duration_s=1.5)


def side(want, k: float, measured: tuple[float, float, float] | None) -> SideRound:
    keys = ("peak_speed_m_s", "smoothness", "duration_s")
    return SideRound(
        k=k,
        eta_per_m2=530.0,
        desired={key: getattr(want, key) for key in keys},
        measured=None if measured is None else dict(zip(keys, measured, strict=True)),
    )


def round_of(index: int, left: SideRound, right: SideRound, status: str = "done") -> RoundRecord:
    return RoundRecord(index, "level", "reach", 0, 0.0, 5.0, status, {"left": left, "right": right})  # type: ignore[arg-type]


def test_rounds_go_to_the_level_they_were_measured_against() -> None:
    history = [
        round_of(0, side(SLOW, 0.03, (0.08, 0.5, 4.0)), side(FAST, 0.07, (0.25, 0.6, 1.4))),
        round_of(1, side(SLOW, 0.02, (0.07, 0.5, 4.4)), side(SLOW, 0.02, None)),  # no indicators
        round_of(2, side(SLOW, 0.5, (0.07, 0.5, 4.4)), side(SLOW, 0.02, (0.07, 0.5, 4.4))),
        round_of(
            3, side(SLOW, 0.03, (0.08, 0.5, 4.0)), side(SLOW, 0.03, (0.0, 0.0, 0.0)), "faulted"
        ),
    ]
    groups = stored_groups(history, {0: SLOW, 3: FAST}, (0.0, 0.12))
    # round 2's left k is outside the range; round 3 faulted
    assert sorted(groups) == [(0, "left"), (0, "right"), (3, "right")]
    k, errors = groups[0, "left"][0]
    assert k == 0.03
    assert errors == pytest.approx([SLOW.peak_speed_m_s - 0.08, SLOW.smoothness - 0.5, 0.5])
    assert [k for k, _ in groups[0, "left"]] == [0.03, 0.02]
    assert len(groups[3, "right"]) == 1
    # a level with other desired indicators takes none of them
    assert stored_groups(history, {1: desired_indicators(0.22672, duration_s=3.5)}, (0, 1)) == {}


def test_the_sweep_covers_each_level_in_turn_with_k_rising() -> None:
    protocol = load_protocol("experiment2")
    spaces = build_workspaces(Subject(height_mm=1750), Setup(), samples=20_000, seed=0)
    levels = protocol.difficulty_levels()
    plans = plan_rounds(protocol.model_copy(update={"phases": levels}), spaces, 0)
    sweep, ks = sweep_plan(plans, 42, (0.0, 0.12), seed=3)
    assert len(sweep) == 42
    assert ks.shape == (42, 2)
    assert [r.index for r in sweep] == list(range(42))
    assert [r.level for r in sweep] == [0] * 11 + [1] * 11 + [2] * 11 + [3] * 9
    for level in range(4):
        block = ks[[r.level == level for r in sweep]]
        assert (np.diff(block, axis=0) >= 0).all()  # rising within a level
        assert ((block >= 0.005) & (block <= 0.12)).all()
    # the reaches alternate direction, as a session's do
    assert sweep[0].tasks != sweep[1].tasks
    assert sweep[0].tasks == sweep[2].tasks
    again, ks_again = sweep_plan(plans, 42, (0.0, 0.12), seed=3)
    assert np.array_equal(ks, ks_again)
    assert again == sweep


def minimum_jerk(duration_s: float, length_m: float, t_s: np.ndarray) -> np.ndarray:
    tau = np.clip(t_s / duration_s, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return np.column_stack([-0.4 + s * length_m, np.full_like(t_s, 0.2)])


def test_a_reach_broken_into_pieces_is_not_one_movement() -> None:
    from rehabarm.assess.errors import ONE_MOVEMENT_FRACTION, one_movement, reach_errors
    from rehabarm.assess.indicators import IndicatorSettings, measure

    settings = IndicatorSettings(segmentation="speed", onset_fraction=0.05)
    t = np.arange(0, 6.0, 1e-3)
    whole = measure(t, minimum_jerk(4.5, 0.2267, t), settings)
    assert one_movement(whole.path_length_m, 0.2267)
    # two reaches of half the distance with a pause: the segmentation measures one piece
    first = minimum_jerk(1.5, 0.2267 / 2, t)
    second = minimum_jerk(1.5, 0.2267 / 2, t - 3.0)
    broken = first + second - np.array([-0.4, 0.2])
    piece = measure(t, broken, settings)
    assert piece.path_length_m == pytest.approx(0.2267 / 2, rel=0.05)
    assert not one_movement(piece.path_length_m, 0.2267)
    edge = piece.path_length_m / ONE_MOVEMENT_FRACTION  # the longest distance it still covers
    assert one_movement(piece.path_length_m, edge * 0.999)
    assert not one_movement(piece.path_length_m, edge * 1.001)
    assert one_movement(piece.path_length_m, None)  # no targets' distance (a trace): whole

    # the learner is told the broken reach took all the time allowed, not the piece's 1.3 s
    spaces = build_workspaces(Subject(height_mm=1750), Setup(), samples=20_000, seed=0)
    planned = plan_rounds(load_protocol("experiment2"), spaces)[0]  # level 1: 4.5 s
    assert planned.allowed_s == pytest.approx(1.5 * 4.5)  # time_allowed's default
    plain = reach_errors(SLOW, piece)
    censored = reach_errors(SLOW, piece, planned.phase.distance_m, planned.allowed_s)
    assert plain[2] == pytest.approx(SLOW.duration_s - piece.duration_s)
    assert censored[:2] == plain[:2]
    assert censored[2] == pytest.approx(SLOW.duration_s - 1.5 * 4.5)
    allowed = (planned.phase.distance_m, planned.allowed_s)
    assert reach_errors(SLOW, whole, *allowed) == reach_errors(SLOW, whole)


def test_a_stored_broken_reach_reads_as_too_slow() -> None:
    spaces = build_workspaces(Subject(height_mm=1750), Setup(), samples=20_000, seed=0)
    planned = plan_rounds(load_protocol("experiment2"), spaces)[0]  # level 1: 4.5 s, 0.2267 m
    piece = side(SLOW, 0.02, (0.08, 0.5, 1.3))
    whole = side(SLOW, 0.03, (0.09, 0.5, 3.9))
    piece.measured["path_length_mm"] = 100.0
    whole.measured["path_length_mm"] = 220.0
    history = [round_of(0, piece, whole)]
    plain = stored_groups(history, {0: SLOW}, (0.0, 0.12))
    read = stored_groups(history, {0: SLOW}, (0.0, 0.12), {0: planned})
    assert plain[0, "left"][0][1][2] == pytest.approx(SLOW.duration_s - 1.3)
    assert read[0, "left"][0][1][2] == pytest.approx(SLOW.duration_s - 1.5 * 4.5)
    assert read[0, "left"][0][1][:2] == plain[0, "left"][0][1][:2]
    assert read[0, "right"] == plain[0, "right"]  # whole: as measured
