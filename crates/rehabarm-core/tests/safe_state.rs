//! Time to the safe state, measured (docs/safety.md, "Campaigns"): each hazard injected into
//! the controller's tick through a scripted device, at a seeded random moment of a running
//! session and with seeded random values, many times; counted from the first tick whose
//! reading breaks the limit as docs/safety.md states it (computed here from the script, not
//! asked of the supervisor) to the first tick whose state is fault and whose command written
//! to the device is hold. The watchdogs are counted from their timeout, and from the moment
//! the link or the session fell silent. `REHABARM_SAFE_STATE_REPS` sets the repetitions per
//! hazard (default: the test suite's bounded run; `make fuzz` runs 1000).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use common::Rng;

use common::{controller, square, TestRobot};
use rehabarm_core::{
    CoreError, Device, DeviceCommand, DeviceSample, FaultCause, SafetyLimits, SafetyState,
};

const DT: f64 = 0.001;

/// The bench's default limits (docs/safety.md, "The robot's limits") on the test bench.
fn limits() -> SafetyLimits {
    SafetyLimits {
        max_force_n: 80.0,
        max_speed_m_s: 1.0,
        device_timeout_s: 0.02,
        session_timeout_s: 1.0,
        ramp_s: 0.05,
        ..common::limits()
    }
}

/// A hazard, and the values it was drawn with.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Hazard {
    NonFinite {
        handle: usize,
        field: usize,
        bits: u64,
    },
    SensorRange {
        handle: usize,
        force_n: f64,
    },
    Force {
        handle: usize,
        force_n: f64,
    },
    Speed {
        handle: usize,
        speed_m_s: f64,
    },
    Wall {
        handle: usize,
        y_m: f64,
    },
    Travel {
        handle: usize,
        z_m: f64,
    },
    EStopInput,
    SoftwareEStop,
    LinkLost,
    SessionSilent,
    ClockFrozen,
    ClockBackwards {
        step_s: f64,
    },
    ClockAhead {
        lead_s: f64,
    },
    ClockFast {
        rate: f64,
    },
    Stale {
        rate: f64,
    },
}

impl Hazard {
    /// The fault docs/safety.md names for it.
    fn expected(&self, cause: &FaultCause) -> bool {
        use FaultCause as F;
        match (*self, *cause) {
            // a non-finite time is reported with the left handle ("or the sample's time")
            (Hazard::NonFinite { handle, field, .. }, F::NonFiniteSensor { handle: h }) => {
                h == if field == 9 { 0 } else { handle }
            }
            (Hazard::SensorRange { handle, .. }, F::SensorOutOfRange { handle: h, .. })
            | (Hazard::Force { handle, .. }, F::ForceLimit { handle: h, .. })
            | (Hazard::Speed { handle, .. }, F::SpeedLimit { handle: h, .. })
            | (Hazard::Wall { handle, .. }, F::WallCrossed { handle: h, .. })
            | (Hazard::Travel { handle, .. }, F::TravelLimit { handle: h, .. }) => h == handle,
            (Hazard::EStopInput | Hazard::SoftwareEStop, F::EStop)
            | (Hazard::LinkLost, F::DeviceLinkLost { .. })
            | (Hazard::SessionSilent, F::SessionSilent { .. })
            | (Hazard::ClockFrozen, F::ClockFrozen { .. })
            | (Hazard::ClockBackwards { .. }, F::ClockBackwards { .. })
            | (Hazard::ClockAhead { .. } | Hazard::ClockFast { .. }, F::ClockDrift { .. })
            | (Hazard::Stale { .. }, F::StaleSample { .. }) => true,
            _ => false,
        }
    }
}

