"""Performance-based assistance: the difficulty level chosen by RBF networks and TOPSIS
(Eq 20-26 of Miao et al. 2024).

After each round the indicator errors of Eq 21, ``x = [dP, dS, dD] = desired - measured``, are
recorded with the difficulty level ``k`` the round ran at. One
:class:`~rehabarm.adapt.rbf.RBFNetwork` per indicator learns ``k -> expected error`` (the paper's
"inverse functions"); a grid of candidate levels in the allowed range is scored by TOPSIS and the
best becomes the next ``k``.

**The reading of Eq 26** (the printed formula is garbled; see the paper notes). Each candidate's
criteria are costs: how far its predicted error lies beyond the desired minimum error ``x*``
(paper: 15 mm/s, 0.15, 0.5 s), ``c_i(k) = max(|f_i(k)| - x*_i, 0) / x*_i``, so that any error
within ``x*`` is as good as none, weighted by ``lambda``. Candidates whose predicted error
breaks a threshold of Eq 21 (``|f_i(k)| > thr_i``) are dropped. Among equals (all within
``x*``), the candidate nearest the current ``k`` wins: the assistance does not move without a
reason.

**Trust region.** Gaussian networks fall to zero away from their data, which would read as
"no error" there: only candidates within ``max_step`` of the levels already tried are scored.

**Cold start and exploration.** From ``k0`` (paper: 0.1) until the history is informative
(at least ``min_history`` rounds over a spread of ``min_spread`` in k), the next level is the
proportional guess of the velocity admittance (the handle's speed is ``k`` times the hand's
force, see the paper notes): ``k <- k * P_desired / P_measured``. Every move is limited to
``max_step`` per round and to the allowed range.

**Pre-training** (the paper's 1,200 groups of indicators from earlier sessions) is an array of
levels and errors given to :meth:`DifficultyController.pretrain`; it joins the history. A
controller whose pre-training is informative starts at the level its networks choose
(:attr:`DifficultyController.start_`, mode ``"pretrained"``) instead of ``k0``: the paper's
networks "skip the convergence procedure" (Discussion), which is what its Figure 8 and its
duration RMSE of 0.02 s over all 40 rounds show. ``start = "k0"`` keeps the cold start.

Every decision is kept, with its candidates' predicted errors, their costs and closeness, the
chosen ``k`` and the reason, for storage and the dashboard.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from rehabarm.adapt.rbf import RBFNetwork
from rehabarm.adapt.topsis import topsis
from rehabarm.assess.indicators import INDICATOR_KEYS
from rehabarm.config import ConfigModel, FieldCheckError, Range, Triple, range_within, within
from rehabarm.errors import InputError

__all__ = ["ControllerSettings", "Decision", "DifficultyController", "DifficultySettings"]

FloatArray = NDArray[np.float64]


class ControllerSettings(ConfigModel):
    """Settings of the difficulty controller (defaults: the paper's second experiment)."""

    k_range: Annotated[Range, range_within(0.0, 10.0, "(m/s)/N")] = Field(
        (0.0, 0.12), description="allowed difficulty levels (the paper's [0, 0.12])"
    )
    k0: Annotated[float, within(0.0, 10.0, "(m/s)/N")] = Field(
        0.1, description="cold-start level (paper: 0.1)"
    )
    candidates: Annotated[int, within(3, 10_001, "levels")] = Field(
        121, description="candidate levels on a uniform grid over k_range"
    )
    desired_min_error: Triple = Field(
        (0.015, 0.15, 0.5), description="x* of Eq 26 [m/s, 1, s]: 15 mm/s, 0.15, 0.5 s"
    )
    thresholds: Triple = Field(
        (0.1, 0.3, 2.0), description="P_thr, S_thr, D_thr of Eq 21 [m/s, 1, s]"
    )
    weights: Triple = Field((1.0, 1.0, 1.0), description="lambda of Eq 26, one per indicator")
    max_step: Annotated[float, within(1e-6, 10.0, "(m/s)/N per round")] = Field(
        0.02, description="largest change of k between rounds"
    )
    min_history: Annotated[int, within(2, 1000, "rounds")] = Field(
        4, description="rounds before the networks are used"
    )
    min_spread: Annotated[float, within(0.0, 10.0, "(m/s)/N")] = Field(
        0.01, description="spread of k the history must cover before the networks are used"
    )
    n_nodes: Annotated[int, within(1, 200, "nodes")] = Field(20, description="RBF nodes (Eq 22)")
    alpha: Annotated[float, within(0.0, 1.0, "relative")] = Field(
        1e-6, description="ridge regularisation of the networks"
    )
    start: Literal["pretrained", "k0"] = Field(
        "pretrained",
        description="the first round's level: the networks' choice when the pre-training is "
        "informative (the paper's networks skip the convergence), or always k0",
    )
    tie_break: Literal["nearest", "least_assistance"] = Field(
        "nearest",
        description="among equally close candidates (all within x*): the one nearest the "
        "current level, or the smallest k (the least assistance that still meets x*)",
    )

    @model_validator(mode="after")
    def _consistent(self) -> ControllerSettings:
        lo, hi = self.k_range
        if not lo <= self.k0 <= hi:
            raise ValueError(f"k0 = {self.k0:g}: expected within k_range [{lo:g}, {hi:g}]")
        if not hi > lo:
            raise ValueError(f"k_range [{lo:g}, {hi:g}]: expected min < max")
        w = np.asarray(self.weights)
        if not (np.isfinite(w).all() and (w >= 0).all() and w.sum() > 0):
            raise ValueError(f"weights {list(self.weights)}: expected values >= 0, sum > 0")
        for name in ("desired_min_error", "thresholds"):
            values = np.asarray(getattr(self, name))
            if not (values > 0).all():
                raise ValueError(f"{name} {list(values)}: expected three values > 0")
        if not (np.asarray(self.thresholds) >= np.asarray(self.desired_min_error)).all():
            raise ValueError("thresholds: expected each >= its desired_min_error (x*)")
        return self


@dataclass(frozen=True)
class Decision:
    """One between-round decision, explained."""

    round: int  #: rounds recorded when it was made (pre-training excluded)
    k_used: float  #: level of the round just finished (before the first round: k0)
    errors: tuple[float, float, float] | None  #: its errors [dP m/s, dS, dD s] (None: no round)
    k_next: float  #: the chosen level
    reason: str  #: why, in words
    mode: str  #: "explore" (cold start), "topsis", or "pretrained" (before the first round)
    candidates: FloatArray | None = None  #: (C,) candidate levels
    predicted: FloatArray | None = None  #: (C, 3) predicted errors
    cost: FloatArray | None = None  #: (C, 3) criteria given to TOPSIS
    feasible: NDArray[np.bool_] | None = None  #: (C,) within the Eq 21 thresholds
    closeness: FloatArray | None = None  #: (C,) TOPSIS closeness (0 where infeasible)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able record (arrays as lists) for storage and the dashboard."""
        out: dict[str, Any] = {
            "round": self.round,
            "k_used": self.k_used,
            "errors": None
            if self.errors is None
            else dict(zip(INDICATOR_KEYS, self.errors, strict=True)),
            "k_next": self.k_next,
            "reason": self.reason,
            "mode": self.mode,
        }
        for name in ("candidates", "predicted", "cost", "feasible", "closeness"):
            value = getattr(self, name)
            out[name] = None if value is None else np.asarray(value).tolist()
        return out


def _errors(errors: ArrayLike, where: str) -> FloatArray:
    e = np.asarray(errors, dtype=float).reshape(-1)
    if e.shape != (3,):
        raise InputError(f"{where}: expected the 3 errors [dP, dS, dD], got {e.size} values")
    if not np.isfinite(e).all():
        raise InputError(f"{where}: errors {e.tolist()} are not all finite")
    return e


@dataclass
class DifficultyController:
    """Chooses each next round's difficulty level k for one side and one task (Eq 20-26).

    Parameters
    ----------
    desired_peak_speed_m_s : float
        The task's desired peak speed (Eq 18), used by the exploration.
    settings : ControllerSettings

    Examples
    --------
    >>> c = DifficultyController(0.17)
    >>> c.k_
    0.1
    >>> c.update(0.1, [0.05, 0.02, -0.3]).mode     # too slow: explore upwards
    'explore'
    """

    desired_peak_speed_m_s: float
    settings: ControllerSettings = dataclass_field(default_factory=ControllerSettings)
    history_k_: list[float] = dataclass_field(default_factory=list, init=False)
    history_errors_: list[tuple[float, float, float]] = dataclass_field(
        default_factory=list, init=False
    )
    decisions_: list[Decision] = dataclass_field(default_factory=list, init=False)
    pretrained_: int = dataclass_field(default=0, init=False)
    #: the first round's level chosen from the pre-training (None: the cold start at k0)
    start_: Decision | None = dataclass_field(default=None, init=False)

    def __post_init__(self) -> None:
        p = self.desired_peak_speed_m_s
        if not (np.isfinite(p) and p > 0):
            raise InputError(f"desired_peak_speed_m_s = {p!r}: expected a finite value > 0")

    @property
    def k_(self) -> float:
        """The level to run the next round at."""
        if self.decisions_:
            return self.decisions_[-1].k_next
        return self.settings.k0 if self.start_ is None else self.start_.k_next

    def candidates(self) -> FloatArray:
        """The candidate levels, a uniform grid over ``k_range``."""
        lo, hi = self.settings.k_range
        return np.linspace(lo, hi, self.settings.candidates)

    def pretrain(self, k: ArrayLike, errors: ArrayLike) -> DifficultyController:
        """Add earlier rounds (levels (n,), errors (n, 3)) to the history; checked whole first."""
        ks = np.asarray(k, dtype=float).reshape(-1)
        es = np.asarray(errors, dtype=float)
        if es.shape != (len(ks), 3):
            raise InputError(f"pretrain: expected errors of shape ({len(ks)}, 3), got {es.shape}")
        lo, hi = self.settings.k_range
        bad = np.flatnonzero(~np.isfinite(ks) | (ks < lo) | (ks > hi) | ~np.isfinite(es).all(1))
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"pretrain row {i}: k = {ks[i]!r}, errors = {es[i].tolist()}: "
                f"expected finite errors and k within [{lo:g}, {hi:g}]"
            )
        self.history_k_ += ks.tolist()
        self.history_errors_ += [tuple(row) for row in es.tolist()]
        self.pretrained_ += len(ks)
        if self.settings.start == "pretrained" and not self.decisions_ and self._informative():
            k0 = self.settings.k0
            k, why, arrays = self._choose(k0, limit=False)  # no round ran before it
            self.start_ = Decision(0, k0, None, k, "pretrained: " + why, "pretrained", *arrays)
        return self

    def update(self, k: float, errors: ArrayLike) -> Decision:
        """Record a finished round (its level and errors, Eq 21) and choose the next level.

        A round with non-finite or missing errors, or a level out of range, is refused and
        leaves the controller as it was.
        """
        lo, hi = self.settings.k_range
        if not (np.isfinite(k) and lo <= k <= hi):
            raise InputError(f"k = {k!r}: expected a level within [{lo:g}, {hi:g}]")
        e = _errors(errors, f"round {len(self.history_k_) - self.pretrained_}")
        self.history_k_.append(float(k))
        self.history_errors_.append((float(e[0]), float(e[1]), float(e[2])))
        decision = self._decide(float(k), e)
        self.decisions_.append(decision)
        return decision

    def _informative(self) -> bool:
        ks = np.asarray(self.history_k_)
        return len(ks) >= self.settings.min_history and np.ptp(ks) >= self.settings.min_spread

    def _limit(self, k: float, target: float) -> tuple[float, str]:
        lo, hi = self.settings.k_range
        step = self.settings.max_step
        limited = float(np.clip(np.clip(target, k - step, k + step), lo, hi))
        note = "" if np.isclose(limited, target) else f", limited to {limited:.4f} (max step)"
        return limited, note

    def _decide(self, k: float, e: FloatArray) -> Decision:
        s = self.settings
        n = len(self.history_k_)
        if not self._informative():
            measured = self.desired_peak_speed_m_s - e[0]
            if measured <= 1e-6:
                target = k + s.max_step
                why = "no measurable speed"
            else:
                target = k * self.desired_peak_speed_m_s / measured
                why = f"peak speed {measured * 1e3:.1f} of {self.desired_peak_speed_m_s * 1e3:.1f}"
            k_next, note = self._limit(k, target)
            return Decision(
                n, k, tuple(e), k_next, f"explore: {why} mm/s, k <- k P_d / P{note}", "explore"
            )
        k_next, why, arrays = self._choose(k)
        return Decision(n, k, tuple(e), k_next, why, "topsis", *arrays)

    def _choose(
        self, k: float, limit: bool = True
    ) -> tuple[
        float, str, tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_], FloatArray]
    ]:
        """The TOPSIS choice from the networks fitted to the history, moving from level `k`
        (at most ``max_step`` when `limit`): the chosen level, why, and the candidates' arrays
        for the record."""
        s = self.settings
        x_star = np.asarray(s.desired_min_error)
        ks = np.asarray(self.history_k_)[:, None]
        errs = np.asarray(self.history_errors_)
        grid = self.candidates()
        # a trust region: Gaussian networks fall to zero away from their data, which would
        # read as "no error" there; only levels within max_step of those tried are candidates
        tried = (grid >= ks.min() - s.max_step) & (grid <= ks.max() + s.max_step)
        # the three networks of Eq 22 share their input (k), hence their centres and width:
        # one fit with three outputs is the three networks at a third of the cost
        net = RBFNetwork(n_nodes=s.n_nodes, alpha=s.alpha).fit(ks, errs)
        predicted = net.predict(grid[:, None])
        cost = np.maximum(np.abs(predicted) - x_star, 0.0) / x_star
        feasible = np.all(np.abs(predicted) <= np.asarray(s.thresholds), axis=1) & tried
        pool = feasible if feasible.any() else tried
        closeness = np.zeros(len(grid))
        closeness[pool] = topsis(cost[pool], s.weights, [False, False, False])
        best = np.flatnonzero(np.isclose(closeness, closeness.max(), rtol=0, atol=1e-12))
        if s.tie_break == "least_assistance":
            pick = int(best[np.argmin(grid[best])])  # among equals, the most challenging
        else:
            pick = int(best[np.argmin(np.abs(grid[best] - k))])  # among equals, the nearest
        k_next, note = self._limit(k, float(grid[pick])) if limit else (float(grid[pick]), "")
        within = bool(np.all(cost[pick] == 0.0))
        why = (
            f"TOPSIS: candidate {grid[pick]:.4f} (closeness {closeness[pick]:.3f}; predicted "
            f"errors {predicted[pick, 0] * 1e3:.1f} mm/s, {predicted[pick, 1]:.3f}, "
            f"{predicted[pick, 2]:.2f} s{', all within x*' if within else ''})"
        )
        if not feasible.any():
            why += "; no candidate within the Eq 21 thresholds, best of all taken"
        return k_next, why + note, (grid, predicted, cost, feasible, closeness)


