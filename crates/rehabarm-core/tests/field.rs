//! The boundary geometry and the repulsive field: closed forms, properties, bad input.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use proptest::prelude::*;
use rehabarm_core::{repulsive, Boundary, CoreError, FieldParams, Polygon};

fn square() -> Polygon {
    let v = [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]];
    Polygon::new(&v, [0.0, 0.0]).expect("valid square")
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn square_obstacle_is_the_ray_crossing() {
    let sq = square();
    let o = sq.obstacle([0.1, 0.05]).expect("query");
    // the ray from the centre through (0.1, 0.05) leaves the square at x = 0.3, y = 0.15
    assert!(close(o.point[0], 0.3, 1e-15) && close(o.point[1], 0.15, 1e-15));
    assert!(close(
        o.distance,
        (0.2f64.powi(2) + 0.1f64.powi(2)).sqrt(),
        1e-15
    ));
    assert!(o.inside);
    let out = sq.obstacle([0.4, 0.2]).expect("query");
    assert!(!out.inside);
    assert!(close(out.point[0], 0.3, 1e-15) && close(out.point[1], 0.15, 1e-15));
}

#[test]
fn field_closed_form_on_a_square() {
    let sq = square();
    let params = FieldParams::new(400.0, 0.1, 1.0).expect("params");
    let d = 0.03;
    let s = repulsive(&sq, &params, [0.3 - d, 0.0]).expect("query");
    let magnitude = 2.0 * 400.0 * d * (-400.0 * d * d).exp();
    assert!(close(s.force_n[0], -magnitude, 1e-12) && s.force_n[1] == 0.0);
    assert!(close(s.potential, (-400.0 * d * d).exp(), 1e-15));
    // peak: sqrt(2 eta) e^-1/2 = 17.15 N at eta = 400, at d* = 1/sqrt(2 eta) = 35.4 mm
    let peak = repulsive(&sq, &params, [0.3 - params.peak_distance_m(), 0.0]).expect("query");
    assert!(close(
        -peak.force_n[0],
        800f64.sqrt() * (-0.5f64).exp(),
        1e-12
    ));
    assert!(close(params.peak_distance_m(), 0.0353553, 1e-7));
    // beyond d0 inside: nothing
    let far = repulsive(&sq, &params, [0.3 - 0.11, 0.0]).expect("query");
    assert_eq!(far.force_n, [0.0, 0.0]);
    assert_eq!(far.potential, 0.0);
}

#[test]
fn outside_the_force_points_back_in_and_saturates() {
    let sq = square();
    let params = FieldParams::new(400.0, 0.1, 1.0).expect("params");
    let peak = params.magnitude_inside(params.peak_distance_m());
    let mut last = 0.0;
    for k in 1..60 {
        let d = 0.005 * k as f64;
        let s = repulsive(&sq, &params, [0.3 + d, 0.0]).expect("query");
        assert!(!s.inside);
        assert!(s.force_n[0] < 0.0, "outside force must point inwards");
        let m = -s.force_n[0];
        assert!(
            m >= last - 1e-12 && m <= peak + 1e-12,
            "monotone up to the peak"
        );
        last = m;
    }
    assert!(close(last, peak, 1e-12));
}

#[test]
fn c_shape_with_an_interior_reference() {
    let c = common::c_shape();
    // the area centroid (-0.0139, 0) lies in the gap; a reference in the spine works
    assert!(matches!(
        Polygon::new(&c, [0.05, 0.0]),
        Err(CoreError::ReferenceOutside { .. })
    ));
    let poly = Polygon::new(&c, [-0.15, 0.0]).expect("valid C");
    // handle in the upper arm of the C: the line from the reference crosses the boundary
    // several times; the obstacle is the crossing nearest the handle
    let o = poly.obstacle([0.1, 0.17]).expect("query");
    assert!(o.inside);
    // the line meets the inner edge y = 0.12 at 89 mm and the top edge y = 0.2 at 53 mm
    let top_x = 0.1 + 0.03 * 0.25 / 0.17;
    assert!(
        close(o.point[0], top_x, 1e-12) && close(o.point[1], 0.2, 1e-12),
        "{o:?}"
    );
    assert!(close(
        o.distance,
        (0.03f64.powi(2) + (top_x - 0.1).powi(2)).sqrt(),
        1e-12
    ));
    // a handle in the gap is outside
    assert!(!poly.obstacle([0.1, 0.0]).expect("query").inside);
}

