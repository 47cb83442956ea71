//! The real network path on loopback: the controller's loop thread with a UdpDevice, the
//! emulator serving a SimDevice, 5 % of the samples lost; then the emulator stops and the
//! link watchdog trips. And the emulator's own rules: one peer at a time, a non-finite command
//! refused (the robot holds), its clock scripted.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::square;
use rehabarm_core::udp::{decode_sample, encode_command, COMMAND_LEN};
use rehabarm_core::{
    spawn, AxisParams, Controller, ControllerConfig, CoreError, DeviceCommand, DeviceSample,
    FaultCause, LevelMapping, LoopCommand, LoopConfig, SafetyLimits, Supervisor, UdpDevice,
};
use rehabarm_sim::{
    serve, ClockFault, EmulatorClock, EmulatorConfig, SimDevice, SubjectParams, VirtualSubject,
};

/// The simulated robot's travel in these tests [m].
const TRAVEL: [[[f64; 2]; 3]; 2] = [
    [[-0.8, -0.02], [-0.4, 0.4], [-0.1, 0.1]],
    [[0.02, 0.8], [-0.4, 0.4], [-0.1, 0.1]],
];

#[test]
fn a_session_over_loopback_with_packet_loss_then_a_lost_link() {
    let travel = TRAVEL;
    let sim = resting_robot();
    let emulator_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let robot_addr = emulator_socket.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_emulator = Arc::clone(&stop);
    let config = EmulatorConfig {
        loss: 0.05,
        seed: 7,
        ..EmulatorConfig::default()
    };
    let emulator = std::thread::spawn(move || serve(&emulator_socket, sim, config, &stop_emulator));

    let limits = SafetyLimits {
        max_force_n: 60.0,
        max_speed_m_s: 0.8,
        sensor_range_n: 200.0,
        // the emulator is a thread without real-time priority: on a loaded test machine it
        // can be descheduled for longer than a robot's 20 ms (measured once: a lost link before
        // the robot went silent)
        max_sample_age_s: 0.05,
        clock_tolerance_s: 0.005,
        max_clock_drift: 2e-4,
        device_timeout_s: 0.05,
        session_timeout_s: 5.0,
        small_force_n: 3.0,
        ramp_s: 0.05,
        walls: [Some(square(-0.4, 0.0, 0.35)), Some(square(0.4, 0.0, 0.35))],
        travel_m: travel,
    };
    let controller = Controller::new(
        ControllerConfig {
            boundaries: [square(-0.4, 0.0, 0.3), square(0.4, 0.0, 0.3)],
            base: AxisParams::new(0.5, 1.0, 0.0, 0.0).unwrap(),
            mapping: LevelMapping::Compliance,
            d0_m: 0.1,
            gain_nm: 1.0,
            ramp_s: 0.1,
            k0: [0.05, 0.05],
            eta0: [400.0, 400.0],
        },
        Supervisor::new(limits).unwrap(),
    )
    .unwrap();
    let device = UdpDevice::connect("127.0.0.1:0".parse().unwrap(), robot_addr).unwrap();
    let mut handle = spawn(
        controller,
        device,
        LoopConfig {
            max_ticks: 1500,
            ..LoopConfig::default()
        },
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(100)); // samples flowing
    handle.commands.push(LoopCommand::Arm).unwrap();
    handle.commands.push(LoopCommand::Start).unwrap();
    let mut running = 0u32;
    let mut lost_link = None;
    let stop_at = Instant::now() + Duration::from_millis(900);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !handle.finished() && Instant::now() < deadline {
        let _ = handle.commands.push(LoopCommand::Heartbeat);
        while let Ok(s) = handle.telemetry.pop() {
            if s.output_scale > 0.0 {
                running += 1;
            }
        }
        if let Ok(f) = handle.faults.pop() {
            lost_link.get_or_insert((f, Instant::now()));
        }
        if Instant::now() >= stop_at && !stop.load(Ordering::Relaxed) {
            stop.store(true, Ordering::Relaxed); // the robot goes silent
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let report = handle.join().unwrap();
    let stats = emulator.join().unwrap().unwrap();
    assert!(report.refused.is_none(), "{:?}", report.refused);
    // 5 % of the samples dropped, and the session ran through them
    let loss = stats.dropped as f64 / (stats.sent + stats.dropped) as f64;
    assert!((0.02..0.09).contains(&loss), "loss {loss}");
    assert!(running > 500, "running for {running} ticks");
    // then the robot went silent: the watchdog tripped, not any other check
    let (fault, _) = lost_link.expect("a fault once the emulator stopped");
    assert!(
        matches!(fault.cause, FaultCause::DeviceLinkLost { silent_s } if silent_s < 0.06),
        "{fault:?}"
    );
}

/// The simulated robot with its virtual subjects (at rest unless given tasks), its handles
/// at (-/+0.4, 0.1) m.
fn resting_robot() -> SimDevice {
    let subjects = [
        VirtualSubject::new(SubjectParams::healthy(), 1),
        VirtualSubject::new(SubjectParams::healthy(), 2),
    ];
    SimDevice::new(subjects, [[-0.4, 0.1, 0.0], [0.4, 0.1, 0.0]], TRAVEL, 0.002).unwrap()
}

/// A command frame with the given velocity of the left handle along x.
fn command_frame(vx: f64, seq: u32) -> [u8; COMMAND_LEN] {
    let mut command = DeviceCommand::hold(0.0);
    command.hold = false;
    command.handles[0].velocity_m_s[0] = vx;
    let mut frame = [0u8; COMMAND_LEN];
    encode_command(&command, seq, &mut frame);
    frame
}

/// The samples waiting on `socket` (non-blocking), decoded.
fn samples(socket: &UdpSocket) -> Vec<DeviceSample> {
    let mut buf = [0u8; 512];
    let mut out = Vec::new();
    while let Ok(n) = socket.recv(&mut buf) {
        out.push(decode_sample(&buf[..n]).unwrap().1);
    }
    out
}

#[test]
fn one_peer_at_a_time_and_a_non_finite_command_holds_the_robot() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let robot = socket.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_emulator = Arc::clone(&stop);
    let config = EmulatorConfig {
        peer_timeout_s: 0.2,
        ..EmulatorConfig::default()
    };
    let emulator =
        std::thread::spawn(move || serve(&socket, resting_robot(), config, &stop_emulator));
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    for s in [&a, &b] {
        s.set_nonblocking(true).unwrap();
    }
    // A moves the left handle at 0.1 m/s; B, meanwhile, tries to take over
    for i in 0..100 {
        a.send_to(&command_frame(0.1, i), robot).unwrap();
        b.send_to(&command_frame(-0.5, i), robot).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let to_a = samples(&a);
    assert!(to_a.len() > 50, "A was served: {}", to_a.len());
    assert!(samples(&b).is_empty(), "B took none of the stream");
    let vx = to_a.last().unwrap().handles[0].velocity_m_s[0];
    assert!((vx - 0.1).abs() < 1e-3, "A's command moved the robot: {vx}");
    // A's NaN command: refused, the robot holds; the stream goes on, finite
    a.send_to(&command_frame(f64::NAN, 100), robot).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let held = samples(&a);
    assert!(!held.is_empty());
    assert!(held
        .iter()
        .all(|s| s.handles[0].velocity_m_s.iter().all(|v| v.is_finite())));
    let vx = held.last().unwrap().handles[0].velocity_m_s[0];
    assert!(vx.abs() < 1e-6, "the robot holds after a NaN command: {vx}");
    // A falls silent past the peer timeout: B may take over
    std::thread::sleep(Duration::from_millis(300));
    for i in 0..20 {
        b.send_to(&command_frame(-0.05, 200 + i), robot).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(20));
    assert!(!samples(&b).is_empty(), "B is served once A left");
    stop.store(true, Ordering::Relaxed);
    let stats = emulator.join().unwrap().unwrap();
    assert_eq!(stats.non_finite, 1);
    assert!(stats.foreign >= 90, "{stats:?}");
}

#[test]
fn the_emulator_clock_freezes_steps_and_drifts_as_asked() {
    let plain = EmulatorClock {
        offset_s: -100.0,
        drift: 1e-3,
        ..EmulatorClock::default()
    };
    assert_eq!(plain.time_s(0.0), -100.0);
    assert!((plain.time_s(10.0) - (-100.0 + 10.01)).abs() < 1e-12);
    let at = |fault| EmulatorClock {
        fault: Some(fault),
        fault_at_s: 2.0,
        ..EmulatorClock::default()
    };
    let frozen = at(ClockFault::Freeze);
    assert_eq!(
        (frozen.time_s(1.0), frozen.time_s(2.0), frozen.time_s(5.0)),
        (1.0, 2.0, 2.0)
    );
    let back = at(ClockFault::StepBack { step_s: 0.05 });
    assert_eq!((back.time_s(1.0), back.time_s(3.0)), (1.0, 2.95));
    let ahead = at(ClockFault::StepAhead { step_s: 0.05 });
    assert_eq!((ahead.time_s(1.0), ahead.time_s(3.0)), (1.0, 3.05));
    // settings out of range are refused, naming the setting
    let bad = EmulatorConfig {
        clock: EmulatorClock {
            fault: Some(ClockFault::StepBack { step_s: -1.0 }),
            ..EmulatorClock::default()
        },
        ..EmulatorConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(CoreError::InvalidParameter {
            name: "clock step_s",
            ..
        })
    ));
    let bad = EmulatorConfig {
        duration_s: f64::NAN,
        ..EmulatorConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(CoreError::InvalidParameter {
            name: "duration_s",
            ..
        })
    ));
}
