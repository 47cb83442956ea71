//! The frame campaign: fuzzed frames through the decoders and through a `UdpDevice` reading
//! a socket (docs/safety.md, "Campaigns").
//!
//! Seeded random frames: random lengths and bytes; valid frames (from the encoders) with bit
//! flips, truncations and extensions, with and without a recomputed checksum (so that the
//! checksum does not hide the parsing behind it); non-finite and extreme values written into
//! the fields of valid frames; header fields changed. Every frame goes through both decoders,
//! which must not panic, must accept exactly the frames an independent reading of
//! docs/protocol.md accepts, and must give back values that re-encode to the same bytes.
//! `REHABARM_FUZZ_FRAMES` and `REHABARM_FUZZ_SOCKET_FRAMES` set the campaign's size (the
//! defaults are the test suite's bounded run; `make fuzz` runs a million).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use common::Rng;

use std::net::UdpSocket;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use rehabarm_core::udp::{
    decode_command, decode_sample, encode_command, encode_sample, FrameError, COMMAND_LEN,
    KIND_COMMAND, KIND_SAMPLE, SAMPLE_LEN,
};
use rehabarm_core::{Device, DeviceCommand, DeviceSample, HandleCommand, HandleSample, UdpDevice};

/// Values that break careless parsing: non-finite, extreme, subnormal, signed zero, NaNs
/// with payloads.
const SPECIAL: [u64; 14] = [
    0x7FF8_0000_0000_0000, // NaN
    0xFFF8_0000_0000_0000, // -NaN
    0x7FF8_0000_0000_0001, // NaN with a payload
    0x7FF0_0000_0000_0001, // a signalling NaN
    0x7FF0_0000_0000_0000, // +inf
    0xFFF0_0000_0000_0000, // -inf
    0x7FEF_FFFF_FFFF_FFFF, // f64::MAX
    0xFFEF_FFFF_FFFF_FFFF, // f64::MIN
    0x0010_0000_0000_0000, // f64::MIN_POSITIVE
    0x0000_0000_0000_0001, // the smallest subnormal
    0x8000_0000_0000_0000, // -0.0
    0x0000_0000_0000_0000, // 0.0
    0x4415_AF1D_78B5_8C40, // 1e20
    0xC415_AF1D_78B5_8C40, // -1e20
];

fn value(rng: &mut Rng) -> f64 {
    match rng.below(4) {
        0 => f64::from_bits(SPECIAL[rng.below(SPECIAL.len())]),
        1 => f64::from_bits(rng.next()), // any bits at all
        _ => (rng.next() as f64 / u64::MAX as f64 - 0.5) * 2.0,
    }
}

fn any_sample(rng: &mut Rng) -> DeviceSample {
    let mut handle = || HandleSample {
        position_m: [value(rng), value(rng), value(rng)],
        velocity_m_s: [value(rng), value(rng), value(rng)],
        force_n: [value(rng), value(rng), value(rng)],
    };
    let handles = [handle(), handle()];
    DeviceSample {
        time_s: value(rng),
        handles,
        estop: rng.chance(2),
    }
}

fn any_command(rng: &mut Rng) -> DeviceCommand {
    let mut handle = || HandleCommand {
        velocity_m_s: [value(rng), value(rng), value(rng)],
    };
    let handles = [handle(), handle()];
    DeviceCommand {
        time_s: value(rng),
        handles,
        hold: rng.chance(2),
    }
}