/// A hazard of kind `kind` (the index into the list of kinds) with random values.
fn draw(kind: usize, rng: &mut Rng) -> Hazard {
    let handle = rng.below(2);
    let sign = if rng.below(2) == 0 { 1.0 } else { -1.0 };
    match kind {
        0 => Hazard::NonFinite {
            handle,
            field: rng.below(10), // 9 sensor values and the sample's time
            bits: [
                0x7FF8_0000_0000_0000,
                0x7FF0_0000_0000_0000,
                0xFFF0_0000_0000_0000,
            ][rng.below(3)],
        },
        1 => Hazard::SensorRange {
            handle,
            force_n: sign * rng.uniform(200.5, 5000.0),
        },
        2 => Hazard::Force {
            handle,
            force_n: sign * rng.uniform(80.5, 199.0),
        },
        3 => Hazard::Speed {
            handle,
            speed_m_s: sign * rng.uniform(1.01, 5.0),
        },
        4 => Hazard::Wall {
            handle,
            y_m: sign * rng.uniform(0.351, 0.399),
        },
        5 => Hazard::Travel {
            handle,
            z_m: sign * rng.uniform(0.1005, 0.5),
        },
        6 => Hazard::EStopInput,
        7 => Hazard::SoftwareEStop,
        8 => Hazard::LinkLost,
        9 => Hazard::SessionSilent,
        10 => Hazard::ClockFrozen,
        11 => Hazard::ClockBackwards {
            step_s: rng.uniform(0.0015, 1.0),
        },
        12 => Hazard::ClockAhead {
            lead_s: rng.uniform(0.0051, 1.0),
        },
        13 => Hazard::ClockFast {
            rate: rng.uniform(1.05, 3.0),
        },
        _ => Hazard::Stale {
            rate: rng.uniform(0.1, 0.95),
        },
    }
}

const KINDS: [&str; 15] = [
    "NonFiniteSensor",
    "SensorOutOfRange",
    "ForceLimit",
    "SpeedLimit",
    "WallCrossed",
    "TravelLimit",
    "EStop (input)",
    "EStop (software)",
    "DeviceLinkLost",
    "SessionSilent",
    "ClockFrozen",
    "ClockBackwards",
    "ClockDrift (step ahead)",
    "ClockDrift (fast clock)",
    "StaleSample (slow link)",
];

/// The test robot, its readings changed by the hazard from tick `onset` on; every command
/// written is recorded.
struct Scripted {
    robot: TestRobot,
    hazard: Hazard,
    onset_s: f64,
    last_time_s: f64,
    holds: Vec<(f64, bool)>,
}

impl Device for Scripted {
    fn read(&mut self, now_s: f64) -> Result<Option<DeviceSample>, CoreError> {
        let mut s = self
            .robot
            .read(now_s)?
            .expect("the test robot always answers");
        if now_s < self.onset_s - 1e-9 {
            self.last_time_s = s.time_s;
            return Ok(Some(s));
        }
        let since = now_s - self.onset_s;
        match self.hazard {
            Hazard::NonFinite {
                handle,
                field,
                bits,
            } => {
                let h = &mut s.handles[handle];
                let v = f64::from_bits(bits);
                match field {
                    0..=2 => h.position_m[field] = v,
                    3..=5 => h.velocity_m_s[field - 3] = v,
                    6..=8 => h.force_n[field - 6] = v,
                    _ => s.time_s = v,
                }
            }
            Hazard::SensorRange { handle, force_n } | Hazard::Force { handle, force_n } => {
                s.handles[handle].force_n[1] = force_n;
            }
            Hazard::Speed { handle, speed_m_s } => s.handles[handle].velocity_m_s[0] = speed_m_s,
            Hazard::Wall { handle, y_m } => s.handles[handle].position_m[1] = y_m,
            Hazard::Travel { handle, z_m } => s.handles[handle].position_m[2] = z_m,
            Hazard::EStopInput => s.estop = true,
            Hazard::LinkLost => return Ok(None),
            Hazard::ClockFrozen => s.time_s = self.last_time_s,
            Hazard::ClockBackwards { step_s } => s.time_s -= step_s,
            Hazard::ClockAhead { lead_s } => s.time_s += lead_s,
            Hazard::ClockFast { rate } | Hazard::Stale { rate } => {
                s.time_s = self.onset_s + rate * since;
            }
            Hazard::SoftwareEStop | Hazard::SessionSilent => {}
        }
        if !matches!(self.hazard, Hazard::ClockFrozen) {
            self.last_time_s = s.time_s;
        }
        Ok(Some(s))
    }

    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError> {
        self.holds.push((command.time_s, command.hold));
        self.robot.write(command)
    }
}