#[test]
fn bad_boundaries_are_refused() {
    let r = [0.0, 0.0];
    assert_eq!(
        Polygon::new(&[[0.0, 0.0], [1.0, 0.0]], r).err(),
        Some(CoreError::TooFewVertices { count: 2 })
    );
    assert_eq!(
        Polygon::new(&[[0.0, 0.0], [1.0, f64::NAN], [0.0, 1.0]], r).err(),
        Some(CoreError::NonFiniteVertex { index: 1 })
    );
    assert!(matches!(
        Polygon::new(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], [1.0, 0.0]),
        Err(CoreError::ZeroArea { .. })
    ));
    let bowtie = [[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [1.0, -1.0]];
    assert!(matches!(
        Polygon::new(&bowtie, [0.5, 0.0]),
        Err(CoreError::SelfIntersecting { .. })
    ));
    let repeated = [[-1.0, -1.0], [1.0, -1.0], [1.0, -1.0], [0.0, 1.0]];
    assert_eq!(
        Polygon::new(&repeated, r).err(),
        Some(CoreError::RepeatedVertex { index: 1 })
    );
    let closed = [[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0], [-1.0, -1.0]];
    assert!(
        Polygon::new(&closed, r).is_ok(),
        "a closed ring is accepted"
    );
    let cw = [[-1.0, -1.0], [0.0, 1.0], [1.0, -1.0]];
    assert!(Polygon::new(&cw, r).is_ok(), "clockwise is accepted");
}

#[test]
fn bad_parameters_and_positions_are_errors_never_nan() {
    for (eta, d0, gain) in [
        (0.0, 0.1, 1.0),
        (-1.0, 0.1, 1.0),
        (f64::NAN, 0.1, 1.0),
        (400.0, 0.0, 1.0),
        (400.0, f64::INFINITY, 1.0),
        (400.0, 0.1, -1.0),
    ] {
        assert!(matches!(
            FieldParams::new(eta, d0, gain),
            Err(CoreError::InvalidParameter { .. })
        ));
    }
    let sq = square();
    let params = FieldParams::new(400.0, 0.1, 1.0).expect("params");
    for p in [
        [f64::NAN, 0.0],
        [0.0, f64::INFINITY],
        [f64::NEG_INFINITY, 1.0],
    ] {
        assert!(matches!(
            repulsive(&sq, &params, p),
            Err(CoreError::NonFinitePosition { .. })
        ));
    }
    // the reference point itself is a well-defined query
    let at_centre = repulsive(&sq, &params, [0.0, 0.0]).expect("query");
    assert!(at_centre.inside && at_centre.force_n == [0.0, 0.0]);
}

/// Random simple polygons: stars around the origin with random radii (non-convex in general).
fn polygons() -> impl Strategy<Value = Vec<[f64; 2]>> {
    (3usize..40).prop_flat_map(|n| {
        prop::collection::vec(0.15f64..0.5, n)
            .prop_map(|radii| common::star(radii.len(), |i| radii[i]))
    })
}

