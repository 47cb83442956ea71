//! The loopback bench of the campaigns: the emulator serving a robot at rest, and the
//! controller's loop thread reaching it through a `UdpDevice`, both in this process (a test
//! file that uses it also declares `mod common;`, whose squares it shares).
#![allow(dead_code)] // each campaign uses what it needs

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rehabarm_core::{
    spawn, AxisParams, Controller, ControllerConfig, CoreError, LevelMapping, LoopConfig,
    LoopHandle, SafetyLimits, Supervisor, TickSample, UdpDevice,
};

pub use super::common::square;
use rehabarm_sim::{
    serve, EmulatorConfig, EmulatorStats, SimDevice, SubjectParams, VirtualSubject,
};

/// Each handle's travel, rows x, y, z (min, max) [m].
pub const TRAVEL: [[[f64; 2]; 3]; 2] = [
    [[-0.8, -0.02], [-0.4, 0.4], [-0.1, 0.1]],
    [[0.02, 0.8], [-0.4, 0.4], [-0.1, 0.1]],
];

/// The bench's limits (docs/safety.md, "The robot's limits") with this device timeout and
/// sample age [s].
pub fn limits(device_timeout_s: f64, max_sample_age_s: f64) -> SafetyLimits {
    SafetyLimits {
        max_force_n: 80.0,
        max_speed_m_s: 1.0,
        sensor_range_n: 200.0,
        max_sample_age_s,
        clock_tolerance_s: 0.005,
        max_clock_drift: 2e-4,
        device_timeout_s,
        session_timeout_s: 1.0,
        small_force_n: 3.0,
        ramp_s: 0.05,
        walls: [Some(square(-0.4, 0.0, 0.35)), Some(square(0.4, 0.0, 0.35))],
        travel_m: TRAVEL,
    }
}

/// The controller at k 0.05 on square fields around the resting handles.
pub fn controller(limits: SafetyLimits) -> Controller {
    Controller::new(
        ControllerConfig {
            boundaries: [square(-0.4, 0.0, 0.3), square(0.4, 0.0, 0.3)],
            base: AxisParams::new(0.5, 1.0, 0.0, 0.0).expect("base"),
            mapping: LevelMapping::Compliance,
            d0_m: 0.1,
            gain_nm: 1.0,
            ramp_s: 0.1,
            k0: [0.05, 0.05],
            eta0: [400.0, 400.0],
        },
        Supervisor::new(limits).expect("limits"),
    )
    .expect("config")
}

/// A simulated robot at rest, its subjects without a task.
pub fn resting_robot() -> SimDevice {
    let subjects = [
        VirtualSubject::new(SubjectParams::healthy(), 1),
        VirtualSubject::new(SubjectParams::healthy(), 2),
    ];
    SimDevice::new(subjects, [[-0.4, 0.1, 0.0], [0.4, 0.1, 0.0]], TRAVEL, 0.002).expect("sim")
}

/// The emulator on a loopback port, in a thread.
pub struct Emulator {
    pub addr: SocketAddr,
    /// When it was started: its time 0 is a little after this.
    pub started: Instant,
    stop: Arc<AtomicBool>,
    join: JoinHandle<Result<EmulatorStats, CoreError>>,
}

impl Emulator {
    pub fn start(config: EmulatorConfig) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let addr = socket.local_addr().expect("addr");
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let started = Instant::now();
        let join = std::thread::spawn(move || serve(&socket, resting_robot(), config, &flag));
        Emulator {
            addr,
            started,
            stop,
            join,
        }
    }

    pub fn stop(self) -> EmulatorStats {
        self.stop.store(true, Ordering::Relaxed);
        self.join
            .join()
            .expect("emulator thread")
            .expect("emulator")
    }
}

/// The loop thread (real time, 1 kHz) on a `UdpDevice` to `robot`; its local address.
pub fn udp_loop(controller: Controller, robot: SocketAddr) -> (LoopHandle, SocketAddr) {
    let device = UdpDevice::connect("127.0.0.1:0".parse().expect("addr"), robot).expect("udp");
    let local = device.local_addr().expect("local");
    let handle = spawn(controller, device, LoopConfig::default()).expect("loop");
    (handle, local)
}

/// Collect telemetry (heartbeat every millisecond) until `until` says stop; faults seen.
pub fn collect(
    handle: &mut LoopHandle,
    rows: &mut Vec<TickSample>,
    faults: &mut Vec<rehabarm_core::FaultEvent>,
    mut until: impl FnMut(&[TickSample]) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !until(rows) && Instant::now() < deadline && !handle.finished() {
        let _ = handle.commands.push(rehabarm_core::LoopCommand::Heartbeat);
        while let Ok(s) = handle.telemetry.pop() {
            rows.push(s);
        }
        while let Ok(f) = handle.faults.pop() {
            faults.push(f);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Arm and start once a sample came; the answers.
pub fn arm_and_start(handle: &mut LoopHandle) -> Vec<rehabarm_core::LoopReply> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut rows = Vec::new();
    let mut faults = Vec::new();
    collect(handle, &mut rows, &mut faults, |r| {
        r.iter().filter(|s| s.sample.time_s != 0.0).count() > 50
    });
    handle
        .commands
        .push(rehabarm_core::LoopCommand::Arm)
        .expect("ring");
    handle
        .commands
        .push(rehabarm_core::LoopCommand::Start)
        .expect("ring");
    let mut replies = Vec::new();
    while replies.len() < 2 && Instant::now() < deadline {
        if let Ok(r) = handle.replies.pop() {
            replies.push(r);
        }
        while handle.telemetry.pop().is_ok() {}
        std::thread::sleep(Duration::from_millis(1));
    }
    replies
}

/// Tick periods of consecutive rows [s]: (median, p99, max).
pub fn periods(rows: &[TickSample]) -> (f64, f64, f64) {
    let mut d: Vec<f64> = rows.windows(2).map(|w| w[1].time_s - w[0].time_s).collect();
    if d.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    d.sort_by(f64::total_cmp);
    let q = |p: f64| d[((p * (d.len() - 1) as f64).round() as usize).min(d.len() - 1)];
    (q(0.5), q(0.99), d[d.len() - 1])
}

/// The longest time between two new samples in `rows` (by the robot's time changing) [s].
pub fn longest_gap(rows: &[TickSample]) -> f64 {
    let mut last: Option<(f64, f64)> = None; // (robot time, tick time)
    let mut worst = 0.0f64;
    for s in rows {
        match last {
            Some((robot, _)) if robot == s.sample.time_s => {}
            Some((_, at)) => {
                worst = worst.max(s.time_s - at);
                last = Some((s.sample.time_s, s.time_s));
            }
            None => last = Some((s.sample.time_s, s.time_s)),
        }
    }
    worst
}

/// A campaign's size from the environment, else the test suite's bounded default.
pub fn size(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
