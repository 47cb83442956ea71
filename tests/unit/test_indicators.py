"""Indicators against the minimum-jerk closed form, a direct Eq 12-14 loop, and bad input."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest
from scipy import integrate

from rehabarm.assess.desired import (
    PAPER_DURATIONS_S,
    desired_indicators,
    fitts_duration_s,
    minimum_jerk,
)
from rehabarm.assess.indicators import IndicatorSettings, Targets, measure, sparc
from rehabarm.errors import ConfigError, InputError

START = np.array([-0.400, 0.200])
END = np.array([-0.230, 0.050])
L = float(np.linalg.norm(END - START))  # 226.72 mm
NONE = IndicatorSettings(filter="none")


def reach(duration: float, rate_hz: float = 1000.0, t: np.ndarray | None = None) -> tuple:
    if t is None:
        t = np.arange(0.0, duration + 0.5 / rate_hz, 1.0 / rate_hz)
    s, _ = minimum_jerk(t, L, duration)
    return t, START + np.outer(s / L, END - START)


def eq_12_14(t: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """A direct, loop-by-loop reading of Eq 12-14 (the oracle)."""
    peak, path, total = 0.0, 0.0, 0.0
    for i in range(1, len(t)):
        dd = float(np.sqrt(np.sum((p[i] - p[i - 1]) ** 2)))
        dt = float(t[i] - t[i - 1])
        peak = max(peak, dd / dt)
        path += dd
        total += dt
    return peak, path / (total * peak), total


# --- desired (Eq 15-19, Table 1) ------------------------------------------------------------


def test_table_1_of_the_paper() -> None:
    length_mm = L * 1e3
    assert length_mm == pytest.approx(226.72, abs=0.005)
    peaks = [desired_indicators(L, duration_s=d).peak_speed_m_s * 1e3 for d in PAPER_DURATIONS_S]
    assert peaks == pytest.approx([94.46, 121.45, 170.04, 283.39], abs=0.01)
    for d in PAPER_DURATIONS_S:
        desired = desired_indicators(L, duration_s=d)
        assert desired.smoothness == pytest.approx(8 / 15)
        assert round(desired.smoothness, 2) == 0.53
        assert desired.duration_s == d


@pytest.mark.parametrize("duration", [0.7, 1.5, 4.5])
def test_closed_forms_equal_the_numerical_integral(duration: float) -> None:
    t = np.linspace(0, duration, 200_001)
    position, speed = minimum_jerk(t, L, duration)
    assert speed.max() == pytest.approx(1.875 * L / duration, rel=1e-9)  # Eq 18
    area = integrate.trapezoid(speed, t)
    assert area == pytest.approx(L, rel=1e-9)
    assert area / (duration * speed.max()) == pytest.approx(8 / 15, rel=1e-9)  # Eq 19
    np.testing.assert_allclose(np.gradient(position, t), speed, atol=1e-6)  # Eq 16 -> 17


def test_fitts_law() -> None:
    assert fitts_duration_s(0.2, 0.02, 1.0, 1.0) == pytest.approx(1 + np.log2(11))
    by_radius = desired_indicators(L, radius_m=0.02, fitts_a_s=1.0, fitts_b_s=1.0)
    assert by_radius.duration_s == pytest.approx(1 + np.log2(L / 0.02 + 1))
    assert by_radius.peak_speed_m_s == pytest.approx(1.875 * L / by_radius.duration_s)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"duration_s": 1.0, "radius_m": 0.01}, "either duration_s or radius_m"),
        ({}, "either duration_s or radius_m"),
        ({"duration_s": 0.0}, "duration_s = 0"),
        ({"radius_m": -0.01}, "radius_m = -0.01"),
        ({"radius_m": 0.01, "fitts_a_s": -20.0}, "duration of"),
    ],
)
def test_bad_desired_input(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        desired_indicators(L, **kwargs)


# --- measured (Eq 12-14) --------------------------------------------------------------------


@pytest.mark.parametrize("duration", PAPER_DURATIONS_S)
def test_minimum_jerk_at_1khz_default_filter_within_half_a_percent(duration: float) -> None:
    t, p = reach(duration)
    m = measure(t, p)
    desired = desired_indicators(L, duration_s=duration)
    assert m.peak_speed_m_s == pytest.approx(desired.peak_speed_m_s, rel=0.005)
    assert m.smoothness == pytest.approx(desired.smoothness, rel=0.005)
    assert m.duration_s == pytest.approx(duration, rel=0.005)
    assert m.speed_peaks == 1
    assert m.path_length_ratio == pytest.approx(1.0, abs=1e-3)
    # a minimum-jerk reach starts and stops with a step of jerk, which the low-pass rounds
    # off: the filtered normalised jerk is a few per cent under sqrt(360) for fast reaches
    assert m.normalized_jerk == pytest.approx(np.sqrt(360), rel=0.05)
    assert measure(t, p, NONE).normalized_jerk == pytest.approx(np.sqrt(360), rel=0.005)
    assert -1.8 < m.sparc < -1.4


@pytest.mark.parametrize("duration", [1.5, 4.5])
def test_filter_none_is_eq_12_14_exactly(duration: float) -> None:
    t, p = reach(duration)
    m = measure(t, p, NONE)
    peak, smooth, total = eq_12_14(t, p)
    assert m.peak_speed_m_s == pytest.approx(peak, abs=1e-9)
    assert m.smoothness == pytest.approx(smooth, abs=1e-9)
    assert m.duration_s == pytest.approx(total, abs=1e-9)


def test_noise_needs_the_filter() -> None:
    """0.2 mm of noise: the default stays within 3 %; raw differences are far off."""
    rng = np.random.default_rng(2024)
    for duration in PAPER_DURATIONS_S:
        t, p = reach(duration)
        noisy = p + rng.normal(0.0, 0.2e-3, p.shape)
        desired = desired_indicators(L, duration_s=duration)
        m = measure(t, noisy)
        assert m.peak_speed_m_s == pytest.approx(desired.peak_speed_m_s, rel=0.03)
        assert m.smoothness == pytest.approx(desired.smoothness, rel=0.03)
        assert m.duration_s == pytest.approx(duration, rel=0.03)
        raw = measure(t, noisy, NONE)
        # 0.2 mm per sample at 1 kHz is hundreds of mm/s of speed noise
        assert raw.peak_speed_m_s > 2 * desired.peak_speed_m_s
        assert raw.smoothness < 0.75 * desired.smoothness


def test_irregular_steps_dropped_sample_and_100_hz() -> None:
    duration = 2.5
    desired = desired_indicators(L, duration_s=duration)
    rng = np.random.default_rng(7)
    jitter = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 4000))
    t_irregular = jitter[jitter <= duration]
    t_irregular = np.concatenate([[0.0], t_irregular, [duration]])
    t_dropped = np.delete(np.arange(0, duration + 1e-9, 1e-3), [700, 1250, 1251])
    t_100 = np.arange(0, duration + 1e-9, 0.01)
    for t in (t_irregular, t_dropped, t_100):
        t, p = reach(duration, t=t)
        m = measure(t, p)
        assert m.peak_speed_m_s == pytest.approx(desired.peak_speed_m_s, rel=0.005)
        assert m.smoothness == pytest.approx(desired.smoothness, rel=0.005)
        assert m.duration_s == pytest.approx(duration, rel=1e-9)
        exact = measure(t, p, NONE)
        assert exact.duration_s == pytest.approx(duration, abs=1e-12)


def test_three_dimensional_positions() -> None:
    t, p = reach(2.5)
    p3 = np.column_stack([p, np.linspace(0, 0.05, len(t))])
    m = measure(t, p3, NONE)
    peak, smooth, total = eq_12_14(t, p3)
    assert (m.peak_speed_m_s, m.smoothness, m.duration_s) == pytest.approx(
        (peak, smooth, total), abs=1e-9
    )


def test_segmentation_by_targets_and_by_speed() -> None:
    duration = 1.5
    t, p = reach(duration)
    # rest before and after the movement
    pad = 500
    t_full = np.arange(-pad, len(t) + pad) * 1e-3
    p_full = np.vstack([np.repeat(p[:1], pad, 0), p, np.repeat(p[-1:], pad, 0)])
    whole = measure(t_full, p_full)
    assert whole.duration_s == pytest.approx(duration + 1.0, rel=1e-3)  # the whole window
    by_speed = measure(t_full, p_full, IndicatorSettings(segmentation="speed"))
    assert by_speed.duration_s < duration
    assert by_speed.duration_s > 0.6 * duration
    assert by_speed.peak_speed_m_s == pytest.approx(1.875 * L / duration, rel=0.005)
    targets = Targets(start_m=tuple(START), end_m=tuple(END), radius_m=0.005)
    by_targets = measure(t_full, p_full, IndicatorSettings(segmentation="targets"), targets=targets)
    assert 0.6 * duration < by_targets.duration_s < duration
    assert by_targets.start_s > 0.0
    assert by_targets.end_s < duration


def test_sparc_orders_smooth_before_jerky() -> None:
    t = np.arange(0, 2.0, 1e-3)
    _, one = minimum_jerk(t, 0.2, 2.0)
    _, a = minimum_jerk(t, 0.1, 1.0)
    _, b = minimum_jerk(t - 1.0, 0.1, 1.0)
    two = a + b  # two submovements
    assert sparc(two, 1000.0) < sparc(one, 1000.0) < 0
    assert sparc(3.0 * one, 1000.0) == pytest.approx(sparc(one, 1000.0))  # amplitude-free


def test_two_submovements_have_two_speed_peaks() -> None:
    t = np.arange(0, 2.0 + 1e-9, 1e-3)
    s1, _ = minimum_jerk(t, 0.1, 1.0)
    s2, _ = minimum_jerk(t - 1.0, 0.1, 1.0)
    s = s1 + s2
    m = measure(t, np.column_stack([s, 0 * s]))
    assert m.speed_peaks == 2


@pytest.mark.parametrize(
    ("t", "p", "message"),
    [
        ([0.0, 0.001], [[0, 0], [1, 1]], "2 samples: expected at least 3"),
        ([0.0, 0.002, 0.001, 0.003], [[0, 0]] * 4, "sample 2: t_s = 0.001 comes before"),
        ([0.0, 0.001, 0.001, 0.003], [[0, 0]] * 4, "sample 2: t_s = 0.001 repeats"),
        ([0.0, 0.001, 0.002], [[0, 0], [np.nan, 0], [0, 0]], "sample 1: time or position"),
        ([0.0, 0.001, 0.002], [[0, 0, 0, 0]] * 3, "shape"),
    ],
)
def test_bad_rounds_name_the_sample(t: list, p: list, message: str) -> None:
    with pytest.raises(InputError, match=message):
        measure(np.array(t), np.array(p, dtype=float), NONE)


@pytest.mark.parametrize("settings", [NONE, IndicatorSettings()])
@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t, p: (t, p * 1e300), "sample 0: column 'x_mm' = -4e+302: expected |x_mm| <= 2000"),
        (lambda t, p: (t * 1e300, p), "sample 1: column 't_s' = 1e+297: expected |t_s| <= 1e+10"),
        (lambda t, p: (t * 1e-300, p), r"sample 1: t_s = 1e-303 is 1e-303 s after"),
        (lambda t, p: (t + (t > 0.7) * 3600.0, p), r"sample 700: t_s = 3600.7 is 3600 s after"),
    ],
)
def test_values_no_recording_holds_are_refused_before_any_arithmetic(
    change: Any, message: str, settings: IndicatorSettings
) -> None:
    """Near 1e300 the arithmetic of Eq 12-14 overflows (a RuntimeWarning, an error here)."""
    t, p = change(*reach(1.5))
    with pytest.raises(InputError, match=re.escape(message) if "|" in message else message):
        measure(t, p, settings)


@pytest.mark.parametrize(("step_s", "t0_s"), [(1e-6, 0.0), (1e-3, 1e10 - 10.0)])
def test_the_extremes_allowed_give_finite_indicators(step_s: float, t0_s: float) -> None:
    """A reach across the whole allowed range, at the shortest step or at the latest time:
    finite indicators, no warning."""
    t = np.arange(3001) * step_s
    s, _ = minimum_jerk(t, 4.0, float(t[-1]))
    p = np.column_stack([s - 2.0, s - 2.0])
    for settings in (NONE, IndicatorSettings(cutoff_hz=100.0)):
        m = measure(t + t0_s, p, settings)
        values = [v for v in m.to_dict().values() if v is not None]
        assert np.isfinite(values).all()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"start_m": (1e300, 0.0)}, "target start_m = (1e+300, 0.0): expected 2 or 3 coordinates"),
        ({"end_m": (0.0,)}, "target end_m = (0.0,): expected 2 or 3"),
        ({"radius_m": 0.0}, "target radius_m = 0.0: expected 0 < radius_m <= 1 m"),
        ({"radius_m": float("nan")}, "target radius_m = nan"),
    ],
)
def test_bad_targets(kwargs: dict, message: str) -> None:
    given = {"start_m": (-0.4, 0.2), "end_m": (-0.23, 0.05), "radius_m": 0.01} | kwargs
    with pytest.raises(InputError, match=re.escape(message)):
        Targets(**given)


def test_a_movement_that_never_starts() -> None:
    t = np.arange(0, 1.0, 1e-3)
    p = np.zeros((len(t), 2)) + np.array([-0.4, 0.2])
    with pytest.raises(InputError, match="never starts"):
        measure(t, p)
    targets = Targets(start_m=(-0.4, 0.2), end_m=(-0.23, 0.05), radius_m=0.01)
    with pytest.raises(InputError, match="never leaves the start target"):
        measure(t, p, IndicatorSettings(segmentation="targets"), targets=targets)


def test_filter_limits_are_explained() -> None:
    t, p = reach(1.5, rate_hz=10.0)
    with pytest.raises(InputError, match="not below the Nyquist frequency 5 Hz"):
        measure(t, p)
    short_t = np.arange(0, 0.008, 1e-3)
    with pytest.raises(InputError, match="too few for the filter"):
        measure(short_t, np.column_stack([short_t, short_t]))


def test_settings_are_validated() -> None:
    with pytest.raises(ConfigError, match="cutoff_hz"):
        IndicatorSettings(cutoff_hz=0.0)
    with pytest.raises(ConfigError, match="filter"):
        IndicatorSettings.from_mapping({"filter": "kalman"})


@pytest.mark.parametrize(("order", "cutoff"), [(1, 5.0), (2, 8.0), (4, 12.0)])
def test_the_filter_is_scipys_sosfiltfilt(order: int, cutoff: float) -> None:
    from scipy import signal

    from rehabarm.assess.indicators import _butter, _sosfiltfilt

    sos, zi, pad = _butter(order, cutoff, 1000.0)
    x = np.random.default_rng(order).normal(size=(3, 2001)).cumsum(axis=1)
    expected = signal.sosfiltfilt(sos, x, axis=-1)
    np.testing.assert_allclose(_sosfiltfilt(sos, zi, x, pad), expected, rtol=0, atol=1e-12)
