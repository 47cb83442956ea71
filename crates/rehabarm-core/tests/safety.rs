//! The safety supervisor: one test per check (inject the fault, reach Fault with the safe
//! output within two ticks, refuse to run until a reset once the cause is gone), the state
//! machine, the small-force check and the ramp.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use rehabarm_core::{
    CoreError, DeviceSample, FaultCause, HandleSample, SafetyLimits, SafetyState, Supervisor,
};

const DT: f64 = 0.001;

fn limits() -> SafetyLimits {
    let square = |cx: f64| common::square(cx, 0.3);
    // the bench's limits, with walls and travel closer in, for the wall and travel tests
    SafetyLimits {
        walls: [Some(square(-0.4)), Some(square(0.4))],
        travel_m: [
            [[-0.75, -0.02], [-0.35, 0.35], [-0.1, 0.1]],
            [[0.02, 0.75], [-0.35, 0.35], [-0.1, 0.1]],
        ],
        ..common::limits()
    }
}

fn good(t: f64) -> DeviceSample {
    DeviceSample {
        time_s: t,
        handles: [
            HandleSample {
                position_m: [-0.4, 0.1, 0.0],
                ..HandleSample::default()
            },
            HandleSample {
                position_m: [0.4, 0.1, 0.0],
                ..HandleSample::default()
            },
        ],
        estop: false,
    }
}

/// A supervisor running for 100 ticks on good samples, with the session's heartbeat.
fn running() -> (Supervisor, f64) {
    let mut s = Supervisor::new(limits()).expect("limits");
    let mut t = 0.0;
    s.tick(t, Some(good(t)));
    s.arm().expect("arm");
    s.start().expect("start");
    for i in 1..=100 {
        t = i as f64 * DT;
        s.heartbeat(t);
        let v = s.tick(t, Some(good(t)));
        assert_eq!(v.state, SafetyState::Running);
    }
    (s, t)
}

/// Inject `bad` samples (or silence, with None) and return the fault's cause; assert it came
/// within two ticks with the safe output, and that nothing runs until a reset.
fn inject(
    bad: impl Fn(f64) -> Option<DeviceSample>,
    heartbeat: bool,
    ticks_allowed: usize,
) -> FaultCause {
    inject_timed(bad, heartbeat, ticks_allowed).0
}

/// [`inject`], with the 0-based index of the injected tick that faulted.
fn inject_timed(
    bad: impl Fn(f64) -> Option<DeviceSample>,
    heartbeat: bool,
    ticks_allowed: usize,
) -> (FaultCause, usize) {
    let (mut s, t0) = running();
    let mut t = t0;
    let mut cause = None;
    for tick in 0..ticks_allowed {
        t = t0 + (tick + 1) as f64 * DT;
        if heartbeat {
            s.heartbeat(t);
        }
        let v = s.tick(t, bad(t));
        if let Some(f) = v.fault {
            assert_eq!(v.state, SafetyState::Fault);
            assert_eq!(v.output_scale, 0.0, "the safe output: hold");
            assert_eq!(f.time_s, t, "the event carries the tick that raised it");
            cause = Some((f.cause, tick));
            break;
        }
    }
    let (cause, tick) = cause.expect("no fault raised in time");
    // latched: good samples do not clear it, and nothing can start
    for _ in 0..5 {
        t += DT;
        let v = s.tick(t, Some(good(t)));
        assert_eq!((v.state, v.output_scale), (SafetyState::Fault, 0.0));
    }
    assert!(matches!(s.start(), Err(CoreError::Refused { .. })));
    assert!(matches!(s.arm(), Err(CoreError::Refused { .. })));
    // the cause is gone: reset, then arm and start again
    s.reset().expect("reset once the cause is gone");
    assert_eq!(s.state(), SafetyState::Idle);
    // a reset never starts motion: idle holds until an arm and a start
    for _ in 0..50 {
        t += DT;
        s.heartbeat(t);
        let v = s.tick(t, Some(good(t)));
        assert_eq!((v.state, v.output_scale), (SafetyState::Idle, 0.0));
    }
    s.arm().expect("arm");
    s.start().expect("start");
    (cause, tick)
}

