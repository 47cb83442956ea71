//! Boundary geometry for the repulsive field: the obstacle point of Eq 5-6.
//!
//! The obstacle of a handle at `P` is where the line through the boundary's interior reference
//! point `C` (the workspace's geometric centre, Eq 5-6 of Miao et al. 2024) and `P` meets the
//! boundary, the intersection nearest `P`. A non-convex boundary may cross that line many times;
//! the nearest crossing is the one the handle would meet first, and its parity along the line
//! tells inside from outside.
//!
//! Every query line passes through `C`, so the edges are indexed once by the angle they subtend
//! seen from `C` (a pseudo-angle, monotonic in the true one and cheaper): a query looks at the
//! one or two edges in its angular bin instead of all `M`.
//!
//! Well inside the boundary the answer is known without the query: a coarse grid over the
//! polygon stores, per cell, a lower bound of the distance to the boundary of every point of
//! the cell ([`Boundary::clear_of`], O(1)). The field and the supervisor's wall check take
//! that quick path where it holds and the exact query everywhere else, with identical
//! results.
//!
//! One part a file: `polygon` (the [`Polygon`], its validation and its queries), `edge_index`
//! (the angular edge index), `clearance` (the clearance grid of the quick path).

mod clearance;
mod edge_index;
mod polygon;

pub use polygon::Polygon;

use crate::error::CoreError;

/// A point or vector in the plane [m].
pub type Point2 = [f64; 2];

/// Where a position meets the boundary: the result of a [`Boundary`] query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle<const D: usize> {
    /// The obstacle point `O` of Eq 5-6 [m].
    pub point: [f64; D],
    /// Distance from the position to `O` [m].
    pub distance: f64,
    /// Whether the position is inside the boundary (on the boundary counts as inside).
    pub inside: bool,
}

/// A closed boundary around an interior reference point, in `D` dimensions (the planar
/// [`Polygon`] is one).
pub trait Boundary<const D: usize> {
    /// The obstacle of position `p`.
    ///
    /// Real-time safe: no allocation, no panic; a non-finite `p` is an error.
    fn obstacle(&self, p: [f64; D]) -> Result<Obstacle<D>, CoreError>;

    /// The interior reference point the query lines pass through [m].
    fn reference(&self) -> [f64; D];

    /// Whether `p` is known, cheaply, to be inside with every boundary point farther than
    /// `margin_m` from it (a sufficient condition: false says nothing). When true,
    /// [`Boundary::obstacle`] would report `inside` and a distance over `margin_m`. The default
    /// knows nothing.
    ///
    /// Real-time safe: no allocation, no panic; false for a non-finite `p`.
    fn clear_of(&self, p: [f64; D], margin_m: f64) -> bool {
        let _ = (p, margin_m);
        false
    }
}

fn sub(a: Point2, b: Point2) -> Point2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn cross(a: Point2, b: Point2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn dot(a: Point2, b: Point2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
