//! Why the supervisor faulted: [`FaultCause`] with the values that tripped it, and the
//! [`FaultEvent`] that carries it to the session layer (docs/safety.md lists every cause).

use std::fmt;

/// The name of handle `h` (0 left, 1 right), as messages give it.
fn handle_name(h: usize) -> &'static str {
    if h == 0 {
        "left"
    } else {
        "right"
    }
}

/// Why the supervisor faulted, with the values that tripped it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum FaultCause {
    /// A sensor value (position, velocity, force) or the sample's time is NaN or infinite.
    NonFiniteSensor {
        /// Handle index (0 left, 1 right).
        handle: usize,
    },
    /// The force sensor reads beyond its range.
    SensorOutOfRange {
        /// Handle index.
        handle: usize,
        /// |F| [N].
        force_n: f64,
    },
    /// The latest sample arrived later after its measurement than the samples before it, by
    /// more than `max_sample_age_s` (the link delays, or the robot's clock runs slow).
    StaleSample {
        /// Its lateness [s].
        age_s: f64,
    },
    /// The robot's clock stands still: a new sample carries the time of the one before.
    ClockFrozen {
        /// The repeated time, on the robot's clock [s].
        time_s: f64,
    },
    /// The robot's clock went backwards: a new sample is older than the one before.
    ClockBackwards {
        /// How far back [s].
        step_s: f64,
    },
    /// The robot's clock runs ahead of the loop's beyond `clock_tolerance_s` (it jumped, or
    /// drifts faster than `max_clock_drift`).
    ClockDrift {
        /// How far ahead [s].
        lead_s: f64,
    },
    /// A handle's force is over the limit.
    ForceLimit {
        /// Handle index.
        handle: usize,
        /// |F| [N].
        force_n: f64,
    },
    /// A handle's speed is over the limit.
    SpeedLimit {
        /// Handle index.
        handle: usize,
        /// |v| [m/s].
        speed_m_s: f64,
    },
    /// A handle is outside its hard workspace wall.
    WallCrossed {
        /// Handle index.
        handle: usize,
        /// x [m].
        x_m: f64,
        /// y [m].
        y_m: f64,
    },
    /// A handle is outside its travel.
    TravelLimit {
        /// Handle index.
        handle: usize,
        /// Axis (0 x, 1 y, 2 z).
        axis: usize,
        /// Position [m].
        position_m: f64,
    },
    /// The e-stop is pressed (or was commanded).
    EStop,
    /// No new sample from the device within the timeout.
    DeviceLinkLost {
        /// Time since the last sample [s].
        silent_s: f64,
    },
    /// No heartbeat from the session layer within the timeout.
    SessionSilent {
        /// Time since the last heartbeat [s].
        silent_s: f64,
    },
}

impl FaultCause {
    /// Every cause's name, in the order of the checks (docs/safety.md).
    pub const NAMES: [&'static str; 13] = [
        "DeviceLinkLost",
        "EStop",
        "NonFiniteSensor",
        "SensorOutOfRange",
        "ClockFrozen",
        "ClockBackwards",
        "StaleSample",
        "ClockDrift",
        "ForceLimit",
        "SpeedLimit",
        "TravelLimit",
        "WallCrossed",
        "SessionSilent",
    ];

    /// The cause's name, as events and the dashboard show it (`"ForceLimit"`).
    ///
    /// Real-time safe: returns a static string.
    pub fn name(&self) -> &'static str {
        match self {
            FaultCause::NonFiniteSensor { .. } => "NonFiniteSensor",
            FaultCause::SensorOutOfRange { .. } => "SensorOutOfRange",
            FaultCause::StaleSample { .. } => "StaleSample",
            FaultCause::ClockFrozen { .. } => "ClockFrozen",
            FaultCause::ClockBackwards { .. } => "ClockBackwards",
            FaultCause::ClockDrift { .. } => "ClockDrift",
            FaultCause::ForceLimit { .. } => "ForceLimit",
            FaultCause::SpeedLimit { .. } => "SpeedLimit",
            FaultCause::WallCrossed { .. } => "WallCrossed",
            FaultCause::TravelLimit { .. } => "TravelLimit",
            FaultCause::EStop => "EStop",
            FaultCause::DeviceLinkLost { .. } => "DeviceLinkLost",
            FaultCause::SessionSilent { .. } => "SessionSilent",
        }
    }
}

