//! Shapes shared by the integration tests and the benchmark.
#![allow(dead_code)]

use rehabarm_core::Point2;

/// A star-shaped polygon around the origin: `n` vertices at equal angles, radii from `radius`.
pub fn star(n: usize, radius: impl Fn(usize) -> f64) -> Vec<Point2> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let r = radius(i);
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// A C-shaped (non-convex, not star-shaped) region opening to +x, about 0.4 m across, whose
/// area centroid lies in the gap: an interior reference point must be chosen.
pub fn c_shape() -> Vec<Point2> {
    vec![
        [0.2, 0.2],
        [-0.2, 0.2],
        [-0.2, -0.2],
        [0.2, -0.2],
        [0.2, -0.12],
        [-0.1, -0.12],
        [-0.1, 0.12],
        [0.2, 0.12],
    ]
}
