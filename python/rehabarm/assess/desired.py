"""Desired performance indicators: Fitts' law and the minimum-jerk profile (Eq 15-19).

For a reach of length ``L`` between two targets of radius ``R``:

* Fitts' law (Shannon form, Eq 15): ``D_d = a + b log2(L / R + 1)`` [s];
* the minimum-jerk movement (Flash & Hogan 1985; Eq 16-17): ``q(t) = L (10 tau^3 - 15 tau^4 +
  6 tau^5)`` and ``v(t) = (L / D_d) (30 tau^2 - 60 tau^3 + 30 tau^4)`` with ``tau = t / D_d``;
* its peak speed (Eq 18), at ``tau = 1/2``: ``P_d = 1.875 L / D_d``;
* its smoothness, mean over peak speed (Eq 19): ``S_d = (L / D_d) / P_d = 8/15 = 0.533``.

The paper's Table 1 (targets [-400, 200] and [-230, 50] mm, ``L = 226.72 mm``) is four
difficulty levels, desired durations 4.5, 3.5, 2.5 and 1.5 s (the table's duration column,
4.5 in every row, is a typo: only these reproduce its peak speeds, see the paper notes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehabarm.errors import InputError

__all__ = [
    "PAPER_DURATIONS_S",
    "PAPER_FITTS_A_S",
    "PAPER_FITTS_B_S",
    "DesiredIndicators",
    "desired_indicators",
    "fitts_duration_s",
    "minimum_jerk",
]

#: The paper's four difficulty levels (Table 1), as desired durations [s].
PAPER_DURATIONS_S = (4.5, 3.5, 2.5, 1.5)
#: Fitts' constants of the paper's second experiment (a = b = 1) [s].
PAPER_FITTS_A_S = 1.0
PAPER_FITTS_B_S = 1.0


@dataclass(frozen=True)
class DesiredIndicators:
    """Desired peak speed [m/s], smoothness [1] and duration [s] of one reach (Eq 15-19)."""

    peak_speed_m_s: float
    smoothness: float
    duration_s: float

    def to_dict(self) -> dict[str, float]:
        """``{"peak_speed_mm_s", "smoothness", "duration_s"}`` (millimetres at the edge)."""
        return {
            "peak_speed_mm_s": self.peak_speed_m_s * 1e3,
            "smoothness": self.smoothness,
            "duration_s": self.duration_s,
        }


def _positive(name: str, value: float) -> float:
    if not (np.isfinite(value) and value > 0):
        raise InputError(f"{name} = {value!r}: expected a finite value > 0")
    return float(value)


def fitts_duration_s(
    distance_m: float, radius_m: float, a_s: float = 1.0, b_s: float = 1.0
) -> float:
    """Desired duration of Fitts' law, ``a + b log2(L / R + 1)`` [s] (Eq 15).

    Examples
    --------
    >>> round(fitts_duration_s(0.22672, 0.02), 3)
    4.631
    """
    distance = _positive("distance_m", distance_m)
    radius = _positive("radius_m", radius_m)
    if not (np.isfinite(a_s) and np.isfinite(b_s) and b_s > 0):
        raise InputError(f"fitts a = {a_s!r}, b = {b_s!r}: expected finite values with b > 0")
    duration = a_s + b_s * np.log2(distance / radius + 1.0)
    if duration <= 0:
        raise InputError(f"Fitts' law gives a duration of {duration:.3g} s: expected > 0")
    return float(duration)


def minimum_jerk(
    t_s: ArrayLike, distance_m: float, duration_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position along the path [m] and speed [m/s] of the minimum-jerk reach (Eq 16-17).

    `t_s` is clipped to ``[0, duration_s]`` (at rest before and after).
    """
    duration = _positive("duration_s", duration_s)
    distance = _positive("distance_m", distance_m)
    tau = np.clip(np.asarray(t_s, dtype=float) / duration, 0.0, 1.0)
    position = distance * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    speed = distance / duration * (30 * tau**2 - 60 * tau**3 + 30 * tau**4)
    return position, speed


def desired_indicators(
    distance_m: float,
    *,
    duration_s: float | None = None,
    radius_m: float | None = None,
    fitts_a_s: float = PAPER_FITTS_A_S,
    fitts_b_s: float = PAPER_FITTS_B_S,
) -> DesiredIndicators:
    """Desired indicators of a reach of `distance_m`, at a difficulty level given either as a
    desired duration or as a target radius with Fitts' a and b (Eq 15-19).

    Examples
    --------
    >>> d = desired_indicators(0.22672, duration_s=1.5)
    >>> round(d.peak_speed_m_s * 1e3, 2), round(d.smoothness, 3)
    (283.4, 0.533)
    """
    if (duration_s is None) == (radius_m is None):
        raise InputError("give either duration_s or radius_m (with Fitts' a and b), not both")
    distance = _positive("distance_m", distance_m)
    if duration_s is None:
        assert radius_m is not None
        duration = fitts_duration_s(distance, radius_m, fitts_a_s, fitts_b_s)
    else:
        duration = _positive("duration_s", duration_s)
    peak = 1.875 * distance / duration  # Eq 18: v(tau = 1/2) = (L / D) * 30/16
    mean = distance / duration
    return DesiredIndicators(peak_speed_m_s=peak, smoothness=mean / peak, duration_s=duration)
