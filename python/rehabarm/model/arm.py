"""The 7-DOF arm model of each side as a DH chain, placed in the device frame (Eq 1-4).

Joints, proximal to distal (signs in :data:`rehabarm.model.subject.JOINTS`): shoulder flexion,
abduction and internal rotation, elbow flexion, forearm pronation, wrist flexion and radial
deviation. At zero the arm hangs straight down (device +z), the palm faces the body midline and
the thumb points forwards (-y). The tool point is the grip centre, ``grip_m`` beyond the wrist
along the hand; it is what the handle follows.

The DH tables were derived from those joint axes (docs/dev/conventions.md gives the axes); the
tests check them against the anatomy by rotating the arm with Rodrigues' formula, and check that
the right arm is the mirror image of the left (x -> -x about the body midline) for any angles.
The base transform places the shoulder at :meth:`rehabarm.model.bench.Setup.shoulder_position_m`,
which is Eq 1-2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rehabarm.model.bench import Setup
from rehabarm.model.kinematics import DHChain
from rehabarm.model.subject import JOINTS, Side, Subject, check_side

__all__ = ["ArmModel", "arm_model"]

_H = np.pi / 2

# Rotation from the device frame to DH frame 0: x0 = +z (the hanging arm), y0 = -y (forwards),
# z0 = +x (the flexion axis). Columns are the DH axes in device coordinates.
_R_BASE = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])

# alpha [rad] and offset [rad] per joint; a and d are filled from the segment lengths.
_ALPHA = {
    "left": (-_H, _H, -_H, _H, -_H, -_H, 0.0),
    "right": (_H, _H, _H, -_H, -_H, _H, 0.0),
}
_OFFSET = {
    "left": (0.0, _H, _H, 0.0, _H, -_H, 0.0),
    "right": (0.0, -_H, -_H, 0.0, -_H, _H, 0.0),
}
# sign of d for the upper-arm (joint 3) and forearm (joint 5) links: the right chain's
# rotation axes point the other way along the segments.
_D_SIGN = {"left": 1.0, "right": -1.0}


@dataclass(frozen=True)
class ArmModel:
    """One arm of one subject at one bench: an immutable DH chain in the device frame.

    Attributes
    ----------
    side : {"left", "right"}
    chain : DHChain
        7 revolute joints, limits from the subject's ranges of motion, base at the shoulder
        (device frame), tool at the grip centre. ``chain.positions(q)`` gives hand positions in
        the device frame [m].
    joint_names : tuple of str
    """

    side: Side
    chain: DHChain
    joint_names: tuple[str, ...] = tuple(name for name, _ in JOINTS)

    @property
    def shoulder_m(self) -> np.ndarray:
        """Shoulder joint centre in the device frame [m], shape (3,)."""
        return np.array(self.chain.base[:3, 3])


def arm_model(subject: Subject, setup: Setup, side: str) -> ArmModel:
    """Build the arm of `side` for `subject` at `setup` (Eq 1-4 of Miao et al. 2024).

    Examples
    --------
    >>> import numpy as np
    >>> from rehabarm.model.subject import Subject
    >>> from rehabarm.model.bench import Setup
    >>> arm = arm_model(Subject(height_mm=1765), Setup(), "left")
    >>> hand = arm.chain.positions(np.zeros(7))      # arm hanging straight down
    >>> np.round(hand - arm.shoulder_m, 4).tolist()
    [0.0, 0.0, 0.6812]
    """
    s = check_side(side)
    sign = _D_SIGN[s]
    d = (0.0, 0.0, sign * subject.upper_arm_m, 0.0, sign * subject.forearm_m, 0.0, 0.0)
    a = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, subject.grip_m)
    base = np.eye(4)
    base[:3, :3] = _R_BASE
    base[:3, 3] = setup.shoulder_position_m(s, subject)
    chain = DHChain(
        alpha=_ALPHA[s], a=a, d=d, offset=_OFFSET[s], qlim=subject.joint_limits_rad(s), base=base
    )
    return ArmModel(side=s, chain=chain)
