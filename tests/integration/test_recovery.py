"""After a fault, a session never restarts motion by itself on a robot; a reset is refused while
its cause is there and leaves the robot holding until a resume; an e-stop at any moment, before
the loop exists included, latches (rehabarm.session.recovery).

The robot is ``rehabarm emulate`` over UDP, its e-stop input pressed (``--estop AT FOR``) or its
link cut (``--silence AT FOR``) for a while, or the simulator in real time. The truth is the
supervisor's own telemetry (its state every tick, told to the runner's listener), the
answers to the operator's commands and the stored rounds and events.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from emulator import start_emulator, stop_emulator
from rehabarm import Setup, Subject, build_workspaces
from rehabarm.control.devices import UdpDevice
from rehabarm.errors import CommandRefusedError, SessionError
from rehabarm.session.events import EventRecorded, RoundFinished, SamplesArrived, SessionEvent
from rehabarm.session.protocol import Protocol
from rehabarm.session.runner import RunOptions, SessionResult, SessionRunner
from rehabarm.store import open_store

IDLE, READY, RUNNING, PAUSED, FAULT = range(5)
NO_PRIORITY = "ignore:the loop ran without real-time priority:RuntimeWarning"
pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings(NO_PRIORITY)]

#: The emulator's robot: a process without real-time priority on a shared machine, so a
#: slower link's limits than a robot's 20 ms (the tests are about what follows a fault).
EMULATED = Setup.from_mapping({"limits": {"device_timeout_ms": 250.0, "max_sample_age_ms": 100.0}})


def reaches(rounds: int, duration_s: float = 1.0, **recovery: Any) -> Protocol:
    """`rounds` reaches of `duration_s` (as long again to rest)."""
    phase = {"name": "reach", "rounds": rounds, "task": "reach", "k": 0.08,
             "duration_s": duration_s, "time_allowed": 1.0, "rest_s": duration_s}  # fmt: skip
    return Protocol.from_mapping(
        {
            "name": "recovery",
            "field": {"d0_mm": 50.0},
            "recovery": recovery,
            "phases": [phase],
            "display": {"required": False},
        }  # the emulated robot has no subject to see one
    )


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject(height_mm=1750.0)


@pytest.fixture(scope="module")
def spaces(subject: Subject) -> dict:
    return build_workspaces(subject, Setup(), samples=100_000, seed=0)


class Watched:
    """A runner in its own thread (storing in `store`, if given), the supervisor's state of
    every tick it told, its events, and its result (or the SessionError that ended it); `also`
    is told what the runner tells."""

    def __init__(
        self, runner: SessionRunner, also: Callable[[SessionEvent], None] | None, store: Any
    ) -> None:
        self.runner = runner
        self.store = store
        self.states: list[tuple[float, int]] = []  #: (loop time, state) of every tick
        self.rounds: dict[int, float] = {}  #: each round's last tick told (loop time)
        self.events: list[Any] = []
        self.result: SessionResult | None = None
        self.error: SessionError | None = None
        self.also = also
        runner.listener = self._listen
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _listen(self, event: SessionEvent) -> None:
        if isinstance(event, SamplesArrived):
            t, state = event.columns["t_s"], event.columns["state"]
            self.states += zip(t.tolist(), state.tolist(), strict=True)
            if event.round is not None:
                self.rounds[event.round] = float(t[-1])
        elif isinstance(event, EventRecorded):
            self.events.append(event.event)
        if self.also is not None:
            self.also(event)

    def _run(self) -> None:
        try:
            self.result = self.runner.run(self.store)
        except SessionError as exc:
            self.error = exc
            self.result = exc.result  # type: ignore[attr-defined]

    def until(self, test: Callable[[], bool], timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not test():
            assert time.monotonic() < deadline, f"timed out; last states {self.states[-3:]}"
            assert self.thread.is_alive() or test(), f"the session ended: {self.error}"
            time.sleep(0.02)

    def state(self) -> int | None:
        return self.states[-1][1] if self.states else None

    def states_after(self, t_s: float) -> set[int]:
        """The states of the ticks after `t_s` (a command applied at `t_s` acts from the
        next tick on)."""
        return {s for t, s in self.states if t > t_s}


@contextmanager
def watched(
    runner: SessionRunner, also: Callable[[SessionEvent], None] | None = None, store: Any = None
) -> Iterator[Watched]:
    w = Watched(runner, also, store)
    w.thread.start()
    try:
        yield w
    finally:
        runner.stop()
        w.thread.join(30.0)
        assert not w.thread.is_alive(), "the session thread did not end"


@contextmanager
def emulator(*options: str) -> Iterator[int]:
    proc, port, _ = start_emulator(60, *options)
    try:
        yield port
    finally:
        stop_emulator(proc)


def reset_when_released(runner: SessionRunner, timeout_s: float = 10.0) -> tuple[float, int]:
    """Reset, again and again while refused (each refusal naming the e-stop), until accepted:
    (when it took effect, how many were refused)."""
    refused, deadline = 0, time.monotonic() + timeout_s
    refusals: list[str] = []
    while True:
        try:
            state, time_s = runner.operator.command("reset")
            assert state == "idle"
            assert time_s is not None
            for why in refusals:
                assert "the cause is still there: EStop (pressed)" in why, why
            return time_s, refused
        except CommandRefusedError as exc:
            refusals.append(str(exc))
            refused += 1
        assert time.monotonic() < deadline, "the e-stop was never released"
        time.sleep(0.05)


def test_a_reset_while_the_estop_is_pressed_is_refused_and_a_reset_holds_until_resume(
    tmp_path: Path, subject: Subject, spaces: dict
) -> None:
    """The robot's e-stop input pressed for 2 s during a round: the round ends at once as
    faulted, resets are refused (409 on the dashboard) while it is pressed, the accepted reset
    leaves the robot idle (holding) for as long as the operator waits, and the resume starts
    the round again."""
    url = f"sqlite:///{tmp_path / 'estop.db'}"
    with emulator("--estop", "2.0", "2.0") as port, open_store(url) as store:
        runner = SessionRunner(
            reaches(3),
            subject,
            EMULATED,
            workspaces=spaces,
            device=UdpDevice(f"udp://127.0.0.1:{port}"),
            options=RunOptions(operator=True),
        )
        with watched(runner, store=store) as w:
            w.until(lambda: w.state() == FAULT)
            reset_s, refused = reset_when_released(runner)
            assert refused >= 5  # pressed for 2 s: refused at once, again and again
            time.sleep(1.0)  # the operator waits: nothing moves
            assert w.states_after(reset_s) == {IDLE}, w.states_after(reset_s)
            state, resume_s = runner.operator.command("resume")
            assert state == "running"
            w.thread.join(30.0)
        result = w.result
        assert result is not None
        assert result.status == "finished", w.error
        statuses = [r.status for r in result.rounds]
        assert sorted(statuses) == ["done", "done", "done", "faulted"], statuses
        faulted = next(r for r in result.rounds if r.status == "faulted")
        stored = store.samples(result.session_id, round=faulted.index)
        assert stored.num_rows == round(faulted.duration_s * 1000)  # the time it ran
        fault = next(e for e in result.events if e.kind == "fault")
        assert (fault.cause, fault.round) == ("EStop", faulted.index)
        first_fault_tick = next(t for t, s in w.states if s == FAULT)
        assert fault.time_s == first_fault_tick  # the event carries the tick it took effect
        # the round ended at its fault (within a drain of the runner), not when planned
        assert w.rounds[faulted.index] - fault.time_s < 0.1
        assert fault.time_s < reset_s < resume_s
        # between the fault and the resume, never running; after it, running again
        assert RUNNING not in {s for t, s in w.states if fault.time_s <= t < resume_s}
        assert RUNNING in w.states_after(resume_s)


def test_without_an_operator_a_fault_on_a_robot_ends_the_session(
    tmp_path: Path, subject: Subject, spaces: dict
) -> None:
    """The link cut for 0.3 s: on a robot the runner does not reset and start again by itself
    (it did before); with no operator to do it, the session ends, and the robot never ran
    after the fault."""
    with emulator("--silence", "1.5", "0.3") as port:
        runner = SessionRunner(
            reaches(3),
            subject,
            EMULATED,
            workspaces=spaces,
            device=UdpDevice(f"udp://127.0.0.1:{port}"),
        )
        with watched(runner) as w:
            w.thread.join(30.0)
    assert w.error is not None
    assert "DeviceLinkLost" in str(w.error)
    assert "no operator" in str(w.error)
    result = w.result
    assert result is not None
    assert result.status == "aborted"
    fault = next(e for e in result.events if e.kind == "fault")
    assert fault.cause == "DeviceLinkLost"
    assert w.states_after(fault.time_s) <= {FAULT}
    assert [r.status for r in result.rounds][-1] == "faulted"


def test_auto_retry_on_a_robot_resets_by_itself_and_holds_until_the_operator_resumes(
    subject: Subject, spaces: dict
) -> None:
    """``auto_retry = ["DeviceLinkLost"]``: after the link's cut the runner resets by itself
    (a session event) once samples flow again, then the robot holds until the operator's
    resume: motion never restarts by itself on a robot."""
    with emulator("--silence", "1.5", "0.3") as port:
        runner = SessionRunner(
            reaches(3, auto_retry=["DeviceLinkLost"]),
            subject,
            EMULATED,
            workspaces=spaces,
            device=UdpDevice(f"udp://127.0.0.1:{port}"),
            options=RunOptions(operator=True),
        )
        with watched(runner) as w:
            w.until(lambda: any(e.cause == "Reset" for e in w.events))
            reset = next(e for e in w.events if e.cause == "Reset")
            assert reset.kind == "session"
            assert reset.values == {"cause": "DeviceLinkLost"}
            time.sleep(1.0)
            assert w.states_after(reset.time_s) == {IDLE}
            assert runner.operator.command("resume")[0] == "running"
            w.thread.join(30.0)
    assert w.result is not None
    assert w.result.status == "finished", w.error


def test_an_estop_while_the_session_is_prepared_latches_before_the_loop_exists(
    subject: Subject, spaces: dict
) -> None:
    """An e-stop during the pre-training sweep (no loop of the robot yet) used to become a
    plain stop, and the loop was armed and started before the session ended. Now the loop
    starts e-stopped: never running until the operator's reset and resume."""
    level = {"name": "level", "rounds": 2, "task": "reach", "learner": "difficulty",
             "duration_s": 1.0, "rest_s": 0.3}  # fmt: skip
    protocol = Protocol.from_mapping(
        {"name": "p", "difficulty": {"pretrain_rounds": 60}, "phases": [level]}
    )
    runner = SessionRunner(
        protocol, subject, workspaces=spaces, options=RunOptions(realtime=True, operator=True)
    )
    with watched(runner) as w:
        assert runner.loop is None
        assert runner.command("estop")[0] == "fault"  # latched: the loop is not there yet
        with pytest.raises(SessionError, match="being prepared"):
            runner.command("reset")
        w.until(lambda: w.state() is not None)
        time.sleep(0.5)
        assert {s for _, s in w.states} == {FAULT}, "the loop started e-stopped, and holds"
        assert runner.operator.command("reset")[0] == "idle"
        w.until(lambda: w.state() == IDLE)  # the operator sees the robot hold, then resumes
        assert runner.command("resume")[0] == "running"
        w.thread.join(30.0)
    assert w.result is not None
    assert w.result.status == "finished", w.error
    states = [s for _, s in w.states]
    assert set(states[: states.index(IDLE)]) == {FAULT}  # e-stopped from its first tick
    fault = next(e for e in w.result.events if e.kind == "fault")
    assert (fault.cause, fault.round) == ("EStop", 0)


