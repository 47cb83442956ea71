"""Invariants of the repulsive field on random simple polygons, convex and not (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rehabarm.field.repulsive import RepulsiveField
from strategies import points, polygons

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True)


@SETTINGS
@given(polygons(), points, st.floats(100, 2000), st.floats(0.02, 0.2))
def test_zero_beyond_d0_and_inwards_within(case, p, eta, d0) -> None:  # type: ignore[no-untyped-def]
    v, ref = case
    field = RepulsiveField(v, eta, d0_m=d0, reference_m=ref)
    q = field.query(p[None, :])
    f, o, d, inside = q.force_n[0], q.obstacle_m[0], q.distance_m[0], q.inside[0]
    assert np.isfinite(f).all()
    if inside and d > d0:
        np.testing.assert_array_equal(f, 0.0)
        assert q.potential[0] == 0.0
    elif d > 1e-9:
        along = float(np.dot(f, p - o))
        assert along > 0 if inside else along < 0  # away from O inside, back to O outside


@SETTINGS
@given(polygons(), st.floats(0, 2 * np.pi), st.floats(100, 2000))
def test_force_grows_towards_the_boundary_up_to_the_peak(case, angle, eta) -> None:  # type: ignore[no-untyped-def]
    v, ref = case
    field = RepulsiveField(v, eta, d0_m=0.1, reference_m=ref)
    u = np.array([np.cos(angle), np.sin(angle)])
    o, _ = field.obstacle(ref + 1e-6 * u)
    depth = float(np.linalg.norm(o[0] - ref))
    d_star = field.peak_distance_m
    d = np.linspace(min(0.1, depth), d_star, 60)
    d = d[d < depth]
    q = field.query(o[0] - d[:, None] * u)
    # only the stretch where this ray's first crossing stays the obstacle
    same = np.linalg.norm(q.obstacle_m - o[0], axis=1) < 1e-9
    magnitude = np.linalg.norm(q.force_n, axis=1)[same]
    assert np.all(np.diff(magnitude) >= -1e-9)


@SETTINGS
@given(polygons(), points, st.floats(100, 2000))
def test_force_is_minus_the_gradient_of_u_with_the_obstacle_fixed(case, p, eta) -> None:  # type: ignore[no-untyped-def]
    v, ref = case
    field = RepulsiveField(v, eta, d0_m=0.1, reference_m=ref)
    q = field.query(p[None, :])
    d = q.distance_m[0]
    if not q.inside[0] or not 1e-6 < d < 0.1 - 1e-6:
        return
    o = q.obstacle_m[0]

    def u(x: np.ndarray) -> float:
        return float(np.exp(-eta * np.sum((x - o) ** 2)))

    h = 1e-7
    grad = np.array([(u(p + h * e) - u(p - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(q.force_n[0], -grad, rtol=1e-5, atol=1e-6)
