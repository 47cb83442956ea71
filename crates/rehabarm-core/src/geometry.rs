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

/// A closed boundary around an interior reference point (a polygon now; a mesh in 3-D later).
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

/// A simple polygon (counter-clockwise) with an angular edge index around its reference point.
#[derive(Debug, Clone)]
pub struct Polygon {
    vertices: Vec<Point2>,
    reference: Point2,
    area: f64,
    /// Positions closer than this to the boundary count as on it (inside) [m].
    on_boundary_m: f64,
    bins: usize,
    offsets: Vec<u32>,
    edges: Vec<u32>,
    clearance: ClearanceGrid,
}

/// A grid over the polygon's bounding box: per cell (row-major, `nx` a row), a lower bound of
/// the distance to the boundary of every point of the cell where the cell lies inside, else 0
/// [m]. Rounded down to f32 (half the memory; a lower bound stays one).
#[derive(Debug, Clone, Default)]
struct ClearanceGrid {
    origin: Point2,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    lower: Vec<f32>,
}

/// Cells along the longer side of the clearance grid (a cell of a workspace 0.7 m long is
/// 11 mm wide: the quick path holds from 8 mm beyond its margin).
const GRID_CELLS: usize = 64;

/// Cells along a side of the blocks whose near edges are found together.
const BLOCK: usize = 8;

