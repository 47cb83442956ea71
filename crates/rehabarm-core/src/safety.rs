//! The safety supervisor: always on, separate from the adaptive parts (docs/safety.md).
//!
//! Every tick it checks the latest device sample and the watchdogs, and decides the state and
//! the output scale that the controller applies to its command. States: `Idle -> Ready ->
//! Running <-> Paused`, and any state `-> Fault`. A fault is latched: it is cleared only by an
//! explicit [`Supervisor::reset`] once its cause is gone, and while it lasts the output is the
//! defined safe command, scale 0 (hold: zero velocity). Output starts only after a small-force
//! check and ramps up from 0 over `ramp_s`.
//!
//! Checks, every tick in Ready, Running and Paused (the e-stop in every state):
//! finite and in-range sensor values; a fresh sample (received no later than
//! `max_sample_age_s` after the device measured it); each handle's force and speed under their limits; each handle inside its
//! hard wall (the subject's boundary plus a margin, behind the soft field) and its travel; the
//! e-stop input; the device link (a new sample within `device_timeout_s`) and the session layer
//! (a heartbeat within `session_timeout_s`, in Running).

use crate::error::CoreError;
use crate::geometry::{Boundary, Polygon};

/// Number of handles (left, right).
pub const HANDLES: usize = 2;

/// What the device reports for one handle, device frame, SI.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandleSample {
    /// Position [m].
    pub position_m: [f64; 3],
    /// Velocity [m/s].
    pub velocity_m_s: [f64; 3],
    /// Force the person applies, from the handle's force sensor [N].
    pub force_n: [f64; 3],
}

/// One sample of the device: both handles and the e-stop, stamped with the device's time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeviceSample {
    /// When the device measured it, on the supervisor's clock [s].
    pub time_s: f64,
    /// Left and right handles.
    pub handles: [HandleSample; HANDLES],
    /// The e-stop input: true when pressed.
    pub estop: bool,
}

/// Supervisor states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SafetyState {
    /// Nothing runs; no output.
    #[default]
    Idle,
    /// Checks run; no output yet.
    Ready,
    /// Output on (ramped in).
    Running,
    /// Output held at zero; checks run.
    Paused,
    /// Latched fault: output held at zero until a reset once the cause is gone.
    Fault,
}

impl SafetyState {
    /// The state's name.
    pub fn name(self) -> &'static str {
        match self {
            SafetyState::Idle => "idle",
            SafetyState::Ready => "ready",
            SafetyState::Running => "running",
            SafetyState::Paused => "paused",
            SafetyState::Fault => "fault",
        }
    }
}

/// Why the supervisor faulted, with the values that tripped it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum FaultCause {
    /// A sensor value (position, velocity, force) is NaN or infinite.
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
    /// The latest sample is too old.
    StaleSample {
        /// Its age [s].
        age_s: f64,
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

/// A fault with its time: handed to the session layer and stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultEvent {
    /// When it was detected [s].
    pub time_s: f64,
    /// Why.
    pub cause: FaultCause,
}

