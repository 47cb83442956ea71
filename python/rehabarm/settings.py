"""A protocol's sections, each declared once: the repulsive field and its ramp (Eq 5-7), the
learning of eta (Eq 8-11), the difficulty control (Eq 15-26), the safety limits (at most the
robot's, docs/safety.md), what follows a fault (:mod:`rehabarm.recovery`) and the coupling of
mirror tasks. :class:`~rehabarm.protocol.Protocol` holds them beside its phases.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, Strict, model_validator

from rehabarm import _core
from rehabarm.config import (
    ConfigModel,
    FieldCheckError,
    Range,
    optional_fields,
    range_within,
    within,
)
from rehabarm.difficulty import ControllerSettings
from rehabarm.errors import InputError
from rehabarm.setup import BenchLimits
from rehabarm.subject import Side

__all__ = [
    "RETRYABLE",
    "CouplingSettings",
    "DifficultySettings",
    "EtaSettings",
    "FieldSettings",
    "LimitSettings",
    "RecoverySettings",
]


class FieldSettings(ConfigModel):
    """The repulsive field (Eq 5-7) and the ramp of its parameters."""

    eta0_per_m2: Annotated[float, within(1.0, 1e5, "1/m^2")] = Field(
        400.0, description="initial eta of Eq 5-6 (paper: 400)"
    )
    d0_mm: Annotated[float, within(10.0, 500.0, "mm")] = Field(
        100.0, description="range d0 of the field (the paper gives none)"
    )
    gain_nm: Annotated[float, within(0.01, 10.0, "N m")] = Field(
        1.0, description="gain turning -grad U into newtons (peak 17.2 N at eta 400, gain 1)"
    )
    ramp_s: Annotated[float, within(0.0, 5.0, "s")] = Field(
        0.1, description="time over which new parameters (k, eta) are blended in"
    )

    @property
    def d0_m(self) -> float:
        """d0 [m]."""
        return self.d0_mm * 1e-3


class EtaSettings(ConfigModel):
    """The learning of eta (Eq 8-11), an :class:`~rehabarm.constraint.EtaLearner`'s settings."""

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


LimitSettings = optional_fields(
    BenchLimits,
    "LimitSettings",
    """The protocol's safety limits (docs/safety.md): each optional, and at most the robot's.

    The robot's own limits belong to the bench (:class:`~rehabarm.setup.BenchLimits`, the
    setup file's ``[limits]``); a protocol may tighten any of them, never loosen one
    (:meth:`Protocol.limits_on`). A limit left out is the bench's.
    """,
)

#: The causes a protocol may let the runner retry by itself (every one but the e-stop).
RETRYABLE = tuple(c for c in _core.fault_causes() if c != "EStop")


def _retryable(causes: tuple[str, ...] | None) -> tuple[str, ...] | None:
    if causes is None:
        return None
    for cause in causes:
        if cause not in RETRYABLE:
            hint = " (an e-stop is never retried by itself)" if cause == "EStop" else ""
            raise ValueError(
                f"{cause!r} is not a cause to retry{hint}: expected any of {RETRYABLE}"
            )
    return tuple(causes)


class RecoverySettings(ConfigModel):
    """What the runner does after a fault (docs/safety.md, "After a fault").

    The faulted round ends and is stored as ``faulted``. A cause in ``auto_retry`` is reset by
    the runner itself once it is gone; in silico the round then runs again at once, on a real
    robot the robot holds until the operator's resume (the dashboard): motion never restarts
    by itself on a robot. Any other cause waits for the operator's reset and resume, or, with
    no operator (the command line), ends the session.
    """

    auto_retry: Annotated[tuple[str, ...] | None, Strict(False), AfterValidator(_retryable)] = (
        Field(
            None,
            description="causes the runner resets by itself; default: every cause but the e-stop "
            "in silico, none on a robot",
        )
    )
    attempts: Annotated[int, within(1, 10, "attempts")] = Field(
        2, description="times a round may run: after its last attempt faults, the session ends"
    )

    def retries(self, cause: str, in_silico: bool) -> bool:
        """Whether the runner resets `cause` by itself (`in_silico`: a simulated robot)."""
        if cause == "EStop":
            return False
        if self.auto_retry is None:
            return in_silico
        return cause in self.auto_retry


class CouplingSettings(ConfigModel):
    """The spring-damper coupling the two handles in mirror tasks (one side leads)."""

    stiffness_n_m: Annotated[float, within(0.0, 5000.0, "N/m")] = Field(
        200.0, description="spring between a handle and the mirror image of the leader's"
    )
    damping_ns_m: Annotated[float, within(0.0, 500.0, "N s/m")] = Field(
        20.0, description="damper beside the spring"
    )
    max_force_n: Annotated[float, within(0.0, 100.0, "N")] = Field(
        15.0, description="the coupling force is limited to this"
    )
    leader: Literal["unaffected", "left", "right"] = Field(
        "unaffected", description="the leading side; 'unaffected': the subject's unaffected side"
    )

    def leader_side(self, affected_side: str) -> Side:
        """The leading side for a subject's affected side (``"left"``, ``"right"``, ``"none"``).

        ``leader = "unaffected"`` with no affected side (a healthy subject) means the left.
        """
        if affected_side not in ("left", "right", "none"):
            raise InputError(f"affected_side = {affected_side!r}: expected left, right or none")
        if self.leader != "unaffected":
            return self.leader
        return "left" if affected_side in ("right", "none") else "right"
