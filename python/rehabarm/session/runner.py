"""The session runner: a protocol's rounds on a robot, learning between rounds, every round kept.

For each round of each phase (:mod:`rehabarm.session.protocol`) the runner sets k and eta of
both handles (ramped in by the core), couples the handles for mirror tasks (the unaffected side
leads), starts the round (the simulated subject takes its task), runs the loop for the round's
length and collects its samples. Between rounds it measures the indicators of a reach (Eq
12-14, :mod:`rehabarm.session.rounds`) against the phase's desired ones (Eq 15-19), and runs the
phase's learner: eta learning on boundary traces (Eq 8-11,
:class:`~rehabarm.field.learning.EtaLearner`) or difficulty control on reaches (Eq 20-26, one
:class:`~rehabarm.adapt.difficulty.DifficultyController` per level and side).

Safety (:mod:`rehabarm.session.recovery`): a fault of the supervisor ends the round as
``faulted`` (an event with its cause, its values and the time it took effect). The runner
resets a cause the protocol lets it retry once the cause is gone and, in silico, runs the round
again; on a robot, and after an e-stop always, the robot holds until the operator's reset and
resume, or the session ends. A round whose last attempt faults aborts the session
(:class:`~rehabarm.errors.SessionError`, stored as aborted with its reason). Every finished
round is stored at once (:mod:`rehabarm.store`). The limits are the bench's, tightened by the
protocol (:meth:`~rehabarm.session.protocol.Protocol.limits_on`), checked before anything is
stored.

The RBF networks' pre-training data (the paper's 1,200 groups from earlier sessions) comes from
earlier rounds (``RunOptions.history``: the stored rounds of earlier sessions), from an
in-silico sweep of the virtual subject over the allowed levels (``pretrain_rounds`` of the
protocol, :mod:`rehabarm.session.pretrain`), or from both. What happens is told to a listener
as typed events (:mod:`rehabarm.session.events`).

The subject's display (``RunOptions.display``, :mod:`rehabarm.session.display_watch`), once
there, is watched while rounds run (lost, it pauses the robot); rounds follow its countdown.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any, Literal

import numpy as np

from rehabarm.adapt.difficulty import DifficultyController
from rehabarm.assess.desired import DesiredIndicators
from rehabarm.assess.errors import reference
from rehabarm.control.core_args import task_starts
from rehabarm.control.devices import Device, SimDevice, VirtualSubject, device_json
from rehabarm.control.loop import ControlLoop
from rehabarm.control.tasks import REST
from rehabarm.errors import CommandRefusedError, SessionError
from rehabarm.field.learning import EtaLearner
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES, Subject, fm_ue_per_side
from rehabarm.model.workspace import Workspace, build_workspaces
from rehabarm.session.display_watch import DisplayWatch
from rehabarm.session.driver import LET_GO_ROUND, Columns, LoopDriver, Timings
from rehabarm.session.events import Listener, RoundStarted, SessionEvent, SessionStarted
from rehabarm.session.journal import Journal, open_session
from rehabarm.session.options import RunOptions, SessionResult
from rehabarm.session.plan import PlannedRound, level_plans, plan_rounds
from rehabarm.session.pretrain import from_history, pretrain, sweep_groups, sweep_plan
from rehabarm.session.protocol import Phase, Protocol, ProtocolSource
from rehabarm.session.records import EventRecord, RoundRecord, SideRound
from rehabarm.session.recovery import Operator
from rehabarm.session.rounds import track
from rehabarm.session.sides import learn_from_side

__all__ = ["RunOptions", "SessionResult", "SessionRunner"]

Controllers = dict[tuple[int, str], DifficultyController]


class SessionRunner:
    """Runs a protocol for a subject on a device (module docstring).

    Parameters
    ----------
    protocol : Protocol or ProtocolSource
        A ProtocolSource also gives the text the store keeps.
    subject, setup : Subject, Setup
        The subject's ``affected_side`` follows in mirror tasks; the bench's limits cap the
        protocol's.
    device : SimDevice or UdpDevice
        The robot (default: the simulated one, its virtual subject healthy and seeded by
        ``options.seed``). A virtual subject's scores that make another side than the
        subject's affected one the weaker are refused.
    workspaces : mapping side -> Workspace, optional
        Built from the subject and the bench when not given.
    options : RunOptions
    listener : callable(event), optional
        Told what happens (:mod:`rehabarm.session.events`), on the session's thread.

    Everything that can be refused is, here, before anything is stored or moves.
    """

    def __init__(
        self,
        protocol: Protocol | ProtocolSource,
        subject: Subject,
        setup: Setup | None = None,
        *,
        device: Device | None = None,
        workspaces: Mapping[str, Workspace] | None = None,
        options: RunOptions | None = None,
        listener: Listener | None = None,
    ) -> None:
        source = protocol if isinstance(protocol, ProtocolSource) else None
        self.protocol: Protocol = (
            protocol.protocol if isinstance(protocol, ProtocolSource) else protocol
        )
        self.protocol_text = source.text if source is not None else ""
        self.subject = subject
        self.setup = setup or Setup()
        self.options = opts = options or RunOptions()
        self.device = device or SimDevice(VirtualSubject(seed=opts.seed))
        self.in_silico = isinstance(self.device, SimDevice)
        self.limits = self.protocol.limits_on(self.setup.limits)  # looser than the robot's
        self.virtual = (
            self.device.subject
            if isinstance(self.device, SimDevice)
            else opts.sweep_subject or VirtualSubject(seed=opts.seed)
        )
        fm_ue_per_side(subject.affected_side, self.virtual.fm_ue)  # disagreeing scores
        self.eta0 = dict(opts.eta0 or {s: self.protocol.field.eta0_per_m2 for s in SIDES})
        for s in SIDES:  # an eta0 out of range fails here, before the store or the robot
            self.protocol.eta_learner(self.eta0[s])
        self.workspaces = dict(
            workspaces
            or build_workspaces(subject, self.setup, samples=opts.samples, seed=opts.seed)
        )
        self.listener = listener
        self.operator = Operator(present=opts.operator)
        self.display = DisplayWatch(opts.display, self.protocol, self.operator, self.in_silico)
        self.display.check_start()
        self.loop: ControlLoop | None = None  #: the running loop
        self.rounds = plan_rounds(self.protocol, self.workspaces)
        self.affected_side = None if subject.affected_side == "none" else subject.affected_side
        self._timings = Timings()
        self._driver: LoopDriver | None = None
        self._journal: Journal | None = None

    # -- the loop -------------------------------------------------------------------------------
    def _loop(
        self, rounds: Sequence[PlannedRound], k: Mapping[str, float], device: Device
    ) -> ControlLoop:
        """A loop on `device` for `rounds`: the session's robot in real time unless simulated
        and not asked to, or a virtual subject stepped."""
        p = self.protocol
        simulated = isinstance(device, SimDevice)
        first = rounds[0].tasks if rounds else (REST, REST)
        realtime = device is self.device and (self.options.realtime or not simulated)
        return ControlLoop(
            self.workspaces,
            self.setup,
            k=[k[s] for s in SIDES],
            eta=[self.eta0[s] for s in SIDES],
            device=device,
            mode="realtime" if realtime else "stepped",
            schedule=[r.tasks for r in rounds] if simulated else (),
            start_m=np.asarray(task_starts(first, self.setup.plane_z_m)) if simulated else None,
            realtime_priority=not simulated,
            field=p.field,
            coupling=p.coupling,
            limits=self.limits,
            loop=self.options.loop,
        )

    def _tell(self, event: SessionEvent) -> None:
        if self.listener is not None:
            self.listener(event)

    @property
    def _now_s(self) -> float:
        """The session's time: its loop's clock at the latest sample (events are stored on it)."""
        return self._driver.now_s if self._driver is not None else 0.0

    def command(self, name: str, source: str = "operator") -> tuple[str, float | None]:
        """An operator's command: pause, resume, estop, reset or stop; the supervisor's state
        after it and when it took effect (:meth:`rehabarm.session.recovery.Operator.command`).
        Thread-safe."""
        return self.operator.command(name, source)

    def stop(self) -> None:
        """Ask the session to stop after the current round, or now if it waits for the
        operator (stored as aborted: stopped by the operator). Thread-safe."""
        self.operator.command("stop")

    # -- the session ------------------------------------------------------------------------
    def run(self, store: Any = None) -> SessionResult:
        """Run every round; returns the result, and stores it as it goes in `store` (a
        :class:`rehabarm.store.Store`), if given.

        Raises
        ------
        SessionError
            The session was aborted (a round's last attempt faulted, the operator stopped it, a
            fault with no operator to reset it); stored as such, the result on ``.result``.
        """
        began = time.perf_counter()
        self._timings = Timings()
        self._driver = None
        journal = self._journal = Journal(
            store, self._open_store(store), self.listener, self.operator,
            lambda: self._driver.now_s if self._driver is not None else 0.0,
            self._timings, self.options.keep_samples,
        )  # fmt: skip
        result = journal.result
        self._tell(SessionStarted(journal.session_id, self.rounds))
        learners: dict[str, EtaLearner] = {
            s: self.protocol.eta_learner(self.eta0[s]) for s in SIDES
        }
        controllers = self._controllers()
        if self.options.history and controllers:
            self._pretrain_from_history(controllers)
        if self.options.pretrain and controllers and self.protocol.difficulty.pretrain_rounds:
            with self._timings.timed("pretrain_s"):
                self._pretrain(controllers)
        k: dict[str, float] = {s: self._initial_k(self.rounds[0], controllers, s) for s in SIDES}
        loop = self.loop = self._loop(self.rounds, k, self.device)
        self._driver = LoopDriver(loop, self._timings)
        try:
            self.operator.attach(loop)  # an e-stop latched while preparing reaches it now
            self._start(loop)
            for planned in self.rounds:
                if self.operator.stopped:
                    raise SessionError("stopped by the operator")
                self._tell(RoundStarted(planned.index, len(self.rounds), planned.phase.name))
                self._play(loop, planned, learners, controllers)
        except BaseException as exc:  # whatever stops it, the session is stored as aborted
            reason = str(exc) if isinstance(exc, SessionError) else f"{type(exc).__name__}: {exc}"
            result.status, result.reason = "aborted", reason
            journal.session_event("Aborted", {"reason": reason}, None)
            if not isinstance(exc, SessionError):
                raise
        finally:
            self.operator.attach(None)
            self.loop = None
            try:
                loop.close()  # its warnings (no real-time priority) never skip what follows
            finally:
                journal.close()
        result.eta_final = {s: learners[s].eta_ for s in SIDES}
        result.wall_s = time.perf_counter() - began
        result.timing = {"wall_s": result.wall_s, **self._timings.seconds}
        if result.status == "aborted":
            error = SessionError(f"session aborted: {result.reason}")
            error.result = result  # type: ignore[attr-defined]  # the result rides on the error
            raise error from None
        return result

    def _open_store(self, store: Any) -> int | None:
        """The session in `store` (None without one), with its resolved configuration."""
        config = {
            "protocol": self.protocol.resolved(),
            "limits": self.limits.model_dump(mode="json"),
            "subject": self.subject.model_dump(mode="json"),
            "setup": self.setup.model_dump(mode="json"),
            "device": self.device.address,
            "virtual_subject": device_json(SimDevice(self.virtual)),
            "fm_ue": dict(self.virtual.fm_ue),
            "effort_n": self.virtual.effort_n,
            "eta0": self.eta0,
            "pretrain": self.options.pretrain,
            "history_rounds": len(self.options.history),
        }
        name = self.options.subject_name or f"subject-{self.subject.height_mm:.0f}mm"
        return open_session(
            store, name, self.subject, self.options.subject_id, self.setup, self.protocol.name,
            self.protocol_text, config, self.options.seed,
        )  # fmt: skip

    @property
    def _j(self) -> Journal:
        assert self._journal is not None, "the session runs"
        return self._journal

    def _want(self, phase: Phase) -> DesiredIndicators:
        """A reach phase's desired indicators (Eq 15-19) as its rounds are measured
        (:func:`rehabarm.assess.errors.reference`)."""
        desired = self.protocol.desired(phase)
        assert desired is not None
        assert phase.distance_m is not None
        rate_hz = self.options.loop.rate_hz
        return reference(desired, phase.distance_m, self.protocol.indicators, rate_hz)

    def _controllers(self) -> Controllers:
        out: Controllers = {}
        for level, phase in enumerate(self.protocol.difficulty_levels()):
            desired = self._want(phase)
            for side in SIDES:
                out[level, side] = DifficultyController(
                    desired.peak_speed_m_s, self.protocol.difficulty.controller
                )
        return out

    def _initial_k(self, planned: PlannedRound, controllers: Controllers, side: str) -> float:
        if planned.level is not None:
            return float(controllers[planned.level, side].k_)
        assert planned.phase.k is not None
        return float(planned.phase.k)

    # -- a round ------------------------------------------------------------------------------
    def _play(
        self,
        loop: ControlLoop,
        planned: PlannedRound,
        learners: Mapping[str, EtaLearner],
        controllers: Controllers,
    ) -> None:
        """Run a planned round; after a fault recover (:meth:`_recover`) and run it again, up
        to the protocol's attempts; store each attempt as a round."""
        assert self._driver is not None
        result = self._j.result
        phase = planned.phase
        k = {s: self._initial_k(planned, controllers, s) for s in SIDES}
        eta = {s: learners[s].eta_ for s in SIDES}
        attempts = self.protocol.recovery.attempts
        for attempt in range(1, attempts + 1):
            index = len(result.rounds)
            self._ensure_running(loop, index)
            for side in SIDES:
                loop.set_levels(side, k[side], eta[side])
            leader = self.protocol.coupling.leader_side(self.affected_side or "none")
            loop.set_coupling(leader if phase.is_mirror else None)
            idle = partial(self._idle, index, True)
            while not self.display.count_down(loop, planned.index, self._tell, idle):
                self._ensure_running(loop, index)  # paused or faulted meanwhile: then again
            if loop.mode != "stepped":
                loop.drain()  # real time: what came between rounds belongs to no round
            loop.begin_round(planned.index)
            ticks = round(planned.duration_s * loop.rate_hz)
            self._driver.watch = self._watch_display
            try:
                rows, faults = self._driver.run_ticks(ticks, self._j.sink(index))
            finally:
                self._driver.watch = None
            t0 = float(rows["t_s"][0])  # the round's start on the session's (the loop's) clock
            if not faults:
                result.simulated_s += planned.duration_s
                sides: dict[str, SideRound] = {
                    s: self._side(rows, planned, s, k[s], eta[s], learners, controllers)
                    for s in SIDES
                }
                self._finish(planned, index, t0, "done", sides)
                return
            ran_s = len(rows["t_s"]) / loop.rate_hz  # a real-time round ends at its fault
            result.simulated_s += ran_s
            self._j.faults(faults, index)
            sides = {s: SideRound(k=k[s], eta_per_m2=eta[s]) for s in SIDES}
            self._finish(planned, index, t0, "faulted", sides, ran_s)
            cause = faults[0]["cause"]
            if attempt == attempts:
                times = {1: "", 2: " twice"}.get(attempts, f" {attempts} times")
                raise SessionError(f"round {index} ({phase.name}) faulted{times}: {cause}")
            self._recover(loop, cause, f"round {index}: fault {cause}", index)

    def _finish(
        self,
        planned: PlannedRound,
        index: int,
        t0: float,
        status: Literal["done", "faulted"],
        sides: dict[str, SideRound],
        duration_s: float | None = None,
    ) -> None:
        self.display.round_finished(planned.phase.task, planned.phase.assessment, status)
        record = RoundRecord(
            index=index,
            phase=planned.phase.name,
            task=planned.phase.task,
            level=planned.level,
            started_s=t0,
            duration_s=planned.duration_s if duration_s is None else duration_s,
            status=status,
            sides=sides,
        )
        self._j.round(record, planned.index + (status == "done"), len(self.rounds))

    def _side(
        self,
        rows: Columns,
        planned: PlannedRound,
        side: str,
        k: float,
        eta: float,
        learners: Mapping[str, EtaLearner],
        controllers: Controllers,
    ) -> SideRound:
        """One side of a finished round, measured and learnt from
        (:func:`rehabarm.session.sides.learn_from_side`); its events recorded."""
        phase = planned.phase
        record, events = learn_from_side(
            track(rows, side), planned, side, k, eta,
            want=self._want(phase) if phase.is_reach else None,
            settings=self.protocol.indicators,
            learner=learners[side],
            controller=None if planned.level is None else controllers[planned.level, side],
            workspace=self.workspaces[side],
        )  # fmt: skip
        for cause, values in events:
            self._j.round_event(cause, values)
        return record

    def _watch_display(self) -> None:
        if (why := self.display.watch()) is not None:  # not paused: the robot already held
            self._j.event(EventRecord(self._now_s, None, "session", "DisplayLost", {"reason": why}))

    # -- faults (rehabarm.session.recovery) ---------------------------------------------------
    def _idle(self, index: int, watch: bool = False) -> None:
        """Between rounds: the heartbeat, the live view told, each fault raised meanwhile
        (another e-stop) and the operator's commands recorded; `watch`: the display too."""
        assert self._driver is not None
        self._j.between_rounds(self._driver.idle())
        self._j.faults(self._driver.loop.faults(), index)
        self._j.operator_events()
        if watch:
            self._watch_display()

    def _start(self, loop: ControlLoop) -> None:
        """Arm and start after a first sample. A fault before it (an e-stop latched while
        preparing, the robot's e-stop input) is recovered from like any other; a check that
        fails (the refusal names it) ends the session before anything moves."""
        assert self._driver is not None
        _, faults = self._driver.run_ticks(1)
        if faults or loop.command("status") == "fault":
            self._j.faults(faults, 0)
            cause = faults[0]["cause"] if faults else "EStop"
            self._recover(loop, cause, f"before the first round: fault {cause}", 0)
            return
        try:
            if loop.command("status") == "idle":  # (an operator's resume may have started it)
                loop.command("arm")
                self._driver.start_when_released()
        except CommandRefusedError as exc:
            raise SessionError(f"the robot cannot start: {exc}") from None

    def _ensure_running(self, loop: ControlLoop, index: int) -> None:
        """Before round `index`: a fault latched between rounds (an e-stop) is recorded and
        recovered from; a pause waits for the operator's resume."""
        faults = loop.faults()
        state = loop.command("status")
        if faults or state == "fault":
            self._j.faults(faults, index)
            cause = faults[0]["cause"] if faults else "EStop"
            self._recover(loop, cause, f"before round {index}: fault {cause}", index)
        elif state == "paused":
            why = f"paused before round {index}"
            self.operator.wait_for_resume(loop, why, lambda: self._idle(index))

    def _recover(self, loop: ControlLoop, cause: str, why: str, index: int) -> None:
        """Back to running after a fault (:mod:`rehabarm.session.recovery`): the runner resets
        a cause the protocol lets it retry and, in silico only, starts again; otherwise, and
        on a robot always, the robot holds until the operator resumes, or the session ends."""
        assert self._driver is not None
        stopped = lambda: self.operator.stopped  # noqa: E731  (read when asked)
        if self.protocol.recovery.retries(cause, self.in_silico):
            if self.in_silico:
                time_s = self._driver.restart(why, stopped)
                self._j.event(EventRecord(time_s, index, "session", "Reset", {"cause": cause}))
                return
            loop.begin_round(LET_GO_ROUND)
            _, time_s = self._driver.reset_when_gone(why, stopped)
            self._j.event(EventRecord(time_s, index, "session", "Reset", {"cause": cause}))
            why += " (reset by the runner; the robot holds until the operator resumes)"
        else:
            loop.begin_round(LET_GO_ROUND)  # the round is over: the person lets the handles go
        self.operator.wait_for_resume(loop, why, lambda: self._idle(index))

    # -- pre-training (rehabarm.session.pretrain) ---------------------------------------------
    def _pretrain_from_history(self, controllers: Controllers) -> None:
        """Earlier rounds to the controllers of the levels they belong to
        (:func:`rehabarm.session.pretrain.from_history`)."""
        wants = {i: self._want(phase) for i, phase in enumerate(self.protocol.difficulty_levels())}
        values = from_history(
            self.options.history, wants, level_plans(self.protocol, self.workspaces),
            self.protocol.difficulty.controller.k_range, controllers,
        )  # fmt: skip
        self._j.event(EventRecord(0.0, None, "session", "Pretrained", values))

    def _pretrain(self, controllers: Controllers) -> None:
        """The in-silico sweep (:mod:`rehabarm.session.pretrain`) on the virtual subject,
        measured like any round and given to the controllers (not stored)."""
        n = self.protocol.difficulty.pretrain_rounds
        seed = self.options.seed
        k_range = self.protocol.difficulty.controller.k_range
        sweep, ks = sweep_plan(level_plans(self.protocol, self.workspaces), n, k_range, seed + 7919)
        first_k: dict[str, float] = {s: float(ks[0, j]) for j, s in enumerate(SIDES)}
        virtual = SimDevice(dataclasses.replace(self.virtual, seed=seed + 1))
        loop = self._loop(sweep, first_k, virtual)
        try:
            data, still, broken = sweep_groups(
                LoopDriver(loop, self._timings), sweep, ks, self.eta0,
                lambda planned: self._want(planned.phase), self.protocol.indicators,
                lambda: self.operator.stopped,
            )  # fmt: skip
        finally:
            loop.close()
        start_k = pretrain(controllers, data)
        values = {"rounds": n, "source": "in silico", "sides_without_movement": still,
                  "broken_reaches": broken, "start_k": start_k}  # fmt: skip
        self._j.event(EventRecord(0.0, None, "session", "Pretrained", values))
