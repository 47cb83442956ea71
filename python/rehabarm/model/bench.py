"""The bench: device geometry of Eq 1-2, handle height, each handle's travel, the robot's limits.

Device frame (``device``; the paper's OGC): origin at the centre of the table, at the height of
the handles' nominal centre (``la_mm`` above the table top); x towards the subject's right
(the left handle works at x < 0), y towards the subject, z downwards. This right-handed frame is
the reading of Eq 1-2 in which the paper's targets (left [-400, 200] and [-230, 50] mm) are
within reach: the shoulders sit at y = 0.5 D1 + D3 > 0, on the subject's side of the table
(see docs/dev/conventions.md).

Defaults describe a standing 1765 mm subject at a table like the paper's bench; measure and set
the real values of a bench (and D4 for each subject) in a setup file.

The robot's safety limits (:class:`BenchLimits`) belong to the bench too: the supervisor checks
them every tick (docs/safety.md), and a protocol may tighten them, never loosen them
(:meth:`rehabarm.session.protocol.Protocol.limits_on`).
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from rehabarm.config import Bounds, ConfigModel, FieldCheckError, Range, range_within, within
from rehabarm.errors import ConfigError
from rehabarm.model.display import DisplayCalibration
from rehabarm.model.subject import Side, Subject, check_side

__all__ = ["BenchLimits", "HandleTravel", "Setup", "Travel"]


class BenchLimits(ConfigModel):
    """The robot's own safety limits, which the supervisor checks every tick (docs/safety.md).

    They belong to the bench (its setup file): a protocol may only tighten them. Every limit is
    an upper bound, so tighter is smaller. The defaults are choices for an end-effector robot
    like the paper's (which states none): measure and set those of a real robot.
    """

    max_force_n: Annotated[float, within(1.0, 500.0, "N")] = Field(
        80.0, description="largest force on a handle before a ForceLimit fault"
    )
    max_speed_mm_s: Annotated[float, within(1.0, 5000.0, "mm/s")] = Field(
        1000.0, description="largest handle speed before a SpeedLimit fault"
    )
    sensor_range_n: Annotated[float, within(1.0, 5000.0, "N")] = Field(
        200.0, description="the force sensor's range (SensorOutOfRange beyond it)"
    )
    max_sample_age_ms: Annotated[float, within(0.1, 1000.0, "ms")] = Field(
        5.0,
        description="largest lateness of a sample against the robot's learnt clock offset "
        "(StaleSample)",
    )
    clock_tolerance_ms: Annotated[float, within(0.1, 1000.0, "ms")] = Field(
        5.0, description="largest lead of the robot's clock against its learnt offset (ClockDrift)"
    )
    max_clock_drift_ppm: Annotated[float, within(0.0, 10_000.0, "ppm")] = Field(
        200.0,
        description="drift of the robot's clock against the host's that the offset follows "
        "(two quartz clocks: tens of ppm)",
    )
    device_timeout_ms: Annotated[float, within(1.0, 10_000.0, "ms")] = Field(
        20.0, description="longest silence of the device (DeviceLinkLost)"
    )
    session_timeout_ms: Annotated[float, within(10.0, 60_000.0, "ms")] = Field(
        1000.0, description="longest silence of the session layer while running (SessionSilent)"
    )
    small_force_n: Annotated[float, within(0.0, 50.0, "N")] = Field(
        3.0, description="a start or resume needs both handles under this force"
    )
    wall_margin_mm: Annotated[float, within(1.0, 500.0, "mm")] = Field(
        30.0, description="the hard wall is the subject's boundary grown by this"
    )
    max_k: Annotated[float, within(0.001, 10.0, "(m/s)/N")] = Field(
        0.2,
        description="largest admittance k of a handle (the paper's largest is 0.12): at k, a "
        "push of F newtons moves the handle at k F m/s",
    )

    @model_validator(mode="after")
    def _ordered(self) -> BenchLimits:
        if not self.max_force_n < self.sensor_range_n:
            raise FieldCheckError(
                "max_force_n",
                f"expected below sensor_range_n ({self.sensor_range_n:g} N): a force beyond "
                "the sensor's range cannot be measured",
                self.max_force_n,
            )
        if not self.small_force_n < self.max_force_n:
            raise FieldCheckError(
                "small_force_n",
                f"expected below max_force_n ({self.max_force_n:g} N)",
                self.small_force_n,
            )
        return self

    def core(self) -> dict[str, float]:
        """The supervisor's limits in SI, by the names the core takes (docs/safety.md)."""
        return {
            "max_force_n": self.max_force_n,
            "max_speed_m_s": self.max_speed_mm_s * 1e-3,
            "sensor_range_n": self.sensor_range_n,
            "max_sample_age_s": self.max_sample_age_ms * 1e-3,
            "clock_tolerance_s": self.clock_tolerance_ms * 1e-3,
            "max_clock_drift": self.max_clock_drift_ppm / 1e6,
            "device_timeout_s": self.device_timeout_ms * 1e-3,
            "session_timeout_s": self.session_timeout_ms * 1e-3,
            "small_force_n": self.small_force_n,
        }

    @property
    def wall_margin_m(self) -> float:
        """The hard wall's margin [m]."""
        return self.wall_margin_mm * 1e-3

    def tightened(self, asked: dict[str, float | None], source: str, prefix: str) -> BenchLimits:
        """These limits with each value of `asked` that is given (not None) in its place.

        A value over the robot's own is refused: :class:`~rehabarm.errors.ConfigError` naming
        ``source``, the field (``prefix`` + its name), the value and the robot's cap.
        """
        given = {name: value for name, value in asked.items() if value is not None}
        for name, value in given.items():
            cap = getattr(self, name)
            if value > cap:
                meta = BenchLimits.model_fields[name].metadata
                unit = next((m.unit for m in meta if isinstance(m, Bounds)), "")
                raise ConfigError(
                    source,
                    f"{prefix}{name}",
                    value,
                    f"at most the robot's cap, {cap:g} {unit} (the bench's limits.{name}): a "
                    "protocol may tighten the robot's limits, never loosen them",
                )
        try:
            return BenchLimits.from_mapping({**self.model_dump(), **given}, source)
        except ConfigError as exc:  # an order broken by the values given (max_force_n ...)
            raise ConfigError(source, f"{prefix}{exc.field}", exc.value, exc.expected) from None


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
    >>> from rehabarm.model.subject import Subject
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
    limits: BenchLimits = Field(
        default_factory=BenchLimits, description="the robot's safety limits (docs/safety.md)"
    )
    display: DisplayCalibration = Field(
        default_factory=DisplayCalibration,
        description="how the subject's screen draws the bench (rehabarm.model.display)",
    )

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
        box: NDArray[Any] = np.array([t.x_mm, t.y_mm, t.z_mm]) * 1e-3
        return box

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
