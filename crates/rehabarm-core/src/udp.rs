//! The UDP bridge to a robot's controller: a versioned binary frame and a [`Device`] over it
//! (docs/protocol.md is the specification).
//!
//! Every frame is little-endian: a header (magic `RHBM`, version, kind, sequence number, time),
//! a body, and a CRC-32 (IEEE) of everything before it. Samples go from the robot to
//! rehabarm, commands the other way, one datagram each. The decoder checks size, magic,
//! version, kind, checksum and the reserved bits before it reads a field, and never panics
//! (property-tested, fuzzed).

use std::net::{SocketAddr, UdpSocket};

use crate::device::{Device, DeviceCommand, HandleCommand};
use crate::device::{DeviceSample, HandleSample, HANDLES};
use crate::error::CoreError;

/// Frame magic, "RHBM" in the first four bytes.
pub const MAGIC: [u8; 4] = *b"RHBM";
/// Protocol version.
pub const VERSION: u16 = 1;
/// Kind of a sample frame (robot -> rehabarm).
pub const KIND_SAMPLE: u16 = 1;
/// Kind of a command frame (rehabarm -> robot).
pub const KIND_COMMAND: u16 = 2;
const HEADER: usize = 4 + 2 + 2 + 4 + 8; // magic, version, kind, seq, time
/// Size of a sample frame [bytes].
pub const SAMPLE_LEN: usize = HEADER + 4 + HANDLES * 9 * 8 + 4;
/// Size of a command frame [bytes].
pub const COMMAND_LEN: usize = HEADER + 4 + HANDLES * 3 * 8 + 4;

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Not the expected size.
    Length,
    /// Not a rehabarm frame.
    Magic,
    /// Another protocol version.
    Version,
    /// Not the expected kind.
    Kind,
    /// The checksum does not match.
    Checksum,
    /// A flag bit other than bit 0 is set, or a reserved byte is not zero (not a version-1
    /// frame: nothing of it is used).
    Reserved,
}

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn f64(&mut self, x: f64) {
        self.bytes(&x.to_le_bytes());
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        out
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn f64x3(&mut self) -> [f64; 3] {
        [self.f64(), self.f64(), self.f64()]
    }
}

fn header(w: &mut Writer<'_>, kind: u16, seq: u32, time_s: f64) {
    w.bytes(&MAGIC);
    w.bytes(&VERSION.to_le_bytes());
    w.bytes(&kind.to_le_bytes());
    w.bytes(&seq.to_le_bytes());
    w.f64(time_s);
}

fn seal(buf: &mut [u8], len: usize) {
    let crc = crc32fast::hash(&buf[..len - 4]);
    buf[len - 4..len].copy_from_slice(&crc.to_le_bytes());
}

fn open(frame: &[u8], len: usize, kind: u16) -> Result<(u32, f64, bool, Reader<'_>), FrameError> {
    if frame.len() != len {
        return Err(FrameError::Length);
    }
    if frame[..4] != MAGIC {
        return Err(FrameError::Magic);
    }
    let crc = u32::from_le_bytes([
        frame[len - 4],
        frame[len - 3],
        frame[len - 2],
        frame[len - 1],
    ]);
    if crc32fast::hash(&frame[..len - 4]) != crc {
        return Err(FrameError::Checksum);
    }
    let mut r = Reader { buf: frame, at: 4 };
    if u16::from_le_bytes(r.take()) != VERSION {
        return Err(FrameError::Version);
    }
    if u16::from_le_bytes(r.take()) != kind {
        return Err(FrameError::Kind);
    }
    let seq = u32::from_le_bytes(r.take());
    let time = r.f64();
    let flags: [u8; 4] = r.take();
    if flags[0] & !1 != 0 || flags[1..] != [0, 0, 0] {
        return Err(FrameError::Reserved);
    }
    Ok((seq, time, flags[0] == 1, r))
}

/// Encode a sample into `buf` (at least [`SAMPLE_LEN`] bytes); returns the frame's length.
///
/// Real-time safe.
pub fn encode_sample(sample: &DeviceSample, seq: u32, buf: &mut [u8; SAMPLE_LEN]) -> usize {
    let mut w = Writer { buf, at: 0 };
    header(&mut w, KIND_SAMPLE, seq, sample.time_s);
    w.bytes(&[u8::from(sample.estop), 0, 0, 0]);
    for h in &sample.handles {
        for x in h.position_m.iter().chain(&h.velocity_m_s).chain(&h.force_n) {
            w.f64(*x);
        }
    }
    seal(buf, SAMPLE_LEN);
    SAMPLE_LEN
}

