"""The session's side of the subject's display: the link's rule of loss, the watch's pause and
its refusal of a resume, the settings' bounds and the knowledge-of-results score."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rehabarm.apps.server.display import closeness
from rehabarm.errors import CommandRefusedError, ConfigError
from rehabarm.session.display import DisplayBusyError, DisplayLink, DisplaySettings
from rehabarm.session.display_watch import DisplayWatch
from rehabarm.session.protocol import Protocol
from rehabarm.session.recovery import Operator


def _protocol(**display: object) -> Protocol:
    phase = {"name": "r", "rounds": 1, "task": "reach", "k": 0.08, "duration_s": 1.0}
    return Protocol.from_mapping({"name": "p", "display": display, "phases": [phase]})


def test_a_display_is_lost_when_silent_past_the_timeout_or_gone() -> None:
    link = DisplayLink()
    assert link.lost(0.5, now_s=0.0) == "the subject's display disconnected"
    assert link.absent() == "the subject's display is not connected"
    link.connect("a", now_s=10.0)
    assert link.absent() == "the subject's display has drawn nothing yet"
    assert link.lost(0.5, now_s=10.5) is None  # given the timeout from its connection
    assert "no frame for 501 ms (limit 500 ms)" in str(link.lost(0.5, now_s=10.501))
    link.ack("a", now_s=11.0)
    assert link.absent() is None
    assert link.lost(0.5, now_s=11.5) is None
    assert link.lost(0.5, now_s=11.5001) is not None
    link.ack("b", now_s=12.0)  # not the display: ignored
    assert link.lost(0.5, now_s=11.6) is not None
    with pytest.raises(DisplayBusyError, match="another display is already showing"):
        link.connect("b")
    link.disconnect("b")  # not the display: nothing happens
    assert link.connected
    link.disconnect("a")
    assert not link.connected
    assert link.lost(0.5) == "the subject's display disconnected"
    link.connect("b")  # free again


def test_the_watch_pauses_once_until_a_resume_and_refuses_a_resume_while_gone() -> None:
    operator = Operator(present=True)
    link = DisplayLink()
    watch = DisplayWatch(link, _protocol(timeout_s=0.1), operator)
    assert watch.watch() is None
    assert watch.absent() is None
    link.connect("a")
    link.ack("a")
    assert watch.watch() is None
    link.disconnect("a")
    # no loop here: the pause cannot be carried out, so the watch says why (the runner records
    # it as DisplayLost); once only until the next resume
    assert watch.watch() == "the subject's display disconnected"
    assert watch.watch() is None
    assert operator.resume_check is not None
    assert operator.resume_check() == "the subject's display is not connected"
    with pytest.raises(CommandRefusedError, match="resume refused: the subject's display is not"):
        operator._resume(None)  # type: ignore[arg-type]  # refused before the loop is asked
    link.connect("a")
    assert watch.absent() == "the subject's display has drawn nothing yet"
    link.ack("a")
    assert watch.absent() is None


def test_a_robot_needs_the_display_its_protocol_requires() -> None:
    p = _protocol()
    assert p.display.required
    # in silico a session may always run without one
    DisplayWatch(None, p, Operator(present=True), in_silico=True).check_start()
    with pytest.raises(Exception, match=r"protocol 'p' needs the subject's display on a robot"):
        DisplayWatch(None, p, Operator(present=True), in_silico=False).check_start()
    DisplayWatch(None, _protocol(required=False), Operator(True), False).check_start()
    link = DisplayLink()
    link.connect("a")
    link.ack("a")
    DisplayWatch(link, p, Operator(True), in_silico=False).check_start()


def test_feedback_follows_finished_reaches_of_phases_that_are_not_assessments() -> None:
    s = DisplaySettings()
    assert s.shows_feedback("reach", False, "done")
    assert s.shows_feedback("mirror_reach", False, "done")
    assert not s.shows_feedback("reach", True, "done")  # an assessment phase
    assert not s.shows_feedback("reach", False, "faulted")
    assert not s.shows_feedback("trace", False, "done")
    assert not DisplaySettings(feedback=()).shows_feedback("reach", False, "done")


def test_display_settings_are_checked_where_they_are_read() -> None:
    base = {"name": "p", "phases": [{"name": "r", "rounds": 1, "task": "reach", "k": 0.08,
                                      "duration_s": 1.0}]}  # fmt: skip
    for bad, where in (
        ({"timeout_s": 0.01}, "display.timeout_s"),
        ({"countdown_s": -1.0}, "display.countdown_s"),
        ({"feedback": ["score"]}, "display.feedback"),
        ({"volume": 3}, "display.volume"),
    ):
        with pytest.raises(ConfigError) as err:
            Protocol.from_mapping({**base, "display": bad}, "p.toml")
        assert where in str(err.value), err.value
    p = Protocol.from_mapping({**base, "display": {"feedback": ["profile"]}}, "p.toml")
    assert p.display.feedback == ("profile",)
    assert p.display.timeout_s == 0.5


def test_closeness_is_100_on_target_and_falls_linearly_to_0_at_twice_or_none() -> None:
    assert closeness(1.0, 1.0) == 100.0
    assert closeness(1.5, 1.0) == pytest.approx(50.0)
    assert closeness(0.5, 1.0) == pytest.approx(50.0)
    assert closeness(2.0, 1.0) == 0.0
    assert closeness(5.0, 1.0) == 0.0
    assert closeness(None, 1.0) is None
    assert closeness(1.0, None) is None
    assert closeness(float("nan"), 1.0) is None
    assert closeness(1.0, 0.0) is None


@given(st.floats(0.01, 100), st.floats(0.01, 100))
def test_closeness_is_symmetric_in_the_ratio_and_bounded(m: float, d: float) -> None:
    c = closeness(m, d)
    assert c is not None
    assert 0.0 <= c <= 100.0
    assert c == pytest.approx(100.0 * max(0.0, 1.0 - abs(m / d - 1.0)))
