//! The safety supervisor: always on, separate from the adaptive parts (docs/safety.md).
//!
//! Every tick it checks the latest device sample and the watchdogs, and decides the state and
//! the output scale that the controller applies to its command. States: `Idle -> Ready ->
//! Running <-> Paused`, and any state `-> Fault`. A fault is latched: it is cleared only by an
//! explicit [`Supervisor::reset`] once its cause is gone, and while it lasts the output is the
//! defined safe command, scale 0 (hold: zero velocity). A reset leads to Idle, which holds too:
//! motion starts again only with an arm and a start. Output starts only after a small-force
//! check and ramps up from 0 over `ramp_s`.
//!
//! Checks, every tick in Ready, Running and Paused (the e-stop in every state), in order: the
//! device link (a new sample within `device_timeout_s`); the latest sample's sensor checks
//! ([`crate::limits`]); the robot's clock ([`crate::device_clock`]: rising times, lateness
//! and lead against the learnt offset); its motion checks (force, speed, travel, hard wall);
//! the session layer (a heartbeat within `session_timeout_s`, in Running).

use crate::device::DeviceSample;
use crate::device_clock::DeviceClock;
use crate::error::CoreError;
use crate::fault::{FaultCause, FaultEvent};
use crate::limits::{check_motion, check_sensors, norm};
pub use crate::limits::{check_sample, SafetyLimits};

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
    clock: DeviceClock,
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
            clock: DeviceClock::default(),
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

    /// The loop's time of the latest tick [s].
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// The robot's clock as tracked (its learnt offset).
    pub fn device_clock(&self) -> &DeviceClock {
        &self.clock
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

    /// What is wrong now with the device, apart from the session layer: a silent link, or
    /// the latest sample's first failed check (sensors, the robot's clock, motion).
    fn device_cause(&self, now_s: f64) -> Option<FaultCause> {
        let silent = now_s - self.last_arrival_s;
        if silent > self.limits.device_timeout_s {
            return Some(FaultCause::DeviceLinkLost { silent_s: silent });
        }
        let sample = self.last.as_ref()?;
        check_sensors(&self.limits, sample)
            .or(self.clock.cause())
            .or_else(|| check_motion(&self.limits, sample))
    }

    fn current_cause(&self, now_s: f64) -> Option<FaultCause> {
        if let Some(cause) = self.device_cause(now_s) {
            return Some(cause);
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
            self.clock.observe(&self.limits.clock(), s.time_s, now_s);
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

    fn refuse(
        &self,
        command: &'static str,
        reason: &'static str,
        cause: Option<FaultCause>,
    ) -> CoreError {
        CoreError::Refused {
            command,
            state: self.state.name(),
            reason,
            cause,
        }
    }

    /// Idle -> Ready: the checks start. Refused unless the device is talking and its latest
    /// sample passes every check (the refusal names the check that fails). The first arm
    /// fixes the robot's clock offset learnt so far (module [`crate::device_clock`]).
    pub fn arm(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Idle {
            return Err(self.refuse("arm", "only from idle", None));
        }
        if self.last.is_none() {
            return Err(self.refuse("arm", "no sample from the device yet", None));
        }
        if let Some(cause) = self.device_cause(self.now_s) {
            return Err(self.refuse("arm", "a safety check fails", Some(cause)));
        }
        self.clock.lock();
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
            return Err(self.refuse("start", "only from ready", None));
        }
        if !self.small_forces() {
            return Err(self.refuse("start", "a handle is being pushed: release it first", None));
        }
        self.heartbeat_s = self.now_s;
        self.ramp_elapsed_s = 0.0;
        self.state = SafetyState::Running;
        Ok(self.state)
    }

    /// Running -> Paused: output held at zero.
    pub fn pause(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Running {
            return Err(self.refuse("pause", "only while running", None));
        }
        self.state = SafetyState::Paused;
        Ok(self.state)
    }

    /// Paused -> Running after the small-force check; the output ramps in again.
    pub fn resume(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Paused {
            return Err(self.refuse("resume", "only while paused", None));
        }
        if !self.small_forces() {
            return Err(self.refuse("resume", "a handle is being pushed: release it first", None));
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
            return Err(self.refuse("stop", "nothing to stop", None));
        }
        self.state = SafetyState::Idle;
        Ok(self.state)
    }

    /// The software e-stop: any state -> Fault at once.
    pub fn estop(&mut self) -> Verdict {
        let raised = self.trip(self.now_s, FaultCause::EStop);
        self.verdict(raised)
    }

    /// Fault -> Idle, only once the cause is gone: the device is talking and its latest
    /// sample passes every check (the e-stop released among them). The refusal names what is
    /// still wrong. A reset never starts motion: Idle holds until an arm and a start.
    pub fn reset(&mut self) -> Result<SafetyState, CoreError> {
        if self.state != SafetyState::Fault {
            return Err(self.refuse("reset", "no fault to reset", None));
        }
        if self.last.is_none() {
            return Err(self.refuse("reset", "no sample from the device", None));
        }
        if let Some(cause) = self.device_cause(self.now_s) {
            return Err(self.refuse("reset", "the cause is still there", Some(cause)));
        }
        self.fault = None;
        self.state = SafetyState::Idle;
        Ok(self.state)
    }
}
