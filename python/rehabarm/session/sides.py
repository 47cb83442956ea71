"""What one side of a finished round teaches: its indicators measured (Eq 12-14) against the
phase's desired ones (Eq 15-19), its learner updated (eta on a boundary trace, Eq 8-11; the
next k on a reach, Eq 20-26) and its record (:class:`~rehabarm.session.records.SideRound`),
with the session events the side gives rise to (a hand that did not move, a reach broken into
pieces)."""

from __future__ import annotations

from typing import Any

import numpy as np

from rehabarm.adapt.difficulty import DifficultyController
from rehabarm.assess.desired import DesiredIndicators
from rehabarm.assess.errors import one_movement, reach_errors
from rehabarm.assess.indicators import INDICATOR_KEYS, IndicatorSettings
from rehabarm.field.learning import EtaLearner
from rehabarm.field.repulsive import RepulsiveField
from rehabarm.model.workspace import Workspace
from rehabarm.session.plan import PlannedRound
from rehabarm.session.records import SideRound
from rehabarm.session.rounds import SideTrack, reach_of

__all__ = ["SideEvents", "learn_from_side"]

#: (cause, values) of each session event a side gave rise to
SideEvents = list[tuple[str, dict[str, Any]]]


def learn_from_side(
    tr: SideTrack,
    planned: PlannedRound,
    side: str,
    k: float,
    eta: float,
    *,
    want: DesiredIndicators | None,
    settings: IndicatorSettings,
    learner: EtaLearner,
    controller: DifficultyController | None,
    workspace: Workspace,
) -> tuple[SideRound, SideEvents]:
    """Side `side` of `planned`, run at `k` and `eta`, measured (`want`: its reach's desired
    indicators, as measured) and learnt from: `learner` on a trace phase of the eta learner,
    `controller` (its level's and side's) on a reach of a difficulty level. Its record and
    events."""
    phase = planned.phase
    events: SideEvents = []
    desired = measured = decision = None
    deviation = None
    lo, hi = planned.movement_s
    if phase.is_reach:
        assert want is not None
        desired = {key: float(getattr(want, key)) for key in INDICATOR_KEYS}
        m = reach_of(tr, settings)
        if isinstance(m, str):  # the hand did not move: nothing to learn from
            events.append(("NoMovement", {"side": side, "why": m}))
            return SideRound(
                k=k,
                eta_per_m2=eta,
                desired=desired,
                mean_force_human_n=float(tr.force_human_n.mean()),
                mean_force_rep_n=float(tr.force_rep_n.mean()),
                max_force_rep_n=float(tr.force_rep_n.max()),
                left_workspace_s=tr.outside_s,
            ), events
        measured = m.to_dict()
        measured.update(
            peak_speed_m_s=m.peak_speed_m_s, smoothness=m.smoothness, duration_s=m.duration_s
        )
        lo, hi = m.start_s, m.end_s
        if phase.learner == "difficulty" and controller is not None:
            assert phase.distance_m is not None
            errors = reach_errors(want, m, phase.distance_m, planned.allowed_s)
            if not one_movement(m.path_length_m, phase.distance_m):
                events.append(("BrokenReach", {
                    "side": side, "measured_fraction": m.path_length_m / phase.distance_m,
                    "duration_error_s": errors[2]}))  # fmt: skip
            decision = controller.update(
                float(np.clip(k, *controller.settings.k_range)), errors
            ).to_dict()
    if phase.learner == "eta":
        field = RepulsiveField.from_workspace(workspace, eta=eta)
        chosen = learner.update(field.signed_distance(tr.window(lo, hi)))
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
        mean_force_human_n=tr.mean_human_force_n(lo, hi),
        mean_force_rep_n=float(tr.force_rep_n.mean()),
        max_force_rep_n=float(tr.force_rep_n.max()),
        deviation_m=deviation,
        left_workspace_s=tr.outside_s,
        decision=decision,
    ), events
