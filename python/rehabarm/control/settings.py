"""The settings of the robot's loop a protocol gives, each declared once (the one home of their
defaults): the repulsive field and its ramp (Eq 5-7), the safety limits (at most the robot's,
docs/safety.md) and the coupling of mirror tasks.
:class:`~rehabarm.session.protocol.Protocol` holds them beside its phases and learners;
:class:`~rehabarm.control.loop.ControlLoop` takes them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field

from rehabarm.config import ConfigModel, optional_fields, within
from rehabarm.errors import InputError
from rehabarm.field.learning import ETA0_PER_M2
from rehabarm.model.bench import BenchLimits
from rehabarm.model.subject import Side

__all__ = ["CouplingSettings", "FieldSettings", "LimitSettings", "LoopSettings"]


class LoopSettings(ConfigModel):
    """How the loop runs: its tick rate and the admittance law's virtual mass (Eq 27)."""

    rate_hz: Annotated[float, within(100.0, 10_000.0, "Hz")] = Field(
        1000.0, description="the loop's tick rate (the paper's real-time controller: 1 kHz)"
    )
    mass_kg: Annotated[float, within(0.01, 100.0, "kg")] = Field(
        0.5, description="virtual mass of each axis in the admittance law (Eq 27)"
    )


class FieldSettings(ConfigModel):
    """The repulsive field (Eq 5-7) and the ramp of its parameters."""

    eta0_per_m2: Annotated[float, within(1.0, 1e5, "1/m^2")] = Field(
        ETA0_PER_M2, description="initial eta of Eq 5-6 (paper: 400)"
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


if TYPE_CHECKING:  # mypy cannot see a model made by a call: what it reads of the one below

    class LimitSettings(ConfigModel):
        """Each field of BenchLimits, optional (None: the bench's)."""

        def __getattr__(self, name: str) -> float | None: ...

else:
    LimitSettings = optional_fields(
        BenchLimits,
        "LimitSettings",
        """The protocol's safety limits (docs/safety.md): each optional, and at most the robot's.

        The robot's own limits belong to the bench (:class:`~rehabarm.model.bench.BenchLimits`, the
        setup file's ``[limits]``); a protocol may tighten any of them, never loosen one
        (:meth:`Protocol.limits_on`). A limit left out is the bench's.
        """,
    )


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
