"""Assessing a round: the desired indicators (Eq 15-19), the measured ones (Eq 12-14), their
errors (Eq 20-21) and the recordings they are measured from."""

from rehabarm.assess.desired import DesiredIndicators, desired_indicators, fitts_duration_s
from rehabarm.assess.errors import errors_of, one_movement, reach_errors, reference
from rehabarm.assess.indicators import (
    INDICATOR_KEYS,
    Indicators,
    IndicatorSettings,
    measure,
    measure_recording,
)
from rehabarm.assess.recordings import read_recording

__all__ = [
    "INDICATOR_KEYS",
    "DesiredIndicators",
    "IndicatorSettings",
    "Indicators",
    "desired_indicators",
    "errors_of",
    "fitts_duration_s",
    "measure",
    "measure_recording",
    "one_movement",
    "reach_errors",
    "read_recording",
    "reference",
]
