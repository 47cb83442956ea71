"""How the bench's device frame maps to the subject's screen: the display calibration a setup
saves (``[display]`` in setup.toml) and the affine map it gives for a screen of a given size.

The subject faces the screen across the table. The calibration says which device direction is
"up" on the screen (default ``-y``: away from the subject, so a reach away from the body goes
up), whether the picture is mirrored left-right (a mirror between the screen and the subject),
the scale (default: both handles' travel fitted to the screen) and the device point at the
screen's centre (default: the centre of the travel). The map is a rotation of the device's
x-y plane by a multiple of 90 degrees, an optional mirror, a scale and a shift, so it keeps
shapes: a circle of radius r mm is drawn as a circle of radius r * scale px.

Examples
--------
>>> from rehabarm.model.bench import Setup
>>> m = Setup().display.screen_map(Setup(), 1920, 1080)
>>> [round(v, 1) for v in m.to_px_mm([[0.0, 0.0]])[0].tolist()]
[960.0, 553.1]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from rehabarm.config import ConfigModel, within
from rehabarm.errors import InputError

if TYPE_CHECKING:
    from rehabarm.model.bench import Setup

__all__ = ["DisplayCalibration", "ScreenMap"]

#: Each choice of "up" as (the device direction drawn up, the one drawn to the right), x-y.
_AXES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "-y": ((0.0, -1.0), (1.0, 0.0)),
    "+x": ((1.0, 0.0), (0.0, 1.0)),
    "+y": ((0.0, 1.0), (-1.0, 0.0)),
    "-x": ((-1.0, 0.0), (0.0, -1.0)),
}


@dataclass(frozen=True)
class ScreenMap:
    """The affine map from the device frame's x-y [mm] to screen pixels (x right, y down):
    ``px = matrix @ p_mm + offset_px``. The page applies the same six numbers."""

    matrix: tuple[tuple[float, float], tuple[float, float]]
    offset_px: tuple[float, float]
    scale_px_per_mm: float
    width_px: int
    height_px: int

    def to_px_mm(self, points_mm: ArrayLike) -> NDArray[np.float64]:
        """Device points (..., 2) [mm] -> screen pixels (..., 2)."""
        p = np.asarray(points_mm, dtype=float)
        out: NDArray[np.float64] = p @ np.asarray(self.matrix).T + np.asarray(self.offset_px)
        return out

    def to_mm_px(self, points_px: ArrayLike) -> NDArray[np.float64]:
        """Screen pixels (..., 2) -> device points (..., 2) [mm] (the inverse)."""
        p = np.asarray(points_px, dtype=float) - np.asarray(self.offset_px)
        out: NDArray[np.float64] = p @ np.linalg.inv(np.asarray(self.matrix)).T
        return out

    def as_json(self) -> dict[str, object]:
        """The map as the page takes it: ``{"a": [[..], [..]], "b": [..], "scale": s}``."""
        return {
            "a": [list(row) for row in self.matrix],
            "b": list(self.offset_px),
            "scale_px_per_mm": self.scale_px_per_mm,
            "width_px": self.width_px,
            "height_px": self.height_px,
        }


class DisplayCalibration(ConfigModel):
    """How the device frame is drawn on the subject's screen (module docstring)."""

    up: Literal["-y", "+y", "-x", "+x"] = Field(
        "-y", description="the device direction drawn up (-y: away from the subject)"
    )
    mirrored: bool = Field(False, description="the picture flipped left-right")
    scale_px_per_mm: Annotated[float | None, within(0.01, 100.0, "px/mm")] = Field(
        None, description="pixels per millimetre (default: the travel fitted to the screen)"
    )
    centre_mm: tuple[float, float] | None = Field(
        None, description="the device point (x, y) at the screen's centre (default: the travel's)"
    )
    margin_px: Annotated[float, within(0.0, 500.0, "px")] = Field(
        40.0, description="the border left free when the travel is fitted to the screen"
    )

    def screen_map(self, setup: Setup, width_px: int, height_px: int) -> ScreenMap:
        """The map for a screen of `width_px` x `height_px` at `setup`'s bench.

        Raises
        ------
        InputError
            A screen smaller than twice the margin, or of a non-positive size.
        """
        if not (width_px > 2 * self.margin_px and height_px > 2 * self.margin_px):
            raise InputError(
                f"screen {width_px} x {height_px} px: expected more than twice margin_px "
                f"({self.margin_px:g}) each way"
            )
        up, right = (np.asarray(v) for v in _AXES[self.up])
        if self.mirrored:
            right = -right
        box = np.array([[t.x_mm, t.y_mm] for t in (setup.travel.left, setup.travel.right)])
        lo, hi = box[:, :, 0].min(axis=0), box[:, :, 1].max(axis=0)  # x-y extent of both
        centre = (lo + hi) / 2 if self.centre_mm is None else np.asarray(self.centre_mm)
        scale = self.scale_px_per_mm
        if scale is None:
            extent = hi - lo
            across, along = abs(right @ extent), abs(up @ extent)
            scale = min(
                (width_px - 2 * self.margin_px) / across, (height_px - 2 * self.margin_px) / along
            )
        matrix = np.vstack([right, -up]) * scale  # screen y grows downwards
        offset = np.array([width_px / 2, height_px / 2]) - matrix @ centre
        return ScreenMap(
            matrix=((float(matrix[0, 0]), float(matrix[0, 1])),
                    (float(matrix[1, 0]), float(matrix[1, 1]))),
            offset_px=(float(offset[0]), float(offset[1])),
            scale_px_per_mm=float(scale),
            width_px=int(width_px),
            height_px=int(height_px),
        )  # fmt: skip
