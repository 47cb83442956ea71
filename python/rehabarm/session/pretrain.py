"""The RBF networks' pre-training data (the paper's "1,200 groups of indicators from earlier
sessions", Eq 22-25): from stored rounds, or planned as an in-silico sweep.

Both give, per difficulty level and side, pairs of a level k and the errors of Eq 20
(``desired - measured``) that :meth:`rehabarm.adapt.difficulty.DifficultyController.pretrain`
takes. :func:`sweep_groups` plays the sweep on the virtual subject's loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from rehabarm.adapt.difficulty import DifficultyController
from rehabarm.assess.desired import DesiredIndicators
from rehabarm.assess.errors import errors_of, one_movement, reach_errors
from rehabarm.assess.indicators import INDICATOR_KEYS, IndicatorSettings
from rehabarm.model.subject import SIDES
from rehabarm.session.driver import LoopDriver
from rehabarm.session.plan import PlannedRound
from rehabarm.session.records import RoundRecord
from rehabarm.session.rounds import reach_of, track

__all__ = ["Groups", "from_history", "pretrain", "stored_groups", "sweep_groups", "sweep_plan"]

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
                    allowed = (None, None) if plan is None else (plan.phase.distance_m,
                                                                 plan.allowed_s)  # fmt: skip
                    errors = errors_of(want, part.measured, path_m, *allowed)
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


def sweep_groups(
    driver: LoopDriver,
    sweep: Sequence[PlannedRound],
    ks: NDArray[np.float64],
    eta0: Mapping[str, float],
    want: Callable[[PlannedRound], DesiredIndicators],
    settings: IndicatorSettings,
    stopped: Callable[[], bool],
) -> tuple[Groups, int, int]:
    """Play the sweep (:func:`sweep_plan`) on the virtual subject's loop (stepped, in silico)
    and measure each round like any: the groups, the sides that did not move and the reaches
    broken into pieces. A faulted round is passed over (the loop restarts)."""
    loop = driver.loop
    data: Groups = {}
    still = broken = 0
    driver.run_ticks(1)  # a first sample for the supervisor
    loop.command("arm")
    loop.command("start")
    for planned, kk in zip(sweep, ks, strict=True):
        for j, side in enumerate(SIDES):
            loop.set_levels(side, float(kk[j]), eta0[side])
        loop.begin_round(planned.index)
        rows, faults = driver.run_ticks(round(planned.duration_s * loop.rate_hz))
        if faults:  # in silico: reset and go on with the next round of the sweep
            driver.restart(f"pre-training: fault {faults[0]['cause']}", stopped)
            continue
        desired = want(planned)
        for j, side in enumerate(SIDES):
            m = reach_of(track(rows, side), settings)
            if isinstance(m, str):  # the hand did not move (a handle far too stiff)
                still += 1
                continue
            broken += not one_movement(m.path_length_m, planned.phase.distance_m)
            errors = reach_errors(desired, m, planned.phase.distance_m, planned.allowed_s)
            data.setdefault((planned.level or 0, side), []).append((float(kk[j]), errors))
    return data, still, broken


def pretrain(
    controllers: Mapping[tuple[int, str], DifficultyController], data: Groups
) -> dict[str, float]:
    """Give `data` to the controllers of its levels and sides
    (:meth:`~rehabarm.adapt.difficulty.DifficultyController.pretrain`); the level each
    controller starts at when its networks chose it, by ``"level/side"``."""
    for key, rounds in data.items():
        controllers[key].pretrain([r[0] for r in rounds], [r[1] for r in rounds])
    return {
        f"{level}/{side}": c.start_.k_next
        for (level, side), c in sorted(controllers.items())
        if c.start_ is not None
    }


def from_history(
    history: Sequence[RoundRecord],
    wants: Mapping[int, DesiredIndicators],
    levels: Sequence[PlannedRound],
    k_range: tuple[float, float],
    controllers: Mapping[tuple[int, str], DifficultyController],
) -> dict[str, object]:
    """Earlier rounds to the controllers of the difficulty levels (`levels`, planned) they
    belong to (:func:`stored_groups`); the values of the ``Pretrained`` event."""
    plans = {r.level or 0: r for r in reversed(levels)}
    data = stored_groups(history, wants, k_range, plans)
    groups = {f"{level}/{side}": len(v) for (level, side), v in sorted(data.items())}
    start_k = pretrain(controllers, data)
    return {"rounds": len(history), "source": "stored", "groups": groups, "start_k": start_k}
