//! The quick paths of the tick give what the full queries give, bit for bit: the field's
//! (`repulsive_force`, the clearance grid) and the supervisor's (the wall's clearance, the
//! force and speed limits tested on squares).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use proptest::prelude::*;
use rehabarm_core::field::repulsive_force;
use rehabarm_core::safety::check_sample;
use rehabarm_core::{
    repulsive, Boundary, DeviceSample, FaultCause, FieldParams, HandleSample, Polygon,
};

/// Random simple polygons: stars around the origin with random radii (non-convex in general),
/// some with a deep notch.
fn polygons() -> impl Strategy<Value = Vec<[f64; 2]>> {
    (3usize..60).prop_flat_map(|n| {
        prop::collection::vec(0.05f64..0.5, n)
            .prop_map(|radii| common::star(radii.len(), |i| radii[i]))
    })
}

/// Distance from `p` to the nearest edge of the ring `v`, the independent truth [m].
fn distance_to_ring(v: &[[f64; 2]], p: [f64; 2]) -> f64 {
    (0..v.len())
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1])
                / (ab[0] * ab[0] + ab[1] * ab[1]))
                .clamp(0.0, 1.0);
            let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

fn bits<const D: usize>(v: [f64; D]) -> [u64; D] {
    v.map(f64::to_bits)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

    #[test]
    fn the_quick_field_is_the_full_field(v in polygons(), rx in -0.2f64..0.2, ry in -0.2f64..0.2,
                                         eta in 100.0f64..2000.0, d0 in 0.0f64..0.2,
                                         points in prop::collection::vec((-0.6f64..0.6, -0.6f64..0.6), 64)) {
        // an off-centre reference: lines through it cross a non-convex boundary several times
        let Ok(poly) = Polygon::new(&v, [rx, ry]) else { return Ok(()); };
        let params = FieldParams::new(eta, d0.max(1e-3), 1.0).expect("params");
        for (px, py) in points {
            let p = [px, py];
            let full = repulsive(&poly, &params, p).expect("query");
            let quick = repulsive_force(&poly, &params, p).expect("query");
            prop_assert_eq!(bits(quick.0), bits(full.force_n), "force at {:?}", p);
            prop_assert_eq!(quick.1, full.inside, "inside at {:?}", p);
            for margin in [0.0, d0] {
                if poly.clear_of(p, margin) {
                    // known inside and clear: so says the full query, and the geometry
                    let o = poly.obstacle(p).expect("query");
                    prop_assert!(o.inside && o.distance > margin);
                    prop_assert!(distance_to_ring(&v, p) > margin);
                }
            }
        }
    }
}

#[test]
fn the_quick_path_holds_well_inside() {
    // a disc of 0.3 m: every point within 0.15 m of the centre is more than 0.1 m inside
    let v = common::star(90, |_| 0.3);
    let poly = Polygon::new(&v, [0.0, 0.0]).expect("valid");
    let (mut held, mut total) = (0, 0);
    for k in 0..1000 {
        let (a, r) = (k as f64 * 2.399963, 0.15 * (k as f64 / 1000.0).sqrt());
        let p = [r * a.cos(), r * a.sin()];
        total += 1;
        held += usize::from(poly.clear_of(p, 0.1));
        assert!(poly.clear_of(p, 0.0), "{p:?} is 0.15 m inside");
    }
    assert!(
        held * 10 >= total * 9,
        "the quick path held {held} of {total} times"
    );
    // never outside, nor for a non-finite position
    assert!(!poly.clear_of([0.31, 0.0], 0.0));
    assert!(!poly.clear_of([f64::NAN, 0.0], 0.0));
    assert!(!poly.clear_of([0.0, 0.0], f64::NAN));
    assert!(!poly.clear_of([0.0, 0.0], 1.0));
}

fn sample(position: [f64; 3], velocity: [f64; 3], force: [f64; 3]) -> DeviceSample {
    let mut handles = [HandleSample::default(); 2];
    handles[0] = HandleSample {
        position_m: position,
        velocity_m_s: velocity,
        force_n: force,
    };
    handles[1] = HandleSample {
        position_m: [0.4, 0.0, 0.0],
        ..HandleSample::default()
    };
    DeviceSample {
        time_s: 1.0,
        handles,
        estop: false,
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
fn limits_decide_as_the_norm_does_at_every_ulp() {
    let limits = common::limits();
    // forces and speeds a few ulps either side of their limits, along skew directions
    for (limit, is_force) in [(limits.max_force_n, true), (limits.max_speed_m_s, false)] {
        for dir in [[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.36, 0.48, 0.8]] {
            let mut x = limit * (1.0 - 1e-12);
            while x < limit * (1.0 + 1e-12) {
                let v = [dir[0] * x, dir[1] * x, dir[2] * x];
                let s = if is_force {
                    sample([-0.4, 0.0, 0.0], [0.0; 3], v)
                } else {
                    sample([-0.4, 0.0, 0.0], v, [0.0; 3])
                };
                let cause = check_sample(&limits, &s);
                let expected = norm(v) > limit;
                match cause {
                    Some(FaultCause::ForceLimit { force_n, .. }) if is_force => {
                        assert!(expected && force_n == norm(v));
                    }
                    Some(FaultCause::SpeedLimit { speed_m_s, .. }) if !is_force => {
                        assert!(expected && speed_m_s == norm(v));
                    }
                    None => assert!(!expected, "{v:?} over {limit} passed"),
                    other => panic!("{other:?} at {v:?}"),
                }
                x = x.next_up().next_up().next_up();
            }
        }
    }
    // an overflowing norm is over any limit
    let huge = sample([-0.4, 0.0, 0.0], [0.0; 3], [1e200, 1e200, 0.0]);
    assert!(matches!(
        check_sample(&limits, &huge),
        Some(FaultCause::SensorOutOfRange { force_n, .. }) if force_n.is_infinite()
    ));
}

#[test]
fn the_wall_check_is_the_full_query() {
    let limits = common::limits();
    let wall = limits.walls[0].clone().expect("a wall");
    for k in 0..4000 {
        let (a, r) = (k as f64 * 2.399963, 0.5 * (k as f64 / 4000.0));
        let p = [-0.4 + r * a.cos(), r * a.sin(), 0.0];
        if !(-0.8..=-0.02).contains(&p[0]) || p[1].abs() > 0.4 {
            continue; // out of travel: another check
        }
        let crossed = matches!(
            check_sample(&limits, &sample(p, [0.0; 3], [0.0; 3])),
            Some(FaultCause::WallCrossed { .. })
        );
        let inside = wall.obstacle([p[0], p[1]]).expect("query").inside;
        assert_eq!(crossed, !inside, "at {p:?}");
    }
}