/// Decode a sample frame: (sequence number, sample).
///
/// Real-time safe: never panics, whatever the bytes.
pub fn decode_sample(frame: &[u8]) -> Result<(u32, DeviceSample), FrameError> {
    let (seq, time_s, estop, mut r) = open(frame, SAMPLE_LEN, KIND_SAMPLE)?;
    let mut handles = [HandleSample::default(); HANDLES];
    for h in &mut handles {
        h.position_m = r.f64x3();
        h.velocity_m_s = r.f64x3();
        h.force_n = r.f64x3();
    }
    Ok((
        seq,
        DeviceSample {
            time_s,
            handles,
            estop,
        },
    ))
}

/// Encode a command into `buf`; returns the frame's length.
///
/// Real-time safe.
pub fn encode_command(command: &DeviceCommand, seq: u32, buf: &mut [u8; COMMAND_LEN]) -> usize {
    let mut w = Writer { buf, at: 0 };
    header(&mut w, KIND_COMMAND, seq, command.time_s);
    w.bytes(&[u8::from(command.hold), 0, 0, 0]);
    for h in &command.handles {
        for x in &h.velocity_m_s {
            w.f64(*x);
        }
    }
    seal(buf, COMMAND_LEN);
    COMMAND_LEN
}

/// Decode a command frame: (sequence number, command).
///
/// Real-time safe: never panics, whatever the bytes.
pub fn decode_command(frame: &[u8]) -> Result<(u32, DeviceCommand), FrameError> {
    let (seq, time_s, hold, mut r) = open(frame, COMMAND_LEN, KIND_COMMAND)?;
    let mut handles = [HandleCommand::default(); HANDLES];
    for h in &mut handles {
        h.velocity_m_s = r.f64x3();
    }
    Ok((
        seq,
        DeviceCommand {
            time_s,
            handles,
            hold,
        },
    ))
}

/// Counters of what the UDP device received and refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Samples accepted.
    pub received: u64,
    /// Frames refused for their size.
    pub bad_length: u64,
    /// Frames of another protocol or version, the wrong kind, or with reserved bits set.
    pub bad_header: u64,
    /// Frames with a wrong checksum.
    pub bad_checksum: u64,
    /// Samples older than one already taken (out of order or duplicated): dropped.
    pub out_of_order: u64,
    /// Sequence numbers skipped (packets lost on the way).
    pub lost: u64,
    /// Commands the socket could not send.
    pub send_errors: u64,
}

/// A robot (or the emulator) reached over UDP: a [`Device`] like any other.
#[derive(Debug)]
pub struct UdpDevice {
    socket: UdpSocket,
    peer: SocketAddr,
    last_seq: Option<u32>,
    seq_out: u32,
    stats: LinkStats,
}

impl UdpDevice {
    /// Bind `local` and talk to `peer`; the socket is non-blocking.
    pub fn connect(local: SocketAddr, peer: SocketAddr) -> Result<Self, CoreError> {
        let refuse = || CoreError::InvalidParameter {
            name: "udp",
            value: f64::from(local.port()),
            expected: "a local UDP address that can be bound, non-blocking",
        };
        let socket = UdpSocket::bind(local).map_err(|_| refuse())?;
        socket.set_nonblocking(true).map_err(|_| refuse())?;
        Ok(UdpDevice {
            socket,
            peer,
            last_seq: None,
            seq_out: 0,
            stats: LinkStats::default(),
        })
    }

    /// The local address (to tell the robot where to send).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }

    /// What was received and refused so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }
}

impl Device for UdpDevice {
    /// Drain the socket and keep the newest valid sample (by sequence number).
    fn read(&mut self, _now_s: f64) -> Result<Option<DeviceSample>, CoreError> {
        let mut buf = [0u8; 512];
        let mut newest = None;
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            if from != self.peer {
                continue;
            }
            match decode_sample(&buf[..n]) {
                Ok((seq, sample)) => {
                    let newer = self
                        .last_seq
                        .is_none_or(|last| seq.wrapping_sub(last) as i32 > 0);
                    if !newer {
                        self.stats.out_of_order += 1;
                        continue;
                    }
                    if let Some(last) = self.last_seq {
                        self.stats.lost += u64::from(seq.wrapping_sub(last).saturating_sub(1));
                    }
                    self.last_seq = Some(seq);
                    self.stats.received += 1;
                    newest = Some(sample);
                }
                Err(FrameError::Length) => self.stats.bad_length += 1,
                Err(FrameError::Checksum) => self.stats.bad_checksum += 1,
                Err(_) => self.stats.bad_header += 1,
            }
        }
        Ok(newest)
    }

    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError> {
        let mut buf = [0u8; COMMAND_LEN];
        encode_command(command, self.seq_out, &mut buf);
        self.seq_out = self.seq_out.wrapping_add(1);
        if self.socket.send_to(&buf, self.peer).is_err() {
            self.stats.send_errors += 1;
        }
        Ok(())
    }
}
