//! The loop thread: rates, statistics, the rings, commands and faults.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use std::time::{Duration, Instant};

use common::TestRobot;
use rehabarm_core::{
    spawn, Controller, FaultCause, LoopCommand, LoopConfig, PeriodStats, SafetyLimits,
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
fn as_fast_as_possible_with_commands_and_telemetry() {
    let mut robot = TestRobot::new();
    robot.force[0] = [2.0, 0.0, 0.0];
    let config = LoopConfig {
        as_fast_as_possible: true,
        max_ticks: 2_000,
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
            if s.command_m_s[0][0] > 0.0 {
                moving += 1;
                first_moving.get_or_insert(received);
            }
        }
    }
    let report = handle.join().unwrap();
    assert_eq!(report.ticks, 2_000);
    assert_eq!(report.dropped, 0, "a ring of 65536 holds 2000 samples");
    assert_eq!(received, 2_000);
    // when Arm and Start arrive depends on the machine's load; from then on every tick moves
    let first = first_moving.expect("the handle never moved");
    assert_eq!(moving, received - first + 1, "a tick after the start did not move");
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
        as_fast_as_possible: false,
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
