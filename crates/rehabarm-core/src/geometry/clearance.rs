//! The clearance grid: the quick path of a query well inside the boundary.

use super::polygon::Polygon;
use super::{dot, sub, Point2};

/// A grid over the polygon's bounding box: per cell (row-major, `nx` a row), a lower bound of
/// the distance to the boundary of every point of the cell where the cell lies inside, else 0
/// [m]. Rounded down to f32 (half the memory; a lower bound stays one).
#[derive(Debug, Clone, Default)]
pub(super) struct ClearanceGrid {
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

impl ClearanceGrid {
    /// The clearance grid of `polygon` over its bounding box `lo`-`hi`. A cell's bound is the
    /// distance of its centre to the nearest edge, less half its diagonal (distance is
    /// 1-Lipschitz), less a slack far above rounding (`1e-9` of the polygon's size: the cell a query computes may
    /// be its neighbour by an ulp, and the exact query's distance has its own rounding); 0 when
    /// the centre is outside or the bound is not positive. The inside test of a row of centres
    /// is the crossing rule of `winding_contains`, the row's crossings found once.
    ///
    /// The distances are exact, found in two levels: per block of [`BLOCK`] x [`BLOCK`] cells,
    /// the distance `D` of the block's middle to every edge; an edge farther than `D + 2 r`
    /// from it (`r` the block's radius) is farther from each point of the block than that
    /// point's nearest edge, so only the others are visited per cell. Cost O(blocks M + cells
    /// k), k the edges near a block.
    pub(super) fn new(polygon: &Polygon, lo: Point2, hi: Point2) -> Self {
        let n = polygon.vertices().len();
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
                let (a, b) = polygon.edge(i);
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
                let nearest = polygon.distance_to_edges(middle);
                let reach = nearest + 2.0 * radius + rounding;
                near.clear();
                near.extend((0..n).filter(|&e| polygon.distance_to_edge(e, middle) <= reach));
                for j in bj..j1 {
                    for i in bi..i1 {
                        if !inside[j * nx + i] {
                            continue;
                        }
                        let q = centre(i, j);
                        let d = near
                            .iter()
                            .map(|&e| polygon.distance_to_edge(e, q))
                            .fold(f64::INFINITY, f64::min);
                        if d - slack > 0.0 {
                            lower[j * nx + i] = f32_below(d - slack);
                        }
                    }
                }
            }
        }
        ClearanceGrid {
            origin: lo,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            lower,
        }
    }

    /// Whether the bound at `p`'s cell exceeds `margin_m`: [`super::Boundary::clear_of`].
    ///
    /// Real-time safe.
    pub(super) fn clear_of(&self, p: Point2, margin_m: f64) -> bool {
        let fx = (p[0] - self.origin[0]) * self.inv_cell;
        let fy = (p[1] - self.origin[1]) * self.inv_cell;
        // false for NaN too: every comparison with it is
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64) {
            return false;
        }
        // in range: a conversion through i32 is exact and cheaper than one to usize
        let cell = (fy as i32) as usize * self.nx + (fx as i32) as usize;
        self.lower.get(cell).is_some_and(|&bound| {
            let bound = f64::from(bound);
            bound > 0.0 && bound > margin_m // 0: not known inside
        })
    }
}