#[test]
fn nan_force() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.handles[1].force_n[2] = f64::NAN;
            Some(s)
        },
        true,
        2,
    );
    assert_eq!(c, FaultCause::NonFiniteSensor { handle: 1 });
}

#[test]
fn force_sensor_out_of_range() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.handles[0].force_n = [250.0, 0.0, 0.0];
            Some(s)
        },
        true,
        2,
    );
    assert!(matches!(c, FaultCause::SensorOutOfRange { handle: 0, .. }));
}

/// The time `running()` ends at, where each clock test's fault begins.
const T0: f64 = 100.0 * DT;

#[test]
fn stale_sample() {
    // the link delays more and more: each sample arrives 0.5 ms later after its measurement
    // than the one before (its time still rises); the 11th is 5.5 ms late, over 5 ms
    let (c, tick) = inject_timed(|t| Some(good(T0 + 0.5 * (t - T0))), true, 12);
    assert!(
        matches!(c, FaultCause::StaleSample { age_s } if (age_s - 0.0055).abs() < 1e-5),
        "{c:?}"
    );
    assert_eq!(tick, 10);
}

#[test]
fn clock_frozen() {
    // sequence numbers rise, the robot's time stays put: the first repeat faults
    let c = inject(|_| Some(good(T0)), true, 2);
    assert!(matches!(c, FaultCause::ClockFrozen { .. }), "{c:?}");
}

#[test]
fn clock_backwards() {
    let c = inject(|t| Some(good(t - 0.05)), true, 2);
    assert!(
        matches!(c, FaultCause::ClockBackwards { step_s } if (step_s - 0.049).abs() < 1e-9),
        "{c:?}"
    );
}

#[test]
fn clock_jumps_ahead() {
    let c = inject(|t| Some(good(t + 0.05)), true, 2);
    assert!(
        matches!(c, FaultCause::ClockDrift { lead_s } if (lead_s - 0.05).abs() < 1e-5),
        "{c:?}"
    );
}

#[test]
fn clock_runs_fast() {
    // 1.5 s a second: 0.5 ms ahead per tick, beyond the 5 ms tolerance at the 11th
    let (c, tick) = inject_timed(|t| Some(good(T0 + 1.5 * (t - T0))), true, 12);
    assert!(matches!(c, FaultCause::ClockDrift { .. }), "{c:?}");
    assert_eq!(tick, 10);
}

/// Run a supervisor for `seconds` on a robot clock `robot(t)` of the loop's `t`; the first
/// fault and when, if any.
fn run_on_clock(robot: impl Fn(f64) -> f64, seconds: f64) -> Option<(FaultCause, f64)> {
    let mut s = Supervisor::new(limits()).unwrap();
    s.tick(0.0, Some(good(robot(0.0))));
    s.arm().unwrap();
    s.start().unwrap();
    let ticks = (seconds / DT).round() as usize;
    for i in 1..=ticks {
        let t = i as f64 * DT;
        s.heartbeat(t);
        if let Some(f) = s.tick(t, Some(good(robot(t)))).fault {
            return Some((f.cause, t));
        }
    }
    None
}

#[test]
fn any_offset_of_the_robots_clock_is_learnt_and_kept() {
    // a robot clock 1000 s behind or ahead of the loop's runs; a jump of 6 ms either way faults
    for offset in [-1000.0, 1000.0] {
        assert_eq!(run_on_clock(|t| t + offset, 1.0), None);
        let jumped = run_on_clock(|t| t + offset + if t > 0.5 { 0.006 } else { 0.0 }, 1.0);
        assert!(
            matches!(jumped, Some((FaultCause::ClockDrift { .. }, _))),
            "{jumped:?}"
        );
        let late = run_on_clock(|t| t + offset - if t > 0.5 { 0.006 } else { 0.0 }, 1.0);
        assert!(
            matches!(late, Some((FaultCause::ClockBackwards { .. }, _))),
            "{late:?}"
        );
    }
}

