"""The session runner: a protocol's rounds on a robot, learning between rounds, every round kept.

For each round of each phase (:mod:`rehabarm.session.protocol`) the runner sets k and eta of both
handles (ramped in by the core), couples the handles for mirror tasks (the unaffected side
leads), starts the round (the simulated subject takes its task), runs the loop for the round's
length and collects its samples. Between rounds it measures the indicators of a reach (Eq
12-14) against the phase's desired ones (Eq 15-19), and runs the phase's learner: eta learning
on boundary traces (Eq 8-11, :class:`~rehabarm.field.learning.EtaLearner`) or difficulty control on
reaches (Eq 20-26, one :class:`~rehabarm.adapt.difficulty.DifficultyController` per level and side).

Safety (:mod:`rehabarm.session.recovery`): a fault of the supervisor ends the round as ``faulted``
(an event with its cause, its values and the time it took effect). The runner resets a cause the
protocol lets it retry once the cause is gone and, in silico, runs the round again; on a robot,
and after an e-stop always, the robot holds until the operator's reset and resume, or the
session ends. A round whose last attempt faults aborts the session
(:class:`~rehabarm.errors.SessionError`, stored as aborted with its reason). Every finished
round is stored at once (:mod:`rehabarm.store`). The limits are the bench's, tightened by the
protocol (:meth:`~rehabarm.session.protocol.Protocol.limits_on`), checked before anything is stored.

The RBF networks' pre-training data (the paper's 1,200 groups from earlier sessions) comes from
earlier rounds given by the caller (``history``: the stored rounds of earlier sessions), from
an in-silico sweep of the virtual subject over the allowed levels (``pretrain_rounds`` of the
protocol), or from both.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from rehabarm import __version__
from rehabarm.adapt.difficulty import DifficultyController
from rehabarm.assess.desired import DesiredIndicators
from rehabarm.assess.errors import one_movement, reach_errors, reference
from rehabarm.assess.indicators import INDICATOR_KEYS, measure
from rehabarm.control.devices import parse_device
from rehabarm.control.loop import ControlLoop
from rehabarm.control.tasks import REST
from rehabarm.errors import CommandRefusedError, InputError, SessionError
from rehabarm.field.learning import EtaLearner
from rehabarm.field.repulsive import RepulsiveField
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES, Subject, fm_ue_per_side
from rehabarm.model.workspace import Workspace, build_workspaces
from rehabarm.session.plan import PlannedRound, plan_rounds, start_point
from rehabarm.session.pretrain import Groups, stored_groups, sweep_plan
from rehabarm.session.protocol import Phase, Protocol
from rehabarm.session.records import SAMPLE_SCHEMA, EventRecord, RoundRecord, SideRound
from rehabarm.session.recovery import Operator

__all__ = ["SessionResult", "SessionRunner"]

LET_GO_ROUND = 2**32 - 1  #: a round past any schedule: the simulated subject rests
RATE_HZ = 1000.0  #: the control loop's rate (ControlLoop's default), at which rounds are sampled
Columns = dict[str, NDArray[Any]]


@dataclass
class SessionResult:
    """What a session produced (also in the store when one was given)."""

    rounds: list[RoundRecord]
    events: list[EventRecord]
    status: str  #: "finished" or "aborted"
    reason: str = ""
    session_id: int | None = None
    samples: pa.Table | None = None  #: kept when ``keep_samples``
    eta_final: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    simulated_s: float = 0.0
    #: wall time [s] in the loop (simulation or robot), in the store, in pre-training
    timing: dict[str, float] = field(default_factory=dict)


class SessionRunner:
    """Runs a protocol for a subject on a device (module docstring).

    Parameters
    ----------
    protocol : Protocol
    subject, setup : Subject, Setup
    device : "sim" or "udp://HOST:PORT"
        Checked here (:func:`~rehabarm.control.devices.parse_device`), before anything is stored.
    store : rehabarm.store.Store, optional
        Where the session, its rounds, events and samples go as they happen.
    fm_ue : float or per side
        Fugl-Meyer score of the virtual subject (66: healthy): a number is the affected side's
        (the other scores 66). The affected side is the subject's (``affected_side``: it
        follows in mirror tasks); scores that make another side the weaker are refused.
    effort_n : float, optional
        The virtual subject's comfortable effort F_c [N] before impairment (default: the one
        calibrated to the paper's subjects, docs/guide/simulation.md); also in pre-training.
    eta0 : per side, optional
        Start eta (e.g. carried over from an earlier session's eta learning).
    pretrain : bool
        Run the protocol's in-silico pre-training sweep before difficulty phases.
    history : sequence of RoundRecord
        Earlier rounds (``store.rounds(id)`` of earlier sessions): every finished reach round
        whose desired indicators are those of one of this protocol's difficulty levels gives
        that level's controllers its k and errors (Eq 20), per side, before the first round.
    realtime : bool
        Run a simulated session in real time (to watch it live); a robot always runs so.
    live : callable(kind, data), optional
        Told as things happen: ("samples", columns of a part of a round, or of a wait between
        rounds with "round" None), ("round", its RoundRecord), ("event", an EventRecord),
        ("state", {"round", "of", "phase"}).
    operator : bool
        An operator is there (the dashboard): after a fault that needs one (an e-stop always)
        the session waits for their reset and resume (:meth:`command`) or stop instead of
        ending.
    """

    def __init__(
        self,
        protocol: Protocol,
        subject: Subject,
        setup: Setup | None = None,
        *,
        device: str = "sim",
        store: Any = None,
        protocol_text: str = "",
        subject_name: str = "",
        fm_ue: float | Mapping[str, float] = 66.0,
        effort_n: float | None = None,
        eta0: Mapping[str, float] | None = None,
        seed: int = 0,
        workspaces: Mapping[str, Workspace] | None = None,
        samples: int = 1_000_000,
        pretrain: bool = True,
        history: Sequence[RoundRecord] = (),
        keep_samples: bool = False,
        progress: Callable[[int, int], None] | None = None,
        realtime: bool = False,
        live: Callable[[str, Any], None] | None = None,
        operator: bool = False,
    ) -> None:
        self.protocol = protocol
        self.subject = subject
        self.setup = setup or Setup()
        self.in_silico = parse_device(device)[0] == "sim"  # a bad address fails here
        self.device = device
        self.limits = protocol.limits_on(self.setup.limits)  # looser than the robot's: refused
        self.store = store
        self.protocol_text = protocol_text
        self.subject_name = subject_name or f"subject-{subject.height_mm:.0f}mm"
        self.fm_ue = fm_ue_per_side(subject.affected_side, fm_ue)
        self.effort_n = effort_n
        self.eta0 = dict(eta0 or {s: protocol.field.eta0_per_m2 for s in SIDES})
        for s in SIDES:  # an eta0 out of range fails here, before the store or the robot
            protocol.eta_learner(self.eta0[s])
        self.seed = int(seed)
        self.workspaces = dict(
            workspaces or build_workspaces(subject, self.setup, samples=samples, seed=seed)
        )
        self.pretrain = pretrain
        self.history = list(history)
        self.keep_samples = keep_samples
        self.progress = progress
        self.realtime = realtime or not self.in_silico
        self.live = live
        self.operator = Operator(present=operator)
        self.loop: ControlLoop | None = None  #: the running loop
        self.rounds = plan_rounds(protocol, self.workspaces)
        self._writer: Any = None
        self._timing: dict[str, float] = {}
        self._kept: list[pa.Table] = []
        self._now_s = 0.0  #: the session's time: the loop's clock at its latest sample
        self.affected_side = None if subject.affected_side == "none" else subject.affected_side

    # -- the loop ---------------------------------------------------------------------------
    def _loop(
        self,
        rounds: Sequence[PlannedRound],
        k: Mapping[str, float],
        seed: int,
        in_silico: bool = False,
    ) -> ControlLoop:
        """The loop of the session's device, or (`in_silico`) of the virtual subject, stepped."""
        p = self.protocol
        first = rounds[0].tasks if rounds else (REST, REST)
        start = [[*start_point(first[h]), self.setup.plane_z_m] for h in range(2)]
        device = "sim" if in_silico else self.device
        simulated = device == "sim"
        return ControlLoop(
            self.workspaces,
            self.setup,
            k=[k[s] for s in SIDES],
            eta=[self.eta0[s] for s in SIDES],
            device=device,
            mode="realtime" if self.realtime and not in_silico else "stepped",
            rate_hz=RATE_HZ,
            schedule=[r.tasks for r in rounds] if simulated else (),
            start_m=np.asarray(start) if simulated else None,
            realtime_priority=not simulated,
            fm_ue=[self.fm_ue[s] for s in SIDES],
            effort_n=self.effort_n,
            seed=seed,
            d0_m=p.field.d0_m,
            gain_nm=p.field.gain_nm,
            ramp_s=p.field.ramp_s,
            limits=self.limits,
            coupling=(p.coupling.stiffness_n_m, p.coupling.damping_ns_m, p.coupling.max_force_n),
        )

    @contextmanager
    def _timed(self, key: str) -> Iterator[None]:
        began = time.perf_counter()
        try:
            yield
        finally:
            self._timing[key] = self._timing.get(key, 0.0) + time.perf_counter() - began

    def _run_ticks(
        self, loop: ControlLoop, ticks: int, sink: Callable[[Columns], None] | None = None
    ) -> tuple[Columns, list[dict[str, Any]]]:
        """Run `ticks` ticks: granted at once (stepped), or in real time, draining every
        20 ms with a heartbeat and ending early at a fault. Each part goes to `sink` as it
        arrives (to the store: a crash loses at most what the writer had not flushed). The
        rows and the faults raised meanwhile."""
        if loop.mode == "stepped":
            with self._timed("loop_s"):
                rows = loop.advance(ticks)
            if sink is not None:
                sink(rows)
            self._clock(loop, rows)
            return rows, loop.faults()
        parts: list[Columns] = []
        faults: list[dict[str, Any]] = []
        got, until = 0, time.monotonic() + ticks / loop.rate_hz + 1.0
        while got < ticks and not faults and time.monotonic() < until:
            time.sleep(0.02)
            with self._timed("loop_s"):
                loop.heartbeat()
                part = loop.drain()
                faults = loop.faults()
            if len(part["t_s"]) == 0:
                continue
            got += len(part["t_s"])
            parts.append(part)
            if sink is not None:
                sink(part)
        if not parts:
            raise SessionError("the loop sent no telemetry: is the device talking?")
        rows = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        self._clock(loop, rows)
        return rows, faults

    def _clock(self, loop: ControlLoop, rows: Columns) -> None:
        """The session's time: its loop's clock at the latest sample (events are stored on
        it); the pre-training sweep's loop has a clock of its own."""
        if loop is self.loop and len(rows["t_s"]):
            self._now_s = float(rows["t_s"][-1])

    def _idle(self, loop: ControlLoop, result: SessionResult, index: int) -> None:
        """While the robot holds between rounds: the heartbeat, the live view told, and each
        fault raised meanwhile (another e-stop) recorded."""
        loop.heartbeat()
        part = loop.advance(1) if loop.mode == "stepped" else loop.drain()
        if len(part["t_s"]):
            self._tell("samples", {"round": None, **part})
            self._clock(loop, part)
        self._record_faults(result, loop.faults(), index)

    def _tell(self, kind: str, data: Any) -> None:
        if self.live is not None:
            self.live(kind, data)

    def command(self, name: str) -> str:
        """An operator's command: pause, resume, estop or reset; the supervisor's state after
        it (:meth:`rehabarm.session.recovery.Operator.command`, which also says when).
        Thread-safe."""
        return self.operator.command(name)[0]

    def stop(self) -> None:
        """Ask the session to stop after the current round, or now if it waits for the
        operator (stored as aborted: stopped by the operator). Thread-safe."""
        self.operator.stop()

    # -- the session ------------------------------------------------------------------------
    def run(self) -> SessionResult:
        """Run every round; returns the result (and stores it as it goes)."""
        began = time.perf_counter()
        session_id = self._open_store()
        learners = {s: self.protocol.eta_learner(self.eta0[s]) for s in SIDES}
        controllers = self._controllers()
        result = SessionResult(rounds=[], events=[], status="finished", session_id=session_id)
        self._timing = {}
        self._now_s = 0.0
        if self.history and controllers:
            self._pretrain_from_history(controllers, result)
        if self.pretrain and controllers and self.protocol.difficulty.pretrain_rounds:
            with self._timed("pretrain_s"):
                self._pretrain(controllers, result)
        k = {s: self._initial_k(self.rounds[0], controllers, s) for s in SIDES}
        loop = self._loop(self.rounds, k, self.seed)
        self._writer = self.store.sample_writer(session_id) if self.store is not None else None
        self._kept = []
        self.loop = loop
        try:
            self.operator.attach(loop)  # an e-stop latched while preparing reaches it now
            self._start(loop, result)
            for planned in self.rounds:
                if self.operator.stopped:
                    raise SessionError("stopped by the operator")
                self._tell(
                    "state",
                    {"round": planned.index, "of": len(self.rounds), "phase": planned.phase.name},
                )
                self._play(loop, planned, learners, controllers, result)
                if self.progress:
                    self.progress(planned.index + 1, len(self.rounds))
        except BaseException as exc:  # whatever stops it, the session is stored as aborted
            reason = str(exc) if isinstance(exc, SessionError) else f"{type(exc).__name__}: {exc}"
            result.status, result.reason = "aborted", reason
            event = EventRecord(self._now_s, None, "session", "Aborted", {"reason": reason})
            self._event(result, event)
            if not isinstance(exc, SessionError):
                raise
        finally:
            self.operator.attach(None)
            self.loop = None
            try:
                loop.close()  # its warnings (no real-time priority) never skip what follows
            finally:
                try:
                    if self._writer is not None:
                        self._writer.close()
                finally:
                    if self.store is not None:
                        self.store.finish_session(session_id, result.status, result.reason)
        result.eta_final = {s: learners[s].eta_ for s in SIDES}
        result.samples = pa.concat_tables(self._kept) if self._kept else None
        result.wall_s = time.perf_counter() - began
        result.timing = {"wall_s": result.wall_s, **self._timing}
        if result.status == "aborted":
            error = SessionError(f"session aborted: {result.reason}")
            error.result = result  # type: ignore[attr-defined]
            raise error from None
        return result

    def _open_store(self) -> int | None:
        if self.store is None:
            return None
        subject_id = self.store.ensure_subject(
            self.subject_name, self.subject.model_dump(mode="json")
        )
        setup_id = self.store.ensure_setup(self.setup.model_dump(mode="json"))
        config = {
            "protocol": self.protocol.resolved(),
            "limits": self.limits.model_dump(mode="json"),
            "subject": self.subject.model_dump(mode="json"),
            "setup": self.setup.model_dump(mode="json"),
            "device": self.device,
            "fm_ue": self.fm_ue,
            "effort_n": self.effort_n,
            "eta0": self.eta0,
            "pretrain": self.pretrain,
            "history_rounds": len(self.history),
        }
        return self.store.start_session(
            subject_id,
            setup_id,
            self.protocol.name,
            self.protocol_text,
            config,
            __version__,
            self.seed,
        )

    def _event(self, result: SessionResult, event: EventRecord) -> None:
        result.events.append(event)
        self._tell("event", event)
        if self.store is not None and result.session_id is not None:
            self.store.add_event(result.session_id, event)

    def _round_event(self, result: SessionResult, cause: str, values: dict[str, Any]) -> None:
        """A session event about the round being measured (the next to be stored)."""
        self._event(result, EventRecord(self._now_s, len(result.rounds), "session", cause, values))

    def _want(self, phase: Phase) -> DesiredIndicators:
        """A reach phase's desired indicators (Eq 15-19) as its rounds are measured
        (:func:`rehabarm.assess.errors.reference`)."""
        desired = self.protocol.desired(phase)
        assert desired is not None
        assert phase.distance_m is not None
        return reference(desired, phase.distance_m, self.protocol.indicators, RATE_HZ)

    def _controllers(self) -> dict[tuple[int, str], DifficultyController]:
        out = {}
        for level, phase in enumerate(self.protocol.difficulty_levels()):
            desired = self._want(phase)
            for side in SIDES:
                out[level, side] = DifficultyController(
                    desired.peak_speed_m_s, self.protocol.difficulty.controller
                )
        return out

    def _initial_k(self, planned: PlannedRound, controllers: Mapping, side: str) -> float:
        if planned.level is not None:
            return float(controllers[planned.level, side].k_)
        assert planned.phase.k is not None
        return float(planned.phase.k)

    def _play(
        self,
        loop: ControlLoop,
        planned: PlannedRound,
        learners: Mapping[str, EtaLearner],
        controllers: Mapping[tuple[int, str], DifficultyController],
        result: SessionResult,
    ) -> None:
        """Run a planned round; after a fault recover (:meth:`_recover`) and run it again, up
        to the protocol's attempts; store each attempt as a round."""
        phase = planned.phase
        k = {s: self._initial_k(planned, controllers, s) for s in SIDES}
        eta = {s: learners[s].eta_ for s in SIDES}
        attempts = self.protocol.recovery.attempts
        for attempt in range(1, attempts + 1):
            index = len(result.rounds)
            self._ensure_running(loop, result, index)
            for side in SIDES:
                loop.set_levels(side, k[side], eta[side])
            leader = self.protocol.coupling.leader_side(self.affected_side or "none")
            loop.set_coupling(leader if phase.is_mirror else None)
            if loop.mode != "stepped":
                loop.drain()  # real time: what came between rounds belongs to no round
            loop.begin_round(planned.index)
            rows, faults = self._run_ticks(
                loop, round(planned.duration_s * loop.rate_hz), self._sink(index)
            )
            t0 = float(rows["t_s"][0])  # the round's start on the session's (the loop's) clock
            if not faults:
                result.simulated_s += planned.duration_s
                sides = {
                    s: self._side(rows, planned, s, k[s], eta[s], learners, controllers, result)
                    for s in SIDES
                }
                self._finish(result, planned, index, t0, "done", sides)
                return
            ran_s = len(rows["t_s"]) / loop.rate_hz  # a real-time round ends at its fault
            result.simulated_s += ran_s
            self._record_faults(result, faults, index)
            sides = {s: SideRound(k=k[s], eta_per_m2=eta[s]) for s in SIDES}
            self._finish(result, planned, index, t0, "faulted", sides, ran_s)
            cause = faults[0]["cause"]
            if attempt == attempts:
                times = {1: "", 2: " twice"}.get(attempts, f" {attempts} times")
                raise SessionError(f"round {index} ({phase.name}) faulted{times}: {cause}")
            self._recover(loop, cause, f"round {index}: fault {cause}", result, index)

    def _sink(self, index: int) -> Callable[[Columns], None]:
        """Where a round's samples go as they arrive: the store's writer, and memory."""
        first: list[float] = []

        def sink(part: Columns) -> None:
            if not first:
                first.append(float(part["t_s"][0]))
            table = _table(part, index, first[0])
            if self._writer is not None:
                with self._timed("store_s"):
                    self._writer.append(index, table)
            if self.keep_samples:
                self._kept.append(table)
            self._tell("samples", {"round": index, **part})

        return sink

    def _finish(
        self,
        result: SessionResult,
        planned: PlannedRound,
        index: int,
        t0: float,
        status: str,
        sides: dict[str, SideRound],
        duration_s: float | None = None,
    ) -> None:
        record = RoundRecord(
            index=index,
            phase=planned.phase.name,
            task=planned.phase.task,
            level=planned.level,
            started_s=t0,
            duration_s=planned.duration_s if duration_s is None else duration_s,
            status=status,  # type: ignore[arg-type]
            sides=sides,
        )
        result.rounds.append(record)
        self._tell("round", record)
        if self.store is not None and result.session_id is not None:
            with self._timed("store_s"):
                self._writer.flush()
                self.store.finish_round(result.session_id, record)

    def _record_faults(
        self, result: SessionResult, faults: list[dict[str, Any]], index: int
    ) -> None:
        """Each fault as an event of round `index`, at the time it took effect."""
        for f in faults:
            values = {key: v for key, v in f.items() if key not in ("time_s", "cause")}
            self._event(result, EventRecord(f["time_s"], index, "fault", f["cause"], values))

    def _start(self, loop: ControlLoop, result: SessionResult) -> None:
        """Arm and start after a first sample. A fault before it (an e-stop latched while
        preparing, the robot's e-stop input) is recovered from like any other; a check that
        fails (the refusal names it) ends the session before anything moves."""
        _, faults = self._run_ticks(loop, 1)
        if faults or loop.command("status") == "fault":
            self._record_faults(result, faults, 0)
            cause = faults[0]["cause"] if faults else "EStop"
            self._recover(loop, cause, f"before the first round: fault {cause}", result, 0)
            return
        try:
            if loop.command("status") == "idle":  # (an operator's resume may have started it)
                loop.command("arm")
                self._start_when_released(loop)
        except CommandRefusedError as exc:
            raise SessionError(f"the robot cannot start: {exc}") from None

    def _ensure_running(self, loop: ControlLoop, result: SessionResult, index: int) -> None:
        """Before round `index`: a fault latched between rounds (an e-stop) is recorded and
        recovered from; a pause waits for the operator's resume."""
        faults = loop.faults()
        state = loop.command("status")
        if faults or state == "fault":
            self._record_faults(result, faults, index)
            cause = faults[0]["cause"] if faults else "EStop"
            self._recover(loop, cause, f"before round {index}: fault {cause}", result, index)
        elif state == "paused":
            why = f"paused before round {index}"
            self.operator.wait_for_resume(loop, why, lambda: self._idle(loop, result, index))

    def _recover(
        self, loop: ControlLoop, cause: str, why: str, result: SessionResult, index: int
    ) -> None:
        """Back to running after a fault (:mod:`rehabarm.session.recovery`): the runner resets a
        cause the protocol lets it retry and, in silico only, starts again; otherwise, and on a
        robot always, the robot holds until the operator resumes, or the session ends."""
        loop.begin_round(LET_GO_ROUND)  # the round is over: the person lets the handles go
        if self.protocol.recovery.retries(cause, self.in_silico):
            _, time_s = self._reset_when_gone(loop, why)
            self._event(result, EventRecord(time_s, index, "session", "Reset", {"cause": cause}))
            if self.in_silico:
                self._run_ticks(loop, 1)
                try:
                    loop.command("arm")
                    self._start_when_released(loop)
                except CommandRefusedError as exc:
                    raise SessionError(
                        f"{why}, and the supervisor refused to resume ({exc})"
                    ) from None
                return
            why += " (reset by the runner; the robot holds until the operator resumes)"
        self.operator.wait_for_resume(loop, why, lambda: self._idle(loop, result, index))

    def _reset_when_gone(
        self, loop: ControlLoop, why: str, within_s: float = 3.0
    ) -> tuple[str, float]:
        """Reset once the fault's cause is gone, trying every 100 ms for `within_s`."""
        waited = 0.0
        while True:
            try:
                return loop.command_timed("reset")
            except CommandRefusedError as exc:
                if waited >= within_s or self.operator.stopped:
                    raise SessionError(f"{why}, and its cause did not go ({exc})") from None
            self._run_ticks(loop, round(0.1 * loop.rate_hz))
            waited += 0.1

    def _start_when_released(self, loop: ControlLoop, within_s: float = 3.0) -> None:
        """Start once the small-force check passes (the hands have let go), within `within_s`."""
        waited = 0.0
        while True:
            try:
                loop.command("start")
                return
            except CommandRefusedError:
                if waited >= within_s:
                    raise
            _, faults = self._run_ticks(loop, round(0.1 * loop.rate_hz))
            if faults:  # a fault meanwhile (an e-stop): starting is refused from now on
                raise CommandRefusedError(f"start refused: fault {faults[0]['cause']}")
            waited += 0.1

    def _side(
        self,
        rows: Columns,
        planned: PlannedRound,
        side: str,
        k: float,
        eta: float,
        learners: Mapping[str, EtaLearner],
        controllers: Mapping[tuple[int, str], DifficultyController],
        result: SessionResult,
    ) -> SideRound:
        phase = planned.phase
        t = rows["t_s"] - rows["t_s"][0]
        p = np.column_stack([rows[f"{side}_x_m"], rows[f"{side}_y_m"]])
        f_h = np.hypot(rows[f"{side}_fx_human_n"], rows[f"{side}_fy_human_n"])
        f_rep = np.hypot(rows[f"{side}_fx_rep_n"], rows[f"{side}_fy_rep_n"])
        dt = np.diff(t, prepend=t[0])
        outside_s = float(dt[~rows[f"{side}_inside"]].sum())
        desired = measured = decision = None
        deviation = None
        lo, hi = planned.movement_s
        if phase.is_reach:
            want = self._want(phase)
            try:
                m = measure(t, p, self.protocol.indicators)
            except InputError as exc:  # the hand did not move: nothing to learn from
                self._round_event(result, "NoMovement", {"side": side, "why": str(exc)})
                return SideRound(
                    k=k,
                    eta_per_m2=eta,
                    desired={key: float(getattr(want, key)) for key in INDICATOR_KEYS},
                    mean_force_human_n=float(f_h.mean()),
                    mean_force_rep_n=float(f_rep.mean()),
                    max_force_rep_n=float(f_rep.max()),
                    left_workspace_s=outside_s,
                )
            measured = m.to_dict()
            measured.update(
                peak_speed_m_s=m.peak_speed_m_s, smoothness=m.smoothness, duration_s=m.duration_s
            )
            desired = {key: float(getattr(want, key)) for key in INDICATOR_KEYS}
            lo, hi = m.start_s, m.end_s
            if phase.learner == "difficulty" and planned.level is not None:
                errors = reach_errors(want, m, phase.distance_m, planned.allowed_s)
                if not one_movement(m.path_length_m, phase.distance_m):
                    assert phase.distance_m is not None
                    self._round_event(result, "BrokenReach", {
                        "side": side, "measured_fraction": m.path_length_m / phase.distance_m,
                        "duration_error_s": errors[2]})  # fmt: skip
                controller = controllers[planned.level, side]
                decision = controller.update(
                    float(np.clip(k, *controller.settings.k_range)), errors
                )
                decision = decision.to_dict()
        window = (t >= lo) & (t <= hi)
        if phase.learner == "eta":
            field = RepulsiveField.from_workspace(self.workspaces[side], eta=eta)
            d = field.signed_distance(p[window])
            chosen = learners[side].update(d)
            deviation = chosen.deviation_m
            decision = {
                "eta": chosen.eta,
                "eta_next": chosen.eta_next,
                "target_distance_m": chosen.target_distance_m,
                "deviation_m": chosen.deviation_m,
                "signed_deviation_m": chosen.signed_deviation_m,
                "converged": chosen.converged,
            }
        return SideRound(
            k=k,
            eta_per_m2=eta,
            desired=desired,
            measured=measured,
            mean_force_human_n=float(f_h[window].mean()) if window.any() else float("nan"),
            mean_force_rep_n=float(f_rep.mean()),
            max_force_rep_n=float(f_rep.max()),
            deviation_m=deviation,
            left_workspace_s=outside_s,
            decision=decision,
        )

    def _pretrain_from_history(
        self, controllers: Mapping[tuple[int, str], DifficultyController], result: SessionResult
    ) -> None:
        """Earlier rounds to the controllers of the levels they belong to
        (:func:`rehabarm.session.pretrain.stored_groups`)."""
        wants = {i: self._want(phase) for i, phase in enumerate(self.protocol.difficulty_levels())}
        plans = {r.level or 0: r for r in reversed(self._level_plans())}  # each level's first
        k_range = self.protocol.difficulty.controller.k_range
        data = stored_groups(self.history, wants, k_range, plans)
        groups = {f"{level}/{side}": len(v) for (level, side), v in sorted(data.items())}
        self._pretrained(controllers, data, result, rounds=len(self.history), source="stored",
                         groups=groups)  # fmt: skip

    def _level_plans(self) -> list[PlannedRound]:
        """The rounds of the protocol's difficulty levels alone, planned."""
        levels = self.protocol.difficulty_levels()
        return plan_rounds(self.protocol.model_copy(update={"phases": levels}), self.workspaces, 0)

    def _pretrained(
        self, controllers: Mapping, data: Groups, result: SessionResult, **values: Any
    ) -> None:
        """Give `data` to the controllers and record it as a ``Pretrained`` event, with the
        level each controller starts at when its networks chose it (``start_k``)."""
        for key, rounds in data.items():
            controllers[key].pretrain([r[0] for r in rounds], [r[1] for r in rounds])
        values["start_k"] = {
            f"{level}/{side}": c.start_.k_next
            for (level, side), c in sorted(controllers.items())
            if c.start_ is not None
        }
        self._event(result, EventRecord(0.0, None, "session", "Pretrained", values))

    def _pretrain(
        self, controllers: Mapping[tuple[int, str], DifficultyController], result: SessionResult
    ) -> None:
        """The in-silico sweep (:func:`rehabarm.session.pretrain.sweep_plan`), measured like any
        round and given to the controllers (not stored)."""
        n = self.protocol.difficulty.pretrain_rounds
        plans = self._level_plans()
        sweep, ks = sweep_plan(
            plans, n, self.protocol.difficulty.controller.k_range, self.seed + 7919
        )
        first_k = {s: float(ks[0, j]) for j, s in enumerate(SIDES)}
        loop = self._loop(sweep, first_k, self.seed + 1, in_silico=True)
        data: Groups = {}
        still = broken = 0
        try:
            self._run_ticks(loop, 1)  # a first sample for the supervisor
            loop.command("arm")
            loop.command("start")
            for planned, kk in zip(sweep, ks, strict=True):
                for j, side in enumerate(SIDES):
                    loop.set_levels(side, float(kk[j]), self.eta0[side])
                loop.begin_round(planned.index)
                rows, faults = self._run_ticks(loop, round(planned.duration_s * loop.rate_hz))
                if faults:  # in silico: reset and go on with the next round of the sweep
                    loop.begin_round(LET_GO_ROUND)
                    self._reset_when_gone(loop, f"pre-training: fault {faults[0]['cause']}")
                    self._run_ticks(loop, 1)
                    loop.command("arm")
                    self._start_when_released(loop)
                    continue
                want = self._want(planned.phase)
                t = rows["t_s"] - rows["t_s"][0]
                for j, side in enumerate(SIDES):
                    p = np.column_stack([rows[f"{side}_x_m"], rows[f"{side}_y_m"]])
                    try:
                        m = measure(t, p, self.protocol.indicators)
                    except InputError:  # the hand did not move (a handle far too stiff)
                        still += 1
                        continue
                    broken += not one_movement(m.path_length_m, planned.phase.distance_m)
                    errors = reach_errors(want, m, planned.phase.distance_m, planned.allowed_s)
                    data.setdefault((planned.level or 0, side), []).append((float(kk[j]), errors))
        finally:
            loop.close()
        self._pretrained(controllers, data, result, rounds=n, source="in silico",
                         sides_without_movement=still, broken_reaches=broken)  # fmt: skip


def _table(rows: Columns, round_index: int, t_first: float) -> pa.Table:
    """A part of a round's telemetry as a table of SAMPLE_SCHEMA (t_s from the round's first
    sample)."""
    n = len(rows["t_s"])
    columns = {"round": np.full(n, round_index, dtype=np.int32), "t_s": rows["t_s"] - t_first}
    for name in SAMPLE_SCHEMA.names[2:]:
        columns[name] = rows[name]
    return pa.table(columns, schema=SAMPLE_SCHEMA)
