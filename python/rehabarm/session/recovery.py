"""After a fault: what a session does, and the operator's commands it waits for.

A fault ends the round it happens in; the robot already holds (the supervisor's safe state).
Then, by the protocol's ``[recovery]`` (:class:`RecoverySettings`):

* a cause the runner may reset by itself (``auto_retry``; by default every cause but the
  e-stop in silico, none on a robot): it resets the supervisor once the cause is gone. In
  silico the round then runs again at once; on a robot the robot holds (idle) until the
  operator resumes: on a robot motion never restarts by itself;
* any other cause, an e-stop always: the session waits for the operator's reset and resume
  (the dashboard), or, with no operator (the command line), ends.

A reset never starts motion: it is refused while its cause is there (the refusal names it) and
leaves the supervisor idle, holding. A resume arms and starts it (the small-force check first).
An e-stop at any moment latches, even before the session's loop exists (while pre-training):
the loop then starts e-stopped, and nothing moves until a reset and a resume.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Annotated

from pydantic import AfterValidator, Field, Strict

from rehabarm import _core
from rehabarm.config import ConfigModel, within
from rehabarm.control.loop import ControlLoop
from rehabarm.errors import CommandRefusedError, InputError, SessionError
from rehabarm.session.records import EventRecord

__all__ = ["OPERATOR_COMMANDS", "RETRYABLE", "Operator", "RecoverySettings"]

#: The causes a protocol may let the runner retry by itself (every one but the e-stop).
RETRYABLE = tuple(c for c in _core.fault_causes() if c != "EStop")


def _retryable(causes: tuple[str, ...] | None) -> tuple[str, ...] | None:
    if causes is None:
        return None
    for cause in causes:
        if cause not in RETRYABLE:
            hint = " (an e-stop is never retried by itself)" if cause == "EStop" else ""
            raise ValueError(
                f"{cause!r} is not a cause to retry{hint}: expected any of {RETRYABLE}"
            )
    return tuple(causes)


class RecoverySettings(ConfigModel):
    """What the runner does after a fault (docs/safety.md, "After a fault").

    The faulted round ends and is stored as ``faulted``. A cause in ``auto_retry`` is reset by
    the runner itself once it is gone; in silico the round then runs again at once, on a real
    robot the robot holds until the operator's resume (the dashboard): motion never restarts
    by itself on a robot. Any other cause waits for the operator's reset and resume, or, with
    no operator (the command line), ends the session.
    """

    auto_retry: Annotated[tuple[str, ...] | None, Strict(False), AfterValidator(_retryable)] = (
        Field(
            None,
            description="causes the runner resets by itself; default: every cause but the e-stop "
            "in silico, none on a robot",
        )
    )
    attempts: Annotated[int, within(1, 10, "attempts")] = Field(
        2, description="times a round may run: after its last attempt faults, the session ends"
    )

    def retries(self, cause: str, in_silico: bool) -> bool:
        """Whether the runner resets `cause` by itself (`in_silico`: a simulated robot)."""
        if cause == "EStop":
            return False
        if self.auto_retry is None:
            return in_silico
        return cause in self.auto_retry


#: What an operator may ask of a running session.
OPERATOR_COMMANDS = ("pause", "resume", "estop", "reset", "stop")
#: The cause of each command's event.
COMMAND_CAUSES = {"pause": "Pause", "resume": "Resume", "estop": "EStop", "reset": "Reset",
                  "stop": "Stop"}  # fmt: skip
POLL_S = 0.05  #: how often a waiting session looks at the supervisor (and beats its heart)


class Operator:
    """The operator's side of a running session: commands from any thread, and the waits of
    the session's thread (module docstring).

    Parameters
    ----------
    present : bool
        An operator is there to reset and resume (the dashboard); else a fault that needs one
        ends the session.

    Every command carried out is an event (kind ``operator``, its cause the command's, its
    ``source`` who gave it) at the time it took effect on the loop's clock; the session's
    thread takes them (:meth:`take_events`) and stores them with the session's own.
    """

    def __init__(self, present: bool) -> None:
        self.present = present
        #: (cause, time_s, values): the values name the source, and the reason if given
        self._events: list[tuple[str, float | None, dict[str, str]]] = []
        #: why a resume must be refused now (the subject's display is gone), or None
        self.resume_check: Callable[[], str | None] | None = None
        self._lock = threading.RLock()
        self._loop: ControlLoop | None = None
        self._estop = False  #: an e-stop asked while no loop existed
        self._resumed = threading.Event()  #: the operator resumed (what a waiting session awaits)
        self._stopped = threading.Event()
        self.resumes = 0  #: resumes carried out

    # -- the operator's thread ----------------------------------------------------------------
    def command(
        self, name: str, source: str = "operator", reason: str | None = None
    ) -> tuple[str, float | None]:
        """pause, resume, estop, reset or stop: the supervisor's state after it (``stopping``
        after a stop), and when it took effect on the loop's clock [s] (None: no loop yet, or a
        stop, which takes effect after the current round). Thread-safe. `source` names who gave
        it in its event, `reason` why (when not the operator's own choice).

        A resume goes on from a pause, or after a fault once it is reset (an arm and a start).

        Raises
        ------
        CommandRefusedError
            Refused by the supervisor (the message names the check that fails), or a resume
            before the fault is reset or with nothing to resume.
        SessionError
            No loop to command yet (a reset, pause or resume while the session is prepared).
        """
        if name not in OPERATOR_COMMANDS:
            raise InputError(f"command {name!r}: expected one of {', '.join(OPERATOR_COMMANDS)}")
        with self._lock:
            state, time_s = self._carry_out(name)
            values = {"source": source} if reason is None else {"source": source, "reason": reason}
            self._events.append((COMMAND_CAUSES[name], time_s, values))
            return state, time_s

    def _carry_out(self, name: str) -> tuple[str, float | None]:
        loop = self._loop
        if name == "stop":
            self._stopped.set()
            self._resumed.set()  # a waiting session wakes to see it
            return "stopping", None
        if name == "estop":
            if loop is None:  # latched: the loop starts e-stopped
                self._estop = True
                return "fault", None
            return loop.command_timed("estop")
        if loop is None:
            latched = "; the e-stop stays latched" if self._estop else ""
            raise SessionError(
                f"{name}: the session is being prepared and the robot's loop is not "
                f"running yet{latched}"
            )
        if name == "resume":
            return self._resume(loop)
        return loop.command_timed(name)

    def _resume(self, loop: ControlLoop) -> tuple[str, float | None]:
        why = self.resume_check() if self.resume_check is not None else None
        if why is not None:
            raise CommandRefusedError(f"resume refused: {why}")
        state = loop.command("status")
        if state == "fault":
            raise CommandRefusedError(
                "resume refused in state fault: the fault is still latched: reset it first"
            )
        if state == "running":
            raise CommandRefusedError("resume refused in state running: nothing to resume")
        if state == "idle":  # after a reset: the robot holds until this arm and start
            state = loop.command("arm")
        # both refused while a handle is pushed (the small-force check)
        answer = loop.command_timed("resume" if state == "paused" else "start")
        self.resumes += 1
        self._resumed.set()
        return answer

    def take_events(self, now_s: float, round_index: int | None) -> list[EventRecord]:
        """The commands' events since the last call, in round `round_index`; one with no time of
        its own (before the loop, a stop) at `now_s`."""
        with self._lock:
            taken, self._events = self._events, []
        return [
            EventRecord(now_s if t is None else t, round_index, "operator", cause, values)
            for cause, t, values in taken
        ]

    @property
    def loop(self) -> ControlLoop | None:
        """The session's loop (None before it exists and after it ends)."""
        return self._loop

    @property
    def stopped(self) -> bool:
        """Whether a stop was asked."""
        return self._stopped.is_set()

    # -- the session's thread -------------------------------------------------------------------
    def attach(self, loop: ControlLoop | None) -> None:
        """The session's loop (None: it ended). An e-stop latched before reaches it at once."""
        with self._lock:
            self._loop = loop
            self._resumed.clear()
            if loop is not None and self._estop:
                loop.command("estop")
                self._estop = False

    def wait_for_resume(self, loop: ControlLoop, why: str, idle: Callable[[], None]) -> None:
        """Hold until the operator has reset (where needed) and resumed, calling `idle` (the
        heartbeat and the live view) meanwhile; SessionError when there is no operator or
        the operator stops the session."""
        if not self.present:
            raise SessionError(f"{why}; no operator to reset and resume (the command line)")
        try:
            while True:
                if self._stopped.is_set():
                    raise SessionError(f"stopped by the operator ({why})")
                resumed = self._resumed.is_set() and loop.command("status") == "running"
                idle()  # also what came since the last call: another e-stop is recorded
                if resumed:
                    return
                self._resumed.wait(POLL_S)
        finally:
            self._resumed.clear()  # taken: the next wait needs a resume of its own