#[test]
fn a_drift_within_the_rate_is_followed_and_a_faster_one_faults() {
    // 200 ppm allowed: 100 ppm either way runs for 100 s (10 ms of drift, twice the tolerance)
    for rate in [1.0 + 1e-4, 1.0 - 1e-4] {
        assert_eq!(run_on_clock(|t| rate * t, 100.0), None, "rate {rate}");
    }
    // 400 ppm fast: the lead grows by 200 ppm net, past 5 ms after 25 s
    let fast = run_on_clock(|t| (1.0 + 4e-4) * t, 40.0);
    assert!(
        matches!(fast, Some((FaultCause::ClockDrift { .. }, t)) if (t - 25.0).abs() < 0.01),
        "{fast:?}"
    );
    // 400 ppm slow: the samples look ever later, StaleSample after 25 s
    let slow = run_on_clock(|t| (1.0 - 4e-4) * t, 40.0);
    assert!(
        matches!(slow, Some((FaultCause::StaleSample { .. }, t)) if (t - 25.0).abs() < 0.01),
        "{slow:?}"
    );
}

#[test]
fn refusals_name_the_check_that_fails() {
    let mut s = Supervisor::new(limits()).unwrap();
    let mut pushed = good(0.0);
    pushed.handles[0].force_n = [70.0, 0.0, 0.0];
    s.tick(0.0, Some(pushed));
    let refused = s.arm().unwrap_err();
    assert!(
        matches!(
            refused,
            CoreError::Refused {
                command: "arm",
                cause: Some(FaultCause::ForceLimit { handle: 0, .. }),
                ..
            }
        ),
        "{refused:?}"
    );
    assert_eq!(
        refused.to_string(),
        "arm refused in state idle: a safety check fails: ForceLimit (left handle, 70.00 N)"
    );
    // a step back of the robot's clock while idle, before the first arm, is refused too
    s.tick(0.001, Some(good(-0.0005)));
    assert!(matches!(
        s.arm(),
        Err(CoreError::Refused {
            cause: Some(FaultCause::ClockBackwards { .. }),
            ..
        })
    ));
    // the e-stop, pressed while faulted: the reset names it
    let mut s = Supervisor::new(limits()).unwrap();
    let mut pressed = good(0.0);
    pressed.estop = true;
    s.tick(0.0, Some(pressed));
    assert_eq!(s.state(), SafetyState::Fault);
    pressed.time_s = 0.001;
    s.tick(0.001, Some(pressed));
    assert_eq!(
        s.reset().unwrap_err().to_string(),
        "reset refused in state fault: the cause is still there: EStop (pressed)"
    );
    s.tick(0.002, Some(good(0.002)));
    assert_eq!(s.reset(), Ok(SafetyState::Idle));
}

#[test]
fn force_over_the_limit() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.handles[0].force_n = [50.0, 40.0, 0.0];
            Some(s)
        },
        true,
        2,
    );
    assert!(
        matches!(c, FaultCause::ForceLimit { handle: 0, force_n } if (force_n - 64.03).abs() < 0.01)
    );
}

#[test]
fn speed_over_the_limit() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.handles[1].velocity_m_s = [0.9, 0.0, 0.0];
            Some(s)
        },
        true,
        2,
    );
    assert!(matches!(c, FaultCause::SpeedLimit { handle: 1, .. }));
}

#[test]
fn handle_past_the_wall() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.handles[0].position_m[1] = 0.32;
            Some(s)
        },
        true,
        2,
    );
    assert!(matches!(c, FaultCause::WallCrossed { handle: 0, .. }));
}

#[test]
fn handle_past_its_travel() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.handles[1].position_m[2] = 0.15;
            Some(s)
        },
        true,
        2,
    );
    assert!(matches!(
        c,
        FaultCause::TravelLimit {
            handle: 1,
            axis: 2,
            ..
        }
    ));
}

#[test]
fn estop_input() {
    let c = inject(
        |t| {
            let mut s = good(t);
            s.estop = true;
            Some(s)
        },
        true,
        2,
    );
    assert_eq!(c, FaultCause::EStop);
}

