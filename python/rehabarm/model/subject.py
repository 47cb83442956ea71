"""The subject: body height, arm segments, shoulder offset and joint ranges of motion.

Lengths are given in millimetres at the edge (files, CLI) and read in metres inside
(``upper_arm_m``...). Segment lengths default to Winter's anthropometric ratios of body height
H (Winter 2009, *Biomechanics and Motor Control of Human Movement*, 4th ed., Fig. 4.1): upper
arm 0.186 H, forearm 0.146 H, hand 0.108 H. The shoulder offset S = 0.179 H is the paper's
(Miao et al. 2024, Eq 1-2, after Miao et al. 2018). Joint ranges default to the healthy-adult
norms of the American Academy of Orthopaedic Surgeons (AAOS 1965, as tabulated by Norkin &
White, *Measurement of Joint Motion: A Guide to Goniometry*, 5th ed., 2016); a therapist's
goniometry overrides them per joint and side.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from rehabarm.config import ConfigModel, Range, range_within, within
from rehabarm.errors import InputError

__all__ = [
    "JOINTS",
    "SIDES",
    "JointRanges",
    "Side",
    "SideRanges",
    "Subject",
    "check_side",
    "fm_ue_per_side",
]

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")

#: The 7 joints of the arm model, proximal to distal, with the sign convention of each angle.
JOINTS: tuple[tuple[str, str], ...] = (
    ("shoulder_flexion", "flexion +, extension -"),
    ("shoulder_abduction", "abduction +, adduction -"),
    ("shoulder_rotation", "internal rotation +, external rotation -"),
    ("elbow_flexion", "flexion +, 0 = full extension"),
    ("forearm_pronation", "pronation +, supination -, 0 = thumb up"),
    ("wrist_flexion", "flexion (palmar) +, extension -"),
    ("wrist_deviation", "radial deviation +, ulnar deviation -"),
)

WINTER_UPPER_ARM = 0.186
WINTER_FOREARM = 0.146
WINTER_HAND = 0.108
PAPER_SHOULDER_OFFSET = 0.179


def check_side(side: str) -> Side:
    """Return `side` if it is ``"left"`` or ``"right"``, else raise :class:`InputError`."""
    if side not in SIDES:
        raise InputError(f"side must be 'left' or 'right', got {side!r}")
    return side


class JointRanges(ConfigModel):
    """Range of motion of the 7 joints of one arm, in degrees ([min, max], signs as in JOINTS).

    Defaults are the AAOS healthy-adult norms; each allowed envelope is wider than any healthy
    range (hypermobility included) and refuses values no human joint reaches.
    """

    shoulder_flexion_deg: Annotated[Range, range_within(-90, 200, "deg")] = Field(
        (-60.0, 180.0), description="flexion + / extension -; AAOS 0-180 / 0-60"
    )
    shoulder_abduction_deg: Annotated[Range, range_within(-90, 200, "deg")] = Field(
        (0.0, 180.0), description="abduction + / adduction -; AAOS 0-180"
    )
    shoulder_rotation_deg: Annotated[Range, range_within(-120, 120, "deg")] = Field(
        (-90.0, 70.0), description="internal + / external - rotation; AAOS 0-70 / 0-90"
    )
    elbow_flexion_deg: Annotated[Range, range_within(-30, 170, "deg")] = Field(
        (0.0, 150.0), description="flexion, 0 = full extension; AAOS 0-150"
    )
    forearm_pronation_deg: Annotated[Range, range_within(-120, 120, "deg")] = Field(
        (-80.0, 80.0), description="pronation + / supination -, 0 = thumb up; AAOS 0-80 / 0-80"
    )
    wrist_flexion_deg: Annotated[Range, range_within(-100, 100, "deg")] = Field(
        (-70.0, 80.0), description="flexion + / extension -; AAOS 0-80 / 0-70"
    )
    wrist_deviation_deg: Annotated[Range, range_within(-60, 60, "deg")] = Field(
        (-30.0, 20.0), description="radial + / ulnar - deviation; AAOS 0-20 / 0-30"
    )

    def as_array_rad(self) -> np.ndarray:
        """The 7 ranges as an array of shape (7, 2), radians, in JOINTS order."""
        rows = [getattr(self, f"{name}_deg") for name, _ in JOINTS]
        rad: np.ndarray = np.deg2rad(np.asarray(rows, dtype=float))
        return rad


class SideRanges(ConfigModel):
    """Joint ranges of both arms; a side left out of a file keeps the healthy norms."""

    left: JointRanges = Field(default_factory=JointRanges)
    right: JointRanges = Field(default_factory=JointRanges)


class Subject(ConfigModel):
    """A subject's body as the arm model needs it (no name: subjects are pseudonymous).

    Examples
    --------
    >>> s = Subject(height_mm=1765)
    >>> round(s.upper_arm_m, 4), round(s.shoulder_offset_m, 4)
    (0.3283, 0.3159)
    """

    height_mm: Annotated[float, within(1000, 2300, "mm")] = Field(description="body height H")
    upper_arm_mm: Annotated[float | None, within(100, 600, "mm")] = Field(
        None, description="shoulder to elbow joint centre; default 0.186 H (Winter)"
    )
    forearm_mm: Annotated[float | None, within(100, 500, "mm")] = Field(
        None, description="elbow to wrist joint centre; default 0.146 H (Winter)"
    )
    hand_mm: Annotated[float | None, within(50, 300, "mm")] = Field(
        None, description="wrist joint centre to fingertip; default 0.108 H (Winter)"
    )
    grip_fraction: Annotated[float, within(0.0, 1.0, "fraction of hand length")] = Field(
        0.5, description="grip centre (the handle) as a fraction of hand length from the wrist"
    )
    shoulder_offset_mm: Annotated[float | None, within(50, 500, "mm")] = Field(
        None, description="shoulder joint to body midline, S of Eq 1-2; default 0.179 H"
    )
    affected_side: Literal["left", "right", "none"] = Field(
        default="none", description="the impaired side, or 'none' for a healthy subject"
    )
    rom: SideRanges = Field(default_factory=SideRanges, description="joint ranges per side")

    @model_validator(mode="after")
    def _segments_fit_height(self) -> Subject:
        arm = self.upper_arm_m + self.forearm_m + self.hand_m
        if arm > 0.6 * self.height_m:
            raise ValueError(
                f"arm length {arm * 1e3:.0f} mm exceeds 0.6 x height ({0.6 * self.height_mm:.0f}"
                " mm): expected measured lengths of the same person"
            )
        return self

    @property
    def height_m(self) -> float:
        """Body height H [m]."""
        return self.height_mm * 1e-3

    @property
    def upper_arm_m(self) -> float:
        """Upper-arm length [m]: measured, or 0.186 H."""
        mm = self.upper_arm_mm
        return mm * 1e-3 if mm is not None else WINTER_UPPER_ARM * self.height_m

    @property
    def forearm_m(self) -> float:
        """Forearm length [m]: measured, or 0.146 H."""
        mm = self.forearm_mm
        return mm * 1e-3 if mm is not None else WINTER_FOREARM * self.height_m

    @property
    def hand_m(self) -> float:
        """Hand length [m]: measured, or 0.108 H."""
        mm = self.hand_mm
        return mm * 1e-3 if mm is not None else WINTER_HAND * self.height_m

    @property
    def grip_m(self) -> float:
        """Wrist joint centre to the grip centre (the handle) [m]."""
        return self.grip_fraction * self.hand_m

    @property
    def shoulder_offset_m(self) -> float:
        """S of Eq 1-2 [m]: shoulder joint to body midline, measured or 0.179 H."""
        mm = self.shoulder_offset_mm
        return mm * 1e-3 if mm is not None else PAPER_SHOULDER_OFFSET * self.height_m

    def joint_limits_rad(self, side: str) -> np.ndarray:
        """Joint ranges of one arm, shape (7, 2), radians, in JOINTS order."""
        ranges: JointRanges = getattr(self.rom, check_side(side))
        return ranges.as_array_rad()


def fm_ue_per_side(affected_side: str, fm_ue: float | Mapping[str, float]) -> dict[str, float]:
    """The virtual subject's Fugl-Meyer UE score (0-66, 66 healthy) of each side.

    A number is the affected side's score (the other side scores 66; no affected side: it must
    be 66); a mapping gives each side's. The affected side is the subject's
    (:attr:`Subject.affected_side`): scores that make another side the weaker, or impair a
    side of a subject with none, are refused.

    Examples
    --------
    >>> fm_ue_per_side("right", 30)
    {'left': 66.0, 'right': 30.0}
    """
    if isinstance(fm_ue, Mapping):
        missing = [s for s in SIDES if s not in fm_ue]
        if missing:
            raise InputError(
                f"fm_ue {dict(fm_ue)!r}: expected a score for each side, not {missing}"
            )
        scores: dict[str, float] = {s: float(fm_ue[s]) for s in SIDES}
    else:
        scores = {s: float(fm_ue) if s == affected_side else 66.0 for s in SIDES}
        if affected_side == "none":
            scores = {s: float(fm_ue) for s in SIDES}
    for side, score in scores.items():
        if not 0.0 <= score <= 66.0:  # also refuses NaN
            raise InputError(f"fm_ue of the {side} side = {score:g}: expected a score in [0, 66]")
    if affected_side == "none":
        if min(scores.values()) < 66.0:
            raise InputError(
                f"fm_ue {scores}: a score under 66 (impaired) needs the subject's affected side: "
                "set affected_side to left or right"
            )
        return scores
    other = "left" if check_side(affected_side) == "right" else "right"
    if scores[other] < scores[affected_side]:
        raise InputError(
            f"fm_ue {scores}: the {other} side scores lower, but the subject's affected side is "
            f"the {affected_side}: the affected side must have the lower score"
        )
    return scores
