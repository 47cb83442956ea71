//! The loop thread: rates, statistics, the rings, commands and faults.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::TestRobot;
use rehabarm_core::{
    spawn, Answer, Controller, CoreError, Device, DeviceCommand, DeviceSample, FaultCause,
    LoopCommand, LoopConfig, LoopHandle, LoopReply, Mode, PeriodStats, SafetyLimits, SafetyState,
};

fn controller() -> Controller {
    let limits = SafetyLimits {
        device_timeout_s: 0.05,
        session_timeout_s: 5.0,
        ramp_s: 0.05,
        ..common::limits()
    };
    common::controller(limits, 0.5, 0.05)
}

#[test]
fn period_statistics() {
    let mut s = PeriodStats::new(0.001);
    assert!(s.quantile_s(0.5).is_nan());
    for i in 0..100 {
        s.record(if i < 98 { 0.001 } else { 0.003 });
    }
    assert!((s.quantile_s(0.5) - 0.0010005).abs() < 1e-9);
    assert!((s.quantile_s(0.99) - 0.0030005).abs() < 1e-9);
    assert_eq!(s.overruns(), 2);
    assert_eq!(s.count(), 100);
    assert_eq!(s.max_s(), 0.003);
    s.record(1.0); // beyond the histogram
    assert!(s.quantile_s(1.0) >= 0.02);
}

#[test]
fn free_with_commands_and_telemetry() {
    let mut robot = TestRobot::new();
    robot.force[0] = [2.0, 0.0, 0.0];
    let config = LoopConfig {
        mode: Mode::Free,
        // long enough that Arm and Start arrive on any machine (the session watchdog trips
        // after 5 s of loop time without heartbeats: only the 1000 ticks after the start count)
        max_ticks: 200_000,
        ..LoopConfig::default()
    };
    let mut handle = spawn(controller(), robot, config).unwrap();
    // the loop may already be ticking: arm and start it now
    handle.commands.push(LoopCommand::Arm).unwrap();
    handle.commands.push(LoopCommand::Start).unwrap();
    let mut received = 0u64;
    let mut moving = 0u64;
    let mut first_moving = None;
    let deadline = Instant::now() + Duration::from_secs(20);
    while !(handle.finished() && handle.telemetry.is_empty()) && Instant::now() < deadline {
        while let Ok(s) = handle.telemetry.pop() {
            received += 1;
            let moves = s.command_m_s[0][0] > 0.0;
            if first_moving.is_none() && moves {
                first_moving = Some(received);
            }
            if first_moving.is_some_and(|first| received < first + 1000) && moves {
                moving += 1;
            }
        }
    }
    let report = handle.join().unwrap();
    assert_eq!(report.ticks, 200_000);
    assert_eq!(received + report.dropped, 200_000);
    // when Arm and Start arrive depends on the machine's load; from then on every tick moves
    assert!(first_moving.is_some(), "the handle never moved");
    assert_eq!(moving, 1000, "a tick soon after the start did not move");
    assert!(report.refused.is_none(), "{:?}", report.refused);
    assert!(report.realtime.is_err(), "not asked for in simulation");
}

#[test]
fn real_time_at_1_khz() {
    let config = LoopConfig {
        max_ticks: 500,
        ..LoopConfig::default()
    };
    let handle = spawn(controller(), TestRobot::new(), config).unwrap();
    let report = handle.join().unwrap();
    assert_eq!(report.ticks, 500);
    let median = report.periods.quantile_s(0.5);
    assert!((median - 0.001).abs() < 0.0002, "median period {median}");
    // whether the OS granted FIFO priority is reported either way
    println!(
        "real-time priority: {:?}; p99 {:.1} us; overruns {}",
        report.realtime,
        report.periods.quantile_s(0.99) * 1e6,
        report.periods.overruns()
    );
}

#[test]
fn estop_through_the_ring_faults_at_once() {
    let config = LoopConfig {
        mode: Mode::Realtime,
        max_ticks: 300,
        ..LoopConfig::default()
    };
    let mut handle = spawn(controller(), TestRobot::new(), config).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    handle.commands.push(LoopCommand::EStop).unwrap();
    let report_deadline = Instant::now() + Duration::from_secs(5);
    let mut fault = None;
    while fault.is_none() && Instant::now() < report_deadline {
        fault = handle.faults.pop().ok();
    }
    assert_eq!(fault.map(|f| f.cause), Some(FaultCause::EStop));
    let report = handle.join().unwrap();
    assert_eq!(report.ticks, 300);
}

