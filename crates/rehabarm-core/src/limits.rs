//! The supervisor's limits and the checks of one sample against them (docs/safety.md).
//!
//! The checks of a sample on its own, in order: the e-stop, every value finite, each force
//! sensor within its range (the sensor checks); each handle's force and speed under their
//! limits, inside its travel and its hard wall (the motion checks). The supervisor checks the
//! robot's clock between the two ([`crate::device_clock`]).

use crate::device::{DeviceSample, HANDLES};
use crate::device_clock::ClockLimits;
use crate::error::CoreError;
use crate::fault::FaultCause;
use crate::geometry::{Boundary, Polygon};

/// The supervisor's limits: immutable, validated.
#[derive(Debug, Clone)]
pub struct SafetyLimits {
    /// Largest |F| a handle may see [N].
    pub max_force_n: f64,
    /// Largest |v| of a handle [m/s].
    pub max_speed_m_s: f64,
    /// The force sensor's range [N]: beyond it the reading is a sensor fault.
    pub sensor_range_n: f64,
    /// Largest lateness of a sample against the robot's learnt clock offset [s].
    pub max_sample_age_s: f64,
    /// Largest lead of the robot's clock against its learnt offset [s].
    pub clock_tolerance_s: f64,
    /// Largest drift of the robot's clock against the loop's [s/s] (2e-4: 200 ppm).
    pub max_clock_drift: f64,
    /// Device watchdog [s].
    pub device_timeout_s: f64,
    /// Session-layer watchdog [s].
    pub session_timeout_s: f64,
    /// Output starts only while both handles' |F| is below this [N].
    pub small_force_n: f64,
    /// Output ramp after start or resume [s].
    pub ramp_s: f64,
    /// Hard wall of each handle in the x-y plane (the boundary plus a margin), or none.
    pub walls: [Option<Polygon>; HANDLES],
    /// Travel of each handle: rows x, y, z; columns min, max [m].
    pub travel_m: [[[f64; 2]; 3]; HANDLES],
}

impl SafetyLimits {
    /// The output ramp rehabarm's supervisor runs with [s] ([`SafetyLimits::ramp_s`]): after a
    /// start or a resume the output scale goes from 0 to 1 in 0.1 s.
    pub const DEFAULT_RAMP_S: f64 = 0.1;

    /// Check that every limit is a finite positive number and every travel has min < max.
    pub fn validate(self) -> Result<Self, CoreError> {
        let positive = [
            ("max_force_n", self.max_force_n),
            ("max_speed_m_s", self.max_speed_m_s),
            ("sensor_range_n", self.sensor_range_n),
            ("max_sample_age_s", self.max_sample_age_s),
            ("clock_tolerance_s", self.clock_tolerance_s),
            ("device_timeout_s", self.device_timeout_s),
            ("session_timeout_s", self.session_timeout_s),
            ("small_force_n", self.small_force_n),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(CoreError::InvalidParameter {
                    name,
                    value,
                    expected: "a finite value > 0",
                });
            }
        }
        let at_least_zero = [
            ("ramp_s", self.ramp_s, "a finite value >= 0 [s]"),
            (
                "max_clock_drift",
                self.max_clock_drift,
                "a finite drift rate >= 0 and below 0.01 [s/s]",
            ),
        ];
        for (name, value, expected) in at_least_zero {
            if !(value.is_finite() && value >= 0.0) {
                return Err(CoreError::InvalidParameter {
                    name,
                    value,
                    expected,
                });
            }
        }
        if self.max_clock_drift >= 0.01 {
            return Err(CoreError::InvalidParameter {
                name: "max_clock_drift",
                value: self.max_clock_drift,
                expected: "a finite drift rate >= 0 and below 0.01 [s/s]",
            });
        }
        for travel in &self.travel_m {
            for &[lo, hi] in travel {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(CoreError::InvalidParameter {
                        name: "travel_m",
                        value: lo,
                        expected: "finite [min, max] with min < max",
                    });
                }
            }
        }
        Ok(self)
    }

    /// The limits the robot's clock is checked against.
    pub fn clock(&self) -> ClockLimits {
        ClockLimits {
            max_sample_age_s: self.max_sample_age_s,
            clock_tolerance_s: self.clock_tolerance_s,
            max_clock_drift: self.max_clock_drift,
        }
    }
}

