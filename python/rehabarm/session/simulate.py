"""Simulated sessions: the virtual subject on the simulated robot (``crates/rehabarm-sim``).

The loop, the controller, the safety supervisor and the virtual subject all run in Rust,
without the GIL, as fast as possible (``rehabarm._core.simulate``); this module builds their
inputs from a subject, a setup and its workspaces, and writes the samples in the CSV format
that ``rehabarm indicators`` and ``rehabarm calibrate`` read.

Rounds, with the paper's targets (left [-400, 200] and [-230, 50] mm, right mirrored):

* ``task="reach"``: target-to-target reaches, alternating direction, each of the desired
  duration, then a rest of ``rest_s`` for the hand to settle;
* ``task="trace"``: one tour of the workspace boundary per round, ``trace_inset_mm`` inside it
  (the subject's habit of staying clear of the edge), left anticlockwise as seen from above,
  right mirrored, at ``trace_speed_mm_s``: 0.2 s at rest, the tour, then ``rest_s``.

The rounds are planned as a session plans a phase of them (:mod:`rehabarm.session.plan`).

The hard wall of the supervisor is the workspace boundary grown by the bench's
``limits.wall_margin_mm`` (:func:`rehabarm.control.core_args.core_bench`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from rehabarm import _core
from rehabarm.control.core_args import core_bench, core_controller, task_starts
from rehabarm.control.devices import SimDevice, VirtualSubject
from rehabarm.control.settings import FieldSettings, LoopSettings
from rehabarm.errors import InputError
from rehabarm.model.bench import Setup
from rehabarm.model.subject import SIDES, Subject
from rehabarm.model.workspace import Workspace, build_workspaces
from rehabarm.session.plan import PlannedRound, plan_rounds
from rehabarm.session.protocol import Phase, Protocol

__all__ = ["CSV_COLUMNS", "SimResult", "simulate", "simulate_planned"]

#: The columns of ``rehabarm simulate``'s CSV, in order.
CSV_COLUMNS = (
    "round",
    "side",
    "t_s",
    "x_mm",
    "y_mm",
    "fx_human_n",
    "fy_human_n",
    "fx_rep_n",
    "fy_rep_n",
)


@dataclass(frozen=True)
class SimResult:
    """The samples of a simulated run (SI units; per handle axis 1 is left, right)."""

    round: NDArray[np.uint32]  #: (N,)
    t_s: NDArray[np.float64]  #: (N,) time since the round's start
    position_m: NDArray[np.float64]  #: (N, 2 handles, 2)
    force_human_n: NDArray[np.float64]  #: (N, 2, 2)
    force_rep_n: NDArray[np.float64]  #: (N, 2, 2)
    inside: NDArray[np.bool_]  #: (N, 2)
    simulated_s: float
    sim_wall_s: float

    @property
    def rounds(self) -> int:
        return int(self.round.max()) + 1 if len(self.round) else 0

    def write_csv(self, path: str | Path) -> None:
        """Write the samples as ``round,side,t_s,x_mm,y_mm,fx_human_n,...`` rows, both sides
        (all left rows, then all right rows).

        Values are rounded as ``numpy.round`` rounds them, to well below what a sensor
        resolves (1 us, 0.1 um, 10 uN: shorter text), and written in fixed point by the core
        (``rehabarm._core.write_samples_csv``): each reads back to its rounded value exactly.
        A 40-round session's 240,000 rows take a few tens of milliseconds.
        """
        _core.write_samples_csv(
            os.fspath(path),
            ",".join(CSV_COLUMNS),
            SIDES,
            np.asarray(self.round, dtype=np.int64),
            np.asarray(self.t_s, dtype=np.float64),
            np.asarray(self.position_m, dtype=np.float64),
            np.asarray(self.force_human_n, dtype=np.float64),
            np.asarray(self.force_rep_n, dtype=np.float64),
        )


def simulate_planned(
    planned: Sequence[PlannedRound],
    workspaces: Mapping[str, Workspace],
    setup: Setup,
    protocol: Protocol,
    k: Sequence[float],
    eta: Sequence[float],
    device: SimDevice,
) -> dict[str, Any]:
    """Play `planned` rounds on the simulated robot at fixed k and eta (left, right), the
    handles starting at the first round's tasks, in `protocol`'s field and coupling: the core's
    columns (``_core.simulate``)."""
    bench = core_bench(
        workspaces, setup, setup.limits.wall_margin_mm,
        task_starts(planned[0].tasks, setup.plane_z_m),
    )  # fmt: skip
    controller = core_controller(
        k, eta, setup.limits, protocol.field, protocol.coupling, LoopSettings()
    )
    rounds = [(*r.tasks, r.duration_s) for r in planned]
    out: dict[str, Any] = _core.simulate(bench, controller, device.subject, device.lag_s, rounds)
    return out


def simulate(
    subject: Subject,
    setup: Setup,
    *,
    task: Literal["reach", "trace"] = "reach",
    rounds: int = 10,
    k: float = 0.08,
    eta: float = 530.0,
    seed: int = 0,
    duration_s: float = 2.5,
    rest_s: float = 0.5,
    trace_inset_mm: float | None = None,
    trace_speed_mm_s: float | None = None,
    fm_ue: float | Mapping[str, float] = 66.0,
    workspaces: Mapping[str, Workspace] | None = None,
    samples: int = 200_000,
) -> SimResult:
    """Simulate `rounds` rounds of `task` at fixed k and eta (module docstring).

    The rounds are one phase of a protocol, checked and planned as a session's are
    (:class:`~rehabarm.session.protocol.Phase`, :func:`~rehabarm.session.plan.plan_rounds`):
    the same bounds, the same tasks, the same lengths.

    Parameters
    ----------
    fm_ue : float or {"left": ..., "right": ...}
        Fugl-Meyer upper-extremity score of the virtual subject (66: healthy); a number is
        both sides'.
    setup : Setup
        The bench, the simulated robot's limits (``setup.limits``) among it: k at most its
        ``max_k``, the hard wall its ``wall_margin_mm`` beyond each workspace.
    workspaces : mapping side -> Workspace, optional
        Built from `subject` and `setup` (with `samples`) when not given.

    Raises
    ------
    ConfigError
        A value out of its phase's range (naming it, and the range), or a k over the bench's
        ``max_k``.
    """
    phase: dict[str, Any] = {"name": "simulate", "rounds": rounds, "task": task, "k": k,
                             "rest_s": rest_s}  # fmt: skip
    if task == "reach":
        phase.update(duration_s=duration_s, time_allowed=1.0)  # a round: the reach, the rest
    elif task == "trace":
        # None: the phase's own default
        phase.update(trace_inset_mm=trace_inset_mm, trace_speed_mm_s=trace_speed_mm_s)
    else:
        raise InputError(f"task = {task!r}: expected 'reach' or 'trace'")
    protocol = Protocol(name="simulate", phases=[Phase.from_mapping(phase, "simulate")])
    protocol.limits_on(setup.limits)  # k at most the bench's max_k
    FieldSettings.from_mapping({"eta0_per_m2": eta}, "simulate eta")
    scores: Mapping[str, float] = (
        fm_ue if isinstance(fm_ue, Mapping) else dict.fromkeys(SIDES, fm_ue)
    )
    virtual = VirtualSubject(scores, seed=seed)
    spaces = (
        dict(workspaces)
        if workspaces is not None
        else build_workspaces(subject, setup, samples=samples, seed=seed)
    )
    out = simulate_planned(plan_rounds(protocol, spaces), spaces, setup, protocol, (k, k),
                           (eta, eta), SimDevice(virtual))  # fmt: skip
    return SimResult(
        round=np.asarray(out["round"]),
        t_s=np.asarray(out["t_s"]),
        position_m=np.asarray(out["position_m"]),
        force_human_n=np.asarray(out["force_human_n"]),
        force_rep_n=np.asarray(out["force_rep_n"]),
        inside=np.asarray(out["inside"]),
        simulated_s=float(out["simulated_s"]),
        sim_wall_s=float(out["sim_wall_s"]),
    )
