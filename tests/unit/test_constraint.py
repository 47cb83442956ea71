"""The repulsive field against a shapely oracle, the curvature closed form, the eta learner."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

from rehabarm.errors import BoundaryError, InputError
from rehabarm.field.learning import EtaLearner
from rehabarm.field.repulsive import (
    RepulsiveField,
    force_line,
    interior_reference,
    max_curvature_distance_m,
)
from strategies import points, polygons

SQUARE = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
C_SHAPE = np.array(
    [
        [0.2, 0.2],
        [-0.2, 0.2],
        [-0.2, -0.2],
        [0.2, -0.2],
        [0.2, -0.12],
        [-0.1, -0.12],
        [-0.1, 0.12],
        [0.2, 0.12],
    ]
)


def oracle_obstacle(poly: Polygon, c: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, bool]:
    """The nearest intersection of the line through c and p with the boundary (shapely)."""
    u = p - c
    n = np.linalg.norm(u)
    u = u / n if n > 0 else np.array([1.0, 0.0])
    span = 10.0 * (1.0 + np.ptp(np.asarray(poly.exterior.coords), axis=0).max())
    hits = poly.exterior.intersection(LineString([c - span * u, c + span * u]))
    points = np.array([g.coords[0] for g in getattr(hits, "geoms", [hits])])
    best = points[np.argmin(np.linalg.norm(points - p, axis=1))]
    return best, bool(poly.covers(Point(p)))


def oracle_force(field: RepulsiveField, p: np.ndarray, o: np.ndarray, inside: bool) -> np.ndarray:
    d = np.linalg.norm(p - o)
    eta, d0, gain = field.eta, field.d0_m, field.gain_nm

    def magnitude(x: float) -> float:
        return 0.0 if x > d0 else gain * 2 * eta * x * np.exp(-eta * x * x)

    if d == 0:
        return np.zeros(2)
    if inside:
        return magnitude(d) * (p - o) / d
    return magnitude(min(d, 1 / np.sqrt(2 * eta), d0)) * (o - p) / d


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    polygons(),
    st.lists(points, min_size=1, max_size=20),
    st.floats(100, 2000),
    st.floats(0.02, 0.2),
)
def test_field_equals_the_shapely_oracle(
    case: tuple[np.ndarray, np.ndarray], pts: list[np.ndarray], eta: float, d0: float
) -> None:
    v, ref = case
    field = RepulsiveField(v, eta, d0_m=d0, reference_m=ref)
    p = np.array(pts)
    q = field.query(p)
    poly = Polygon(v)
    for i in range(len(p)):
        o, inside = oracle_obstacle(poly, ref, p[i])
        np.testing.assert_allclose(q.obstacle_m[i], o, atol=1e-9)
        if poly.exterior.distance(Point(p[i])) > 1e-9:  # on the boundary, either is right
            assert q.inside[i] == inside
        assert q.distance_m[i] == pytest.approx(np.linalg.norm(p[i] - o), abs=1e-9)
        np.testing.assert_allclose(
            q.force_n[i], oracle_force(field, p[i], o, inside), atol=1e-9 * (1 + eta)
        )


def test_square_closed_form() -> None:
    field = RepulsiveField(SQUARE, 400.0)
    np.testing.assert_allclose(field.reference_m, [0, 0], atol=1e-12)
    d = np.array([0.0, 0.01, 0.03, 0.05, 0.0999, 0.1001])
    p = np.column_stack([0.3 - d, np.zeros_like(d)])
    expected = np.where(d <= 0.1, 2 * 400 * d * np.exp(-400 * d**2), 0.0)
    np.testing.assert_allclose(-field.force(p)[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(field.potential(p), np.where(d <= 0.1, np.exp(-400 * d**2), 0))
    assert field.peak_distance_m == pytest.approx(1 / np.sqrt(800))
    peak = field.force([[0.3 - field.peak_distance_m, 0.0]])[0, 0]
    assert -peak == pytest.approx(np.sqrt(800) * np.exp(-0.5))  # 17.2 N, paper notes
    assert field.peak_force_n == pytest.approx(-peak, rel=1e-12)  # the field's own figure


def test_outside_force_points_back_and_crossing_is_reported() -> None:
    field = RepulsiveField(SQUARE, 400.0)
    p = np.array([[0.32, 0.0], [0.0, -0.5], [1.0, 1.0]])
    q = field.query(p)
    assert not q.inside.any()
    inwards = np.einsum("ij,ij->i", q.force_n, q.obstacle_m - p)
    assert (inwards > 0).all()
    peak = np.sqrt(800) * np.exp(-0.5)
    # 20 mm out: as 20 mm in; beyond the peak distance (35 mm): the peak, however far
    expected = [2 * 400 * 0.02 * np.exp(-400 * 0.02**2), peak, peak]
    assert np.linalg.norm(q.force_n, axis=1) == pytest.approx(expected)
    assert (field.signed_distance(p) < 0).all()


def test_c_shape_reference_and_crossings() -> None:
    ref = interior_reference(C_SHAPE)
    poly = Polygon(C_SHAPE)
    assert not poly.contains(poly.centroid)  # the centroid lies in the gap
    assert poly.contains(Point(ref))
    field = RepulsiveField(C_SHAPE, 530.0)
    np.testing.assert_allclose(field.reference_m, ref)
    p = np.array([[0.1, 0.17], [0.15, 0.0], [0.19, -0.19]])
    q = field.query(p)
    for i in range(len(p)):
        o, inside = oracle_obstacle(poly, ref, p[i])
        np.testing.assert_allclose(q.obstacle_m[i], o, atol=1e-12)
        assert q.inside[i] == inside
    assert q.inside.tolist() == [True, False, True]


def test_workspace_field() -> None:
    from rehabarm import Setup, Subject, build_workspace

    ws = build_workspace(Subject(height_mm=1765), Setup(), "left", samples=20_000)
    field = RepulsiveField.from_workspace(ws, 530.0)
    np.testing.assert_allclose(field.reference_m, ws.centroid_m)
    # the paper's targets lie within d0 of the boundary: "repulsive forces appear only if the
    # handles approach the targets" (section 3.2); they push inwards, below the peak
    targets = np.array([[-0.4, 0.2], [-0.23, 0.05]])
    q = field.query(targets)
    assert q.inside.all()
    assert (np.einsum("ij,ij->i", q.force_n, targets - q.obstacle_m) >= 0).all()
    assert (np.linalg.norm(q.force_n, axis=1) <= np.sqrt(2 * 530) * np.exp(-0.5) + 1e-9).all()


@pytest.mark.parametrize(
    ("boundary", "kind"),
    [
        ([[0, 0], [1, 0]], "TooFewVertices"),
        ([[0, 0], [1, 0], [2, 0]], "ZeroArea"),
        ([[0, 0], [3, 0], [3, 1], [1, -1]], "SelfIntersecting"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "RepeatedVertex"),
        ([[0, 0], [1, np.nan], [0, 1]], "NonFiniteVertex"),
    ],
)
def test_degenerate_boundaries(boundary: list, kind: str) -> None:
    with pytest.raises(BoundaryError) as info:
        RepulsiveField(np.array(boundary, dtype=float), 400.0)
    assert info.value.kind == kind
    assert isinstance(info.value, ValueError)


def test_self_intersection_names_the_edges() -> None:
    with pytest.raises(BoundaryError, match="edges 0 and 2 intersect") as info:
        RepulsiveField(np.array([[0, 0], [3, 0], [3, 1], [1, -1]], dtype=float), 400.0)
    assert info.value.details == {"first": 0, "second": 2}


def test_reference_outside_is_refused() -> None:
    with pytest.raises(BoundaryError) as info:
        RepulsiveField(C_SHAPE, 400.0, reference_m=[0.1, 0.0])
    assert info.value.kind == "ReferenceOutside"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"eta": 0.0}, "eta_per_m2 = 0"),
        ({"eta": -400.0}, "eta_per_m2 = -400"),
        ({"eta": np.nan}, "eta_per_m2 = NaN"),
        ({"eta": 400.0, "d0_m": 0.0}, "d0_m = 0"),
        ({"eta": 400.0, "d0_m": np.inf}, "d0_m = inf"),
        ({"eta": 400.0, "gain_nm": -1.0}, "gain_nm = -1"),
    ],
)
def test_bad_parameters(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        RepulsiveField(SQUARE, **kwargs)


def test_non_finite_positions_are_errors_naming_the_row() -> None:
    field = RepulsiveField(SQUARE, 400.0)
    with pytest.raises(InputError, match="points_m row 2"):
        field.force([[0.0, 0.0], [0.1, 0.1], [np.nan, 0.0]])
    with pytest.raises(InputError, match="row 0"):
        field.potential([[np.inf, 0.0]])
    with pytest.raises(InputError, match=r"shape \(N, 2\)"):
        field.force(np.zeros((3, 3)))


@pytest.mark.parametrize(("eta", "expected_mm"), [(400.0, 35.4), (530.0, 30.7), (560.0, 29.9)])
def test_max_curvature_distance_matches_the_closed_form(eta: float, expected_mm: float) -> None:
    field = RepulsiveField(SQUARE, eta)
    d_mm = max_curvature_distance_m(field) * 1e3
    assert d_mm == pytest.approx(expected_mm, abs=0.06)
    assert d_mm == pytest.approx(1e3 / np.sqrt(2 * eta), abs=0.05)


def test_force_line_is_eq_9_along_a_ray() -> None:
    field = RepulsiveField(SQUARE, 400.0)
    line = force_line(field, direction_rad=0.0)
    d = line.distance_m
    np.testing.assert_allclose(line.force_n, 800 * d * np.exp(-400 * d**2), atol=1e-9)
    # curvature of the closed form F(d) = 2 eta d exp(-eta d^2), away from the ends
    f1 = 800 * np.exp(-400 * d**2) * (1 - 800 * d**2)
    f2 = -4 * 400**2 * d * np.exp(-400 * d**2) * (3 - 800 * d**2)
    exact = f2 / (1 + f1**2) ** 1.5
    inner = slice(5, -5)
    np.testing.assert_allclose(line.curvature[inner], exact[inner], rtol=2e-3, atol=1e-3)


# --- EtaLearner (Eq 8, 11) -------------------------------------------------------------------


def test_paper_arithmetic_and_stop() -> None:
    learner = EtaLearner()  # eta0 400, d_eta 30, rate 0.5, epsilon 30 mm
    far = np.full(50, -0.01)  # 10 mm outside: 45 mm from ^C d, never converges
    for k in range(1, 8):
        decision = learner.update(far)
        assert not decision.converged
        assert decision.eta == pytest.approx(400 + 15 * (k - 1))
        assert learner.eta_ == pytest.approx(400 + 15 * k)
    # a round within epsilon of ^C d converges and eta stops there
    eta = learner.eta_
    near = np.full(50, 1 / np.sqrt(2 * eta) + 0.01)
    stop = learner.update(near)
    assert stop.converged
    assert stop.eta_next == stop.eta == eta
    # later rounds keep it, whatever they show (the paper's rule stops learning)
    assert learner.update(far).eta_next == eta
    assert [d.round for d in learner.history_] == list(range(9))


def test_deviation_is_eq_11() -> None:
    learner = EtaLearner()
    d = np.array([0.01, 0.02, 0.05, -0.005])
    decision = learner.update(d)
    target = 1 / np.sqrt(800)
    assert decision.target_distance_m == pytest.approx(target)
    assert decision.deviation_m == pytest.approx(np.mean(np.abs(target - d)))
    assert decision.converged == (decision.deviation_m < 0.03)


def test_signed_rule_grows_and_shrinks() -> None:
    learner = EtaLearner(rule="signed", epsilon_m=0.005)
    assert learner.update(np.full(10, 0.0)).eta_next == 415.0  # nearer the edge: grow
    assert learner.update(np.full(10, 0.09)).eta_next == 400.0  # further in: shrink
    learner.update(np.full(10, 1 / np.sqrt(800)))
    assert learner.history_[-1].converged
    assert learner.update(np.full(10, 0.0)).eta_next == 415.0  # keeps learning


def test_learner_uses_the_field_numerically_when_given() -> None:
    field = RepulsiveField(SQUARE, 400.0)
    numeric = EtaLearner(field=field).update(np.full(10, 0.02))
    closed = EtaLearner().update(np.full(10, 0.02))
    assert numeric.target_distance_m == pytest.approx(closed.target_distance_m, abs=5e-5)


def test_bad_rounds_are_refused_and_leave_the_learner_as_it_was() -> None:
    learner = EtaLearner()
    learner.update(np.full(5, 0.0))
    before = list(learner.history_)
    for bad, message in [
        ([], "no samples"),
        ([0.01, np.nan], "sample 1 is not finite"),
        ([np.inf], "sample 0"),
    ]:
        with pytest.raises(InputError, match=message):
            learner.update(bad)
    assert learner.history_ == before
    assert learner.eta_ == 415.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"eta0": -1.0}, "eta0"),
        ({"d_eta": 0.0}, "d_eta"),
        ({"rate": 1.5}, "rate"),
        ({"epsilon_m": 0.0}, "epsilon_m"),
        ({"rule": "other"}, "rule"),
    ],
)
def test_bad_learner_settings(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        EtaLearner(**kwargs)