/// `|v|`. Real-time safe.
pub(crate) fn norm(v: [f64; 3]) -> f64 {
    norm_sq(v).sqrt()
}

/// `|v|^2`. Real-time safe.
fn norm_sq(v: [f64; 3]) -> f64 {
    v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
}

/// `sqrt(sq)` when it exceeds `limit` (a finite limit > 0), else None: exactly the test
/// `sqrt(sq) > limit`, with the square root taken only near or over the limit. Below
/// `limit^2 (1 - 1e-12)` (computed with a relative error under 1e-15) the true root is under
/// `limit`, so its rounded value is at most `limit`. (Strictly below: an infinite `sq` is
/// never below an overflowed threshold.) Real-time safe.
fn over(sq: f64, limit: f64) -> Option<f64> {
    if sq < limit * limit * (1.0 - 1e-12) {
        return None;
    }
    let root = sq.sqrt();
    (root > limit).then_some(root)
}

/// Whether every value is finite: `x * 0` is 0 for a finite `x` and NaN otherwise, and a sum
/// with a NaN is NaN (one test instead of one a value). Real-time safe.
fn all_finite(values: &[f64]) -> bool {
    values.iter().fold(0.0, |acc, &v| acc + v * 0.0).is_finite()
}

/// The first sensor check a sample fails, if any: the e-stop, every value finite, each
/// force sensor within its range.
///
/// Real-time safe.
pub(crate) fn check_sensors(limits: &SafetyLimits, sample: &DeviceSample) -> Option<FaultCause> {
    if sample.estop {
        return Some(FaultCause::EStop);
    }
    for (i, h) in sample.handles.iter().enumerate() {
        let values = [
            sample.time_s,
            h.position_m[0],
            h.position_m[1],
            h.position_m[2],
            h.velocity_m_s[0],
            h.velocity_m_s[1],
            h.velocity_m_s[2],
            h.force_n[0],
            h.force_n[1],
            h.force_n[2],
        ];
        if !all_finite(&values) {
            return Some(FaultCause::NonFiniteSensor { handle: i });
        }
        if let Some(force) = over(norm_sq(h.force_n), limits.sensor_range_n) {
            return Some(FaultCause::SensorOutOfRange {
                handle: i,
                force_n: force,
            });
        }
    }
    None
}

/// The first motion check a sample fails, if any: each handle's force and speed, its travel
/// and its hard wall.
///
/// Real-time safe.
pub(crate) fn check_motion(limits: &SafetyLimits, sample: &DeviceSample) -> Option<FaultCause> {
    for (i, h) in sample.handles.iter().enumerate() {
        if let Some(force) = over(norm_sq(h.force_n), limits.max_force_n) {
            return Some(FaultCause::ForceLimit {
                handle: i,
                force_n: force,
            });
        }
        if let Some(speed) = over(norm_sq(h.velocity_m_s), limits.max_speed_m_s) {
            return Some(FaultCause::SpeedLimit {
                handle: i,
                speed_m_s: speed,
            });
        }
        for (axis, &[lo, hi]) in limits.travel_m[i].iter().enumerate() {
            let x = h.position_m[axis];
            if x < lo || x > hi {
                return Some(FaultCause::TravelLimit {
                    handle: i,
                    axis,
                    position_m: x,
                });
            }
        }
        if let Some(wall) = &limits.walls[i] {
            let p = [h.position_m[0], h.position_m[1]];
            // well inside, the quick path knows what the query would say
            if !wall.clear_of(p, 0.0) && !wall.obstacle(p).is_ok_and(|o| o.inside) {
                return Some(FaultCause::WallCrossed {
                    handle: i,
                    x_m: p[0],
                    y_m: p[1],
                });
            }
        }
    }
    None
}

/// The first check of a sample on its own that it fails, if any: the sensor checks, then the
/// motion checks (the robot's clock needs the samples before it: [`Supervisor`] checks it
/// between the two).
///
/// Real-time safe.
pub fn check_sample(limits: &SafetyLimits, sample: &DeviceSample) -> Option<FaultCause> {
    check_sensors(limits, sample).or_else(|| check_motion(limits, sample))
}
