//! The robot emulator: serves the UDP protocol (docs/protocol.md) from a [`SimDevice`], so
//! that the real network path is tested end to end on loopback (`rehabarm emulate`).
//!
//! At `rate_hz` it takes the newest command that arrived, steps the simulation to the current
//! time, and sends the sample to whoever sent the last command. `loss` drops that fraction of
//! outgoing samples (seeded), to test the link watchdog.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rehabarm_core::udp::{decode_command, encode_sample, SAMPLE_LEN};
use rehabarm_core::{CoreError, Device};

use crate::device::SimDevice;

/// How the emulator runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmulatorConfig {
    /// Sample rate [Hz].
    pub rate_hz: f64,
    /// Fraction of samples dropped, 0..1.
    pub loss: f64,
    /// Seed of the drops.
    pub seed: u64,
    /// Stop after this long [s] (0: until `stop` is set).
    pub duration_s: f64,
}

/// What the emulator did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EmulatorStats {
    /// Samples sent.
    pub sent: u64,
    /// Samples dropped on purpose.
    pub dropped: u64,
    /// Valid commands received.
    pub commands: u64,
    /// Frames refused.
    pub refused: u64,
}

/// Serve the protocol on `socket` until `stop` is set or the duration has passed.
pub fn serve(
    socket: &UdpSocket,
    mut sim: SimDevice,
    config: EmulatorConfig,
    stop: &AtomicBool,
) -> Result<EmulatorStats, CoreError> {
    if !(config.rate_hz > 0.0 && config.rate_hz <= 100_000.0 && (0.0..=1.0).contains(&config.loss))
    {
        return Err(CoreError::InvalidParameter {
            name: "emulator",
            value: config.rate_hz,
            expected: "0 < rate_hz <= 100000 and 0 <= loss <= 1",
        });
    }
    socket
        .set_nonblocking(true)
        .map_err(|_| CoreError::InvalidParameter {
            name: "socket",
            value: 0.0,
            expected: "a socket that can be made non-blocking",
        })?;
    let mut rng = Pcg64Mcg::seed_from_u64(config.seed);
    let period = Duration::from_secs_f64(1.0 / config.rate_hz);
    let start = Instant::now();
    let mut deadline = start;
    let mut peer: Option<SocketAddr> = None;
    let mut stats = EmulatorStats::default();
    let mut seq = 0u32;
    let mut inbox = [0u8; 512];
    let mut frame = [0u8; SAMPLE_LEN];
    while !stop.load(Ordering::Relaxed) {
        let now_s = start.elapsed().as_secs_f64();
        if config.duration_s > 0.0 && now_s >= config.duration_s {
            break;
        }
        while let Ok((n, from)) = socket.recv_from(&mut inbox) {
            match decode_command(&inbox[..n]) {
                Ok((_, command)) => {
                    stats.commands += 1;
                    peer = Some(from);
                    sim.write(&command)?;
                }
                Err(_) => stats.refused += 1,
            }
        }
        if let (Some(sample), Some(to)) = (sim.read(now_s)?, peer) {
            encode_sample(&sample, seq, &mut frame);
            seq = seq.wrapping_add(1);
            if config.loss > 0.0 && rng.random::<f64>() < config.loss {
                stats.dropped += 1;
            } else if socket.send_to(&frame, to).is_ok() {
                stats.sent += 1;
            }
        }
        deadline += period;
        if let Some(rest) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(rest);
        } else {
            deadline = Instant::now();
        }
    }
    Ok(stats)
}
