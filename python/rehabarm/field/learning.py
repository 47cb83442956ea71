"""The learning of eta from boundary-tracing rounds (Eq 8, 10 and 11): its settings, as a
protocol gives them, and the learner.

Each round, the handle's sampled distances to the boundary are compared with the field's
maximum-curvature distance (Eq 10, :func:`rehabarm.field.repulsive.max_curvature_distance_m`);
eta grows (Eq 8) until their mean deviation is below epsilon (Eq 11). The learner's defaults
are the paper's, declared once in :class:`EtaSettings`.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, model_validator

from rehabarm.config import ConfigModel, FieldCheckError, Range, range_within, within
from rehabarm.errors import InputError
from rehabarm.field.repulsive import RepulsiveField, max_curvature_distance_m

__all__ = ["EtaDecision", "EtaLearner", "EtaSettings"]

#: eta's start (Eq 5-6, paper: 400) [1/m^2]: the field's default (``[field] eta0_per_m2``).
ETA0_PER_M2 = 400.0


class EtaSettings(ConfigModel):
    """The learning of eta (Eq 8-11), an :class:`EtaLearner`'s settings."""

    d_eta_per_m2: Annotated[float, within(0.1, 1e4, "1/m^2")] = Field(
        30.0, description="d_eta of Eq 8 (paper: 30)"
    )
    rate: Annotated[float, within(0.001, 1.0, "1")] = Field(
        0.5, description="delta of Eq 8 (paper: 0.5)"
    )
    epsilon_mm: Annotated[float, within(1.0, 200.0, "mm")] = Field(
        30.0, description="epsilon of Eq 11 (paper: 30 mm)"
    )
    rule: Literal["paper", "signed"] = Field(
        "paper", description="'paper': grow only, stop when converged; 'signed': both ways"
    )
    eta_range_per_m2: Annotated[Range, range_within(1.0, 1e5, "1/m^2")] = Field(
        (50.0, 5000.0), description="eta is kept within [min, max]"
    )

    @model_validator(mode="after")
    def _range(self) -> EtaSettings:
        lo, hi = self.eta_range_per_m2
        if not lo < hi:
            raise FieldCheckError("eta_range_per_m2", "expected min < max", [lo, hi])
        return self


_PAPER = EtaSettings()  #: the paper's settings, the learner's defaults


@dataclass(frozen=True)
class EtaDecision:
    """One boundary-tracing round's decision (kept for storage and figures)."""

    round: int  #: 0-based round of the learner
    eta: float  #: eta used during the round [1/m^2]
    target_distance_m: float  #: ^C d at that eta [m] (Eq 10)
    deviation_m: float  #: mean |^C d - d_i| over the round's samples [m] (Eq 11)
    signed_deviation_m: float  #: mean (^C d - d_i) [m]: > 0 when the handle ran nearer the edge
    converged: bool  #: Eq 11 holds: deviation < epsilon
    eta_next: float  #: eta for the next round [1/m^2] (Eq 8)


