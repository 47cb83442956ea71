"""The desired indicators as a round is measured (rehabarm.assess.errors.reference): closed forms
of the minimum-jerk reach cut at a fraction of its peak speed."""

from __future__ import annotations

import math

import pytest

from rehabarm.assess.desired import desired_indicators
from rehabarm.assess.errors import reference
from rehabarm.assess.indicators import IndicatorSettings

L_M = 0.22672  # the paper's reach


def cut(fraction: float) -> float:
    """tau at which a minimum-jerk speed, 16 tau^2 (1 - tau)^2 of its peak, equals `fraction`."""
    return 0.5 - 0.5 * math.sqrt(1.0 - 4.0 * math.sqrt(fraction / 16.0))


def progress(tau: float) -> float:
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


@pytest.mark.parametrize("fraction", [0.01, 0.05, 0.1])
@pytest.mark.parametrize("duration_s", [4.5, 1.5])
def test_speed_segmentation_of_an_ideal_reach(fraction: float, duration_s: float) -> None:
    desired = desired_indicators(L_M, duration_s=duration_s)
    settings = IndicatorSettings(segmentation="speed", onset_fraction=fraction)
    got = reference(desired, L_M, settings, 1000.0)
    tau = cut(fraction)
    span = 1.0 - 2.0 * tau  # of the duration, between the two crossings
    # within 5 ms: the 8 Hz filter widens the tails a little (3 ms at 1 % of a 1.5 s reach)
    assert got.duration_s == pytest.approx(span * duration_s, abs=5e-3)
    # mean speed over the window over the peak speed 1.875 L / D
    smoothness = (1.0 - 2.0 * progress(tau)) / (span * 1.875)
    assert got.smoothness == pytest.approx(smoothness, rel=5e-3)  # the same widening
    assert got.peak_speed_m_s == pytest.approx(desired.peak_speed_m_s, rel=1e-3)


def test_a_whole_window_is_eq_15_19_itself() -> None:
    desired = desired_indicators(L_M, duration_s=2.5)
    got = reference(desired, L_M, IndicatorSettings(), 1000.0)
    assert got.duration_s == pytest.approx(2.5)
    assert got.smoothness == pytest.approx(8 / 15, rel=1e-3)
    assert got.peak_speed_m_s == pytest.approx(desired.peak_speed_m_s, rel=1e-3)