fn winding_inside(v: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[(i + 1) % v.len()]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
        {
            inside = !inside;
        }
    }
    inside
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    #[test]
    fn field_properties(v in polygons(), px in -0.6f64..0.6, py in -0.6f64..0.6,
                        eta in 100.0f64..2000.0, d0 in 0.02f64..0.2) {
        let poly = Polygon::new(&v, [0.0, 0.0]).expect("a star around its centre is valid");
        let params = FieldParams::new(eta, d0, 1.0).expect("params");
        let p = [px, py];
        let s = repulsive(&poly, &params, p).expect("query");
        prop_assert!(s.force_n.iter().all(|f| f.is_finite()));
        prop_assert_eq!(s.inside, winding_inside(&v, p));
        // the obstacle is on the line through the reference and the handle
        let line = p[0] * s.obstacle_m[1] - p[1] * s.obstacle_m[0];
        prop_assert!(line.abs() < 1e-12);
        let (fx, fy) = (s.force_n[0], s.force_n[1]);
        let away = [p[0] - s.obstacle_m[0], p[1] - s.obstacle_m[1]];
        if s.inside && s.distance_m > d0 {
            prop_assert_eq!(s.force_n, [0.0, 0.0]);
        } else if s.distance_m > 1e-9 {
            // inwards: away from the obstacle inside, towards it outside
            let along = fx * away[0] + fy * away[1];
            let inwards = if s.inside { along > 0.0 } else { along < 0.0 };
            prop_assert!(inwards, "force {:?} not inwards at {:?}", s.force_n, p);
        }
        if s.inside && s.distance_m < d0 - 1e-6 && s.distance_m > 1e-6 {
            // F = -grad U with the obstacle held fixed: central differences
            let o = s.obstacle_m;
            let u = |x: f64, y: f64| (-eta * ((x - o[0]).powi(2) + (y - o[1]).powi(2))).exp();
            let h = 1e-7;
            let gx = (u(p[0] + h, p[1]) - u(p[0] - h, p[1])) / (2.0 * h);
            let gy = (u(p[0], p[1] + h) - u(p[0], p[1] - h)) / (2.0 * h);
            let scale = 1.0 + fx.abs().max(fy.abs());
            prop_assert!((fx + gx).abs() < 1e-5 * scale && (fy + gy).abs() < 1e-5 * scale);
        }
    }

    #[test]
    fn force_grows_towards_the_boundary_up_to_the_peak(v in polygons(), angle in 0.0f64..std::f64::consts::TAU,
                                                       eta in 100.0f64..2000.0) {
        let poly = Polygon::new(&v, [0.0, 0.0]).expect("valid");
        let params = FieldParams::new(eta, 0.1, 1.0).expect("params");
        let u = [angle.cos(), angle.sin()];
        let edge = poly.obstacle([u[0] * 0.01, u[1] * 0.01]).expect("query");
        let r = (edge.point[0].powi(2) + edge.point[1].powi(2)).sqrt();
        let d_star = params.peak_distance_m().min(0.1);
        let mut last = -1.0;
        // from d0 inwards of the boundary to the peak, along the ray
        for k in 0..=50 {
            let d = 0.1 - (0.1 - d_star) * k as f64 / 50.0;
            if d >= r { continue; }
            let s = repulsive(&poly, &params, [u[0] * (r - d), u[1] * (r - d)]).expect("query");
            // only where this ray's crossing is the nearest one (a star's ray crosses once)
            let m = (s.force_n[0].powi(2) + s.force_n[1].powi(2)).sqrt();
            prop_assert!(m >= last - 1e-9, "force must grow towards the boundary");
            last = m;
        }
    }

    #[test]
    fn off_centre_reference_many_crossings(v in polygons(), rx in -0.3f64..0.3, ry in -0.3f64..0.3,
                                           px in -0.6f64..0.6, py in -0.6f64..0.6) {
        // a reference away from the star's centre: lines through it cross the boundary
        // several times, and inside/outside must still agree with the winding rule
        prop_assume!(winding_inside(&v, [rx, ry]));
        let Ok(poly) = Polygon::new(&v, [rx, ry]) else { return Ok(()); };
        let o = poly.obstacle([px, py]).expect("query");
        prop_assert_eq!(o.inside, winding_inside(&v, [px, py]));
        // the obstacle is a boundary point: on some edge
        let on_edge = (0..v.len()).any(|i| {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let t = ((o.point[0] - a[0]) * ab[0] + (o.point[1] - a[1]) * ab[1])
                / (ab[0] * ab[0] + ab[1] * ab[1]);
            let q = [a[0] + t.clamp(0.0, 1.0) * ab[0], a[1] + t.clamp(0.0, 1.0) * ab[1]];
            ((q[0] - o.point[0]).powi(2) + (q[1] - o.point[1]).powi(2)).sqrt() < 1e-12
        });
        prop_assert!(on_edge);
    }
}
