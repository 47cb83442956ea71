//! The admittance law of each handle axis (Eq 27-29 of Miao et al. 2024), discretised.
//!
//! Per axis, `m q'' + b q' + c (q - q_rest) = F`, with `F = F_human + F_rep` (Eq 29): mass `m`
//! [kg], damping `b` [N s/m], stiffness `c` [N/m]. The paper's simplified law `F = k q` (Eq 28)
//! and its use of k as a compliance-like gain (larger k for faster tasks, k in [0, 0.12]) are
//! read as a **velocity admittance** `q' = k F` (paper notes): the difficulty level sets the
//! damping, `b = 1/k`, with a small mass for smoothness ([`LevelMapping::Compliance`], the
//! default). [`LevelMapping::Stiffness`] takes Eq 28 literally, `c = k`.
//!
//! **Scheme.** Backward (implicit) Euler with the measured time step `dt` of each tick:
//! `v' = (m v + dt (F - c (q - q_rest))) / (m + dt b + dt^2 c)`, `q' = q + dt v'`. It is
//! A-stable: for any `dt > 0` and any `m, b, c >= 0` (not all zero) the free response decays
//! and the stored energy `E = m v^2 / 2 + c (q - q_rest)^2 / 2` never grows by more than the
//! work `F (q' - q)` done on it (the tests check this passivity on random parameters). With
//! `m = c = 0` it is exactly `v' = F / b`.

use crate::error::CoreError;

/// Which parameter of the law the session layer's difficulty level k sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LevelMapping {
    /// Velocity admittance: `b = 1/k` [N s/m], so that `q' ~ k F` (k in (m/s)/N); k = 0 holds
    /// the handle (infinite damping). The default reading.
    #[default]
    Compliance,
    /// Eq 28 literally: `c = k` [N/m].
    Stiffness,
}

/// Parameters of one axis: immutable, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisParams {
    mass_kg: f64,
    damping_ns_m: f64,
    stiffness_n_m: f64,
    rest_m: f64,
}

impl AxisParams {
    /// Validate `m, b, c >= 0` (finite, or `b` infinite: the axis is held), not all zero.
    pub fn new(
        mass_kg: f64,
        damping_ns_m: f64,
        stiffness_n_m: f64,
        rest_m: f64,
    ) -> Result<Self, CoreError> {
        let bad = |name, value: f64, expected| CoreError::InvalidParameter {
            name,
            value,
            expected,
        };
        if !(mass_kg.is_finite() && mass_kg >= 0.0) {
            return Err(bad("mass_kg", mass_kg, "a finite value >= 0 [kg]"));
        }
        if damping_ns_m.is_nan() || damping_ns_m < 0.0 {
            return Err(bad("damping_ns_m", damping_ns_m, "a value >= 0 [N s/m]"));
        }
        if !(stiffness_n_m.is_finite() && stiffness_n_m >= 0.0) {
            return Err(bad(
                "stiffness_n_m",
                stiffness_n_m,
                "a finite value >= 0 [N/m]",
            ));
        }
        if !rest_m.is_finite() {
            return Err(bad("rest_m", rest_m, "a finite position [m]"));
        }
        if mass_kg == 0.0 && damping_ns_m == 0.0 && stiffness_n_m == 0.0 {
            return Err(bad("mass_kg", 0.0, "m, b and c not all zero"));
        }
        Ok(AxisParams {
            mass_kg,
            damping_ns_m,
            stiffness_n_m,
            rest_m,
        })
    }

    /// The velocity admittance of level `k` [(m/s)/N] with a small mass: `b = 1/k`, `c = 0`.
    pub fn velocity_admittance(k: f64, mass_kg: f64) -> Result<Self, CoreError> {
        if !(k.is_finite() && k >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "k",
                value: k,
                expected: "a finite level >= 0 [(m/s)/N]",
            });
        }
        let damping = if k > 0.0 { 1.0 / k } else { f64::INFINITY };
        AxisParams::new(mass_kg, damping, 0.0, 0.0)
    }

    /// These parameters with the difficulty level `k` applied as `mapping` says.
    pub fn with_level(&self, k: f64, mapping: LevelMapping) -> Result<Self, CoreError> {
        if !(k.is_finite() && k >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "k",
                value: k,
                expected: "a finite level >= 0",
            });
        }
        match mapping {
            LevelMapping::Compliance => {
                let b = if k > 0.0 { 1.0 / k } else { f64::INFINITY };
                AxisParams::new(self.mass_kg, b, self.stiffness_n_m, self.rest_m)
            }
            LevelMapping::Stiffness => {
                AxisParams::new(self.mass_kg, self.damping_ns_m, k, self.rest_m)
            }
        }
    }

    /// Mass [kg].
    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// Damping [N s/m] (infinite: held).
    pub fn damping_ns_m(&self) -> f64 {
        self.damping_ns_m
    }

    /// Stiffness [N/m].
    pub fn stiffness_n_m(&self) -> f64 {
        self.stiffness_n_m
    }

    /// Rest position of the spring [m].
    pub fn rest_m(&self) -> f64 {
        self.rest_m
    }

    /// Stored energy `m v^2 / 2 + c (q - q_rest)^2 / 2` [J].
    ///
    /// Real-time safe.
    pub fn energy_j(&self, state: AxisState) -> f64 {
        let x = state.position_m - self.rest_m;
        0.5 * self.mass_kg * state.velocity_m_s.powi(2) + 0.5 * self.stiffness_n_m * x * x
    }
}

/// The changing state of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisState {
    /// Position q [m].
    pub position_m: f64,
    /// Velocity q' [m/s].
    pub velocity_m_s: f64,
}

/// One backward-Euler step of an axis under force `force_n` over `dt_s` (module docs).
///
/// Real-time safe: no allocation, no panic; a non-finite force or a `dt_s` that is not a
/// finite positive number leaves the state unchanged and returns an error.
pub fn step(
    params: &AxisParams,
    state: AxisState,
    force_n: f64,
    dt_s: f64,
) -> Result<AxisState, CoreError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(CoreError::InvalidParameter {
            name: "dt_s",
            value: dt_s,
            expected: "a finite time step > 0 [s]",
        });
    }
    if !force_n.is_finite() {
        return Err(CoreError::NonFiniteValue {
            name: "force_n",
            value: force_n,
        });
    }
    let (m, b, c) = (params.mass_kg, params.damping_ns_m, params.stiffness_n_m);
    let velocity = if b.is_infinite() {
        0.0 // held
    } else {
        let spring = c * (state.position_m - params.rest_m);
        (m * state.velocity_m_s + dt_s * (force_n - spring)) / (m + dt_s * b + dt_s * dt_s * c)
    };
    Ok(AxisState {
        position_m: state.position_m + dt_s * velocity,
        velocity_m_s: velocity,
    })
}
