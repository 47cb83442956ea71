"""Hypothesis strategies shared by the test files."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from rehabarm.field.repulsive import interior_reference

points = st.tuples(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7)).map(np.array)


@st.composite
def polygons(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Random simple polygons, convex or not, with a random interior reference point."""
    n = draw(st.integers(3, 30))
    if draw(st.booleans()):  # a star: random radii at equal angles (non-convex in general)
        radii = np.array(draw(st.lists(st.floats(0.1, 0.5), min_size=n, max_size=n)))
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
        v = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    else:  # convex: the hull of random points
        pts = np.array(
            draw(
                st.lists(
                    st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
                    min_size=max(n, 3),
                    max_size=max(n, 3),
                )
            )
        )
        hull = shapely.MultiPoint(pts).convex_hull
        if hull.geom_type != "Polygon" or hull.area < 1e-3:
            v = np.array([[-0.3, -0.3], [0.3, -0.3], [0.0, 0.3]])
        else:
            v = np.asarray(hull.exterior.coords)[:-1]
    poly = Polygon(v)
    fx, fy = draw(st.floats(0, 1)), draw(st.floats(0, 1))
    x0, y0, x1, y1 = poly.bounds
    ref = np.array([x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)])
    if not poly.contains(Point(ref)) or poly.exterior.distance(Point(ref)) < 1e-4:
        ref = interior_reference(v)
    return v, ref