#[test]
fn lost_device_link() {
    // nothing arrives: the watchdog (10 ms) trips at the first tick past it
    let c = inject(|_| None, true, 12);
    assert!(
        matches!(c, FaultCause::DeviceLinkLost { silent_s } if silent_s > 0.01 && silent_s < 0.012)
    );
}

#[test]
fn silent_session_layer() {
    let c = inject(|t| Some(good(t)), false, 502);
    assert!(matches!(c, FaultCause::SessionSilent { .. }));
}

#[test]
fn reset_is_refused_while_the_cause_is_there() {
    let (mut s, mut t) = running();
    let mut pushed = good(t);
    pushed.handles[0].force_n = [70.0, 0.0, 0.0];
    t += DT;
    assert!(s.tick(t, Some(pushed)).fault.is_some());
    for _ in 0..3 {
        t += DT;
        pushed.time_s = t;
        s.tick(t, Some(pushed));
        assert!(matches!(
            s.reset(),
            Err(CoreError::Refused {
                reason: "the cause is still there",
                ..
            })
        ));
    }
    t += DT;
    s.tick(t, Some(good(t)));
    assert_eq!(s.reset(), Ok(SafetyState::Idle));
}

#[test]
fn software_estop_from_any_state() {
    let (mut s, _) = running();
    let v = s.estop();
    assert_eq!((v.state, v.output_scale), (SafetyState::Fault, 0.0));
    assert_eq!(v.fault.map(|f| f.cause), Some(FaultCause::EStop));
    let mut idle = Supervisor::new(limits()).unwrap();
    assert_eq!(idle.estop().state, SafetyState::Fault);
}

#[test]
fn output_starts_after_the_small_force_check_and_ramps_in() {
    let mut s = Supervisor::new(limits()).unwrap();
    let mut t = 0.0;
    let mut pushed = good(t);
    pushed.handles[1].force_n = [5.0, 0.0, 0.0];
    s.tick(t, Some(pushed));
    s.arm().unwrap();
    assert!(matches!(
        s.start(),
        Err(CoreError::Refused {
            command: "start",
            ..
        })
    ));
    t += DT;
    s.tick(t, Some(good(t)));
    s.start().unwrap();
    let mut last = -1.0;
    for i in 1..=300 {
        t += DT;
        s.heartbeat(t);
        let v = s.tick(t, Some(good(t)));
        assert!(v.output_scale >= last && v.output_scale <= 1.0);
        if i <= 199 {
            assert!(v.output_scale < 1.0, "still ramping at tick {i}");
        }
        last = v.output_scale;
    }
    assert_eq!(last, 1.0);
    // pause holds, resume ramps in again
    s.pause().unwrap();
    t += DT;
    assert_eq!(s.tick(t, Some(good(t))).output_scale, 0.0);
    s.resume().unwrap();
    t += DT;
    s.heartbeat(t);
    assert!(s.tick(t, Some(good(t))).output_scale < 0.05);
}

#[test]
fn the_state_machine_refuses_what_it_should() {
    let mut s = Supervisor::new(limits()).unwrap();
    assert!(s.arm().is_err(), "no sample yet");
    assert!(s.start().is_err() && s.pause().is_err() && s.resume().is_err() && s.reset().is_err());
    s.tick(0.0, Some(good(0.0)));
    assert_eq!(s.arm(), Ok(SafetyState::Ready));
    assert!(s.arm().is_err());
    assert_eq!(s.stop(), Ok(SafetyState::Idle));
    assert!(s.stop().is_err());
    // idle: output held, no watchdogs
    assert_eq!(s.tick(5.0, None).state, SafetyState::Idle);
}

#[test]
fn limits_are_validated() {
    let mut bad = limits();
    bad.max_force_n = 0.0;
    assert!(matches!(
        Supervisor::new(bad),
        Err(CoreError::InvalidParameter {
            name: "max_force_n",
            ..
        })
    ));
    let mut bad = limits();
    bad.travel_m[0][1] = [0.3, -0.3];
    assert!(Supervisor::new(bad).is_err());
    let mut bad = limits();
    bad.ramp_s = f64::NAN;
    assert!(Supervisor::new(bad).is_err());
}
