//! The real network path on loopback: the controller's loop thread with a UdpDevice, the
//! emulator serving a SimDevice, 5 % of the samples lost; then the emulator stops and the
//! link watchdog trips.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::square;
use rehabarm_core::{
    spawn, AxisParams, Controller, ControllerConfig, FaultCause, LevelMapping, LoopCommand,
    LoopConfig, SafetyLimits, Supervisor, UdpDevice,
};
use rehabarm_sim::{serve, EmulatorConfig, SimDevice, SubjectParams, VirtualSubject};

#[test]
fn a_session_over_loopback_with_packet_loss_then_a_lost_link() {
    let travel = [
        [[-0.8, -0.02], [-0.4, 0.4], [-0.1, 0.1]],
        [[0.02, 0.8], [-0.4, 0.4], [-0.1, 0.1]],
    ];
    let subjects = [
        VirtualSubject::new(SubjectParams::healthy(), 1),
        VirtualSubject::new(SubjectParams::healthy(), 2),
    ];
    let sim = SimDevice::new(subjects, [[-0.4, 0.1, 0.0], [0.4, 0.1, 0.0]], travel, 0.002).unwrap();
    let emulator_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let robot_addr = emulator_socket.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_emulator = Arc::clone(&stop);
    let config = EmulatorConfig {
        rate_hz: 1000.0,
        loss: 0.05,
        seed: 7,
        duration_s: 0.0,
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
