//! The UDP frames and device: round trips, refusals, order and loss, and a decoder that never
//! panics on any bytes (proptest).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

use std::net::UdpSocket;

use proptest::prelude::*;
use rehabarm_core::udp::{
    decode_command, decode_sample, encode_command, encode_sample, FrameError, COMMAND_LEN,
    SAMPLE_LEN,
};
use rehabarm_core::{Device, DeviceCommand, DeviceSample, HandleCommand, HandleSample, UdpDevice};

fn sample(t: f64) -> DeviceSample {
    DeviceSample {
        time_s: t,
        handles: [
            HandleSample {
                position_m: [-0.4, 0.2, 0.01],
                velocity_m_s: [0.1, -0.2, 0.0],
                force_n: [1.5, 2.5, -0.5],
            },
            HandleSample {
                position_m: [0.4, 0.2, 0.0],
                velocity_m_s: [0.0, 0.3, 0.0],
                force_n: [-1.0, 0.0, 0.0],
            },
        ],
        estop: t > 1.0,
    }
}

#[test]
fn round_trips() {
    let mut buf = [0u8; SAMPLE_LEN];
    for (seq, t) in [(0u32, 0.5), (7, 1.5), (u32::MAX, 1e6)] {
        assert_eq!(encode_sample(&sample(t), seq, &mut buf), SAMPLE_LEN);
        assert_eq!(decode_sample(&buf), Ok((seq, sample(t))));
    }
    let command = DeviceCommand {
        time_s: 2.25,
        handles: [
            HandleCommand {
                velocity_m_s: [0.1, 0.2, 0.0],
            },
            HandleCommand {
                velocity_m_s: [-0.1, 0.0, 0.0],
            },
        ],
        hold: false,
    };
    let mut cbuf = [0u8; COMMAND_LEN];
    encode_command(&command, 42, &mut cbuf);
    assert_eq!(decode_command(&cbuf), Ok((42, command)));
    encode_command(&DeviceCommand::hold(3.0), 43, &mut cbuf);
    assert!(decode_command(&cbuf).unwrap().1.hold);
}

#[test]
fn refusals() {
    let mut buf = [0u8; SAMPLE_LEN];
    encode_sample(&sample(0.5), 1, &mut buf);
    assert_eq!(
        decode_sample(&buf[..SAMPLE_LEN - 1]),
        Err(FrameError::Length)
    );
    let mut bad = buf;
    bad[40] ^= 0x01;
    assert_eq!(decode_sample(&bad), Err(FrameError::Checksum));
    let mut other = buf;
    other[0] = b'X';
    assert_eq!(decode_sample(&other), Err(FrameError::Magic));
    // a frame of version 2, correctly sealed: refused for its version
    let mut v2 = buf;
    v2[4] = 2;
    let crc = crc32(&v2[..SAMPLE_LEN - 4]);
    v2[SAMPLE_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(decode_sample(&v2), Err(FrameError::Version));
    let mut cbuf = [0u8; COMMAND_LEN];
    encode_command(&DeviceCommand::hold(0.0), 0, &mut cbuf);
    assert_eq!(decode_sample(&cbuf), Err(FrameError::Length));
}

fn crc32(bytes: &[u8]) -> u32 {
    // the IEEE CRC-32, bit by bit: an independent oracle of the checksum
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn the_checksum_is_ieee_crc32() {
    let mut buf = [0u8; SAMPLE_LEN];
    encode_sample(&sample(0.25), 9, &mut buf);
    let stored = u32::from_le_bytes(buf[SAMPLE_LEN - 4..].try_into().unwrap());
    assert_eq!(stored, crc32(&buf[..SAMPLE_LEN - 4]));
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926); // the standard check value
}

#[test]
fn the_device_keeps_the_newest_and_counts_loss_and_disorder() {
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut device =
        UdpDevice::connect("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap()).unwrap();
    let to = device.local_addr().unwrap();
    let mut buf = [0u8; SAMPLE_LEN];
    for (seq, t) in [(0u32, 0.000), (1, 0.001), (3, 0.003), (2, 0.002)] {
        encode_sample(&sample(t), seq, &mut buf);
        robot.send_to(&buf, to).unwrap();
    }
    robot.send_to(b"garbage", to).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let got = device.read(0.0).unwrap().expect("a sample");
    assert_eq!(got.time_s, 0.003, "the newest by sequence number");
    let stats = device.stats();
    assert_eq!(
        (
            stats.received,
            stats.out_of_order,
            stats.lost,
            stats.bad_length
        ),
        (3, 1, 1, 1)
    );
    assert!(device.read(0.0).unwrap().is_none(), "nothing new");
    // commands reach the robot as valid frames
    device.write(&DeviceCommand::hold(0.5)).unwrap();
    let mut inbox = [0u8; 256];
    robot
        .set_read_timeout(Some(std::time::Duration::from_secs(1)))
        .unwrap();
    let (n, _) = robot.recv_from(&mut inbox).unwrap();
    assert_eq!(
        decode_command(&inbox[..n]).unwrap(),
        (0, DeviceCommand::hold(0.5))
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

    #[test]
    fn decoders_never_panic_on_any_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = decode_sample(&bytes);
        let _ = decode_command(&bytes);
    }

    #[test]
    fn a_flipped_bit_is_always_caught(index in 0usize..SAMPLE_LEN, bit in 0u8..8) {
        let mut buf = [0u8; SAMPLE_LEN];
        encode_sample(&sample(0.75), 5, &mut buf);
        buf[index] ^= 1 << bit;
        prop_assert!(decode_sample(&buf).is_err());
    }
}
