"""One between-round decision of the difficulty controller beside scipy's RBFInterpolator.

The decision: refit the networks on a history of 1,200 rounds (the paper's 1,200 groups of
indicators) and score the 121 candidate levels by TOPSIS
(:meth:`rehabarm.adapt.difficulty.DifficultyController.update`). The peer does the same job with the
radial-basis tool a user would otherwise pick, ``scipy.interpolate.RBFInterpolator`` (Gaussian
kernel of the same width, smoothing for noisy data), then the same TOPSIS scoring. Median of 30
decisions each. Run: ``make bench``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.interpolate import RBFInterpolator

import benchlib
from rehabarm.adapt.difficulty import DifficultyController
from rehabarm.adapt.topsis import topsis

REPEATS = 30
L = 0.22672


def history(rng: np.random.Generator, n: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """Levels and errors of a synthetic subject on a velocity admittance (1.5 s task)."""
    k = rng.uniform(0.0, 0.12, n)
    p = k * 8.0 / (1 + k * 16.0)
    p_d = 1.875 * L / 1.5
    errors = np.column_stack(
        [
            p_d - p,
            0.5 * np.log(np.maximum(p, 1e-4) / p_d) ** 2,
            1.5 - 1.875 * L / np.maximum(p, 1e-4),
        ]
    )
    return k, errors + rng.normal(0, 1, errors.shape) * [0.005, 0.01, 0.05]


def ours(k: np.ndarray, errors: np.ndarray) -> float:
    c = DifficultyController(1.875 * L / 1.5).pretrain(k, errors)
    t0 = time.perf_counter_ns()
    c.update(0.1, errors[0])
    return (time.perf_counter_ns() - t0) / 1e6


def peer(k: np.ndarray, errors: np.ndarray) -> float:
    grid = np.linspace(0.0, 0.12, 121)
    x_star = np.array([0.015, 0.15, 0.5])
    t0 = time.perf_counter_ns()
    sigma = 0.12 / np.sqrt(40)  # the Haykin width of 20 centres over the range
    fit = RBFInterpolator(
        k[:, None], errors, kernel="gaussian", epsilon=1 / (np.sqrt(2) * sigma), smoothing=1e-3
    )
    predicted = fit(grid[:, None])
    cost = np.maximum(np.abs(predicted) - x_star, 0.0) / x_star
    topsis(cost, [1, 1, 1], [False, False, False])
    return (time.perf_counter_ns() - t0) / 1e6


def main() -> None:
    k, errors = history(np.random.default_rng(0))
    ours(k, errors)  # warm up imports and caches
    mine = statistics.median(ours(k, errors) for _ in range(REPEATS))
    theirs = statistics.median(peer(k, errors) for _ in range(REPEATS))
    record = {
        **benchlib.environment(),
        "history": len(k),
        "candidates": 121,
        "rehabarm_decision_median_ms": mine,
        "rbfinterpolator_median_ms": theirs,
        "ratio_peer_over_rehabarm": theirs / mine,
        "goal_under_20_ms": mine < 20.0,
    }
    benchlib.write_results("difficulty", record)
    print(
        f"difficulty decision, 1200-round history, 121 candidates ({record['date']}, "
        f"OPENBLAS_CORETYPE {record['openblas_coretype']}), median of {REPEATS}"
    )
    print(f"  rehabarm DifficultyController.update      {mine:8.2f} ms")
    print(
        f"  scipy RBFInterpolator + the same TOPSIS    {theirs:8.2f} ms   ({theirs / mine:.1f} x)"
    )
    print(f"goal < 20 ms: {'met' if mine < 20 else 'MISSED'}")


if __name__ == "__main__":
    main()