/// The supervisor's limits: immutable, validated.
#[derive(Debug, Clone)]
pub struct SafetyLimits {
    /// Largest |F| a handle may see [N].
    pub max_force_n: f64,
    /// Largest |v| of a handle [m/s].
    pub max_speed_m_s: f64,
    /// The force sensor's range [N]: beyond it the reading is a sensor fault.
    pub sensor_range_n: f64,
    /// Oldest acceptable sample [s].
    pub max_sample_age_s: f64,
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
    /// Check that every limit is a finite positive number and every travel has min < max.
    pub fn validate(self) -> Result<Self, CoreError> {
        let positive = [
            ("max_force_n", self.max_force_n),
            ("max_speed_m_s", self.max_speed_m_s),
            ("sensor_range_n", self.sensor_range_n),
            ("max_sample_age_s", self.max_sample_age_s),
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
        if !(self.ramp_s.is_finite() && self.ramp_s >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "ramp_s",
                value: self.ramp_s,
                expected: "a finite value >= 0 [s]",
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
}

/// `|v|`. Real-time safe.
fn norm(v: [f64; 3]) -> f64 {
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

/// The first safety check a sample fails, if any (the checks of the module docs). Its age is
/// taken when it was received, `received_s`: silence afterwards is the link watchdog's.
///
/// Real-time safe.
pub fn check_sample(
    limits: &SafetyLimits,
    sample: &DeviceSample,
    received_s: f64,
) -> Option<FaultCause> {
    if sample.estop {
        return Some(FaultCause::EStop);
    }
    let mut force_sq = [0.0; HANDLES];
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
        force_sq[i] = norm_sq(h.force_n);
        if let Some(force) = over(force_sq[i], limits.sensor_range_n) {
            return Some(FaultCause::SensorOutOfRange {
                handle: i,
                force_n: force,
            });
        }
    }
    let age = received_s - sample.time_s;
    if age > limits.max_sample_age_s {
        return Some(FaultCause::StaleSample { age_s: age });
    }
    for (i, h) in sample.handles.iter().enumerate() {
        if let Some(force) = over(force_sq[i], limits.max_force_n) {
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

/// What the supervisor decided this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The state after this tick.
    pub state: SafetyState,
    /// Scale for the controller's output, 0 (hold) to 1: 0 in every state but Running.
    pub output_scale: f64,
    /// A fault raised this tick.
    pub fault: Option<FaultEvent>,
}

/// The supervisor: immutable limits and its changing state.
#[derive(Debug, Clone)]
pub struct Supervisor {
    limits: SafetyLimits,
    state: SafetyState,
    fault: Option<FaultEvent>,
    last: Option<DeviceSample>,
    last_arrival_s: f64,
    heartbeat_s: f64,
    now_s: f64,
    ramp_elapsed_s: f64,
}

impl Supervisor {
    /// A supervisor in Idle.
    pub fn new(limits: SafetyLimits) -> Result<Self, CoreError> {
        Ok(Supervisor {
            limits: limits.validate()?,
            state: SafetyState::Idle,
            fault: None,
            last: None,
            last_arrival_s: f64::NEG_INFINITY,
            heartbeat_s: f64::NEG_INFINITY,
            now_s: 0.0,
            ramp_elapsed_s: 0.0,
        })
    }

    /// The limits.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// The current state.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<FaultEvent> {
        self.fault
    }

    /// The session layer's heartbeat (call at least every `session_timeout_s`).
    ///
    /// Real-time safe.
    pub fn heartbeat(&mut self, now_s: f64) {
        self.heartbeat_s = now_s;
    }

    fn trip(&mut self, now_s: f64, cause: FaultCause) -> Option<FaultEvent> {
        if self.state == SafetyState::Fault {
            return None; // latched: the first cause is the one reported
        }
        let event = FaultEvent {
            time_s: now_s,
            cause,
        };
        self.state = SafetyState::Fault;
        self.fault = Some(event);
        Some(event)
    }

    fn verdict(&self, fault: Option<FaultEvent>) -> Verdict {
        let scale = if self.state == SafetyState::Running {
            if self.limits.ramp_s > 0.0 {
                (self.ramp_elapsed_s / self.limits.ramp_s).min(1.0)
            } else {
                1.0
            }
        } else {
            0.0
        };
        Verdict {
            state: self.state,
            output_scale: scale,
            fault,
        }
    }

    fn current_cause(&self, now_s: f64) -> Option<FaultCause> {
        let silent = now_s - self.last_arrival_s;
        if silent > self.limits.device_timeout_s {
            return Some(FaultCause::DeviceLinkLost { silent_s: silent });
        }
        if let Some(sample) = &self.last {
            if let Some(cause) = check_sample(&self.limits, sample, self.last_arrival_s) {
                return Some(cause);
            }
        }
        if self.state == SafetyState::Running {
            let silent = now_s - self.heartbeat_s;
            if silent > self.limits.session_timeout_s {
                return Some(FaultCause::SessionSilent { silent_s: silent });
            }
        }
        None
    }

    /// One tick: take the device's new sample (None when nothing arrived) and decide.
    ///
    /// Real-time safe: no allocation, no panic.
    pub fn tick(&mut self, now_s: f64, sample: Option<DeviceSample>) -> Verdict {
        let dt = if now_s.is_finite() {
            (now_s - self.now_s).max(0.0)
        } else {
            0.0
        };
        self.now_s = now_s;
        if let Some(s) = sample {
            self.last = Some(s);
            self.last_arrival_s = now_s;
        }
        let mut raised = None;
        if self.state != SafetyState::Fault {
            let cause = match self.state {
                SafetyState::Idle => self.last.filter(|s| s.estop).map(|_| FaultCause::EStop),
                _ => self.current_cause(now_s),
            };
            if let Some(cause) = cause {
                raised = self.trip(now_s, cause);
            }
        }
        if self.state == SafetyState::Running {
            self.ramp_elapsed_s += dt;
        }
        self.verdict(raised)
    }

    fn refuse(&self, command: &'static str, reason: &'static str) -> CoreError {
        CoreError::Refused {
            command,
            state: self.state.name(),
            reason,
        }
    }

    /// Idle -> Ready: the checks start. Refused unless the device is talking and its latest
    /// sample passes every check.
    pub fn arm(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Idle {
            return Err(self.refuse("arm", "only from idle"));
        }
        if self.current_cause(self.now_s).is_some() || self.last.is_none() {
            return Err(self.refuse("arm", "the device is silent or a safety check fails"));
        }
        self.state = SafetyState::Ready;
        Ok(self.state)
    }

    fn small_forces(&self) -> bool {
        self.last.is_some_and(|s| {
            s.handles
                .iter()
                .all(|h| norm(h.force_n) < self.limits.small_force_n)
        })
    }

    /// Ready -> Running after the small-force check; the output ramps in from 0.
    pub fn start(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Ready {
            return Err(self.refuse("start", "only from ready"));
        }
        if !self.small_forces() {
            return Err(self.refuse("start", "a handle is being pushed: release it first"));
        }
        self.heartbeat_s = self.now_s;
        self.ramp_elapsed_s = 0.0;
        self.state = SafetyState::Running;
        Ok(self.state)
    }

    /// Running -> Paused: output held at zero.
    pub fn pause(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Running {
            return Err(self.refuse("pause", "only while running"));
        }
        self.state = SafetyState::Paused;
        Ok(self.state)
    }

    /// Paused -> Running after the small-force check; the output ramps in again.
    pub fn resume(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Paused {
            return Err(self.refuse("resume", "only while paused"));
        }
        if !self.small_forces() {
            return Err(self.refuse("resume", "a handle is being pushed: release it first"));
        }
        self.heartbeat_s = self.now_s;
        self.ramp_elapsed_s = 0.0;
        self.state = SafetyState::Running;
        Ok(self.state)
    }

    /// Ready, Running or Paused -> Idle.
    pub fn stop(&mut self) -> Result<SafetyState, CoreError> {
        if !matches!(
            self.state,
            SafetyState::Ready | SafetyState::Running | SafetyState::Paused
        ) {
            return Err(self.refuse("stop", "nothing to stop"));
        }
        self.state = SafetyState::Idle;
        Ok(self.state)
    }

    /// The software e-stop: any state -> Fault at once.
    pub fn estop(&mut self) -> Verdict {
        let raised = self.trip(self.now_s, FaultCause::EStop);
        self.verdict(raised)
    }

    /// Fault -> Idle, only once the cause is gone (the latest sample passes every check and the
    /// device is talking).
    pub fn reset(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Fault {
            return Err(self.refuse("reset", "no fault to reset"));
        }
        let Some(sample) = &self.last else {
            return Err(self.refuse("reset", "no sample from the device"));
        };
        if check_sample(&self.limits, sample, self.last_arrival_s).is_some() {
            return Err(self.refuse("reset", "the cause is still there"));
        }
        if self.now_s - self.last_arrival_s > self.limits.device_timeout_s {
            return Err(self.refuse("reset", "the device is still silent"));
        }
        if matches!(self.fault.map(|f| f.cause), Some(FaultCause::EStop)) && sample.estop {
            return Err(self.refuse("reset", "the e-stop is still pressed"));
        }
        self.fault = None;
        self.state = SafetyState::Idle;
        Ok(self.state)
    }
}