#[test]
fn shutdown_ends_the_loop_and_bad_rates_are_refused() {
    let mut handle = spawn(controller(), TestRobot::new(), LoopConfig::default()).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    handle.commands.push(LoopCommand::Shutdown).unwrap();
    let report = handle.join().unwrap();
    assert!(report.ticks > 5);
    let bad = LoopConfig {
        rate_hz: 0.0,
        ..LoopConfig::default()
    };
    assert!(spawn(controller(), TestRobot::new(), bad).is_err());
}

/// The test robot, telling the test what it was last told (it lives in the loop thread).
struct Logged {
    robot: TestRobot,
    log: Arc<Mutex<WriteLog>>,
}

#[derive(Default)]
struct WriteLog {
    writes: u64,
    moving: u64,
    last_hold: Option<bool>,
}

impl Device for Logged {
    fn read(&mut self, now_s: f64) -> Result<Option<DeviceSample>, CoreError> {
        self.robot.read(now_s)
    }

    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError> {
        let mut log = self.log.lock().unwrap();
        log.writes += 1;
        if !command.hold {
            log.moving += 1;
        }
        log.last_hold = Some(command.hold);
        self.robot.write(command)
    }
}

fn reply(handle: &mut LoopHandle) -> LoopReply {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        if let Ok(r) = handle.replies.pop() {
            return r;
        }
        assert!(Instant::now() < deadline, "no answer within 5 s");
        std::thread::sleep(Duration::from_micros(100));
    }
}

#[test]
fn stepped_runs_exactly_the_granted_ticks_and_never_drops() {
    // a session timeout of 50 ms of loop time: only the grants keep the supervisor fed
    let limits = SafetyLimits {
        session_timeout_s: 0.05,
        ..common::limits()
    };
    let log = Arc::new(Mutex::new(WriteLog::default()));
    let mut robot = TestRobot::new();
    robot.force[0] = [1.0, 0.5, 0.0]; // under the small-force check, enough to move
    let device = Logged {
        robot,
        log: Arc::clone(&log),
    };
    let config = LoopConfig {
        mode: Mode::Stepped,
        telemetry_capacity: 16, // the smallest ring, drained slowly below
        ..LoopConfig::default()
    };
    let mut handle = spawn(common::controller(limits, 0.5, 0.05), device, config).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(handle.telemetry.slots(), 0, "a tick without a grant");
    assert_eq!(log.lock().unwrap().writes, 0);
    // answered in order, each with the state after it
    handle.commands.push(LoopCommand::Start).unwrap();
    handle.wake();
    let early = reply(&mut handle);
    assert!(
        matches!(
            early,
            Err(CoreError::Refused {
                command: "start",
                state: "idle",
                ..
            })
        ),
        "{early:?}"
    );
    // one tick, for a first sample (arming needs one)
    handle
        .commands
        .push(LoopCommand::Grant { ticks: 1 })
        .unwrap();
    handle.wake();
    let deadline = Instant::now() + Duration::from_secs(5);
    let first = loop {
        if let Ok(s) = handle.telemetry.pop() {
            break s;
        }
        assert!(Instant::now() < deadline, "no tick for a grant");
        std::thread::yield_now();
    };
    assert_eq!(first.state, SafetyState::Idle);
    handle.commands.push(LoopCommand::Arm).unwrap();
    handle.commands.push(LoopCommand::Start).unwrap();
    handle.wake();
    // each answer says when it took effect: after the one tick run so far
    let at = |state| {
        Ok(Answer {
            state,
            time_s: first.time_s,
        })
    };
    assert_eq!(reply(&mut handle), at(SafetyState::Ready));
    assert_eq!(reply(&mut handle), at(SafetyState::Running));
    assert!(handle.replies.is_empty());
    // 3000 ticks in uneven grants, read slowly through a ring of 16
    let grants = [1u64, 999, 7, 1500, 493];
    let granted: u64 = 1 + grants.iter().sum::<u64>();
    let mut times = vec![first.time_s];
    for g in grants {
        handle
            .commands
            .push(LoopCommand::Grant { ticks: g })
            .unwrap();
        handle.wake();
        let wanted = times.len() + g as usize;
        let deadline = Instant::now() + Duration::from_secs(30);
        while times.len() < wanted {
            if let Ok(s) = handle.telemetry.pop() {
                assert_ne!(s.state, SafetyState::Fault, "fault at {}", s.time_s);
                times.push(s.time_s);
                if times.len() % 97 == 0 {
                    std::thread::sleep(Duration::from_millis(1)); // a slow reader
                }
            } else {
                assert!(Instant::now() < deadline, "only {} samples", times.len());
                std::thread::yield_now();
            }
        }
    }
    // nothing beyond the grants, even when waited for
    std::thread::sleep(Duration::from_millis(50));
    assert!(handle.telemetry.pop().is_err(), "a tick beyond the grants");
    assert_eq!(times.len() as u64, granted);
    // the loop's clock: tick i at i periods, none skipped
    for (i, t) in times.iter().enumerate() {
        assert_eq!(*t, i as f64 * 0.001);
    }
    assert!(log.lock().unwrap().moving > 2_900, "the handle was driven");
    handle.commands.push(LoopCommand::Shutdown).unwrap();
    handle.wake();
    let report = handle.join().unwrap();
    assert_eq!(report.ticks, granted);
    assert_eq!(report.dropped, 0);
    let log = log.lock().unwrap();
    // one write a tick, then the hold written when the loop ended
    assert_eq!(log.writes, granted + 1);
    assert_eq!(log.last_hold, Some(true));
}

