"""DHChain against roboticstoolbox-python (the peer), and its input checks."""

from __future__ import annotations

import numpy as np
import pytest
import roboticstoolbox as rtb
from spatialmath import SE3

from rehabarm import DHChain, InputError


def random_se3(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = q, rng.uniform(-1, 1, 3)
    return t


def random_chain(rng: np.random.Generator, n: int) -> tuple[DHChain, rtb.DHRobot]:
    alpha, offset = rng.uniform(-np.pi, np.pi, (2, n))
    a, d = rng.uniform(-0.5, 0.5, (2, n))
    base, tool = random_se3(rng), random_se3(rng)
    ours = DHChain(alpha, a, d, offset, base=base, tool=tool)
    links = [rtb.RevoluteDH(d=d[i], a=a[i], alpha=alpha[i], offset=offset[i]) for i in range(n)]
    peer = rtb.DHRobot(links, base=SE3(base, check=False), tool=SE3(tool, check=False))
    return ours, peer


@pytest.mark.parametrize("n", [1, 2, 3, 6, 7, 9])
def test_forward_equals_roboticstoolbox(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(5):
        ours, peer = random_chain(rng, n)
        q = rng.uniform(-2 * np.pi, 2 * np.pi, (40, n))
        t = ours.forward(q)
        assert t.shape == (40, 4, 4)
        expected = np.stack([peer.fkine(qi).A for qi in q])
        np.testing.assert_allclose(t, expected, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours.positions(q), expected[:, :3, 3], rtol=0, atol=1e-9)


def test_single_configuration_shapes() -> None:
    chain = DHChain([0.1, 0.2], [0.3, 0.4], [0.0, 0.1], [0.0, 0.0])
    assert chain.forward([0.1, 0.2]).shape == (4, 4)
    assert chain.positions([0.1, 0.2]).shape == (3,)
    np.testing.assert_allclose(chain.forward([[0.1, 0.2]])[0], chain.forward([0.1, 0.2]))


def test_planar_two_link_closed_form() -> None:
    l1, l2 = 0.3, 0.25
    chain = DHChain([0, 0], [l1, l2], [0, 0], [0, 0])
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (100, 2))
    x = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 0] + q[:, 1])
    y = l1 * np.sin(q[:, 0]) + l2 * np.sin(q[:, 0] + q[:, 1])
    np.testing.assert_allclose(chain.positions(q), np.column_stack([x, y, 0 * x]), atol=1e-12)


def test_first_joint_lever_reconstructs_the_tool_point() -> None:
    rng = np.random.default_rng(8)
    ours, _ = random_chain(rng, 7)
    q = rng.uniform(-3, 3, (50, 7))
    lever = ours.first_joint_lever(q[:, 1:])
    theta = q[:, 0] + ours.offset[0]
    c, s = np.cos(theta), np.sin(theta)
    frame0 = np.column_stack(
        [c * lever[:, 0] - s * lever[:, 1], s * lever[:, 0] + c * lever[:, 1], lever[:, 2]]
    )
    world = frame0 @ ours.base[:3, :3].T + ours.base[:3, 3]
    np.testing.assert_allclose(world, ours.positions(q), atol=1e-12)


def test_limits() -> None:
    chain = DHChain([0, 0], [1, 1], [0, 0], [0, 0], qlim=[[-1, 1], [0, 2]])
    assert chain.within_limits([[0, 1], [0, 3], [-1, 0]]).tolist() == [True, False, True]
    assert DHChain([0], [1], [0], [0]).within_limits([[100.0]]).tolist() == [True]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"alpha": [], "a": [], "d": [], "offset": []}, "at least one joint"),
        ({"alpha": [0, 0], "a": [1], "d": [0, 0], "offset": [0, 0]}, "a: expected 2 values"),
        ({"alpha": [0, np.nan], "a": [1, 1], "d": [0, 0], "offset": [0, 0]}, "finite"),
        ({"alpha": [0], "a": [1], "d": [0], "offset": [0], "qlim": [[1, -1]]}, "min <= max"),
        ({"alpha": [0], "a": [1], "d": [0], "offset": [0], "qlim": [0, 1, 2]}, "shape (1, 2)"),
        ({"alpha": [0], "a": [1], "d": [0], "offset": [0], "base": np.ones((4, 4))}, "SE(3)"),
        ({"alpha": [0], "a": [1], "d": [0], "offset": [0], "tool": np.eye(3)}, "4x4"),
    ],
)
def test_bad_chains_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        DHChain(**kwargs)


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros((4, 3)), r"expected shape \(N, 2\)"),
        (np.zeros((2, 2, 2)), r"expected shape \(N, 2\)"),
        ([[0.0, np.nan]], "finite"),
        ([[0.0, np.inf]], "finite"),
    ],
)
def test_bad_joint_arrays_are_refused(q: object, message: str) -> None:
    chain = DHChain([0, 0], [1, 1], [0, 0], [0, 0])
    with pytest.raises(InputError, match=message):
        chain.forward(q)
    with pytest.raises(InputError, match=message):
        chain.positions(q)
