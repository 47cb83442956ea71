"""A session's watch over the subject's display (:mod:`rehabarm.session.display`): the check
at the start, the countdown before a round, the pause when the display is lost while a round
runs, and the refusal of a resume until it is back."""

from __future__ import annotations

import time
from collections.abc import Callable

from rehabarm.control.loop import ControlLoop
from rehabarm.errors import InputError, RehabarmError
from rehabarm.session.display import DisplayLink
from rehabarm.session.driver import DRAIN_S, LET_GO_ROUND
from rehabarm.session.events import Countdown
from rehabarm.session.protocol import Protocol
from rehabarm.session.recovery import Operator

__all__ = ["DisplayWatch"]


class DisplayWatch:
    """A session's watch over its display (module docstring): the start's check, the pause
    when it is lost while a round runs, the refusal of a resume until it is back.

    Parameters
    ----------
    link : DisplayLink or None
        None: the session has no display (nothing is watched).
    protocol : Protocol
        Its ``[display]`` settings.
    operator : Operator
        Pauses the robot (source ``display``); its resumes re-arm the watch. Its
        ``resume_check`` is this watch's :meth:`absent`.
    in_silico : bool
        A simulated robot: after the display's pause its virtual subject lets go of the
        handles, as a person does whose screen goes (the round is over for them), so that the
        robot can be resumed; and a session may run without a display.
    """

    def __init__(
        self,
        link: DisplayLink | None,
        protocol: Protocol,
        operator: Operator,
        in_silico: bool = True,
    ) -> None:
        self.link, self.settings, self.operator = link, protocol.display, operator
        self.protocol, self.in_silico = protocol.name, in_silico
        self.seen = False  #: a display was connected during the session
        self._paused_at = -1  #: the operator's resumes when the display paused it (-1: never)
        self._feedback = False  #: the last round's knowledge of results is on the screen
        operator.resume_check = self.absent

    def check_start(self) -> None:
        """InputError when, on a robot, the protocol requires a drawing display and none is."""
        if self.in_silico or not self.settings.required:
            return
        why = "no display is attached" if self.link is None else self.link.absent()
        if why is not None:
            raise InputError(
                f"protocol {self.protocol!r} needs the subject's display on a robot "
                f"(display.required): {why}; open /display on the screen facing the subject, "
                "or set display.required = false"
            )

    @property
    def counts_down(self) -> bool:
        """Whether a round is preceded by the countdown (and the last one's knowledge of
        results) now: a display is connected."""
        return self.link is not None and self.link.connected

    def count_down(
        self,
        loop: ControlLoop,
        round_index: int,
        tell: Callable[[Countdown], None],
        idle: Callable[[], None],
    ) -> bool:
        """With a display, in real time: the countdown before planned round `round_index` (the
        hands at rest), told as a :class:`~rehabarm.session.events.Countdown`, `idle` called
        every 20 ms meanwhile. False when the robot is not running at its end (paused or
        faulted meanwhile: the caller waits that out and counts down again)."""
        feedback, self._feedback = self._feedback, False
        if loop.mode == "stepped" or not self.counts_down:
            return True
        if feedback:  # the knowledge of results stays its time first
            self._wait(self.settings.feedback_s, idle)
        tell(Countdown(round_index, self.settings.countdown_s))
        self._wait(self.settings.countdown_s, idle)
        return loop.command("status") == "running"

    def round_finished(self, task: str, assessment: bool, status: str) -> None:
        """A round ended: its knowledge of results, if any, comes before the next countdown."""
        self._feedback = self.settings.shows_feedback(task, assessment, status)

    @staticmethod
    def _wait(seconds: float, idle: Callable[[], None]) -> None:
        until = time.monotonic() + seconds
        while time.monotonic() < until:
            time.sleep(DRAIN_S)
            idle()

    def absent(self) -> str | None:
        """Why a resume must wait for the display (the session has had one), or None."""
        if self.link is None or not (self.seen or self.link.connected):
            return None
        return self.link.absent()

    def watch(self) -> str | None:
        """While a round runs: pause the robot when the display is lost, once until the next
        resume; the reason when the pause was refused (the robot already holds), else None."""
        if self.link is None:
            return None
        self.seen = self.seen or self.link.connected
        if not self.seen or self._paused_at == self.operator.resumes:
            return None
        why = self.link.lost(self.settings.timeout_s)
        if why is None:
            return None
        self._paused_at = self.operator.resumes
        try:
            self.operator.command("pause", "display", why)
        except RehabarmError:  # refused or no loop: the robot already holds (a fault, a pause)
            return why
        loop = self.operator.loop
        if self.in_silico and loop is not None:
            loop.begin_round(LET_GO_ROUND)
        return None
