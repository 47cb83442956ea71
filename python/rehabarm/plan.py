"""The rounds of a protocol as planned: each side's task and the round's length.

A reach goes between the phase's targets, alternating direction from round to round, in the
phase's desired duration (Eq 15-19); a trace tours the workspace boundary ``trace_inset_mm``
inside it (left as the phase says, right mirrored). The session runner plays these rounds;
the simulated subject takes their tasks (:meth:`rehabarm.control.ControlLoop.begin_round`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rehabarm.desired import DesiredIndicators, minimum_jerk
from rehabarm.indicators import Indicators, IndicatorSettings, measure
from rehabarm.protocol import Phase, Protocol
from rehabarm.records import INDICATOR_KEYS
from rehabarm.sim import task_tuple, trace_path
from rehabarm.subject import SIDES
from rehabarm.workspace import Workspace

__all__ = [
    "ONE_MOVEMENT_FRACTION",
    "TRACE_START_S",
    "PlannedRound",
    "errors_of",
    "one_movement",
    "plan_rounds",
    "reach_errors",
    "start_point",
]

#: The least part of the distance between the targets a measured reach covers to count as one
#: movement (:func:`one_movement`).
ONE_MOVEMENT_FRACTION = 0.8

TRACE_START_S = 0.2  #: a trace starts this long after its round, the hand at rest first


@dataclass(frozen=True)
class PlannedRound:
    """One round as planned from the protocol: its phase, tasks per side and length."""

    index: int
    phase: Phase
    level: int | None
    tasks: tuple[tuple, tuple]  #: (left, right) as the core takes them
    duration_s: float
    movement_s: tuple[float, float]  #: when the movement is meant to happen, round time [s]

    @property
    def allowed_s(self) -> float:
        """The time the round gives its movement, before the rest [s]."""
        return self.duration_s - self.phase.rest_s


def plan_rounds(
    protocol: Protocol, workspaces: Mapping[str, Workspace], first_index: int = 0
) -> list[PlannedRound]:
    """Every round of the protocol with each side's task (reaches alternate direction; a
    trace tours the boundary ``trace_inset_mm`` inside it, left as the phase says, right
    mirrored)."""
    levels = {p.name: i for i, p in enumerate(protocol.difficulty_levels())}
    out: list[PlannedRound] = []
    for phase in protocol.phases:
        desired = protocol.desired(phase)
        paths = {}
        if not phase.is_reach:
            inset = (phase.trace_inset_mm or 0.0) * 1e-3
            paths = {s: trace_path(workspaces[s], inset, phase.clockwise(s)) for s in SIDES}
        for r in range(phase.rounds):
            tasks = []
            if phase.is_reach:
                assert desired is not None
                for side in SIDES:
                    a, b = phase.targets_m(side)
                    frm, to = (a, b) if r % 2 == 0 else (b, a)
                    tasks.append(task_tuple("reach", [frm, to], desired.duration_s, 0.0))
                movement = (0.0, desired.duration_s)
                assert phase.time_allowed is not None  # filled in for reaches
                allowed = phase.time_allowed * desired.duration_s
            else:
                speed = (phase.trace_speed_mm_s or 100.0) * 1e-3
                for side in SIDES:
                    tasks.append(task_tuple("trace", paths[side], speed, TRACE_START_S))
                length = max(_closed_length(paths[s]) for s in SIDES)
                movement = (TRACE_START_S, TRACE_START_S + length / speed)
                allowed = movement[1]
            out.append(
                PlannedRound(
                    index=first_index + len(out),
                    phase=phase,
                    level=levels.get(phase.name),
                    tasks=(tasks[0], tasks[1]),
                    duration_s=allowed + phase.rest_s,
                    movement_s=movement,
                )
            )
    return out


@functools.lru_cache(maxsize=256)
def _reference(
    distance_m: float, duration_s: float, settings_json: str, rate_hz: float
) -> DesiredIndicators:
    settings = IndicatorSettings.model_validate_json(settings_json)
    rest = 0.5 if settings.segmentation != "window" else 0.0
    t = np.arange(round((duration_s + 2 * rest) * rate_hz) + 1) / rate_hz
    s, _ = minimum_jerk(t - rest, distance_m, duration_s)
    m = measure(t, np.column_stack([s, np.zeros_like(s)]), settings)
    return DesiredIndicators(m.peak_speed_m_s, m.smoothness, m.duration_s)


def reference(
    desired: DesiredIndicators, distance_m: float, settings: IndicatorSettings, rate_hz: float
) -> DesiredIndicators:
    """The desired indicators (Eq 15-19) as a round is measured: the ideal minimum-jerk reach
    of `desired`, sampled at `rate_hz` (at rest half a second before and after, unless the
    whole window is the movement) and measured with `settings`.

    The errors of Eq 20 compare like with like: a reach measured from onset to offset at 5 %
    of its peak speed spans 0.881 of a minimum-jerk reach's duration (its smoothness 0.603,
    not 8/15), and the filter rounds its peak; a perfect reach has errors of zero.
    """
    return _reference(
        float(distance_m), float(desired.duration_s), settings.model_dump_json(), float(rate_hz)
    )


def one_movement(path_length_m: float, distance_m: float | None) -> bool:
    """Whether a measured reach is one movement between the targets: its measured window's path
    (``Indicators.path_length_m``) covers at least :data:`ONE_MOVEMENT_FRACTION` of their
    distance (always, without a distance).

    A weak arm on a handle too stiff for it moves in a stop-and-go crawl; the speed segmentation
    then measures the piece around the highest speed peak, whose duration reads as much shorter
    than desired (measured in silico: +3 s of duration error below k = 0.012 at the slowest
    level, against -2.5 s just above it)."""
    return distance_m is None or path_length_m >= ONE_MOVEMENT_FRACTION * distance_m


def reach_errors(
    desired: DesiredIndicators, measured: Indicators, planned: PlannedRound | None = None
) -> list[float]:
    """The errors of Eq 20, ``x = desired - measured``: peak speed [m/s], smoothness,
    duration [s] (:func:`errors_of`)."""
    values = {key: getattr(measured, key) for key in INDICATOR_KEYS}
    return errors_of(desired, values, measured.path_length_m, planned)


def errors_of(
    desired: DesiredIndicators,
    measured: Mapping[str, float],
    path_length_m: float,
    planned: PlannedRound | None = None,
) -> list[float]:
    """The errors of Eq 20 from measured values (SI, by :data:`INDICATOR_KEYS`) and the length
    of the measured window [m].

    With the `planned` round, a reach broken into pieces (see :func:`one_movement`) is read as
    one that took all the time the round allowed: its duration error is
    ``desired - allowed_s``, not the error of the piece that was measured, which would tell a
    learner the reach was too fast when it was too slow. Its peak speed and smoothness are the
    piece's."""
    errors = [float(getattr(desired, key) - measured[key]) for key in INDICATOR_KEYS]
    if planned is not None and not one_movement(path_length_m, planned.phase.distance_m):
        errors[INDICATOR_KEYS.index("duration_s")] = float(desired.duration_s - planned.allowed_s)
    return errors


def _closed_length(path: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(np.diff(np.vstack([path, path[:1]]), axis=0), axis=1).sum())


def start_point(task: tuple) -> list[float]:
    """Where a task begins (x, y) [m]; the origin for a rest."""
    return list(task[1][0]) if task[0] != "rest" else [0.0, 0.0]
