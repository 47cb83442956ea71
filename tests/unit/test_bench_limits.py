"""The robot's limits belong to the bench: a protocol may tighten each, never loosen one; what
the runner may retry by itself after a fault; the affected side comes from the subject."""

from __future__ import annotations

import pytest

from rehabarm.errors import ConfigError, InputError
from rehabarm.model.bench import BenchLimits, Setup
from rehabarm.model.subject import fm_ue_per_side
from rehabarm.session.protocol import Protocol
from rehabarm.session.recovery import RETRYABLE, RecoverySettings

REACH = {"name": "r", "rounds": 1, "task": "reach", "k": 0.08, "duration_s": 1.0}
LEVEL = {"name": "l", "rounds": 1, "task": "reach", "learner": "difficulty", "duration_s": 1.0}
BENCH = Setup().limits


def protocol(**sections: object) -> Protocol:
    return Protocol.from_mapping({"name": "p", "phases": [REACH], **sections})


@pytest.mark.parametrize("name", list(BenchLimits.model_fields))
def test_each_limit_may_be_tightened_and_never_loosened(name: str) -> None:
    cap = getattr(BENCH, name)
    tighter = cap * 0.5
    if name == "small_force_n":  # tighter is smaller for every limit, as for this one
        tighter = 1.0
    limits = protocol(limits={name: tighter}).limits_on(BENCH)
    assert getattr(limits, name) == pytest.approx(tighter)
    assert limits.model_dump(exclude={name}) == BENCH.model_dump(exclude={name})
    looser = protocol(limits={name: cap * 1.5 + 1.0})
    with pytest.raises(ConfigError) as info:
        looser.limits_on(BENCH)
    err = info.value
    assert (err.source, err.field, err.value) == ("protocol p", f"limits.{name}", cap * 1.5 + 1.0)
    assert f"the robot's cap, {cap:g}" in err.expected
    assert f"the bench's limits.{name}" in err.expected


def test_the_issues_loose_protocol_is_refused_by_its_first_loose_limit() -> None:
    loose = protocol(
        limits={"max_force_n": 499.0, "max_speed_mm_s": 5000.0, "device_timeout_ms": 10_000.0,
                "session_timeout_ms": 60_000.0, "wall_margin_mm": 500.0}
    )  # fmt: skip
    with pytest.raises(ConfigError, match=r"limits.max_force_n = 499.0: at most the robot's cap"):
        loose.limits_on(BENCH)


def test_a_bench_with_other_limits_caps_the_protocol() -> None:
    strict = Setup.from_mapping({"limits": {"max_force_n": 40.0, "max_k": 0.05}}).limits
    slow = protocol(phases=[{**REACH, "k": 0.05}])
    assert slow.limits_on(strict).max_force_n == 40.0  # the bench's, not a default
    with pytest.raises(ConfigError, match=r"phases.0.k = 0.08: at most the robot's largest"):
        protocol(phases=[{**REACH, "k": 0.08}]).limits_on(strict)
    assert protocol(phases=[{**REACH, "k": 0.05}]).limits_on(strict).max_k == 0.05


@pytest.mark.parametrize(
    ("sections", "field"),
    [
        ({"phases": [{**REACH, "k": 10.0}]}, "phases.0.k"),
        ({"phases": [LEVEL], "difficulty": {"k0": 0.3, "controller": {"k_range": [0.0, 0.3]}}},
         "difficulty.k0"),
        ({"phases": [LEVEL], "difficulty": {"controller": {"k_range": [0.0, 0.5]}}},
         "difficulty.controller.k_range"),
    ],
)  # fmt: skip
def test_every_k_a_protocol_sets_is_within_the_robots(sections: dict, field: str) -> None:
    p = Protocol.from_mapping({"name": "p", "phases": [REACH], **sections})
    with pytest.raises(ConfigError) as info:
        p.limits_on(BENCH)
    assert info.value.field == field
    assert "limits.max_k = 0.2" in info.value.expected


def test_the_coupling_and_the_order_of_the_limits_hold_after_tightening() -> None:
    with pytest.raises(ConfigError) as info:
        protocol(limits={"max_force_n": 10.0}, coupling={"max_force_n": 15.0}).limits_on(BENCH)
    assert info.value.field == "coupling.max_force_n"
    with pytest.raises(ConfigError) as info:
        # under the small force, 3 N
        protocol(limits={"max_force_n": 2.0}, coupling={"max_force_n": 1.0}).limits_on(BENCH)
    assert info.value.field == "limits.small_force_n"
    assert "below max_force_n (2 N)" in info.value.expected


def test_what_the_runner_may_retry_by_itself() -> None:
    default = RecoverySettings()
    assert all(default.retries(c, in_silico=True) for c in RETRYABLE)
    assert not any(default.retries(c, in_silico=False) for c in RETRYABLE)  # on a robot: none
    assert not default.retries("EStop", in_silico=True)
    link = RecoverySettings(auto_retry=["DeviceLinkLost"])
    assert link.retries("DeviceLinkLost", in_silico=False)
    assert not link.retries("ForceLimit", in_silico=True)  # a list applies in silico too
    assert not RecoverySettings(auto_retry=[]).retries("DeviceLinkLost", in_silico=True)
    with pytest.raises(ConfigError, match="never retried by itself"):
        RecoverySettings(auto_retry=["EStop"])
    with pytest.raises(ConfigError, match="'Clock' is not a cause to retry"):
        RecoverySettings(auto_retry=["Clock"])


@pytest.mark.parametrize(
    ("affected", "fm_ue", "expected"),
    [
        ("none", 66.0, {"left": 66.0, "right": 66.0}),
        ("right", 30.0, {"left": 66.0, "right": 30.0}),
        ("left", {"left": 20.0, "right": 40.0}, {"left": 20.0, "right": 40.0}),
        ("left", {"left": 50.0, "right": 50.0}, {"left": 50.0, "right": 50.0}),
    ],
)
def test_scores_that_agree_with_the_affected_side(affected, fm_ue, expected) -> None:
    assert fm_ue_per_side(affected, fm_ue) == expected


@pytest.mark.parametrize(
    ("affected", "fm_ue", "fragment"),
    [
        ("left", {"left": 66.0, "right": 30.0}, "the right side scores lower"),
        ("none", 30.0, "needs the subject's affected side"),
        ("none", {"left": 66.0, "right": 40.0}, "needs the subject's affected side"),
        ("right", 80.0, "expected a score in [0, 66]"),
        ("right", float("nan"), "expected a score in [0, 66]"),
        ("right", {"left": 66.0}, "expected a score for each side"),
    ],
)
def test_scores_that_disagree_are_refused(affected, fm_ue, fragment) -> None:
    with pytest.raises(InputError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        fm_ue_per_side(affected, fm_ue)