/// Whether the hazard breaks the limit as docs/safety.md states it at tick time `t_s` (the
/// onset at `onset_s`): from the onset on, or (the watchdogs and the growing clock errors)
/// once its measure is past the limit. The software e-stop is there from the tick after the
/// command (the loop applies commands between ticks).
/// `last_s` is the tick before the onset (its time as the loop computes it): the last
/// sample, and the last heartbeat, before the silence.
fn present(hazard: Hazard, l: &SafetyLimits, onset_s: f64, last_s: f64, t_s: f64) -> bool {
    let since = t_s - onset_s;
    let last = last_s;
    since > -1e-9
        && match hazard {
            Hazard::LinkLost => t_s - last > l.device_timeout_s,
            Hazard::SessionSilent => t_s - last > l.session_timeout_s,
            Hazard::ClockFast { rate } => (rate - 1.0) * since > l.clock_tolerance_s,
            Hazard::Stale { rate } => (1.0 - rate) * since > l.max_sample_age_s,
            Hazard::SoftwareEStop => since > DT / 2.0,
            _ => true,
        }
}

/// One run: good running ticks, the hazard from a random tick on. The ticks from the hazard
/// present to the safe state (1: the tick that first reads it holds), and from the onset.
fn run(hazard: Hazard, warmup: usize) -> (u64, u64) {
    let l = limits();
    let mut c = controller(l.clone(), 2.0, 0.05);
    let onset_s = (warmup + 1) as f64 * DT;
    let mut device = Scripted {
        robot: TestRobot::new(),
        hazard,
        onset_s,
        last_time_s: f64::NAN,
        holds: Vec::with_capacity(warmup + 2000),
    };
    c.tick(&mut device, 0.0);
    c.supervisor().arm().expect("arm");
    c.supervisor().start().expect("start");
    let mut present_s = f64::NAN;
    let mut estopped = false;
    for i in 1..=warmup + 1500 {
        let t = i as f64 * DT;
        if !(matches!(hazard, Hazard::SessionSilent) && t >= onset_s - 1e-9) {
            c.supervisor().heartbeat(t);
        }
        if present_s.is_nan() && present(hazard, &l, onset_s, warmup as f64 * DT, t) {
            present_s = t;
        }
        let (row, fault) = c.tick(&mut device, t);
        let hold = device
            .holds
            .last()
            .is_some_and(|&(at, hold)| at == t && hold);
        if let Some(f) = fault {
            assert!(hazard.expected(&f.cause), "{hazard:?} raised {f:?}");
            assert!(
                t >= present_s,
                "{hazard:?} faulted before it was present: {t}"
            );
        }
        if t < onset_s - 1e-9 {
            assert_eq!(row.state, SafetyState::Running, "{hazard:?} warm-up at {t}");
        }
        if row.state == SafetyState::Fault && hold {
            let ticks = |from: f64| ((t - from) / DT).round() as u64 + 1;
            return (ticks(present_s), ticks(onset_s));
        }
        if matches!(hazard, Hazard::SoftwareEStop) && t >= onset_s - 1e-9 && !estopped {
            // as the loop applies a command: after the tick, for the next one to act on
            let _ = c.supervisor().estop();
            estopped = true;
        }
    }
    panic!("{hazard:?}: no safe state within 1.5 s");
}

#[test]
fn every_hazard_reaches_the_safe_state_within_two_ticks() {
    let reps = common::size("REHABARM_SAFE_STATE_REPS", 30);
    let mut rng = Rng(0x5AFE_57A7);
    println!(
        "safe state: {reps} runs per hazard, seed 0x5AFE_57A7, 1 kHz, ticks counted from the \
         hazard present (1: the tick that reads it holds; the software e-stop: the tick after \
         the command)"
    );
    let mut worst = Vec::new();
    for (kind, name) in KINDS.iter().enumerate() {
        let mut ticks = Vec::with_capacity(reps);
        let mut from_onset = Vec::with_capacity(reps);
        for _ in 0..reps {
            let hazard = draw(kind, &mut rng);
            let warmup = 100 + rng.below(500);
            let (n, m) = run(hazard, warmup);
            ticks.push(n);
            from_onset.push(m);
        }
        ticks.sort_unstable();
        from_onset.sort_unstable();
        let median = ticks[ticks.len() / 2];
        let max = ticks[ticks.len() - 1];
        println!(
            "safe state: {name:<24} ticks median {median}, max {max} (within {:.0} ms); from \
             the onset median {}, max {}",
            max as f64 * DT * 1e3,
            from_onset[from_onset.len() / 2],
            from_onset[from_onset.len() - 1],
        );
        worst.push((name, max));
    }
    for (name, max) in worst {
        assert!(max <= 2, "{name}: {max} ticks to the safe state");
    }
    let _ = square(0.0, 0.1); // the shared module's helper, used by the other test files
}
