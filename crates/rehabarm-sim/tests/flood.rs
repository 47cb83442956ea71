//! The flood campaign (docs/safety.md, "Campaigns"): a control loop runs over loopback UDP to
//! the emulator while a second sender, from a foreign address, floods both the emulator's
//! port and the loop's own `UdpDevice` port as fast as it can with garbage, valid commands
//! that try to drive the robot, non-finite commands and forged samples with the e-stop
//! pressed. The loop must keep running without a fault, the emulator must drop the flood as
//! foreign, and no forged sample may reach the supervisor. `REHABARM_FLOOD_FRAMES` sets the
//! flood's size (default: the test suite's bounded run; `make fuzz` sends 200,000).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;
mod udp_bench;

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use rehabarm_core::udp::{encode_command, encode_sample, COMMAND_LEN, SAMPLE_LEN};
use rehabarm_core::{
    DeviceCommand, DeviceSample, HandleSample, LoopCommand, SafetyState, TickSample,
};
use rehabarm_sim::EmulatorConfig;
use udp_bench::{arm_and_start, collect, controller, limits, longest_gap, periods, size};

/// What the flooder sent, by target.
#[derive(Debug, Default, Clone, Copy)]
struct Sent {
    to_emulator: u64,
    to_device: u64,
    send_errors: u64,
}

/// Send `frames` frames from a new socket, alternating between the two targets, as fast as
/// the socket takes them (seeded choice of the kind of frame).
fn flood(frames: u64, emulator: SocketAddr, device: SocketAddr, seed: u64) -> (Sent, f64) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut state = seed;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut drive = DeviceCommand::hold(0.0);
    drive.hold = false;
    drive.handles[0].velocity_m_s = [-0.5, 0.3, 0.0]; // would drive the left handle away
    let mut nan = drive;
    nan.handles[1].velocity_m_s[0] = f64::NAN;
    let forged = DeviceSample {
        time_s: 1e6,
        handles: [HandleSample::default(); 2],
        estop: true,
    };
    let mut command = [0u8; COMMAND_LEN];
    let mut sample = [0u8; SAMPLE_LEN];
    let mut garbage = [0u8; 300];
    let mut sent = Sent::default();
    let began = Instant::now();
    for i in 0..frames {
        let r = next();
        let to_device = i % 2 == 1;
        let frame: &[u8] = match (to_device, r % 3) {
            (false, 0) => {
                encode_command(&drive, i as u32, &mut command);
                &command
            }
            (false, 1) => {
                encode_command(&nan, i as u32, &mut command);
                &command
            }
            (true, 0) => {
                encode_sample(&forged, u32::MAX / 2 + i as u32, &mut sample);
                &sample
            }
            _ => {
                for b in garbage.iter_mut() {
                    *b = next() as u8;
                }
                &garbage[..(r >> 8) as usize % 300]
            }
        };
        let to = if to_device { device } else { emulator };
        match socket.send_to(frame, to) {
            Ok(_) if to_device => sent.to_device += 1,
            Ok(_) => sent.to_emulator += 1,
            Err(_) => sent.send_errors += 1,
        }
    }
    (sent, began.elapsed().as_secs_f64())
}

fn ms(s: f64) -> f64 {
    s * 1e3
}

#[test]
fn a_flood_from_a_foreign_sender_is_refused_and_the_loop_runs_on() {
    let frames = size("REHABARM_FLOOD_FRAMES", 20_000);
    let emulator = udp_bench::Emulator::start(EmulatorConfig::default());
    // the emulator and the flooder are threads without real-time priority on a machine that
    // may be loaded: the watchdog and the sample age are the lenient ones of the emulator's
    // own test, and the figures report how close the link came to the bench's 20 ms
    let (mut handle, device) = udp_bench::udp_loop(controller(limits(0.05, 0.05)), emulator.addr);
    let replies = arm_and_start(&mut handle);
    assert_eq!(replies.len(), 2, "{replies:?}");
    assert!(replies.iter().all(Result::is_ok), "{replies:?}");
    let (mut rows, mut faults): (Vec<TickSample>, Vec<_>) = (Vec::new(), Vec::new());
    // 1 s without the flood
    collect(&mut handle, &mut rows, &mut faults, |r| r.len() >= 1000);
    let quiet = rows.len();
    // the flood, from another thread; the loop's telemetry collected meanwhile
    let done = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&done);
    let robot = emulator.addr;
    let flooder = std::thread::spawn(move || {
        let out = flood(frames, robot, device, 0x00F1_00D5);
        flag.store(true, Ordering::Relaxed);
        out
    });
    collect(&mut handle, &mut rows, &mut faults, |_| {
        done.load(Ordering::Relaxed)
    });
    let (sent, took) = flooder.join().unwrap();
    let flooded = rows.len();
    // and 0.3 s after it
    collect(&mut handle, &mut rows, &mut faults, |r| {
        r.len() >= flooded + 300
    });
    handle.commands.push(LoopCommand::Shutdown).unwrap();
    let report = handle.join().unwrap();
    let stats = emulator.stop();

    let (before, during) = (&rows[..quiet], &rows[quiet..flooded]);
    let (b50, b99, bmax) = periods(before);
    let (d50, d99, dmax) = periods(during);
    println!(
        "flood: {} frames in {took:.3} s ({:.0} frames/s) from a foreign sender: {} to the \
         emulator, {} to the loop's device, {} send errors",
        sent.to_emulator + sent.to_device,
        (sent.to_emulator + sent.to_device) as f64 / took,
        sent.to_emulator,
        sent.to_device,
        sent.send_errors
    );
    println!(
        "flood: emulator counters {stats:?}; {} of the flood's frames to it never counted \
         (the kernel's socket buffer)",
        sent.to_emulator
            .saturating_sub(stats.foreign + stats.refused)
    );
    println!(
        "flood: ticks before {} (period median {:.3} ms, p99 {:.3} ms, max {:.3} ms), during {} \
         (median {:.3} ms, p99 {:.3} ms, max {:.3} ms), longest wait for a sample {:.2} ms \
         before / {:.2} ms during; faults {}",
        before.len(),
        ms(b50),
        ms(b99),
        ms(bmax),
        during.len(),
        ms(d50),
        ms(d99),
        ms(dmax),
        ms(longest_gap(before)),
        ms(longest_gap(during)),
        faults.len()
    );
    println!(
        "flood: loop report ticks {}, overruns {}, real-time priority {:?}",
        report.ticks,
        report.periods.overruns(),
        report.realtime
    );
    assert!(
        faults.is_empty(),
        "the loop faulted under the flood: {faults:?}"
    );
    assert!(
        rows.iter().all(|s| s.state == SafetyState::Running),
        "the loop left running"
    );
    assert!(during.len() > 10, "the loop ticked during the flood");
    // no forged sample reached the supervisor: its e-stop and its time never seen
    assert!(rows
        .iter()
        .all(|s| !s.sample.estop && s.sample.time_s < 1e5));
    // the flood was refused by the emulator as foreign; the loop stayed its peer
    assert!(stats.foreign > 0, "{stats:?}");
    assert!(
        stats.foreign + stats.refused <= sent.to_emulator,
        "{stats:?}"
    );
    assert_eq!(
        stats.non_finite, 0,
        "a foreign NaN command reached the robot: {stats:?}"
    );
    assert!(
        stats.commands <= report.ticks + 1,
        "only the loop's commands were taken: {stats:?}, {} ticks",
        report.ticks
    );
}
