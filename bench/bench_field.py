"""One repulsive-field query for both handles: the Rust core beside shapely, in one run.

The query is what the 1 kHz loop does for each handle every tick: the obstacle point of Eq 5-6
(where the line through the boundary's centre and the handle meets the boundary, nearest the
handle), the distance to it, inside or out, and the force of Eq 7. The boundary has 1,000
vertices (a noisy star, about 0.3 m across), one per handle, the right the mirror of the left.

* **rehabarm core**: the criterion benchmark ``crates/rehabarm-core/benches/field.rs``
  (``cargo bench``), median time of one query of both handles, read from criterion's
  ``estimates.json``.
* **shapely** (the peer a Python user would pick): the same query with shapely 2 from Python:
  a LineString through the centre and the handle, its intersection with the boundary ring, the
  nearest intersection, ``covers`` for inside, the force from the same formula. Median over
  individual queries.
* **numpy** (the plain implementation): the same query vectorised over the 1,000 edges with
  numpy (line-segment crossings, the nearest, crossing parity for inside). Median over queries.
* For reference, rehabarm's vectorised Python API (``RepulsiveField.query``) per point.

Before timing, the shapely and numpy queries and the core are checked to agree to 1e-9 m on
200 points.
Run: ``make bench`` or ``.venv/bin/python bench/bench_field.py``. Figures go to stdout and
``bench/results/field.json``.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

import benchlib
from rehabarm.field.repulsive import RepulsiveField

BENCH_ID = "field_query_both_handles_1000_vertices"
ETA, D0 = 530.0, 0.1
SEED = 0


def star(n: int = 1000) -> np.ndarray:
    """The boundary of crates/rehabarm-core/benches/field.rs: r = 0.3 + 0.05 sin(7 i)."""
    i = np.arange(n)
    a = 2 * np.pi * i / n
    r = 0.3 + 0.05 * np.sin(i * 7.0)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def queries(n: int) -> np.ndarray:
    """Handle positions over all directions, 0.15-0.40 m from the centre (in and out)."""
    k = np.arange(n)
    a = k * 2.399963
    r = 0.15 + 0.25 * ((k * 37 % 101) / 100.0)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def shapely_query(poly: Polygon, ring: LineString, centre: np.ndarray, p: np.ndarray) -> tuple:
    """Obstacle, distance, inside and force of one handle, with shapely."""
    u = p - centre
    u = u / np.linalg.norm(u)
    hits = ring.intersection(LineString([centre - 2.0 * u, centre + 2.0 * u]))
    pts = np.array([g.coords[0] for g in getattr(hits, "geoms", [hits])])
    o = pts[np.argmin(np.linalg.norm(pts - p, axis=1))]
    d = float(np.linalg.norm(p - o))
    inside = poly.covers(Point(p))
    if inside:
        m = 0.0 if d > D0 else 2 * ETA * d * np.exp(-ETA * d * d)
        f = m * (p - o) / d if d > 0 else np.zeros(2)
    else:
        x = min(d, 1 / np.sqrt(2 * ETA), D0)
        f = 2 * ETA * x * np.exp(-ETA * x * x) * (o - p) / d
    return o, d, inside, f


def numpy_query(v: np.ndarray, centre: np.ndarray, p: np.ndarray) -> tuple:
    """Obstacle, distance, inside and force of one handle, numpy over all edges."""
    a, b = v, np.roll(v, -1, axis=0)
    u = (p - centre) / np.linalg.norm(p - centre)
    sa = u[0] * (a[:, 1] - centre[1]) - u[1] * (a[:, 0] - centre[0])
    sb = u[0] * (b[:, 1] - centre[1]) - u[1] * (b[:, 0] - centre[0])
    cross = (sa > 0) != (sb > 0)
    t = sa[cross] / (sa[cross] - sb[cross])
    x = a[cross] + t[:, None] * (b[cross] - a[cross])
    s = (x - centre) @ u
    s_p = float(np.linalg.norm(p - centre))
    k = int(np.argmin(np.abs(s - s_p)))
    o = x[k]
    d = float(np.linalg.norm(p - o))
    inside = bool(np.count_nonzero(s > s_p) % 2)
    m = 0.0 if d > D0 else 2 * ETA * d * np.exp(-ETA * d * d)
    if not inside:
        x_cap = min(d, 1 / np.sqrt(2 * ETA), D0)
        m = -2 * ETA * x_cap * np.exp(-ETA * x_cap * x_cap)
    return o, d, inside, m * (p - o) / d if d > 0 else np.zeros(2)


def numpy_median_ns(vs: list[np.ndarray], points: np.ndarray) -> float:
    times = []
    for p in points:
        t0 = time.perf_counter_ns()
        numpy_query(vs[0], np.zeros(2), p)
        numpy_query(vs[1], np.zeros(2), np.array([-p[0], p[1]]))
        times.append(time.perf_counter_ns() - t0)
    return float(statistics.median(times))


def check(left: RepulsiveField, poly: Polygon, points: np.ndarray) -> float:
    q = left.query(points)
    worst = 0.0
    ring = poly.exterior
    v = left.boundary_m
    for i, p in enumerate(points):
        o, _, inside, f = shapely_query(poly, ring, left.reference_m, p)
        o2, _, inside2, f2 = numpy_query(v, left.reference_m, p)
        assert inside == inside2 == q.inside[i], f"inside differs at {p}"
        worst = max(worst, float(np.abs(o2 - o).max()), float(np.abs(f2 - f).max()) / (2 * ETA))
        worst = max(
            worst,
            float(np.abs(o - q.obstacle_m[i]).max()),
            float(np.abs(f - q.force_n[i]).max()) / (2 * ETA),
        )
    if worst > 1e-9:
        sys.exit(f"shapely and the core disagree by {worst:.2e} m: not the same query")
    return worst


def rust_median_ns() -> float:
    cmd = [
        "cargo",
        "bench",
        "-q",
        "-p",
        "rehabarm-core",
        "--bench",
        "field",
        "--",
        "--warm-up-time",
        "1",
        "--measurement-time",
        "4",
        BENCH_ID,
    ]
    subprocess.run(cmd, cwd=benchlib.REPO, check=True, capture_output=True, text=True)
    estimates = benchlib.REPO / "target" / "criterion" / BENCH_ID / "new" / "estimates.json"
    return float(json.loads(estimates.read_text())["median"]["point_estimate"])


def shapely_median_ns(polys: list[Polygon], centres: list[np.ndarray], points: np.ndarray) -> float:
    rings = [p.exterior for p in polys]
    times = []
    for p in points:
        t0 = time.perf_counter_ns()
        shapely_query(polys[0], rings[0], centres[0], p)
        shapely_query(polys[1], rings[1], centres[1], np.array([-p[0], p[1]]))
        times.append(time.perf_counter_ns() - t0)
    return float(statistics.median(times))


def python_api_ns_per_point(left: RepulsiveField, right: RepulsiveField, n: int) -> float:
    pts = queries(n)
    mirrored = pts * [-1, 1]
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter_ns()
        left.query(pts)
        right.query(mirrored)
        best = min(best, time.perf_counter_ns() - t0)
    return best / n


def main() -> None:
    v = star()
    right_v = v[::-1] * [-1, 1]
    left = RepulsiveField(v, ETA, d0_m=D0, reference_m=[0.0, 0.0])
    right = RepulsiveField(right_v, ETA, d0_m=D0, reference_m=[0.0, 0.0])
    polys = [Polygon(v), Polygon(right_v)]
    worst = check(left, polys[0], queries(200))
    rust = rust_median_ns()
    peer = shapely_median_ns(polys, [np.zeros(2), np.zeros(2)], queries(2000))
    plain = numpy_median_ns([v, right_v], queries(5000))
    api = python_api_ns_per_point(left, right, 100_000)
    record = {
        **benchlib.environment(),
        "shapely": shapely.__version__,
        "numpy": np.__version__,
        "agreement_m": worst,
        "rust_core_median_ns_both_handles": rust,
        "shapely_median_ns_both_handles": peer,
        "numpy_median_ns_both_handles": plain,
        "ratio_numpy_over_rust": plain / rust,
        "python_api_ns_per_point_both_handles": api,
        "ratio_shapely_over_rust": peer / rust,
        "goal_under_1_us": rust < 1000.0,
    }
    benchlib.write_results("field", record)
    print(
        f"field query, both handles, 1000-vertex boundary ({record['date']}, "
        f"OPENBLAS_CORETYPE {record['openblas_coretype']}); agreement {worst:.1e} m"
    )
    print(f"  rehabarm core (criterion median)      {rust:10.0f} ns")
    print(f"  shapely from Python (median)          {peer:10.0f} ns   ({peer / rust:.0f} x)")
    print(f"  numpy over all edges (median)         {plain:10.0f} ns   ({plain / rust:.0f} x)")
    print(f"  rehabarm Python API, vectorised       {api:10.0f} ns per point pair")
    print(f"goal < 1 us: {'met' if rust < 1000 else 'MISSED'}")


if __name__ == "__main__":
    main()
