"""The compliant constraint: the repulsive field at the workspace boundary (Eq 5-7), its force
lines (Eq 9-10), the learning of its eta (Eq 8, 11) and the replay of recorded traces through
that learning."""

from rehabarm.field.calibration import calibrate, calibration_document
from rehabarm.field.learning import EtaDecision, EtaLearner, EtaSettings
from rehabarm.field.repulsive import (
    FieldQuery,
    ForceLine,
    RepulsiveField,
    force_line,
    interior_reference,
    max_curvature_distance_m,
)

__all__ = [
    "EtaDecision",
    "EtaLearner",
    "EtaSettings",
    "FieldQuery",
    "ForceLine",
    "RepulsiveField",
    "calibrate",
    "calibration_document",
    "force_line",
    "interior_reference",
    "max_curvature_distance_m",
]