/// `x` rounded down to an f32 (`as` rounds to nearest).
fn f32_below(x: f64) -> f32 {
    let r = x as f32;
    if f64::from(r) > x {
        r.next_down()
    } else {
        r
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

/// A pseudo-angle of a non-zero direction in [0, 4): monotonic in the true angle, a half
/// turn is exactly 2, and it costs a division where `atan2` costs tens of nanoseconds (the
/// "diamond angle"). The angular index only needs the order of directions, not their angles.
fn pseudo_angle(v: Point2) -> f64 {
    let (x, y) = (v[0], v[1]);
    if y >= 0.0 {
        if x >= 0.0 {
            y / (x + y)
        } else {
            1.0 - x / (-x + y)
        }
    } else if x < 0.0 {
        2.0 - y / (-x - y)
    } else {
        3.0 + x / (x - y)
    }
}

/// A pseudo-angle difference wrapped into (-2, 2] (a half turn either way).
fn wrap_pseudo(d: f64) -> f64 {
    let mut r = d % 4.0;
    if r <= -2.0 {
        r += 4.0;
    } else if r > 2.0 {
        r -= 4.0;
    }
    r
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
            bins: 0,
            offsets: Vec::new(),
            edges: Vec::new(),
            clearance: ClearanceGrid::default(),
        };
        if !polygon.winding_contains(reference) || polygon.distance_to_edges(reference) <= 0.0 {
            return Err(CoreError::ReferenceOutside {
                x: reference[0],
                y: reference[1],
            });
        }
        polygon.build_index();
        polygon.build_clearance(lo, hi);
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

    fn edge(&self, i: usize) -> (Point2, Point2) {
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

    fn distance_to_edge(&self, i: usize, p: Point2) -> f64 {
        let (a, b) = self.edge(i);
        let ab = sub(b, a);
        let t = (dot(sub(p, a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
        let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
        dot(sub(p, q), sub(p, q)).sqrt()
    }

    fn distance_to_edges(&self, p: Point2) -> f64 {
        (0..self.vertices.len())
            .map(|i| self.distance_to_edge(i, p))
            .fold(f64::INFINITY, f64::min)
    }

    /// The bin of a pseudo-angle in [0, 6) (a direction, or the opposite one: plus 2).
    fn bin_of(&self, pseudo: f64) -> usize {
        // non-negative, so truncation is floor; bins is a power of two
        ((pseudo * 0.25 * self.bins as f64) as usize) & (self.bins - 1)
    }

    /// Index every edge under the angular bins it subtends from the reference (plus one bin of
    /// margin each side for rounding), in compressed rows.
    fn build_index(&mut self) {
        let n = self.vertices.len();
        // about eight bins an edge: a bin then lists little more than the edge it looks at
        self.bins = (8 * n).next_power_of_two().clamp(64, 1 << 16);
        let bins = self.bins as isize;
        let width = 4.0 / self.bins as f64;
        let c = self.reference;
        let spans: Vec<(isize, isize)> = (0..n)
            .map(|i| {
                let (a, b) = self.edge(i);
                let angle_a = pseudo_angle(sub(a, c));
                let delta = wrap_pseudo(pseudo_angle(sub(b, c)) - angle_a);
                let (start, end) = if delta >= 0.0 {
                    (angle_a, angle_a + delta)
                } else {
                    (angle_a + delta, angle_a)
                };
                let first = (start / width).floor() as isize - 1;
                let last = (end / width).floor() as isize + 1;
                (first, last.min(first + bins - 1))
            })
            .collect();
        let mut counts = vec![0u32; self.bins + 1];
        for &(first, last) in &spans {
            for k in first..=last {
                counts[k.rem_euclid(bins) as usize + 1] += 1;
            }
        }
        for k in 0..self.bins {
            counts[k + 1] += counts[k];
        }
        let mut fill = counts.clone();
        let mut edges = vec![0u32; counts[self.bins] as usize];
        for (i, &(first, last)) in spans.iter().enumerate() {
            for k in first..=last {
                let slot = &mut fill[k.rem_euclid(bins) as usize];
                edges[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        self.offsets = counts;
        self.edges = edges;
    }

    /// The clearance grid over the bounding box `lo`-`hi`. A cell's bound is the distance of
    /// its centre to the nearest edge, less half its diagonal (distance is 1-Lipschitz), less
    /// a slack far above rounding (`1e-9` of the polygon's size: the cell a query computes may
    /// be its neighbour by an ulp, and the exact query's distance has its own rounding); 0 when
    /// the centre is outside or the bound is not positive. The inside test of a row of centres
    /// is the crossing rule of `winding_contains`, the row's crossings found once.
    ///
    /// The distances are exact, found in two levels: per block of [`BLOCK`] x [`BLOCK`] cells,
    /// the distance `D` of the block's middle to every edge; an edge farther than `D + 2 r`
    /// from it (`r` the block's radius) is farther from each point of the block than that
    /// point's nearest edge, so only the others are visited per cell. Cost O(blocks M + cells
    /// k), k the edges near a block.
    fn build_clearance(&mut self, lo: Point2, hi: Point2) {
        let n = self.vertices.len();
        let size = dot(sub(hi, lo), sub(hi, lo)).sqrt();
        let cell = (hi[0] - lo[0]).max(hi[1] - lo[1]) / GRID_CELLS as f64;
        let nx = (((hi[0] - lo[0]) / cell).ceil() as usize).clamp(1, GRID_CELLS);
        let ny = (((hi[1] - lo[1]) / cell).ceil() as usize).clamp(1, GRID_CELLS);
        let rounding = 1e-9 * (1.0 + size);
        let slack = 0.5 * cell * std::f64::consts::SQRT_2 + rounding;
        let centre = |i: usize, j: usize| {
            [
                lo[0] + (i as f64 + 0.5) * cell,
                lo[1] + (j as f64 + 0.5) * cell,
            ]
        };
        let mut inside = vec![false; nx * ny];
        let mut crossings: Vec<f64> = Vec::with_capacity(n);
        for j in 0..ny {
            let y = centre(0, j)[1];
            crossings.clear();
            for i in 0..n {
                let (a, b) = self.edge(i);
                if (a[1] > y) != (b[1] > y) {
                    crossings.push(a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
                }
            }
            for i in 0..nx {
                // an odd number of crossings to the right (winding_contains's rule)
                let x = centre(i, j)[0];
                inside[j * nx + i] = crossings.iter().filter(|&&c| x < c).count() % 2 == 1;
            }
        }
        let mut lower = vec![0.0f32; nx * ny];
        let mut near: Vec<usize> = Vec::with_capacity(n);
        for bj in (0..ny).step_by(BLOCK) {
            for bi in (0..nx).step_by(BLOCK) {
                let (i1, j1) = ((bi + BLOCK).min(nx), (bj + BLOCK).min(ny));
                if !(bj..j1).any(|j| inside[j * nx + bi..j * nx + i1].contains(&true)) {
                    continue;
                }
                // the middle of the block's cell centres, and their largest distance from it
                let (first, last) = (centre(bi, bj), centre(i1 - 1, j1 - 1));
                let middle = [0.5 * (first[0] + last[0]), 0.5 * (first[1] + last[1])];
                let radius = 0.5 * dot(sub(last, first), sub(last, first)).sqrt();
                let nearest = self.distance_to_edges(middle);
                let reach = nearest + 2.0 * radius + rounding;
                near.clear();
                near.extend((0..n).filter(|&e| self.distance_to_edge(e, middle) <= reach));
                for j in bj..j1 {
                    for i in bi..i1 {
                        if !inside[j * nx + i] {
                            continue;
                        }
                        let q = centre(i, j);
                        let d = near
                            .iter()
                            .map(|&e| self.distance_to_edge(e, q))
                            .fold(f64::INFINITY, f64::min);
                        if d - slack > 0.0 {
                            lower[j * nx + i] = f32_below(d - slack);
                        }
                    }
                }
            }
        }
        self.clearance = ClearanceGrid {
            origin: lo,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            lower,
        };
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
        for &e in self.bin_edges(self.bin_of(pseudo_angle(u))) {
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

    fn bin_edges(&self, bin: usize) -> &[u32] {
        let (lo, hi) = (self.offsets[bin] as usize, self.offsets[bin + 1] as usize);
        self.edges.get(lo..hi).unwrap_or(&[])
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
            (self.bin_of(angle), true),
            (self.bin_of(angle + 2.0), false),
        ] {
            for &e in self.bin_edges(bin) {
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
        let g = &self.clearance;
        let fx = (p[0] - g.origin[0]) * g.inv_cell;
        let fy = (p[1] - g.origin[1]) * g.inv_cell;
        // false for NaN too: every comparison with it is
        if !(fx >= 0.0 && fy >= 0.0 && fx < g.nx as f64 && fy < g.ny as f64) {
            return false;
        }
        // in range: a conversion through i32 is exact and cheaper than one to usize
        let cell = (fy as i32) as usize * g.nx + (fx as i32) as usize;
        g.lower.get(cell).is_some_and(|&bound| {
            let bound = f64::from(bound);
            bound > 0.0 && bound > margin_m // 0: not known inside
        })
    }
}
