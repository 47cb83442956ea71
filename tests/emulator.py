"""The robot emulator (``rehabarm emulate``) for tests: started on a free UDP port, ready."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

EXE = str(Path(sys.executable).with_name("rehabarm"))


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing uses right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def port_taken(port: int) -> bool:
    """Whether a socket is bound to UDP `port`, read from the kernel's table (Linux).

    Not by binding the port: a probe that binds it could take it at the moment the emulator
    binds, which then fails with "Address already in use" (seen once in a full run)."""
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except FileNotFoundError:
            continue
        # "sl local_address ...": local_address is ADDR:PORT, the port in hex
        if any(int(line.split()[1].rsplit(":", 1)[1], 16) == port for line in lines):
            return True
    return False


def start_emulator(duration_s: float, *options: str) -> tuple[subprocess.Popen[str], int, str]:
    """Start ``rehabarm emulate`` for `duration_s` on a free port (with more `options`, such
    as ``--clock-fault freeze``) and return once it listens: (the process, the port, its banner
    line). The caller ends the process."""
    port = free_udp_port()
    proc = subprocess.Popen(
        [EXE, "emulate", "--port", str(port), "--duration-s", str(duration_s), *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        banner = proc.stderr.readline()  # printed once the socket is bound
        deadline = time.monotonic() + 10.0  # a loaded machine can take a while
        while not port_taken(port):
            assert proc.poll() is None, "the emulator ended before it listened"
            assert time.monotonic() < deadline, "the emulator never listened"
            time.sleep(0.005)
    except BaseException as exc:
        proc.kill()
        _, err = proc.communicate(timeout=10)
        exc.add_note(f"the emulator's stderr: {err.strip()}")
        raise
    return proc, port, banner


def stop_emulator(proc: subprocess.Popen[str]) -> str:
    """End an emulator started by :func:`start_emulator` (by its pid) and close its pipes; its
    stdout (the counters it printed, if it ended by itself)."""
    proc.kill()
    out, _ = proc.communicate(timeout=10)
    return out