/// A cause and its values in words: `ForceLimit (left handle, 64.03 N)`.
impl fmt::Display for FaultCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = self.name();
        match *self {
            FaultCause::NonFiniteSensor { handle } => {
                write!(
                    f,
                    "{name} ({} handle or the sample's time)",
                    handle_name(handle)
                )
            }
            FaultCause::SensorOutOfRange { handle, force_n }
            | FaultCause::ForceLimit { handle, force_n } => {
                write!(f, "{name} ({} handle, {force_n:.2} N)", handle_name(handle))
            }
            FaultCause::SpeedLimit { handle, speed_m_s } => {
                write!(
                    f,
                    "{name} ({} handle, {speed_m_s:.3} m/s)",
                    handle_name(handle)
                )
            }
            FaultCause::WallCrossed { handle, x_m, y_m } => write!(
                f,
                "{name} ({} handle at x {:.1} mm, y {:.1} mm)",
                handle_name(handle),
                x_m * 1e3,
                y_m * 1e3
            ),
            FaultCause::TravelLimit {
                handle,
                axis,
                position_m,
            } => write!(
                f,
                "{name} ({} handle, {} = {:.1} mm)",
                handle_name(handle),
                ["x", "y", "z"][axis.min(2)],
                position_m * 1e3
            ),
            FaultCause::StaleSample { age_s } => write!(f, "{name} ({:.1} ms late)", age_s * 1e3),
            FaultCause::ClockFrozen { time_s } => {
                write!(f, "{name} (the robot's time stays at {time_s} s)")
            }
            FaultCause::ClockBackwards { step_s } => {
                write!(f, "{name} ({:.3} ms back)", step_s * 1e3)
            }
            FaultCause::ClockDrift { lead_s } => write!(f, "{name} ({:.1} ms ahead)", lead_s * 1e3),
            FaultCause::EStop => write!(f, "{name} (pressed)"),
            FaultCause::DeviceLinkLost { silent_s } | FaultCause::SessionSilent { silent_s } => {
                write!(f, "{name} (silent for {:.1} ms)", silent_s * 1e3)
            }
        }
    }
}

/// A fault with the time it took effect: handed to the session layer and stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultEvent {
    /// When it took effect, on the loop's clock [s]: the tick that raised it, or the moment a
    /// commanded e-stop was applied.
    pub time_s: f64,
    /// Why.
    pub cause: FaultCause,
}

#[cfg(test)]
mod tests {
    use super::FaultCause;

    #[test]
    fn every_cause_has_its_name_listed_once() {
        let all = [
            FaultCause::NonFiniteSensor { handle: 0 },
            FaultCause::SensorOutOfRange {
                handle: 0,
                force_n: 0.0,
            },
            FaultCause::StaleSample { age_s: 0.0 },
            FaultCause::ClockFrozen { time_s: 0.0 },
            FaultCause::ClockBackwards { step_s: 0.0 },
            FaultCause::ClockDrift { lead_s: 0.0 },
            FaultCause::ForceLimit {
                handle: 0,
                force_n: 0.0,
            },
            FaultCause::SpeedLimit {
                handle: 0,
                speed_m_s: 0.0,
            },
            FaultCause::WallCrossed {
                handle: 0,
                x_m: 0.0,
                y_m: 0.0,
            },
            FaultCause::TravelLimit {
                handle: 0,
                axis: 0,
                position_m: 0.0,
            },
            FaultCause::EStop,
            FaultCause::DeviceLinkLost { silent_s: 0.0 },
            FaultCause::SessionSilent { silent_s: 0.0 },
        ];
        assert_eq!(all.len(), FaultCause::NAMES.len());
        for cause in all {
            let n = FaultCause::NAMES
                .iter()
                .filter(|&&n| n == cause.name())
                .count();
            assert_eq!(n, 1, "{}", cause.name());
            assert!(cause.to_string().starts_with(cause.name()));
        }
    }
}
