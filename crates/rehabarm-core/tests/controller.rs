//! The controller tick on an ideal test robot: hold unless running, v = k F, the field, ramps,
//! faults, and no allocation.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use common::TestRobot;
use rehabarm_core::{Controller, FaultCause, SafetyLimits, SafetyState};

fn controller(k: f64) -> Controller {
    common::controller(
        SafetyLimits {
            ramp_s: 0.0,
            ..common::limits()
        },
        0.0,
        k,
    )
}

fn start(c: &mut Controller, robot: &mut TestRobot) -> f64 {
    c.tick(robot, 0.0);
    c.supervisor().arm().unwrap();
    c.supervisor().start().unwrap();
    0.0
}

#[test]
fn holds_until_running_then_moves_at_k_times_f() {
    let mut c = controller(0.02);
    let mut robot = TestRobot::new();
    c.tick(&mut robot, -0.001); // a tick before the start (the robot's time must rise)
    assert!(robot.last_hold);
    let mut t = start(&mut c, &mut robot);
    robot.force[0] = [2.0, 0.0, 0.0]; // the person pushes the left handle right (1 N ok to start)
    for _ in 0..50 {
        t += 0.001;
        c.supervisor().heartbeat(t);
        let (s, fault) = c.tick(&mut robot, t);
        assert!(fault.is_none());
        assert!(!robot.last_hold);
        assert!(
            (s.command_m_s[0][0] - 0.02 * 2.0).abs() < 1e-12,
            "v = k F in the free interior"
        );
        assert_eq!(s.command_m_s[1], [0.0; 3]);
    }
    assert!((robot.position[0][0] - (-0.4 + 0.04 * 0.049)).abs() < 1e-9);
}

#[test]
fn the_field_pushes_back_near_the_boundary() {
    let mut c = controller(0.02);
    let mut robot = TestRobot::new();
    robot.position[0] = [-0.4 + 0.3 - 0.03, 0.0, 0.0]; // 30 mm inside the right edge
    let mut t = start(&mut c, &mut robot);
    t += 0.001;
    c.supervisor().heartbeat(t);
    let (s, _) = c.tick(&mut robot, t);
    let expected = 2.0 * 400.0 * 0.03 * (-400.0f64 * 0.03 * 0.03).exp();
    assert!((s.force_rep_n[0][0] + expected).abs() < 1e-9);
    assert!((s.command_m_s[0][0] + 0.02 * expected).abs() < 1e-9);
}

#[test]
fn new_levels_are_ramped_in() {
    let mut c = controller(0.02);
    let mut robot = TestRobot::new();
    let mut t = start(&mut c, &mut robot);
    robot.force[0] = [1.0, 0.0, 0.0];
    c.set_levels(0, 0.06, 530.0).unwrap();
    let mut last_k = 0.02;
    for _ in 0..100 {
        t += 0.001;
        c.supervisor().heartbeat(t);
        let (s, _) = c.tick(&mut robot, t);
        assert!(
            s.k[0] >= last_k && s.k[0] - last_k < 0.0005,
            "a ramp, not a step"
        );
        last_k = s.k[0];
    }
    assert!((last_k - 0.06).abs() < 1e-12);
    assert!(c.set_levels(2, 0.05, 400.0).is_err());
    assert!(c.set_levels(0, -0.1, 400.0).is_err());
    assert!(c.set_levels(0, 0.05, 0.0).is_err());
}

#[test]
fn a_fault_holds_at_once() {
    let mut c = controller(0.05);
    let mut robot = TestRobot::new();
    let mut t = start(&mut c, &mut robot);
    robot.force[0] = [2.0, 0.0, 0.0];
    t += 0.001;
    c.supervisor().heartbeat(t);
    c.tick(&mut robot, t);
    assert!(!robot.last_hold);
    robot.force[1] = [80.0, 0.0, 0.0];
    t += 0.001;
    let (s, fault) = c.tick(&mut robot, t);
    assert!(matches!(
        fault.map(|f| f.cause),
        Some(FaultCause::ForceLimit { handle: 1, .. })
    ));
    assert!(robot.last_hold);
    assert_eq!(s.command_m_s, [[0.0; 3]; 2]);
    assert_eq!(c.supervisor().state(), SafetyState::Fault);
}