class DifficultySettings(ConfigModel):
    """Difficulty control (Eq 15-26): the initial level, Fitts' law and the controller.

    The initial level is given once, as ``k0``; ``controller.k0`` is set from it (and, if
    written, must agree).
    """

    k0: Annotated[float, within(0.0, 10.0, "(m/s)/N")] = Field(
        0.1, description="initial difficulty level (paper: 0.1)"
    )
    fitts_a_s: Annotated[float, within(0.0, 10.0, "s")] = Field(
        1.0, description="a of Eq 15 (paper: 1)"
    )
    fitts_b_s: Annotated[float, within(0.05, 10.0, "s")] = Field(
        1.0, description="b of Eq 15 (paper: 1)"
    )
    pretrain_rounds: Annotated[int, within(0, 100_000, "rounds")] = Field(
        1200, description="in-silico pre-training groups of indicators (paper: 1,200; 0: none)"
    )
    controller: ControllerSettings = Field(
        default_factory=ControllerSettings, description="the RBF-TOPSIS controller (Eq 20-26)"
    )

    @model_validator(mode="before")
    @classmethod
    def _k0_once(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        k0 = data.get("k0", cls.model_fields["k0"].default)
        controller = data.get("controller", {})
        if isinstance(controller, ControllerSettings):
            controller = controller.model_dump(exclude_unset=True)
        if isinstance(controller, dict) and "k0" not in controller:
            return {**data, "controller": {**controller, "k0": k0}}
        return data

    @model_validator(mode="after")
    def _agree(self) -> DifficultySettings:
        if self.controller.k0 != self.k0:
            raise FieldCheckError(
                ("controller", "k0"),
                f"expected the initial level once, as difficulty.k0 = {self.k0:g}: "
                "remove controller.k0",
                self.controller.k0,
            )
        return self