def test_an_estop_between_rounds_and_another_while_held_both_wait_for_reset_and_resume(
    subject: Subject, spaces: dict
) -> None:
    """An e-stop the moment a round ends (from the listener, between rounds): the next
    round does not start; while held after the reset a second e-stop latches again, a resume
    is refused until it is reset."""
    runner = SessionRunner(
        reaches(2), subject, workspaces=spaces, options=RunOptions(realtime=True, operator=True)
    )
    pressed: list[float] = []

    def on_round(event: SessionEvent) -> None:
        if isinstance(event, RoundFinished) and not pressed:
            state, time_s = runner.operator.command("estop")
            assert state == "fault"
            pressed.append(time_s)

    with watched(runner, on_round) as w:
        w.until(lambda: bool(pressed) and w.state() == FAULT)
        assert runner.operator.command("reset")[0] == "idle"
        assert runner.operator.command("estop")[0] == "fault"  # again, while held
        with pytest.raises(CommandRefusedError, match="reset it first"):
            runner.operator.command("resume")
        assert runner.operator.command("reset")[0] == "idle"
        assert runner.operator.command("resume")[0] == "running"
        w.thread.join(30.0)
    result = w.result
    assert result is not None
    assert result.status == "finished", w.error
    assert [r.status for r in result.rounds] == ["done", "done"]  # none ran while e-stopped
    faults = [e for e in result.events if e.kind == "fault"]
    assert [(e.cause, e.round) for e in faults] == [("EStop", 1), ("EStop", 1)]
    assert faults[0].time_s == pytest.approx(pressed[0])
    resumed = max(t for t, s in w.states if s == IDLE)
    assert RUNNING not in {s for t, s in w.states if pressed[0] < t <= resumed}


