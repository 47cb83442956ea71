//! AFL++ target: any bytes through both frame decoders. The input's first byte chooses whether
//! the rest goes as it is or, when it has a frame's length, with its checksum recomputed (so
//! that the checksum does not hide the fields behind it from the fuzzer). A panic is a crash;
//! so is a decoded frame that does not re-encode to the same bytes. `frames --write-seeds DIR`
//! writes a valid sample and a valid command frame as the fuzzer's first inputs.

use rehabarm_core::udp::{
    decode_command, decode_sample, encode_command, encode_sample, COMMAND_LEN, SAMPLE_LEN,
};
use rehabarm_core::{DeviceCommand, DeviceSample};

fn check(frame: &[u8]) {
    if let Ok((seq, sample)) = decode_sample(frame) {
        let mut again = [0u8; SAMPLE_LEN];
        encode_sample(&sample, seq, &mut again);
        assert!(again[..] == *frame, "a sample frame does not round trip");
    }
    if let Ok((seq, command)) = decode_command(frame) {
        let mut again = [0u8; COMMAND_LEN];
        encode_command(&command, seq, &mut again);
        assert!(again[..] == *frame, "a command frame does not round trip");
    }
}

/// The frame an input stands for: the bytes after the first, resealed when the first is odd.
fn frame_of(data: &[u8]) -> Vec<u8> {
    let Some((&mode, rest)) = data.split_first() else {
        return Vec::new();
    };
    let mut frame = rest.to_vec();
    let n = frame.len();
    if mode & 1 == 1 && (n == SAMPLE_LEN || n == COMMAND_LEN) {
        let crc = crc32fast::hash(&frame[..n - 4]);
        frame[n - 4..].copy_from_slice(&crc.to_le_bytes());
    }
    frame
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() == 3 && args[1] == "--write-seeds" {
        let dir = std::path::Path::new(&args[2]);
        std::fs::create_dir_all(dir).expect("the seeds' directory");
        let mut sample = [0u8; SAMPLE_LEN];
        encode_sample(&DeviceSample::default(), 1, &mut sample);
        let mut command = [0u8; COMMAND_LEN];
        encode_command(&DeviceCommand::hold(0.5), 2, &mut command);
        for (name, frame) in [("sample", &sample[..]), ("command", &command[..])] {
            for mode in [0u8, 1] {
                let seed = [&[mode][..], frame].concat();
                std::fs::write(dir.join(format!("{name}-{mode}")), seed).expect("a seed");
            }
        }
        return;
    }
    afl::fuzz!(|data: &[u8]| check(&frame_of(data)));
}