#[test]
fn the_default_mode_is_real_time() {
    assert_eq!(LoopConfig::default().mode, Mode::Realtime);
    assert!(!Mode::Realtime.as_fast_as_possible());
    assert!(Mode::Free.as_fast_as_possible() && Mode::Stepped.as_fast_as_possible());
}

#[test]
fn real_time_for_300_ms_keeps_the_period_and_records_the_lateness() {
    let mut handle = spawn(controller(), TestRobot::new(), LoopConfig::default()).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    handle.commands.push(LoopCommand::Shutdown).unwrap();
    let mut received = 0u64;
    while !handle.finished() {
        while handle.telemetry.pop().is_ok() {
            received += 1;
        }
    }
    while handle.telemetry.pop().is_ok() {
        received += 1;
    }
    let report = handle.join().unwrap();
    // the VM is shared with other sessions: 10 % on the median, nothing on the tail
    let median = report.periods.quantile_s(0.5);
    assert!((median - 0.001).abs() <= 0.0001, "median period {median} s");
    assert!(
        (240..=330).contains(&report.ticks),
        "{} ticks in 300 ms",
        report.ticks
    );
    assert_eq!(received + report.dropped, report.ticks);
    // one wake-up a tick that slept (an overrun sleeps not), each late by less than a period
    let lateness = &report.lateness;
    assert!(lateness.count() > 0 && lateness.count() < report.ticks);
    assert!(
        lateness.quantile_s(0.5) < 0.001,
        "{:?}",
        lateness.quantile_s(0.5)
    );
    println!(
        "300 ms at 1 kHz: median period {:.1} us, p99 {:.1} us, lateness median {:.1} us, \
         p99 {:.1} us, max {:.1} us; FIFO priority {:?}",
        median * 1e6,
        report.periods.quantile_s(0.99) * 1e6,
        lateness.quantile_s(0.5) * 1e6,
        lateness.quantile_s(0.99) * 1e6,
        lateness.max_s() * 1e6,
        report.realtime
    );
}

#[test]
fn the_latest_tick_is_read_without_draining_the_telemetry() {
    let config = LoopConfig {
        mode: Mode::Stepped,
        ..LoopConfig::default()
    };
    let mut handle = spawn(controller(), TestRobot::new(), config).unwrap();
    assert_eq!(*handle.latest.read(), None, "no tick yet");
    handle
        .commands
        .push(LoopCommand::Grant { ticks: 100 })
        .unwrap();
    handle.wake();
    let deadline = Instant::now() + Duration::from_secs(10);
    while handle.telemetry.slots() < 100 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(1));
    }
    let before = monotonic_now_ns();
    let latest = handle.latest.read().expect("a tick");
    assert_eq!(latest.tick, 99);
    assert!((latest.sample.time_s - 0.099).abs() < 1e-12);
    // the ring still holds every tick, the last of them the slot's
    assert_eq!(handle.telemetry.slots(), 100);
    let mut last = None;
    while let Ok(s) = handle.telemetry.pop() {
        last = Some(s);
    }
    assert_eq!(last, Some(latest.sample));
    // began on the monotonic clock, before now and not long before
    assert!(latest.monotonic_ns <= before);
    assert!(before - latest.monotonic_ns < 10_000_000_000);
    handle.commands.push(LoopCommand::Shutdown).unwrap();
    handle.wake();
    handle.join().unwrap();
}

/// CLOCK_MONOTONIC [ns], as the loop reads it.
fn monotonic_now_ns() -> i64 {
    let t = nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC).unwrap();
    t.tv_sec() * 1_000_000_000 + t.tv_nsec()
}
