//! The angular edge index: each edge of a polygon listed under the angular bins it subtends
//! seen from the reference point, so that a query line through the reference looks at the one
//! or two edges in its bin.

use super::{sub, Point2};

/// A pseudo-angle of a non-zero direction in [0, 4): monotonic in the true angle, a half
/// turn is exactly 2, and it costs a division where `atan2` costs tens of nanoseconds (the
/// "diamond angle"). The angular index only needs the order of directions, not their angles.
///
/// Real-time safe.
pub(super) fn pseudo_angle(v: Point2) -> f64 {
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

/// The edges under each angular bin, in compressed rows: bin `k` lists
/// `edges[offsets[k]..offsets[k + 1]]`.
#[derive(Debug, Clone, Default)]
pub(super) struct EdgeIndex {
    bins: usize,
    offsets: Vec<u32>,
    edges: Vec<u32>,
}

impl EdgeIndex {
    /// Index every edge of the ring `vertices` under the angular bins it subtends from
    /// `reference` (plus one bin of margin each side for rounding).
    pub(super) fn new(vertices: &[Point2], reference: Point2) -> Self {
        let n = vertices.len();
        let edge = |i: usize| (vertices[i], vertices[(i + 1) % n]);
        // about eight bins an edge: a bin then lists little more than the edge it looks at
        let bins = (8 * n).next_power_of_two().clamp(64, 1 << 16);
        let wrap = bins as isize;
        let width = 4.0 / bins as f64;
        let c = reference;
        let spans: Vec<(isize, isize)> = (0..n)
            .map(|i| {
                let (a, b) = edge(i);
                let angle_a = pseudo_angle(sub(a, c));
                let delta = wrap_pseudo(pseudo_angle(sub(b, c)) - angle_a);
                let (start, end) = if delta >= 0.0 {
                    (angle_a, angle_a + delta)
                } else {
                    (angle_a + delta, angle_a)
                };
                let first = (start / width).floor() as isize - 1;
                let last = (end / width).floor() as isize + 1;
                (first, last.min(first + wrap - 1))
            })
            .collect();
        let mut counts = vec![0u32; bins + 1];
        for &(first, last) in &spans {
            for k in first..=last {
                counts[k.rem_euclid(wrap) as usize + 1] += 1;
            }
        }
        for k in 0..bins {
            counts[k + 1] += counts[k];
        }
        let mut fill = counts.clone();
        let mut edges = vec![0u32; counts[bins] as usize];
        for (i, &(first, last)) in spans.iter().enumerate() {
            for k in first..=last {
                let slot = &mut fill[k.rem_euclid(wrap) as usize];
                edges[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        EdgeIndex {
            bins,
            offsets: counts,
            edges,
        }
    }

    /// The bin of a pseudo-angle in [0, 6) (a direction, or the opposite one: plus 2).
    ///
    /// Real-time safe.
    pub(super) fn bin_of(&self, pseudo: f64) -> usize {
        // non-negative, so truncation is floor; bins is a power of two
        ((pseudo * 0.25 * self.bins as f64) as usize) & (self.bins - 1)
    }

    /// The edges listed under `bin`, a bin of [`EdgeIndex::bin_of`].
    ///
    /// Real-time safe.
    pub(super) fn bin_edges(&self, bin: usize) -> &[u32] {
        let (lo, hi) = (self.offsets[bin] as usize, self.offsets[bin + 1] as usize);
        self.edges.get(lo..hi).unwrap_or(&[])
    }
}
