//! The repulsive potential field at the workspace boundary (Eq 5-7 of Miao et al. 2024).
//!
//! With `d = |P - O|` the distance from the handle `P` to its obstacle `O` (see
//! [`crate::geometry`]), SI units throughout (`d` in m, `eta` in 1/m^2, `gain` in N m):
//!
//! * inside the boundary, `U = exp(-eta d^2)` for `d <= d0`, else 0 (Eq 5-6), and
//!   `F = gain * 2 eta (P - O) U`, which is `-gain * grad U` with `O` held fixed (Eq 7, the
//!   paper's reading): zero at the boundary itself, largest at `d* = 1/sqrt(2 eta)`
//!   (`gain sqrt(2 eta) e^-1/2` = 17.2 N at eta = 400), pointing into the workspace;
//! * outside (the paper is silent), the force points back inwards, from `P` towards `O`: its
//!   magnitude rises from zero at the boundary as inside, up to that of
//!   `min(d*, d0)`, and holds there however far out the handle is. It is continuous across the
//!   boundary and never weakens as the handle goes further out; the safety supervisor treats
//!   the crossing itself as an event. `U` is reported as 1 (its value at the boundary).

use crate::error::CoreError;
use crate::geometry::Boundary;

/// The field's parameters: immutable, validated once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldParams {
    eta_per_m2: f64,
    d0_m: f64,
    gain_nm: f64,
}

impl FieldParams {
    /// Validate `eta > 0` [1/m^2], `d0 > 0` [m] and `gain >= 0` [N m], all finite.
    pub fn new(eta_per_m2: f64, d0_m: f64, gain_nm: f64) -> Result<Self, CoreError> {
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(CoreError::InvalidParameter {
                    name,
                    value,
                    expected,
                })
            }
        };
        check(
            "eta_per_m2",
            eta_per_m2,
            eta_per_m2 > 0.0,
            "a finite value > 0 [1/m^2]",
        )?;
        check("d0_m", d0_m, d0_m > 0.0, "a finite value > 0 [m]")?;
        check(
            "gain_nm",
            gain_nm,
            gain_nm >= 0.0,
            "a finite value >= 0 [N m]",
        )?;
        Ok(FieldParams {
            eta_per_m2,
            d0_m,
            gain_nm,
        })
    }

    /// eta [1/m^2].
    pub fn eta_per_m2(&self) -> f64 {
        self.eta_per_m2
    }

    /// d0, the field's range [m].
    pub fn d0_m(&self) -> f64 {
        self.d0_m
    }

    /// The gain that turns `-grad U` [1/m] into newtons [N m].
    pub fn gain_nm(&self) -> f64 {
        self.gain_nm
    }

    /// Distance of the force peak inside the boundary, `1 / sqrt(2 eta)` [m].
    pub fn peak_distance_m(&self) -> f64 {
        (2.0 * self.eta_per_m2).sqrt().recip()
    }

    /// Force magnitude at distance `d` inside, `gain 2 eta d exp(-eta d^2)` for `d <= d0` [N].
    ///
    /// Real-time safe.
    pub fn magnitude_inside(&self, d: f64) -> f64 {
        if d > self.d0_m {
            0.0
        } else {
            self.gain_nm * 2.0 * self.eta_per_m2 * d * (-self.eta_per_m2 * d * d).exp()
        }
    }
}

/// One field query's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample<const D: usize> {
    /// Repulsive force on the handle [N].
    pub force_n: [f64; D],
    /// Potential `U` of Eq 5-6 (dimensionless).
    pub potential: f64,
    /// The obstacle point `O` [m].
    pub obstacle_m: [f64; D],
    /// `|P - O|` [m].
    pub distance_m: f64,
    /// Whether the handle is inside the boundary.
    pub inside: bool,
}

/// The repulsive field at position `p` (Eq 5-7; the module docs give the outside rule).
///
/// Real-time safe: no allocation, no panic; a non-finite `p` returns an error, never a NaN.
pub fn repulsive<B: Boundary<D>, const D: usize>(
    boundary: &B,
    params: &FieldParams,
    p: [f64; D],
) -> Result<FieldSample<D>, CoreError> {
    let obstacle = boundary.obstacle(p)?;
    let d = obstacle.distance;
    let (magnitude, potential, sign) = if obstacle.inside {
        let u = if d <= params.d0_m {
            (-params.eta_per_m2 * d * d).exp()
        } else {
            0.0
        };
        (params.magnitude_inside(d), u, 1.0)
    } else {
        let cap = params.peak_distance_m().min(params.d0_m);
        (params.magnitude_inside(d.min(cap)), 1.0, -1.0)
    };
    let mut force = [0.0; D];
    if d > 0.0 && magnitude > 0.0 {
        for (k, f) in force.iter_mut().enumerate() {
            *f = sign * magnitude * (p[k] - obstacle.point[k]) / d;
        }
    }
    Ok(FieldSample {
        force_n: force,
        potential,
        obstacle_m: obstacle.point,
        distance_m: d,
        inside: obstacle.inside,
    })
}

/// The force and the inside flag of [`repulsive`] at `p`, bit for bit, without the boundary
/// query where the boundary knows `p` to be farther than d0 inside ([`Boundary::clear_of`]):
/// there the force is zero (the controller's tick needs no more).
///
/// Real-time safe: no allocation, no panic; a non-finite `p` returns an error.
pub fn repulsive_force<B: Boundary<D>, const D: usize>(
    boundary: &B,
    params: &FieldParams,
    p: [f64; D],
) -> Result<([f64; D], bool), CoreError> {
    if boundary.clear_of(p, params.d0_m) {
        // inside and |P - O| >= the distance to the boundary > d0: U = 0 and F = 0 (Eq 5-7)
        return Ok(([0.0; D], true));
    }
    repulsive(boundary, params, p).map(|s| (s.force_n, s.inside))
}
