"""The errors of Eq 20-21 that the difficulty control learns from: each indicator's desired
value less its measured one, the desired values measured as a round is (the reference of a
perfect minimum-jerk reach), and the rule that reads a reach broken into pieces as one that
took all the time allowed.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

from rehabarm.assess.desired import DesiredIndicators, minimum_jerk
from rehabarm.assess.indicators import INDICATOR_KEYS, Indicators, IndicatorSettings, measure

__all__ = ["ONE_MOVEMENT_FRACTION", "errors_of", "one_movement", "reach_errors", "reference"]

#: The least part of the distance between the targets a measured reach covers to count as one
#: movement (:func:`one_movement`).
ONE_MOVEMENT_FRACTION = 0.8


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
    desired: DesiredIndicators,
    measured: Indicators,
    distance_m: float | None = None,
    allowed_s: float | None = None,
) -> list[float]:
    """The errors of Eq 20, ``x = desired - measured``: peak speed [m/s], smoothness,
    duration [s] (:func:`errors_of`)."""
    values = {key: getattr(measured, key) for key in INDICATOR_KEYS}
    return errors_of(desired, values, measured.path_length_m, distance_m, allowed_s)


def errors_of(
    desired: DesiredIndicators,
    measured: Mapping[str, float],
    path_length_m: float,
    distance_m: float | None = None,
    allowed_s: float | None = None,
) -> list[float]:
    """The errors of Eq 20 from measured values (SI, by :data:`INDICATOR_KEYS`) and the length
    of the measured window [m].

    With the time the round allowed its movement (`allowed_s`) and the distance between its
    targets, a reach broken into pieces (see :func:`one_movement`) is read as one that took all
    that time: its duration error is ``desired - allowed_s``, not the error of the piece that
    was measured, which would tell a learner the reach was too fast when it was too slow. Its
    peak speed and smoothness are the piece's."""
    errors = [float(getattr(desired, key) - measured[key]) for key in INDICATOR_KEYS]
    if allowed_s is not None and not one_movement(path_length_m, distance_m):
        errors[INDICATOR_KEYS.index("duration_s")] = float(desired.duration_s - allowed_s)
    return errors