@dataclass
class EtaLearner:
    """Iterative learning of eta from boundary-tracing rounds (Eq 8 and 11), for one side.

    After each round, the handle's sampled distances to the boundary ``d_i`` are compared with
    the maximum-curvature distance ``^C d(eta)`` (Eq 10): converged when the mean absolute
    deviation is below `epsilon_m` (Eq 11); otherwise ``eta <- eta + rate * d_eta`` (Eq 8).

    ``rule="paper"`` (the default) only grows eta and stops at the first converged round, as the
    paper does (eta0 = 400, d_eta = 30, rate = 0.5, epsilon = 30 mm: +15 per round).
    ``rule="signed"`` grows eta when the handle ran nearer the boundary than ``^C d`` (a larger
    eta moves ``^C d`` outwards) and shrinks it when it ran further in, and keeps learning after
    a converged round. eta stays within ``[eta_min, eta_max]``.

    Distances are signed: a sample outside the boundary counts as a negative distance (it is
    further from ``^C d`` than the same distance inside). ``^C d`` is computed from `field`
    (numerically along its rays) when one is given, else from the closed form
    ``1/sqrt(2 eta)``.

    Examples
    --------
    >>> learner = EtaLearner()
    >>> learner.update(np.full(100, 0.005)).eta_next   # far nearer the edge than 35 mm
    415.0
    """

    eta0: float = ETA0_PER_M2
    d_eta: float = _PAPER.d_eta_per_m2
    rate: float = _PAPER.rate
    epsilon_m: float = _PAPER.epsilon_mm * 1e-3
    rule: Literal["paper", "signed"] = _PAPER.rule
    eta_min: float = _PAPER.eta_range_per_m2[0]
    eta_max: float = _PAPER.eta_range_per_m2[1]
    field: RepulsiveField | None = None
    history_: list[EtaDecision] = dataclass_field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        checks = [
            (
                "eta0",
                self.eta0,
                self.eta_min <= self.eta0 <= self.eta_max,
                f"eta_min <= eta0 <= eta_max ({self.eta_min:g}..{self.eta_max:g} 1/m^2)",
            ),
            ("d_eta", self.d_eta, self.d_eta > 0, "> 0 [1/m^2]"),
            ("rate", self.rate, 0 < self.rate <= 1, "0 < rate <= 1"),
            ("epsilon_m", self.epsilon_m, 0 < self.epsilon_m < 1, "0 < epsilon_m < 1 [m]"),
            ("eta_min", self.eta_min, 0 < self.eta_min < self.eta_max, "0 < eta_min < eta_max"),
        ]
        for name, value, ok, expected in checks:
            if not (np.isfinite(value) and ok):
                raise InputError(f"{name} = {value!r}: expected {expected}")
        if self.rule not in ("paper", "signed"):
            raise InputError(f"rule = {self.rule!r}: expected 'paper' or 'signed'")

    @property
    def eta_(self) -> float:
        """The eta to use in the next round [1/m^2]."""
        return self.history_[-1].eta_next if self.history_ else self.eta0

    @property
    def converged_(self) -> bool:
        """Whether the paper's rule has stopped (a round met Eq 11)."""
        return any(d.converged for d in self.history_)

    def target_distance_m(self, eta: float) -> float:
        """^C d at `eta` [m] (Eq 10): along the field's rays, or ``1/sqrt(2 eta)`` without one."""
        if self.field is None:
            return float(1.0 / np.sqrt(2.0 * eta))
        return max_curvature_distance_m(self.field.with_eta(eta))

    def update(self, distances_m: ArrayLike) -> EtaDecision:
        """Take one boundary-tracing round's sampled distances [m] (signed); decide (Eq 8, 11).

        A round with no samples or with a non-finite distance is refused (the learner is left
        as it was).
        """
        d = np.asarray(distances_m, dtype=float).reshape(-1)
        if d.size == 0:
            raise InputError("distances_m: the round has no samples")
        bad = np.flatnonzero(~np.isfinite(d))
        if bad.size:
            raise InputError(f"distances_m: sample {int(bad[0])} is not finite ({d[bad[0]]})")
        eta = self.eta_
        target = self.target_distance_m(eta)
        signed = float(np.mean(target - d))
        deviation = float(np.mean(np.abs(target - d)))
        converged = deviation < self.epsilon_m
        step = self.rate * self.d_eta
        if self.rule == "paper":
            eta_next = eta if (converged or self.converged_) else eta + step
        else:
            eta_next = eta if converged else eta + step * np.sign(signed)
        eta_next = float(np.clip(eta_next, self.eta_min, self.eta_max))
        decision = EtaDecision(
            round=len(self.history_),
            eta=eta,
            target_distance_m=target,
            deviation_m=deviation,
            signed_deviation_m=signed,
            converged=converged,
            eta_next=eta_next,
        )
        self.history_.append(decision)
        return decision
