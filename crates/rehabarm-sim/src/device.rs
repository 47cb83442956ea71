//! [`SimDevice`]: the simulated robot with a virtual subject at its handles.
//!
//! The robot tracks the commanded velocity of each handle through a first-order lag
//! (`lag_s`, the servo's bandwidth; 0 for an ideal robot) and clamps each handle to its travel;
//! the handles' force sensors read what the subject applies. Time advances when the controller
//! reads: `read(now)` integrates from the last read to `now` under the last command.

use rehabarm_core::{CoreError, Device, DeviceCommand, DeviceSample, HandleSample};

use crate::step_memo::StepMemo;
use crate::subject::{Task, VirtualSubject};

/// The simulated robot and subject.
#[derive(Debug, Clone)]
pub struct SimDevice {
    subjects: [VirtualSubject; 2],
    position_m: [[f64; 3]; 2],
    velocity_m_s: [[f64; 3]; 2],
    command: DeviceCommand,
    travel_m: [[[f64; 2]; 3]; 2],
    lag_s: f64,
    // the lag's blend per time step
    blend: Box<StepMemo<f64>>,
    time_s: f64,
    estop: bool,
    schedule: Vec<[Task; 2]>,
    current: Option<(usize, f64)>,
}

/// `task` with its start moved by `by_s`. Real-time safe: changes a number in place.
fn shift(task: &mut Task, by_s: f64) {
    match task {
        Task::Rest => {}
        Task::Reach { start_s, .. } | Task::Trace { start_s, .. } => *start_s += by_s,
    }
}

impl SimDevice {
    /// The lag rehabarm's simulated robot runs with [s] (the `lag_s` of [`SimDevice::new`]):
    /// a servo of 2 ms, as `rehabarm simulate`, a simulated `ControlLoop` and the emulator
    /// run it.
    pub const DEFAULT_LAG_S: f64 = 0.002;

    /// Handles start at `start_m`; travel per handle rows x, y, z (min, max) [m].
    pub fn new(
        subjects: [VirtualSubject; 2],
        start_m: [[f64; 3]; 2],
        travel_m: [[[f64; 2]; 3]; 2],
        lag_s: f64,
    ) -> Result<Self, CoreError> {
        if !(lag_s.is_finite() && lag_s >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "lag_s",
                value: lag_s,
                expected: "a finite value >= 0 [s]",
            });
        }
        Ok(SimDevice {
            subjects,
            position_m: start_m,
            velocity_m_s: [[0.0; 3]; 2],
            command: DeviceCommand::hold(0.0),
            travel_m,
            lag_s,
            blend: Box::new(StepMemo::new(0.0)),
            time_s: 0.0,
            estop: false,
            schedule: Vec::new(),
            current: None,
        })
    }

    /// The same device with each round's tasks (left, right) given in advance, their times
    /// relative to the round's start: [`Device::begin_round`] then swaps them in without
    /// allocating (the rounds' paths are made room for here).
    pub fn with_schedule(mut self, schedule: Vec<[Task; 2]>) -> Self {
        let longest = schedule
            .iter()
            .flatten()
            .map(|t| match t {
                Task::Trace { path, .. } => path.len(),
                _ => 0,
            })
            .max()
            .unwrap_or(0);
        for subject in &mut self.subjects {
            subject.reserve_path(longest);
        }
        self.schedule = schedule;
        self
    }

    /// The subject at a handle (0 left, 1 right), to give it tasks between rounds.
    pub fn subject(&mut self, handle: usize) -> &mut VirtualSubject {
        &mut self.subjects[handle.min(1)]
    }

    /// Press or release the simulated e-stop.
    pub fn set_estop(&mut self, pressed: bool) {
        self.estop = pressed;
    }

    /// Current handle positions [m].
    pub fn positions_m(&self) -> [[f64; 3]; 2] {
        self.position_m
    }
}

impl Device for SimDevice {
    fn read(&mut self, now_s: f64) -> Result<Option<DeviceSample>, CoreError> {
        if !now_s.is_finite() {
            return Err(CoreError::NonFiniteValue {
                name: "now_s",
                value: now_s,
            });
        }
        let dt = (now_s - self.time_s).max(0.0);
        self.time_s = now_s;
        let lag_s = self.lag_s;
        let blend = if lag_s > 0.0 {
            self.blend.get(dt, |dt| 1.0 - (-dt / lag_s).exp())
        } else {
            1.0
        };
        let mut handles = [HandleSample::default(); 2];
        for (h, sample) in handles.iter_mut().enumerate() {
            for axis in 0..3 {
                let target = if self.command.hold {
                    0.0
                } else {
                    self.command.handles[h].velocity_m_s[axis]
                };
                let v = &mut self.velocity_m_s[h][axis];
                *v += blend * (target - *v);
                let [lo, hi] = self.travel_m[h][axis];
                let x = (self.position_m[h][axis] + *v * dt).clamp(lo, hi);
                if x == lo || x == hi {
                    *v = 0.0; // the end stop
                }
                self.position_m[h][axis] = x;
            }
            let p = self.position_m[h];
            let v = self.velocity_m_s[h];
            let f = self.subjects[h].force(now_s, [p[0], p[1]], [v[0], v[1]]);
            *sample = HandleSample {
                position_m: p,
                velocity_m_s: v,
                force_n: [f[0], f[1], 0.0],
            };
        }
        Ok(Some(DeviceSample {
            time_s: now_s,
            handles,
            estop: self.estop,
        }))
    }

    /// Take a command; one that is not finite is refused and the robot holds instead.
    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError> {
        if let Some(value) = command.non_finite() {
            self.command = DeviceCommand::hold(self.time_s);
            return Err(CoreError::NonFiniteValue {
                name: "command",
                value,
            });
        }
        self.command = *command;
        Ok(())
    }

    /// Give both subjects round `round`'s tasks from the schedule, starting at `now_s` (the
    /// previous round's tasks go back to their place, so a round can be run again); a round
    /// past the schedule leaves them at rest.
    fn begin_round(&mut self, round: u32, now_s: f64) {
        if let Some((previous, offset)) = self.current.take() {
            for h in 0..2 {
                let mut old = self.subjects[h].replace_task(Task::Rest);
                shift(&mut old, -offset);
                self.schedule[previous][h] = old; // the slot held a Rest: nothing is freed
            }
        }
        let r = round as usize;
        if r < self.schedule.len() {
            for h in 0..2 {
                let mut task = std::mem::replace(&mut self.schedule[r][h], Task::Rest);
                shift(&mut task, now_s);
                let _rest = self.subjects[h].replace_task(task);
            }
            self.current = Some((r, now_s));
        }
    }
}
