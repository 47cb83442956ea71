"""The RBF networks' pre-training data (the paper's "1,200 groups of indicators from earlier
sessions", Eq 22-25): from stored rounds, or planned as an in-silico sweep.

Both give, per difficulty level and side, pairs of a level k and the errors of Eq 20
(``desired - measured``) that :meth:`rehabarm.adapt.difficulty.DifficultyController.pretrain` takes.
The session runner (:mod:`rehabarm.session.runner`) plays the sweep on the virtual subject.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from rehabarm.assess.desired import DesiredIndicators
from rehabarm.assess.errors import errors_of
from rehabarm.assess.indicators import INDICATOR_KEYS
from rehabarm.session.plan import PlannedRound
from rehabarm.session.records import RoundRecord

__all__ = ["Groups", "stored_groups", "sweep_plan"]

#: (level, side) -> [(k, [dP, dS, dD]), ...]
Groups = dict[tuple[int, str], list[tuple[float, list[float]]]]


def stored_groups(
    history: Iterable[RoundRecord],
    wants: Mapping[int, DesiredIndicators],
    k_range: tuple[float, float],
    plans: Mapping[int, PlannedRound] | None = None,
) -> Groups:
    """Earlier rounds grouped by the level whose desired indicators (`wants`, as measured) they
    had, with their errors (:func:`rehabarm.assess.errors.errors_of`; with a level's planned round
    in `plans`, a broken reach reads as one that took all the time allowed). Faulted rounds,
    rounds without indicators, other levels' rounds and k outside `k_range` are passed
    over."""
    lo, hi = k_range
    out: Groups = {}
    for r in history:
        for side, part in r.sides.items() if r.status == "done" else ():
            if part.desired is None or part.measured is None or not lo <= part.k <= hi:
                continue
            for level, want in wants.items():
                if all(
                    np.isclose(part.desired[key], getattr(want, key), rtol=1e-9, atol=0.0)
                    for key in INDICATOR_KEYS
                ):
                    # a record without its measured path cannot be told broken: as measured
                    path_m = part.measured.get("path_length_mm", np.inf) * 1e-3
                    plan = None if plans is None else plans.get(level)
                    errors = errors_of(
                        want, part.measured, path_m, plan.phase.distance_m, plan.allowed_s
                    )
                    out.setdefault((level, side), []).append((part.k, errors))
    return out


def sweep_plan(
    plans: Sequence[PlannedRound], n: int, k_range: tuple[float, float], seed: int
) -> tuple[list[PlannedRound], NDArray[np.float64]]:
    """`n` in-silico rounds over the difficulty levels of `plans` (the protocol's difficulty
    phases, planned), and their levels (n, 2: left, right).

    Level by level, with k rising gradually over the allowed range (from 0.005): a subject
    whose k jumps every round never matches its internal model to it (it adapts within about
    a second), which a session, changing k by at most ``max_step`` a round, does not see.
    """
    lo, hi = k_range
    rng = np.random.default_rng(seed)
    by_level: dict[int, list[PlannedRound]] = {}
    for r in plans:
        by_level.setdefault(r.level or 0, []).append(r)
    per_level = -(-n // len(by_level))
    sweep: list[PlannedRound] = []
    ks = np.empty((0, 2))
    for level in sorted(by_level):
        count = min(per_level, n - len(sweep))
        if count <= 0:
            break
        block = np.sort(rng.uniform(max(lo, 0.005), hi, size=(count, 2)), axis=0)
        for j in range(count):
            template = by_level[level][j % len(by_level[level])]
            sweep.append(dataclasses.replace(template, index=len(sweep), level=level))
        ks = np.vstack([ks, block])
    return sweep, ks