def test_a_stop_while_held_ends_the_session(subject: Subject, spaces: dict) -> None:
    runner = SessionRunner(
        reaches(2), subject, workspaces=spaces, options=RunOptions(realtime=True, operator=True)
    )
    with watched(runner) as w:
        w.until(lambda: w.state() == RUNNING)
        runner.command("estop")
        w.until(lambda: w.state() == FAULT)
        runner.stop()
        w.thread.join(20.0)
    assert w.result is not None
    assert w.result.status == "aborted"
    assert "stopped by the operator" in w.result.reason


def test_a_fault_before_the_first_round_ends_a_session_without_operator_at_once(
    subject: Subject, spaces: dict
) -> None:
    """The robot's e-stop pressed as the session starts, no operator: refused before anything
    moves, the arm never sent."""
    with emulator("--estop", "0.0", "30.0") as port:
        runner = SessionRunner(
            reaches(1),
            subject,
            EMULATED,
            workspaces=spaces,
            device=UdpDevice(f"udp://127.0.0.1:{port}"),
        )
        with watched(runner) as w:
            w.thread.join(20.0)
    assert w.error is not None
    assert "EStop" in str(w.error), w.error
    assert {s for _, s in w.states} <= {FAULT, IDLE}
    assert not np.isin([READY, RUNNING], [s for _, s in w.states]).any()
