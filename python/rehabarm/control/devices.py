"""The devices a loop can run on, by the address a user gives: ``sim`` (the virtual subject on
the simulated robot, in-process) or ``udp://HOST:PORT`` (a robot's controller, or
``rehabarm emulate``, speaking docs/protocol.md), checked once at the edge."""

from __future__ import annotations

import ipaddress
import socket
from urllib.parse import urlsplit

from rehabarm.errors import InputError

__all__ = ["parse_device"]


def parse_device(device: str) -> tuple[str, str]:
    """``"sim"`` -> ("sim", ""); ``"udp://HOST:PORT"`` -> ("udp", "IP:PORT"), HOST resolved to
    its IPv4 address (``localhost`` is 127.0.0.1).

    Raises
    ------
    InputError
        For anything else, naming what is wrong: another scheme, a port missing or outside
        1..65535, an IPv6 address (the UDP bridge speaks IPv4), a host that does not resolve.
    """
    if device == "sim":
        return "sim", ""
    expected = "expected 'sim' or 'udp://HOST:PORT' (an IPv4 address or host name, port 1..65535)"
    parts = urlsplit(device)
    if parts.scheme != "udp" or not parts.netloc or parts.path or parts.query or parts.fragment:
        raise InputError(f"device {device!r}: {expected}")
    try:
        port = parts.port
    except ValueError:  # not a number, or beyond 65535
        port = -1
    if port is None or not 1 <= port <= 65535:
        raise InputError(f"device {device!r}: the port must be 1..65535; {expected}")
    host = parts.hostname or ""
    try:
        version = ipaddress.ip_address(host).version
    except ValueError:  # a name, not an address
        version = 4
    if version == 6:
        raise InputError(
            f"device {device!r}: IPv6 addresses are not supported by the UDP bridge; give "
            "the robot's IPv4 address or a host name that resolves to one"
        )
    try:
        found = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise InputError(
            f"device {device!r}: the host {host!r} does not resolve to an IPv4 address ({exc})"
        ) from None
    return "udp", f"{found[0][4][0]}:{port}"
