//! The polygon: its validation, its exact queries through the angular edge index, and its
//! clearance grid.

use super::clearance::ClearanceGrid;
use super::edge_index::{pseudo_angle, EdgeIndex};
use super::{cross, dot, sub, Boundary, Obstacle, Point2};
use crate::error::CoreError;

/// A simple polygon (counter-clockwise) with an angular edge index around its reference point.
#[derive(Debug, Clone)]
pub struct Polygon {
    vertices: Vec<Point2>,
    reference: Point2,
    area: f64,
    /// Positions closer than this to the boundary count as on it (inside) [m].
    on_boundary_m: f64,
    index: EdgeIndex,
    clearance: ClearanceGrid,
}

/// Orientation of `c` relative to the directed line `a -> b`: +1 left, -1 right, 0 collinear.
fn orient(a: Point2, b: Point2, c: Point2) -> i8 {
    let v = cross(sub(b, a), sub(c, a));
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

fn on_segment(a: Point2, b: Point2, p: Point2) -> bool {
    p[0] >= a[0].min(b[0])
        && p[0] <= a[0].max(b[0])
        && p[1] >= a[1].min(b[1])
        && p[1] <= a[1].max(b[1])
}

/// Whether closed segments `ab` and `cd` share a point.
fn segments_intersect(a: Point2, b: Point2, c: Point2, d: Point2) -> bool {
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if o1 != o2 && o3 != o4 && o1 != 0 && o2 != 0 && o3 != 0 && o4 != 0 {
        return true;
    }
    (o1 == 0 && on_segment(a, b, c))
        || (o2 == 0 && on_segment(a, b, d))
        || (o3 == 0 && on_segment(c, d, a))
        || (o4 == 0 && on_segment(c, d, b))
        || (o1 != o2 && o3 != o4)
}

impl Polygon {
    /// Validate and index a boundary.
    ///
    /// `vertices` is a ring (closed or not: a repeated first vertex at the end is dropped) in
    /// either orientation; `reference` must lie strictly inside. Errors: fewer than 3 vertices,
    /// a non-finite or repeated vertex, zero area, self-intersection, a reference outside.
    /// Cost O(M log M) for the usual boundary, O(M^2) at worst (the simplicity check).
    pub fn new(vertices: &[Point2], reference: Point2) -> Result<Self, CoreError> {
        let mut v: Vec<Point2> = vertices.to_vec();
        if v.len() > 1 && v.first() == v.last() {
            v.pop();
        }
        if v.len() < 3 {
            return Err(CoreError::TooFewVertices { count: v.len() });
        }
        if let Some(index) = v
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(CoreError::NonFiniteVertex { index });
        }
        if !(reference[0].is_finite() && reference[1].is_finite()) {
            return Err(CoreError::NonFinitePosition {
                x: reference[0],
                y: reference[1],
            });
        }
        let n = v.len();
        if let Some(index) = (0..n).find(|&i| v[i] == v[(i + 1) % n]) {
            return Err(CoreError::RepeatedVertex { index });
        }
        let signed: f64 = (0..n).map(|i| cross(v[i], v[(i + 1) % n])).sum::<f64>() * 0.5;
        let (lo, hi) = v
            .iter()
            .fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), p| {
                (
                    [lo[0].min(p[0]), lo[1].min(p[1])],
                    [hi[0].max(p[0]), hi[1].max(p[1])],
                )
            });
        let scale = dot(sub(hi, lo), sub(hi, lo));
        if signed.abs() <= 1e-12 * scale {
            return Err(CoreError::ZeroArea { area: signed.abs() });
        }
        if signed < 0.0 {
            v.reverse();
        }
        check_simple(&v)?;
        let mut polygon = Polygon {
            vertices: v,
            reference,
            area: signed.abs(),
            on_boundary_m: 1e-12 * (1.0 + scale.sqrt()),
            index: EdgeIndex::default(),
            clearance: ClearanceGrid::default(),
        };
        if !polygon.winding_contains(reference) || polygon.distance_to_edges(reference) <= 0.0 {
            return Err(CoreError::ReferenceOutside {
                x: reference[0],
                y: reference[1],
            });
        }
        polygon.index = EdgeIndex::new(&polygon.vertices, reference);
        polygon.clearance = ClearanceGrid::new(&polygon, lo, hi);
        Ok(polygon)
    }

    /// Vertices, counter-clockwise, ring not closed [m].
    pub fn vertices(&self) -> &[Point2] {
        &self.vertices
    }

    /// Area [m^2].
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Edge `i`: from vertex `i` to the next. Real-time safe.
    pub(super) fn edge(&self, i: usize) -> (Point2, Point2) {
        (
            self.vertices[i],
            self.vertices[(i + 1) % self.vertices.len()],
        )
    }

    fn winding_contains(&self, p: Point2) -> bool {
        let mut inside = false;
        for i in 0..self.vertices.len() {
            let (a, b) = self.edge(i);
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
                if p[0] < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    pub(super) fn distance_to_edge(&self, i: usize, p: Point2) -> f64 {
        let (a, b) = self.edge(i);
        let ab = sub(b, a);
        let t = (dot(sub(p, a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
        let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
        dot(sub(p, q), sub(p, q)).sqrt()
    }

    pub(super) fn distance_to_edges(&self, p: Point2) -> f64 {
        (0..self.vertices.len())
            .map(|i| self.distance_to_edge(i, p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Where the ray from the reference point in `direction` first leaves the polygon: the
    /// crossing nearest the reference on that half-line (there are several on a non-convex
    /// boundary) [m]. A zero or non-finite direction is an error.
    ///
    /// Real-time safe.
    pub fn ray_exit(&self, direction: Point2) -> Result<Point2, CoreError> {
        let norm = dot(direction, direction).sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(CoreError::NonFinitePosition {
                x: direction[0],
                y: direction[1],
            });
        }
        let u = [direction[0] / norm, direction[1] / norm];
        let c = self.reference;
        let mut best: Option<(f64, Point2)> = None;
        for &e in self.index.bin_edges(self.index.bin_of(pseudo_angle(u))) {
            let (a, b) = self.edge(e as usize);
            let (sa, sb) = (cross(u, sub(a, c)), cross(u, sub(b, c)));
            if (sa > 0.0) == (sb > 0.0) {
                continue;
            }
            let t = sa / (sa - sb);
            let x = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            let s = dot(u, sub(x, c));
            if s >= 0.0 && best.is_none_or(|(s_best, _)| s < s_best) {
                best = Some((s, x));
            }
        }
        best.map(|(_, x)| x).ok_or(CoreError::NoCrossing)
    }
}

/// Simplicity: no two edges share a point except adjacent edges at their common vertex.
/// Edges are swept in order of their smallest x, so only overlapping x-ranges are tested.
fn check_simple(v: &[Point2]) -> Result<(), CoreError> {
    let n = v.len();
    let edge = |i: usize| (v[i], v[(i + 1) % n]);
    let mut order: Vec<usize> = (0..n).collect();
    let xmin = |i: usize| v[i][0].min(v[(i + 1) % n][0]);
    let xmax = |i: usize| v[i][0].max(v[(i + 1) % n][0]);
    order.sort_by(|&i, &j| xmin(i).total_cmp(&xmin(j)));
    for (k, &i) in order.iter().enumerate() {
        let (a, b) = edge(i);
        for &j in &order[k + 1..] {
            if xmin(j) > xmax(i) {
                break;
            }
            let (c, d) = edge(j);
            let adjacent = (i + 1) % n == j || (j + 1) % n == i;
            let bad = if adjacent {
                // adjacent edges share one vertex; they must not fold back onto each other
                let (shared, p, q) = if (i + 1) % n == j {
                    (b, a, d)
                } else {
                    (a, b, c)
                };
                orient(shared, p, q) == 0 && dot(sub(p, shared), sub(q, shared)) > 0.0
            } else {
                segments_intersect(a, b, c, d)
            };
            if bad {
                return Err(CoreError::SelfIntersecting {
                    first: i.min(j),
                    second: i.max(j),
                });
            }
        }
    }
    Ok(())
}

impl Boundary<2> for Polygon {
    fn obstacle(&self, p: Point2) -> Result<Obstacle<2>, CoreError> {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return Err(CoreError::NonFinitePosition { x: p[0], y: p[1] });
        }
        let c = self.reference;
        let rel = sub(p, c);
        let s_p = dot(rel, rel).sqrt();
        // the handle at the reference point has no direction of its own: take +x
        let u = if s_p > 0.0 {
            [rel[0] / s_p, rel[1] / s_p]
        } else {
            [1.0, 0.0]
        };
        let angle = pseudo_angle(u);
        let mut best = f64::INFINITY;
        let mut best_point = c;
        let mut beyond = 0u32;
        let mut found = false;
        for (bin, forward) in [
            (self.index.bin_of(angle), true),
            (self.index.bin_of(angle + 2.0), false),
        ] {
            for &e in self.index.bin_edges(bin) {
                let (a, b) = self.edge(e as usize);
                let (sa, sb) = (cross(u, sub(a, c)), cross(u, sub(b, c)));
                if (sa > 0.0) == (sb > 0.0) {
                    continue; // half-open rule: a vertex on the line belongs to one side
                }
                let t = sa / (sa - sb);
                let x = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                let s = dot(u, sub(x, c));
                if (s >= 0.0) != forward {
                    continue; // the other half-line's bin owns this crossing
                }
                found = true;
                if s > s_p {
                    beyond += 1;
                }
                let gap = (s - s_p).abs();
                if gap < best {
                    best = gap;
                    best_point = x;
                }
            }
        }
        if !found {
            return Err(CoreError::NoCrossing);
        }
        Ok(Obstacle {
            point: best_point,
            distance: dot(sub(p, best_point), sub(p, best_point)).sqrt(),
            inside: beyond % 2 == 1 || best <= self.on_boundary_m,
        })
    }

    fn reference(&self) -> Point2 {
        self.reference
    }

    /// O(1): the clearance grid's bound at `p`'s cell exceeds `margin_m` (module docs).
    ///
    /// Real-time safe.
    fn clear_of(&self, p: Point2, margin_m: f64) -> bool {
        self.clearance.clear_of(p, margin_m)
    }
}
