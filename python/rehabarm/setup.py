"""The bench: device geometry of Eq 1-2, handle height and each handle's travel.

Device frame (``device``; the paper's OGC): origin at the centre of the table, at the height of
the handles' nominal centre (``la_mm`` above the table top); x towards the subject's right
(the left handle works at x < 0), y towards the subject, z downwards. This right-handed frame is
the reading of Eq 1-2 in which the paper's targets (left [-400, 200] and [-230, 50] mm) are
within reach: the shoulders sit at y = 0.5 D1 + D3 > 0, on the subject's side of the table
(see docs/dev/conventions.md).

Defaults describe a standing 1765 mm subject at a table like the paper's bench; measure and set
the real values of a bench (and D4 for each subject) in a setup file.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from rehabarm.config import ConfigModel, Range, range_within, within
from rehabarm.subject import Side, Subject, check_side

__all__ = ["HandleTravel", "Setup", "Travel"]


class HandleTravel(ConfigModel):
    """Mechanical travel of one handle along the device axes, device frame, [min, max] in mm."""

    x_mm: Annotated[Range, range_within(-1500, 1500, "mm")] = Field(description="travel along x")
    y_mm: Annotated[Range, range_within(-1500, 1500, "mm")] = Field(description="travel along y")
    z_mm: Annotated[Range, range_within(-1000, 1000, "mm")] = Field(
        (-100.0, 100.0), description="travel along z (downwards)"
    )


class Travel(ConfigModel):
    """Travel of both handles; the defaults are mirror images about the x = 0 plane."""

    left: HandleTravel = Field(
        default_factory=lambda: HandleTravel(x_mm=(-700.0, -20.0), y_mm=(-300.0, 280.0))
    )
    right: HandleTravel = Field(
        default_factory=lambda: HandleTravel(x_mm=(20.0, 700.0), y_mm=(-300.0, 280.0))
    )


class Setup(ConfigModel):
    """Geometry of the bench and the subject's place at it (Eq 1-2 of Miao et al. 2024).

    Examples
    --------
    >>> from rehabarm.subject import Subject
    >>> Setup().shoulder_position_m("left", Subject(height_mm=1765)).round(4).tolist()
    [-0.3159, 0.4, -0.495]
    """

    d1_mm: Annotated[float, within(200, 2000, "mm")] = Field(
        600.0, description="D1: table width along y (towards the subject)"
    )
    d2_mm: Annotated[float, within(400, 1300, "mm")] = Field(
        800.0,
        description="D2: table height above the floor; not used by Eq 1-2 (D4 is measured from "
        "the table top), kept so that D2 + D4 gives the shoulder height above the floor",
    )
    d3_mm: Annotated[float, within(0, 800, "mm")] = Field(
        100.0, description="D3: shoulder joints to the table edge, along y"
    )
    d4_mm: Annotated[float, within(100, 1200, "mm")] = Field(
        645.0,
        description="D4: shoulder joint height above the table top (default: 0.818 H - D2 for a "
        "1765 mm subject, Winter's acromion height; measure it for each subject)",
    )
    la_mm: Annotated[float, within(0, 600, "mm")] = Field(
        150.0, description="L_a: handle centre above the table top at the device's zero height"
    )
    lb_mm: Annotated[float, within(0, 2000, "mm")] = Field(
        600.0, description="L_b: distance between the two handles' x-axis origins"
    )
    handle_height_mm: Annotated[float, within(0, 900, "mm")] = Field(
        150.0, description="handle centre above the table top during planar tasks"
    )
    travel: Travel = Field(default_factory=Travel, description="each handle's travel")

    @model_validator(mode="after")
    def _handle_plane_reachable(self) -> Setup:
        z_mm = self.plane_z_m * 1e3
        for side in ("left", "right"):
            lo, hi = getattr(self.travel, side).z_mm
            if not lo <= z_mm <= hi:
                raise ValueError(
                    f"handle_height_mm {self.handle_height_mm:g} puts the handle at z = "
                    f"{z_mm:g} mm, outside the {side} handle's z travel [{lo:g}, {hi:g}] mm"
                )
        if self.d4_mm <= self.handle_height_mm:
            raise ValueError(
                f"d4_mm {self.d4_mm:g} is not above handle_height_mm {self.handle_height_mm:g}:"
                " expected the shoulders above the handles"
            )
        return self

    @property
    def plane_z_m(self) -> float:
        """z of the planar-task plane in the device frame [m] (z down: higher is negative)."""
        return (self.la_mm - self.handle_height_mm) * 1e-3

    def shoulder_position_m(self, side: str, subject: Subject) -> np.ndarray:
        """Shoulder joint centre of `side` in the device frame [m], shape (3,) (Eq 1-2).

        Eq 1-2 add ``(-/+ S, 0.5 D1 + D3, L_a - D4)`` to the hand position relative to the
        shoulder; the ``0.5 L_b`` term is left to :meth:`device_to_axis`.
        """
        sign = -1.0 if check_side(side) == "left" else 1.0
        return np.array(
            [
                sign * subject.shoulder_offset_m,
                (0.5 * self.d1_mm + self.d3_mm) * 1e-3,
                (self.la_mm - self.d4_mm) * 1e-3,
            ]
        )

    def travel_m(self, side: Side) -> np.ndarray:
        """Travel box of a handle, shape (3, 2): rows x, y, z; columns min, max [m]."""
        t: HandleTravel = getattr(self.travel, check_side(side))
        return np.array([t.x_mm, t.y_mm, t.z_mm]) * 1e-3

    def device_to_axis(self, side: str, p_device_m: np.ndarray) -> np.ndarray:
        """Device-frame positions -> the handle's own axis coordinates (Eq 1-2's 0.5 L_b term).

        Each handle's x axis starts at ``x = -/+ 0.5 L_b``; y and z are shared. Shape (..., 3)
        in and out, metres.
        """
        out = np.array(p_device_m, dtype=float, copy=True)
        out[..., 0] += self._axis_shift_m(side)
        return out

    def axis_to_device(self, side: str, p_axis_m: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`device_to_axis`."""
        out = np.array(p_axis_m, dtype=float, copy=True)
        out[..., 0] -= self._axis_shift_m(side)
        return out

    def _axis_shift_m(self, side: str) -> float:
        return 0.5 * self.lb_mm * 1e-3 * (1.0 if check_side(side) == "left" else -1.0)
