"""The real-time loop under Python's control (``rehabarm._core.ControlLoop``).

The controller, its safety supervisor and the device run in a Rust thread; Python sends
commands (each answered: the supervisor's state, or :class:`~rehabarm.errors.CommandRefusedError`
with its reason), sets k and eta (ramped in), couples the handles, and collects the telemetry
(one row a tick, the columns of :data:`rehabarm.session.records.SAMPLE_SCHEMA`).

Devices (:mod:`rehabarm.control.devices`): a :class:`~rehabarm.control.devices.SimDevice`, the
virtual subject on the simulated robot, in-process, given each round's tasks in advance
(``schedule``; :meth:`ControlLoop.begin_round` starts one); or a
:class:`~rehabarm.control.devices.UdpDevice`, a robot's controller (or ``rehabarm emulate``)
speaking the protocol of docs/protocol.md.

The supervisor's limits are the bench's (:class:`~rehabarm.model.bench.BenchLimits`,
``setup.limits``) or tighter ones; looser ones are refused.

Modes: ``"realtime"`` (the configured rate on absolute deadlines, FIFO priority where the OS
grants it: a :class:`RuntimeWarning` says when it does not), ``"stepped"`` (as fast as
possible, only as many ticks as :meth:`ControlLoop.advance` grants: deterministic, in step
with the session's rounds; a grant stands for the session layer's heartbeat) and ``"free"``
(as fast as possible until closed).

Examples
--------
>>> from rehabarm import Setup, Subject, build_workspaces
>>> spaces = build_workspaces(Subject(height_mm=1765), Setup(), samples=100_000, seed=0)
>>> with ControlLoop(spaces, Setup(), k=0.05, eta=400.0, mode="stepped") as loop:
...     _ = loop.advance(1)                       # a first sample, then arm and start
...     loop.command("arm"), loop.command("start")
...     rows = loop.advance(500)                  # half a second of the loop
('ready', 'running')
>>> len(rows["t_s"])
500
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from rehabarm import _core
from rehabarm.control.core_args import core_bench, core_controller
from rehabarm.control.devices import Device, SimDevice
from rehabarm.control.settings import CouplingSettings, FieldSettings, LoopSettings
from rehabarm.control.tasks import Task
from rehabarm.errors import InputError
from rehabarm.model.bench import BenchLimits, Setup
from rehabarm.model.subject import SIDES
from rehabarm.model.workspace import Workspace

__all__ = ["ControlLoop", "LoopReport"]

Mode = Literal["realtime", "stepped", "free"]


@dataclass(frozen=True)
class LoopReport:
    """What the loop reports when it ends.

    Periods are tick-to-tick in real time (tick durations otherwise); lateness is how late
    each wake-up from the sleep came, cyclictest's measure.
    """

    ticks: int
    dropped: int  #: telemetry samples dropped (real time, ring full)
    period_median_s: float
    period_p99_s: float
    period_max_s: float
    overruns: int  #: periods over 1.5 times the nominal one
    lateness_median_s: float
    lateness_p99_s: float
    lateness_max_s: float
    realtime_priority: bool
    realtime_reason: str
    memory_locked: bool
    refused: str  #: the last command refused, if any

    @classmethod
    def from_core(cls, r: Mapping[str, Any]) -> LoopReport:
        p, lat = r["periods"], r["lateness"]
        return cls(
            ticks=int(r["ticks"]),
            dropped=int(r["dropped"]),
            period_median_s=p["median_s"],
            period_p99_s=p["p99_s"],
            period_max_s=p["max_s"],
            overruns=int(p["overruns"]),
            lateness_median_s=lat["median_s"],
            lateness_p99_s=lat["p99_s"],
            lateness_max_s=lat["max_s"],
            realtime_priority=bool(r["realtime_priority"]),
            realtime_reason=str(r["realtime_reason"]),
            memory_locked=bool(r["memory_locked"]),
            refused=str(r["refused"]),
        )


def _side_index(side: str) -> int:
    if side not in SIDES:
        raise InputError(f"side {side!r}: expected 'left' or 'right'")
    return SIDES.index(side)


def _pair(value: float | Sequence[float] | Mapping[str, float], name: str) -> list[float]:
    if isinstance(value, Mapping):
        return [float(value[s]) for s in SIDES]
    if isinstance(value, Sequence):
        if len(value) != 2:
            raise InputError(f"{name}: expected one value or one per side, got {len(value)}")
        return [float(v) for v in value]
    return [float(value), float(value)]


class ControlLoop:
    """The loop thread of the core on a bench's workspaces (module docstring).

    Parameters
    ----------
    workspaces : mapping side -> Workspace
        Each handle's field boundary.
    k, eta : float or one per side
        Initial difficulty level [(m/s)/N] and field eta [1/m^2] (default: the field's
        ``eta0_per_m2``).
    device : SimDevice or UdpDevice
        The robot (default: the simulated one with a healthy virtual subject).
    schedule : list of (left task, right task), optional
        The simulated subject's task of each round (:mod:`rehabarm.control.tasks`).
    start_m : (2, 3) array, optional
        Where the simulated handles start (default: each workspace's reference point).
    limits : BenchLimits, optional
        The supervisor's limits (default ``setup.limits``, the robot's own); each at most the
        robot's, or :class:`~rehabarm.errors.ConfigError`. The hard wall is each workspace
        grown by its ``wall_margin_mm``.
    field, coupling, loop : FieldSettings, CouplingSettings, LoopSettings
        The repulsive field (d0, gain, the ramp of k and eta), the mirror coupling's
        spring-damper, the tick rate and the admittance's mass (rehabarm.control.settings:
        their defaults).
    """

    def __init__(
        self,
        workspaces: Mapping[str, Workspace],
        setup: Setup,
        *,
        k: float | Sequence[float] | Mapping[str, float],
        eta: float | Sequence[float] | Mapping[str, float] | None = None,
        device: Device | None = None,
        mode: Mode = "realtime",
        schedule: Sequence[tuple[Task, Task]] = (),
        start_m: NDArray[np.float64] | None = None,
        field: FieldSettings | None = None,
        coupling: CouplingSettings | None = None,
        limits: BenchLimits | None = None,
        loop: LoopSettings | None = None,
        realtime_priority: bool = True,
        lock_memory: bool = False,
    ) -> None:
        device = SimDevice() if device is None else device
        field = FieldSettings() if field is None else field
        coupling = CouplingSettings() if coupling is None else coupling
        loop = LoopSettings() if loop is None else loop
        robot = setup.limits
        if limits is not None:  # at most the robot's own
            robot.tightened(limits.model_dump(), "ControlLoop", "limits.")
        chosen = robot if limits is None else limits
        bench = core_bench(workspaces, setup, chosen.wall_margin_mm, start_m)
        self.limits = chosen
        for side_k in _pair(k, "k"):
            self._check_k(side_k)
        self.device = device
        self.mode = mode
        self.rate_hz = float(loop.rate_hz)
        self._asked_priority = bool(realtime_priority)
        controller = core_controller(
            _pair(k, "k"),
            _pair(field.eta0_per_m2 if eta is None else eta, "eta"),
            chosen, field, coupling, loop,
        )  # fmt: skip
        run = {"mode": mode, "realtime_priority": realtime_priority, "lock_memory": lock_memory}
        self._loop = _core.ControlLoop(bench, controller, device, run, list(schedule))
        self.report_: LoopReport | None = None

    def command(self, name: str) -> str:
        """arm, start, pause, resume, stop, reset, estop or status; returns the state after it.

        A refusal raises :class:`~rehabarm.errors.CommandRefusedError` naming the check that
        fails. A reset leaves the robot holding (idle): motion needs an arm and a start.
        """
        return self._loop.command(name)

    def command_timed(self, name: str) -> tuple[str, float]:
        """As :meth:`command`, with the time it took effect on the loop's clock [s]."""
        state, time_s = self._loop.command_timed(name)
        return str(state), float(time_s)

    def set_levels(self, side: str, k: float, eta: float) -> str:
        """New k [(m/s)/N] and eta [1/m^2] for a side, ramped in over the ramp time; k at
        most the limits' ``max_k``."""
        index = _side_index(side)
        self._check_k(k)
        return self._loop.set_levels(index, float(k), float(eta))

    def _check_k(self, k: float) -> None:
        if not (0.0 <= k <= self.limits.max_k):  # also refuses NaN
            raise InputError(
                f"k = {k!r}: expected 0 <= k <= {self.limits.max_k:g} (m/s)/N, the robot's "
                "limits.max_k"
            )

    def set_coupling(self, leader: str | None) -> str:
        """Mirror-couple with `leader` ("left"/"right") leading, or uncouple (None); ramped."""
        return self._loop.set_coupling(None if leader is None else _side_index(leader))

    def begin_round(self, index: int) -> str:
        """Round `index` starts now (the simulated subject takes its scheduled tasks)."""
        return self._loop.begin_round(int(index))

    def heartbeat(self) -> None:
        """The session layer is alive (real time: at least every session timeout)."""
        self._loop.heartbeat()

    def advance(self, ticks: int) -> dict[str, NDArray[Any]]:
        """Stepped mode: run `ticks` ticks; their telemetry, one array per column."""
        if not (isinstance(ticks, int | np.integer) and ticks >= 0):
            raise InputError(f"ticks = {ticks!r}: expected an integer >= 0")
        return self._loop.advance(int(ticks))

    def drain(self) -> dict[str, NDArray[Any]]:
        """The telemetry that has arrived since the last call (real time, free)."""
        return self._loop.drain()

    def latest(self) -> dict[str, Any] | None:
        """The newest tick as one row of numbers (None before the first), read without
        draining the telemetry and at no cost to the loop: what a display shows. Beside the
        telemetry's columns, ``tick_monotonic_s`` is when the tick began on
        :func:`time.monotonic`'s clock and ``tick`` its number."""
        row = self._loop.latest()
        return None if row is None else dict(row)

    def faults(self) -> list[dict[str, Any]]:
        """The faults raised since the last call (time_s, cause, side and values)."""
        return list(self._loop.faults())

    @property
    def finished(self) -> bool:
        return bool(self._loop.finished)

    def close(self) -> LoopReport | None:
        """End the loop (the device is left holding); its report (also in ``report_``)."""
        raw = self._loop.close()
        if raw is not None:
            self.report_ = LoopReport.from_core(raw)
            refused = self._asked_priority and not self.report_.realtime_priority
            if self.mode == "realtime" and refused:
                warnings.warn(
                    "the loop ran without real-time priority "
                    f"({self.report_.realtime_reason}): its timing is the OS's best effort",
                    RuntimeWarning,
                    stacklevel=2,
                )
        return self.report_

    def __enter__(self) -> ControlLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
