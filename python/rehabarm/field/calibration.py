"""Replaying boundary-tracing rounds through the eta learner (``rehabarm calibrate``).

Each side's recorded rounds are taken in round order; for each, the handle's signed distances to
its workspace boundary (positive inside) are measured by that side's
:class:`~rehabarm.field.repulsive.RepulsiveField` and given to its
:class:`~rehabarm.field.learning.EtaLearner` (Eq 8-11 of Miao et al. 2024).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

from rehabarm.assess.recordings import Recording
from rehabarm.errors import InputError
from rehabarm.field.learning import EtaDecision, EtaLearner
from rehabarm.field.repulsive import RepulsiveField
from rehabarm.model.workspace import Workspace

__all__ = ["calibrate", "calibration_document"]


def calibrate(
    recording: Recording,
    workspaces: Mapping[str, Workspace],
    d0_m: float = 0.1,
    **learner: Any,
) -> dict[str, EtaLearner]:
    """One :class:`EtaLearner` per side in `recording`, fed its rounds in order.

    Parameters
    ----------
    recording : Recording with ``round`` and ``side`` columns
    workspaces : the workspaces by side (``rehabarm workspace --json``)
    d0_m : range of the field [m]
    **learner : settings of :class:`EtaLearner` (``eta0``, ``d_eta``, ``rate``, ``epsilon_m``,
        ``rule``)
    """
    if recording.round is None or recording.side is None:
        raise InputError(f"{recording.source}: a trace needs the columns 'round' and 'side'")
    learners: dict[str, EtaLearner] = {}
    fields: dict[str, RepulsiveField] = {}
    for side, number, rows in recording.groups():
        assert side is not None
        if side not in workspaces:
            raise InputError(f"{recording.source}: {side} rounds, but no {side} workspace")
        if side not in learners:
            learners[side] = EtaLearner(**learner)
            fields[side] = RepulsiveField.from_workspace(
                workspaces[side], learners[side].eta0, d0_m=d0_m
            )
        distances = fields[side].signed_distance(recording.p_m[rows, :2])
        try:
            learners[side].update(distances)
        except InputError as exc:
            raise InputError(f"{recording.source}: {side} round {number}: {exc}") from None
    return learners


def _round(decision: EtaDecision, number: int) -> dict[str, Any]:
    d = asdict(decision)
    return {
        "round": number,
        "eta": d["eta"],
        "deviation_mm": d["deviation_m"] * 1e3,
        "converged": d["converged"],
        "target_distance_mm": d["target_distance_m"] * 1e3,
        "eta_next": d["eta_next"],
    }


def calibration_document(
    learners: Mapping[str, EtaLearner], recording: Recording
) -> dict[str, Any]:
    """``{"left": {"rounds": [...], "eta_final": ...}, ...}`` as ``calibrate --json`` prints."""
    round_numbers: dict[str, list[int]] = {}
    for side, number, _ in recording.groups():
        round_numbers.setdefault(str(side), []).append(int(number or 0))
    return {
        side: {
            "rounds": [
                _round(d, n) for d, n in zip(learner.history_, round_numbers[side], strict=True)
            ],
            "eta_final": learner.eta_,
            "converged": learner.converged_,
        }
        for side, learner in learners.items()
    }