/// The IEEE CRC-32 by a table built here: an oracle independent of the codec's crate.
fn crc32(table: &[u32; 256], bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc = table[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

fn crc_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    for (i, slot) in table.iter_mut().enumerate() {
        let mut c = i as u32;
        for _ in 0..8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
        *slot = c;
    }
    table
}

/// Write the checksum of `frame` into its last four bytes (a frame that passes the checksum).
fn reseal(table: &[u32; 256], frame: &mut [u8]) {
    if frame.len() >= 4 {
        let n = frame.len() - 4;
        let crc = crc32(table, &frame[..n]);
        frame[n..].copy_from_slice(&crc.to_le_bytes());
    }
}

/// Whether docs/protocol.md accepts `frame` as a frame of `kind` and length `len`.
fn spec_accepts(table: &[u32; 256], frame: &[u8], len: usize, kind: u16) -> bool {
    frame.len() == len
        && frame[..4] == *b"RHBM"
        && u16::from_le_bytes([frame[4], frame[5]]) == 1
        && u16::from_le_bytes([frame[6], frame[7]]) == kind
        && u32::from_le_bytes(frame[len - 4..].try_into().unwrap())
            == crc32(table, &frame[..len - 4])
        && frame[20] & !1 == 0 // flags: bit 0 only
        && frame[21..24] == [0, 0, 0] // three zero bytes
}

/// One fuzzed frame, and how it was made (for the tally).
fn fuzzed(rng: &mut Rng, table: &[u32; 256]) -> (Vec<u8>, &'static str) {
    let mut frame = if rng.chance(2) {
        let mut buf = [0u8; SAMPLE_LEN];
        encode_sample(&any_sample(rng), rng.next() as u32, &mut buf);
        buf.to_vec()
    } else {
        let mut buf = [0u8; COMMAND_LEN];
        encode_command(&any_command(rng), rng.next() as u32, &mut buf);
        buf.to_vec()
    };
    let how = match rng.below(9) {
        0 => {
            let n = rng.below(400);
            frame = (0..n).map(|_| rng.byte()).collect();
            "random bytes"
        }
        1 | 2 => {
            for _ in 0..=rng.below(8) {
                let i = rng.below(frame.len());
                frame[i] ^= 1 << rng.below(8);
            }
            if rng.chance(2) {
                reseal(table, &mut frame);
                "bit flips, resealed"
            } else {
                "bit flips"
            }
        }
        3 => {
            frame.truncate(rng.below(frame.len()));
            if rng.chance(2) {
                reseal(table, &mut frame);
            }
            "truncated"
        }
        4 => {
            for _ in 0..=rng.below(64) {
                frame.push(rng.byte());
            }
            if rng.chance(2) {
                reseal(table, &mut frame);
            }
            "extended"
        }
        5 => {
            // a special value into a field (time or a body value), resealed: a valid frame
            let slots = (frame.len() - 28) / 8;
            let at = if rng.chance(4) {
                12
            } else {
                24 + 8 * rng.below(slots)
            };
            let bits = SPECIAL[rng.below(SPECIAL.len())];
            frame[at..at + 8].copy_from_slice(&bits.to_le_bytes());
            reseal(table, &mut frame);
            "special value, resealed"
        }
        6 => {
            // magic, version, kind or sequence number changed, resealed
            let at = rng.below(12);
            frame[at] = rng.byte();
            reseal(table, &mut frame);
            "header byte, resealed"
        }
        7 => {
            // the flags and reserved bytes, resealed
            frame[20 + rng.below(4)] = rng.byte();
            reseal(table, &mut frame);
            "flags byte, resealed"
        }
        _ => "valid",
    };
    (frame, how)
}

/// What the decoders did with the campaign's frames.
#[derive(Default, Debug)]
struct Tally {
    frames: u64,
    panics: u64,
    accepted: u64,
    disagree_with_spec: u64,
    round_trip_fails: u64,
    wrong_length_error: u64,
}

/// Decode `frame` as both kinds; check the verdict against the spec and the round trip.
fn check(table: &[u32; 256], frame: &[u8], tally: &mut Tally) {
    tally.frames += 1;
    let decoded = catch_unwind(AssertUnwindSafe(|| {
        (decode_sample(frame), decode_command(frame))
    }));
    let Ok((sample, command)) = decoded else {
        tally.panics += 1;
        return;
    };
    let mut reencoded = Vec::new();
    if let Ok((seq, s)) = &sample {
        let mut buf = [0u8; SAMPLE_LEN];
        encode_sample(s, *seq, &mut buf);
        reencoded = buf.to_vec();
    }
    if let Ok((seq, c)) = &command {
        let mut buf = [0u8; COMMAND_LEN];
        encode_command(c, *seq, &mut buf);
        reencoded = buf.to_vec();
    }
    let spec = [
        (sample.is_ok(), SAMPLE_LEN, KIND_SAMPLE, sample.err()),
        (command.is_ok(), COMMAND_LEN, KIND_COMMAND, command.err()),
    ];
    for (ok, len, kind, err) in spec {
        if ok != spec_accepts(table, frame, len, kind) {
            tally.disagree_with_spec += 1;
        }
        if (err == Some(FrameError::Length)) != (frame.len() != len) {
            tally.wrong_length_error += 1;
        }
    }
    if reencoded.is_empty() {
        return;
    }
    tally.accepted += 1;
    if reencoded != frame {
        tally.round_trip_fails += 1;
    }
}

#[test]
fn fuzzed_frames_through_the_decoders() {
    let frames = common::size("REHABARM_FUZZ_FRAMES", 20_000);
    let table = crc_table();
    let mut rng = Rng(0x5EED_F4A3);
    let mut tally = Tally::default();
    let mut kinds: Vec<(&str, u64)> = Vec::new();
    let began = Instant::now();
    for _ in 0..frames {
        let (frame, how) = fuzzed(&mut rng, &table);
        match kinds.iter_mut().find(|(k, _)| *k == how) {
            Some((_, n)) => *n += 1,
            None => kinds.push((how, 1)),
        }
        check(&table, &frame, &mut tally);
    }
    let took = began.elapsed().as_secs_f64();
    println!(
        "frames: {} through both decoders in {took:.2} s ({:.0} frames/s), seed 0x5EED_F4A3",
        tally.frames,
        tally.frames as f64 / took
    );
    println!("frames: {tally:?}");
    println!("frames: made as {kinds:?}");
    assert_eq!(tally.frames, frames);
    assert_eq!(tally.panics, 0, "{tally:?}");
    assert_eq!(tally.disagree_with_spec, 0, "{tally:?}");
    assert_eq!(tally.wrong_length_error, 0, "{tally:?}");
    assert_eq!(tally.round_trip_fails, 0, "{tally:?}");
    // the campaign reaches the decoders' every path: accepted frames among the refused ones
    assert!(tally.accepted > frames / 10, "{tally:?}");
}

#[test]
fn a_frame_with_another_flag_bit_or_a_reserved_byte_set_is_refused() {
    // docs/protocol.md: the flag byte's bit 0, then three zero bytes; a frame with more set
    // is not a version-1 frame (it once read as an e-stop and did not re-encode to itself)
    let table = crc_table();
    for (at, byte) in [(20, 0x02u8), (20, 0x81), (21, 0x01), (22, 0x10), (23, 0xFF)] {
        let mut buf = [0u8; SAMPLE_LEN];
        encode_sample(&DeviceSample::default(), 1, &mut buf);
        buf[at] = byte;
        reseal(&table, &mut buf);
        assert_eq!(
            decode_sample(&buf),
            Err(FrameError::Reserved),
            "byte {at} = {byte:#x}"
        );
        let mut cbuf = [0u8; COMMAND_LEN];
        encode_command(&DeviceCommand::default(), 1, &mut cbuf);
        cbuf[at] = byte;
        reseal(&table, &mut cbuf);
        assert_eq!(
            decode_command(&cbuf),
            Err(FrameError::Reserved),
            "byte {at} = {byte:#x}"
        );
    }
    // bit 0 alone: the e-stop pressed, the hold asked; and the frame round trips
    let mut buf = [0u8; SAMPLE_LEN];
    encode_sample(&DeviceSample::default(), 1, &mut buf);
    buf[20] = 0x01;
    reseal(&table, &mut buf);
    let (seq, sample) = decode_sample(&buf).unwrap();
    assert!(sample.estop);
    let mut again = [0u8; SAMPLE_LEN];
    encode_sample(&sample, seq, &mut again);
    assert_eq!(again, buf);
}

/// The sample that `robot` sends after each batch of garbage: finite, its time a marker.
fn probe(t: f64) -> DeviceSample {
    DeviceSample {
        time_s: t,
        ..DeviceSample::default()
    }
}

/// Whether the device takes a sample numbered `seq` after one numbered `last`.
fn newer(last: Option<u32>, seq: u32) -> bool {
    last.is_none_or(|last| seq.wrapping_sub(last) as i32 > 0)
}

#[test]
fn fuzzed_frames_through_a_udp_device() {
    let frames = common::size("REHABARM_FUZZ_SOCKET_FRAMES", 2_000);
    let table = crc_table();
    let mut rng = Rng(0xD3_71CE);
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut device =
        UdpDevice::connect("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap()).unwrap();
    let to = device.local_addr().unwrap();
    let (mut sent, mut batches, mut last) = (0u64, 0u64, None::<u32>);
    let began = Instant::now();
    while sent < frames {
        // a batch of garbage, small enough for the socket's buffer
        for _ in 0..32 {
            let (frame, _) = fuzzed(&mut rng, &table);
            if let Ok((seq, _)) = decode_sample(&frame) {
                if newer(last, seq) {
                    last = Some(seq);
                }
            }
            robot.send_to(&frame, to).unwrap();
            sent += 1;
        }
        // then a valid sample, newer than any the garbage held: the device must take it
        let seq = last.map_or(0, |l| l.wrapping_add(1));
        last = Some(seq);
        let marker = batches as f64 + 0.5;
        let mut buf = [0u8; SAMPLE_LEN];
        encode_sample(&probe(marker), seq, &mut buf);
        robot.send_to(&buf, to).unwrap();
        sent += 1;
        batches += 1;
        let deadline = Instant::now() + Duration::from_secs(5);
        let got = loop {
            let read = catch_unwind(AssertUnwindSafe(|| device.read(0.0)));
            let read = read
                .expect("the device never panics")
                .expect("read never fails");
            if let Some(s) = read {
                if s.time_s.to_bits() == marker.to_bits() {
                    break s;
                }
            }
            assert!(
                Instant::now() < deadline,
                "batch {batches}: the probe never came"
            );
            std::thread::sleep(Duration::from_micros(50));
        };
        assert_eq!(got, probe(marker), "the device kept the valid sample whole");
    }
    let took = began.elapsed().as_secs_f64();
    let stats = device.stats();
    let counted = stats.received
        + stats.out_of_order
        + stats.bad_length
        + stats.bad_header
        + stats.bad_checksum;
    println!(
        "socket: {sent} frames to a UdpDevice in {took:.2} s ({:.0} frames/s), {batches} \
         valid probes all taken; {stats:?}",
        sent as f64 / took
    );
    assert_eq!(
        counted, sent,
        "every frame that arrived was taken or counted: {stats:?}"
    );
    assert!(stats.received >= batches);
}

#[test]
fn a_foreign_sender_is_ignored_by_the_device() {
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut device =
        UdpDevice::connect("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap()).unwrap();
    let to = device.local_addr().unwrap();
    let mut buf = [0u8; SAMPLE_LEN];
    for seq in 0..100u32 {
        encode_sample(&probe(f64::from(seq) + 100.0), seq, &mut buf);
        stranger.send_to(&buf, to).unwrap();
    }
    encode_sample(&probe(0.25), 0, &mut buf);
    robot.send_to(&buf, to).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(device.read(0.0).unwrap(), Some(probe(0.25)));
    assert_eq!(
        device.stats().received,
        1,
        "the stranger's samples are not taken"
    );
    let _ = common::TestRobot::new(); // the shared module, used by the other test files
}
