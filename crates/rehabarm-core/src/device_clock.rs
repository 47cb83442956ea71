//! The robot's clock as the supervisor tracks it (docs/safety.md, "The robot's clock").
//!
//! Every sample carries the time the robot measured it, on the robot's own clock, which may
//! have any constant offset from the loop's. The tracker learns that offset and checks each new
//! sample against it, both ways:
//!
//! * the time must increase from one sample to the next (`ClockFrozen` when it repeats,
//!   `ClockBackwards` when it falls);
//! * the sample's lateness, `(arrival - time) - offset`, must stay at most `max_sample_age_s`
//!   (`StaleSample`: the link delays, or the robot's clock runs slow) and at least
//!   `-clock_tolerance_s` (`ClockDrift`: the robot's clock runs ahead of the loop's).
//!
//! Until the supervisor is first armed the offset is the smallest `arrival - time` seen (the
//! sample that travelled fastest); from then on it follows the samples by at most
//! `max_clock_drift` seconds per second, the drift two free-running clocks may have. A jump, or
//! a drift faster than that, therefore stays a fault: it clears only in a new loop (a new
//! session), which learns the offset anew.

use crate::fault::FaultCause;

/// What the tracker checks against (from the supervisor's limits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockLimits {
    /// Largest lateness of a sample [s].
    pub max_sample_age_s: f64,
    /// Largest lead of the robot's clock [s].
    pub clock_tolerance_s: f64,
    /// Largest drift rate of the robot's clock against the loop's [s/s].
    pub max_clock_drift: f64,
}

/// The tracked robot clock: the learnt offset and the verdict on the latest sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceClock {
    last_time_s: f64,
    last_arrival_s: f64,
    offset_s: f64,
    locked: bool,
    cause: Option<FaultCause>,
}

impl Default for DeviceClock {
    fn default() -> Self {
        DeviceClock {
            last_time_s: f64::NAN,
            last_arrival_s: f64::NAN,
            offset_s: f64::NAN,
            locked: false,
            cause: None,
        }
    }
}

impl DeviceClock {
    /// Take a new sample's time `time_s` (robot's clock), which arrived at `arrival_s` (loop's
    /// clock), and judge it. A non-finite time is left to the sensor check.
    ///
    /// Real-time safe.
    pub fn observe(&mut self, limits: &ClockLimits, time_s: f64, arrival_s: f64) {
        if !(time_s.is_finite() && arrival_s.is_finite()) {
            self.cause = None;
            return;
        }
        let mut cause = None;
        if self.last_time_s.is_finite() {
            if time_s == self.last_time_s {
                cause = Some(FaultCause::ClockFrozen { time_s });
            } else if time_s < self.last_time_s {
                cause = Some(FaultCause::ClockBackwards {
                    step_s: self.last_time_s - time_s,
                });
            }
        }
        let seen = arrival_s - time_s;
        if !self.offset_s.is_finite() {
            self.offset_s = seen;
        } else if !self.locked {
            self.offset_s = self.offset_s.min(seen);
        } else {
            let step = limits.max_clock_drift * (arrival_s - self.last_arrival_s).max(0.0);
            self.offset_s += (seen - self.offset_s).clamp(-step, step);
        }
        if cause.is_none() {
            let lateness = seen - self.offset_s;
            if lateness > limits.max_sample_age_s {
                cause = Some(FaultCause::StaleSample { age_s: lateness });
            } else if lateness < -limits.clock_tolerance_s {
                cause = Some(FaultCause::ClockDrift { lead_s: -lateness });
            }
        }
        self.last_time_s = time_s;
        self.last_arrival_s = arrival_s;
        self.cause = cause;
    }

    /// From now on the offset only follows at the drift rate (the supervisor's first arm).
    pub fn lock(&mut self) {
        self.locked = true;
    }

    /// What is wrong with the latest sample's time, if anything.
    ///
    /// Real-time safe.
    pub fn cause(&self) -> Option<FaultCause> {
        self.cause
    }

    /// The learnt offset, loop's clock minus robot's [s] (NaN before the first sample).
    pub fn offset_s(&self) -> f64 {
        self.offset_s
    }
}
