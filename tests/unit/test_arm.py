"""The 7-DOF arm against an independent model: products of exponentials about anatomical axes.

The DH tables of rehabarm.model.arm were derived by hand; here the same arm is written as rotations
about the joint axes of the zero pose (arm hanging, palm to the midline, thumb forwards), each
through its joint centre, composed with scipy's rotations. The two must agree for any angles.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rehabarm import Setup, Subject, arm_model

# joint axes of the left arm at zero (device frame: x right, y towards the subject, z down),
# and which joint centre each passes through: 0 shoulder, 1 elbow, 2 wrist
LEFT_AXES = [
    ((1, 0, 0), 0),  # shoulder flexion: about the lateral axis, forwards = -y
    ((0, -1, 0), 0),  # abduction: about the forward axis, outwards = -x for the left arm
    ((0, 0, 1), 0),  # internal rotation: about the upper arm
    ((1, 0, 0), 1),  # elbow flexion
    ((0, 0, 1), 1),  # pronation: about the forearm
    ((0, 1, 0), 2),  # wrist flexion: towards the palm (the palm faces the midline)
    ((1, 0, 0), 2),  # radial deviation: towards the thumb (forwards)
]


def mirror_axis(w: tuple[int, int, int]) -> tuple[int, int, int]:
    """A rotation axis under the reflection x -> -x (a pseudo-vector: -M w)."""
    return (w[0], -w[1], -w[2])


def poe_positions(subject: Subject, side: str, q: np.ndarray) -> np.ndarray:
    lu, lf, lg = subject.upper_arm_m, subject.forearm_m, subject.grip_m
    centres = [np.zeros(3), np.array([0, 0, lu]), np.array([0, 0, lu + lf])]
    axes = [(mirror_axis(w) if side == "right" else w, c) for w, c in LEFT_AXES]
    x = np.tile([0.0, 0.0, lu + lf + lg], (len(q), 1))
    for i in range(6, -1, -1):
        w, c = axes[i]
        rot = Rotation.from_rotvec(np.outer(q[:, i], w))
        x = rot.apply(x - centres[c]) + centres[c]
    return x


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("height_mm", [1500.0, 1765.0, 1950.0])
def test_dh_arm_equals_products_of_exponentials(side: str, height_mm: float) -> None:
    subject = Subject(height_mm=height_mm)
    arm = arm_model(subject, Setup(), side)
    rng = np.random.default_rng(int(height_mm))
    q = rng.uniform(-np.pi, np.pi, (500, 7))
    got = arm.chain.positions(q) - arm.shoulder_m
    np.testing.assert_allclose(got, poe_positions(subject, side, q), atol=1e-12)


def test_right_arm_is_the_mirror_of_the_left() -> None:
    subject, setup = Subject(height_mm=1765), Setup()
    left, right = arm_model(subject, setup, "left"), arm_model(subject, setup, "right")
    q = np.random.default_rng(5).uniform(-np.pi, np.pi, (1000, 7))
    mirrored = left.chain.positions(q) * [-1, 1, 1]
    np.testing.assert_allclose(right.chain.positions(q), mirrored, atol=1e-12)


def test_anatomy_of_single_joint_motions() -> None:
    subject = Subject(height_mm=1765)
    arm = arm_model(subject, Setup(), "left")
    reach = subject.upper_arm_m + subject.forearm_m + subject.grip_m
    h = np.pi / 2

    def hand(**angles: float) -> np.ndarray:
        q = np.zeros(7)
        for name, value in angles.items():
            q[arm.joint_names.index(name)] = value
        return arm.chain.positions(q) - arm.shoulder_m

    np.testing.assert_allclose(hand(), [0, 0, reach], atol=1e-12)  # hanging down (+z)
    np.testing.assert_allclose(hand(shoulder_flexion=h), [0, -reach, 0], atol=1e-12)
    np.testing.assert_allclose(hand(shoulder_abduction=h), [-reach, 0, 0], atol=1e-12)
    fore = subject.forearm_m + subject.grip_m
    elbow = hand(elbow_flexion=h)
    np.testing.assert_allclose(elbow, [0, -fore, subject.upper_arm_m], atol=1e-12)
    # internal rotation swings the flexed forearm to the midline (+x for the left arm)
    inward = hand(elbow_flexion=h, shoulder_rotation=h)
    np.testing.assert_allclose(inward, [fore, 0, subject.upper_arm_m], atol=1e-12)


def test_joint_limits_come_from_the_subject() -> None:
    subject = Subject.from_mapping(
        {"height_mm": 1765, "rom": {"right": {"elbow_flexion_deg": [10, 100]}}}
    )
    arm = arm_model(subject, Setup(), "right")
    assert arm.chain.qlim is not None
    np.testing.assert_allclose(np.rad2deg(arm.chain.qlim[3]), [10, 100])


def test_shoulder_at_eq_1_2_position() -> None:
    subject, setup = Subject(height_mm=1750), Setup()
    for side in ("left", "right"):
        arm = arm_model(subject, setup, side)
        np.testing.assert_allclose(arm.shoulder_m, setup.shoulder_position_m(side, subject))
