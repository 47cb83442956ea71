"""The UDP protocol from its specification (docs/protocol.md), against ``rehabarm emulate``.

The frames here are built and read with struct and zlib from the documented layout, not with
rehabarm's own codec: an independent check of both.
"""

from __future__ import annotations

import json
import socket
import struct
import time
import zlib

import pytest

from emulator import start_emulator

HEADER = struct.Struct("<4sHHIdB3x")


def command(seq: int, t: float, hold: bool, left=(0.0, 0.0, 0.0), right=(0.0, 0.0, 0.0)) -> bytes:
    body = HEADER.pack(b"RHBM", 1, 2, seq, t, int(hold)) + struct.pack("<6d", *left, *right)
    return body + struct.pack("<I", zlib.crc32(body))


def read_sample(frame: bytes) -> dict:
    assert len(frame) == 172
    assert struct.unpack("<I", frame[-4:])[0] == zlib.crc32(frame[:-4])
    magic, version, kind, seq, t, flags = HEADER.unpack(frame[:24])
    values = struct.unpack("<18d", frame[24:168])
    return {
        "magic": magic,
        "version": version,
        "kind": kind,
        "seq": seq,
        "t": t,
        "estop": bool(flags & 1),
        "left": values[:9],
        "right": values[9:],
    }


def test_emulator_speaks_the_documented_protocol() -> None:
    proc, port, banner = start_emulator(4)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(0.2)
        samples: list[dict] = []
        deadline = time.monotonic() + 2.0
        seq = 0
        while time.monotonic() < deadline and len(samples) < 50:
            # move the left handle at 50 mm/s in +x, hold nothing
            sock.sendto(command(seq, 0.0, hold=False, left=(0.05, 0.0, 0.0)), ("127.0.0.1", port))
            seq += 1
            try:
                data, _ = sock.recvfrom(512)
            except TimeoutError:
                continue
            samples.append(read_sample(data))
        sock.sendto(b"not a frame", ("127.0.0.1", port))
        assert len(samples) >= 50
        first, last = samples[0], samples[-1]
        assert (first["magic"], first["version"], first["kind"]) == (b"RHBM", 1, 1)
        assert [s["seq"] for s in samples] == sorted(s["seq"] for s in samples)
        assert last["t"] > first["t"]
        assert first["left"][0] == pytest.approx(-0.4, abs=0.05)  # starts at the paper's target
        assert last["left"][0] > first["left"][0]  # moved in +x as commanded
        assert last["right"][0] == pytest.approx(first["right"][0], abs=1e-3)  # the right rests
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert banner.startswith("rehabarm emulator on udp://127.0.0.1")
    stats = json.loads(out)
    assert stats["commands"] >= 50
    assert stats["refused"] >= 1
