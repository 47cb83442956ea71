"""Indicators of one 10 s round at 1 kHz, filter included: rehabarm beside plain scipy.

* **rehabarm**: :func:`rehabarm.assess.indicators.measure` with the default settings (input checks,
  the zero-phase Butterworth filter, Eq 12-14, and the extras: SPARC, speed peaks, normalised
  jerk, path length ratio).
* **plain scipy** (the peer): ``butter`` + ``sosfiltfilt`` on the positions, the speed by
  differences, and Eq 12-14, with no checks and no extras: the least a user would write.

Both see the same noisy minimum-jerk reach (10 s, 0.2 mm noise, seeded) and must give the same
three indicators (checked before timing). Median of 200 runs each. Run: ``make bench``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy import signal

import benchlib
from rehabarm.assess.desired import minimum_jerk
from rehabarm.assess.indicators import measure

REPEATS = 200


def round_10s() -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, 10.0 + 5e-4, 1e-3)
    s, _ = minimum_jerk(t, 0.5, 10.0)
    rng = np.random.default_rng(0)
    p = np.column_stack([s, 0.3 * s]) + rng.normal(0.0, 0.2e-3, (len(t), 2))
    return t, p


def plain_scipy(t: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    step = t[1] - t[0]
    sos = signal.butter(2, 8.0, fs=1.0 / step, output="sos")
    smooth = signal.sosfiltfilt(sos, p, axis=0)
    dd = np.linalg.norm(np.diff(smooth, axis=0), axis=1)
    peak = dd.max() / step
    duration = t[-1] - t[0]
    return peak, dd.sum() / (duration * peak), duration


def median_us(fn, *args) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter_ns()
        fn(*args)
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1e3


def main() -> None:
    t, p = round_10s()
    ours = measure(t, p)
    peer = plain_scipy(t, p)
    mine = (ours.peak_speed_m_s, ours.smoothness, ours.duration_s)
    if not np.allclose(mine, peer, rtol=1e-9):
        raise SystemExit(f"rehabarm {mine} and plain scipy {peer} disagree: not the same job")
    rehabarm_us = median_us(measure, t, p)
    scipy_us = median_us(plain_scipy, t, p)
    record = {
        **benchlib.environment(),
        "samples": len(t),
        "rehabarm_median_us": rehabarm_us,
        "plain_scipy_median_us": scipy_us,
        "ratio_rehabarm_over_scipy": rehabarm_us / scipy_us,
        "goal_under_2_ms": rehabarm_us < 2000.0,
    }
    benchlib.write_results("indicators", record)
    print(
        f"indicators of a 10 s round at 1 kHz ({record['date']}, OPENBLAS_CORETYPE "
        f"{record['openblas_coretype']}), median of {REPEATS}"
    )
    print(f"  rehabarm measure (checks, filter, Eq 12-14, extras)  {rehabarm_us:8.0f} us")
    print(
        f"  plain scipy (filter, Eq 12-14)                       {scipy_us:8.0f} us"
        f"   (rehabarm / scipy = {rehabarm_us / scipy_us:.2f})"
    )
    print(f"goal < 2 ms: {'met' if rehabarm_us < 2000 else 'MISSED'}")


if __name__ == "__main__":
    main()
