"""Invariants of DH chains on random tables (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rehabarm import DHChain

angles = st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False)
lengths = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def chains_and_q(draw: st.DrawFn) -> tuple[DHChain, np.ndarray]:
    n = draw(st.integers(1, 8))
    alpha = draw(arrays(float, n, elements=angles))
    offset = draw(arrays(float, n, elements=angles))
    a = draw(arrays(float, n, elements=lengths))
    d = draw(arrays(float, n, elements=lengths))
    q = draw(arrays(float, (draw(st.integers(1, 20)), n), elements=angles))
    return DHChain(alpha, a, d, offset), q


@settings(max_examples=200, deadline=None, derandomize=True)
@given(chains_and_q())
def test_transforms_stay_in_se3(case: tuple[DHChain, np.ndarray]) -> None:
    chain, q = case
    t = chain.forward(q)
    r = t[:, :3, :3]
    np.testing.assert_allclose(
        r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_array_equal(t[:, 3], np.broadcast_to([0, 0, 0, 1], (len(q), 4)))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(chains_and_q())
def test_positions_equal_forward_translation(case: tuple[DHChain, np.ndarray]) -> None:
    chain, q = case
    np.testing.assert_allclose(chain.positions(q), chain.forward(q)[:, :3, 3], atol=1e-12)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(chains_and_q())
def test_reach_is_bounded_by_link_lengths(case: tuple[DHChain, np.ndarray]) -> None:
    chain, q = case
    bound = np.sum(np.hypot(chain.a, chain.d)) + 1e-12
    assert np.all(np.linalg.norm(chain.positions(q), axis=1) <= bound)
