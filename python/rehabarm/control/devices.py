"""The devices a loop runs on, as objects: the simulated robot with its virtual subject
(:class:`SimDevice`, in-process) or a robot's controller over UDP (:class:`UdpDevice`, or
``rehabarm emulate``, speaking docs/protocol.md). A device given as text (``--device``) is
parsed once, at the edge (:func:`parse_device`).

Examples
--------
>>> SimDevice(VirtualSubject(fm_ue={"left": 66.0, "right": 30.0}, seed=3)).subject.fm_ue
{'left': 66.0, 'right': 30.0}
>>> UdpDevice("udp://localhost:9870").peer
'127.0.0.1:9870'
"""

from __future__ import annotations

import ipaddress
import math
import socket
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

from rehabarm import _core
from rehabarm.errors import InputError
from rehabarm.model.subject import SIDES, fm_ue_per_side

__all__ = ["SIM_LAG_S", "Device", "SimDevice", "UdpDevice", "VirtualSubject", "parse_device"]

#: A Fugl-Meyer upper-extremity score of a healthy arm, the scale's top.
HEALTHY_FM_UE = 66.0


def _healthy() -> dict[str, float]:
    return {s: HEALTHY_FM_UE for s in SIDES}


@dataclass(frozen=True)
class VirtualSubject:
    """The virtual subject at the simulated robot's handles (``crates/rehabarm-sim``).

    Parameters
    ----------
    fm_ue : per side
        Fugl-Meyer upper-extremity score of each arm, 0-66 (66: healthy); it scales the arm's
        effort and its tremor (docs/guide/simulation.md).
    effort_n : float, optional
        The comfortable effort F_c of a healthy arm [N] before the score scales it; None: the
        one calibrated to the paper's subjects.
    seed : int
        Seed of its variability (each side draws from its own stream).
    """

    fm_ue: Mapping[str, float] = field(default_factory=_healthy)
    effort_n: float | None = None
    seed: int = 0

    @classmethod
    def impaired(
        cls,
        affected_side: str,
        fm_ue: float | Mapping[str, float],
        *,
        effort_n: float | None = None,
        seed: int = 0,
    ) -> VirtualSubject:
        """A virtual subject whose `affected_side` scores `fm_ue` (a number: the other side
        healthy; a mapping: each side's), refused when the scores make another side the
        weaker (:func:`rehabarm.model.subject.fm_ue_per_side`)."""
        return cls(fm_ue_per_side(affected_side, fm_ue), effort_n, seed)

    def __post_init__(self) -> None:
        scores = dict(self.fm_ue)
        if set(scores) != set(SIDES):
            raise InputError(f"fm_ue {scores!r}: expected a score for each side, left and right")
        for side, score in scores.items():
            if not 0.0 <= float(score) <= HEALTHY_FM_UE:  # also refuses NaN
                raise InputError(f"fm_ue of the {side} side = {score!r}: expected 0..66")
        object.__setattr__(self, "fm_ue", {s: float(scores[s]) for s in SIDES})
        if self.effort_n is not None and not (math.isfinite(self.effort_n) and self.effort_n > 0.0):
            raise InputError(f"effort_n = {self.effort_n!r}: expected a finite force > 0 [N]")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise InputError(f"seed = {self.seed!r}: expected an integer 0..2**63-1")


#: The simulated robot's servo lag [s], the core's default (``SimDevice::DEFAULT_LAG_S``).
SIM_LAG_S: float = _core.core_defaults()["sim_lag_s"]


@dataclass(frozen=True)
class SimDevice:
    """The virtual subject on the simulated robot, in-process: the robot tracks the commanded
    velocity through its servo's first-order lag `lag_s` [s]; its subject takes each round's
    tasks in advance."""

    subject: VirtualSubject = field(default_factory=VirtualSubject)
    lag_s: float = SIM_LAG_S

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lag_s) and self.lag_s >= 0.0):
            raise InputError(f"lag_s = {self.lag_s!r}: expected a finite time >= 0 [s]")

    @property
    def address(self) -> str:
        """How a user names it (``--device``)."""
        return "sim"


@dataclass(frozen=True)
class UdpDevice:
    """A robot's controller (or ``rehabarm emulate``) reached over UDP (docs/protocol.md).

    Parameters
    ----------
    address : str
        ``udp://HOST:PORT``: HOST an IPv4 address or a name that resolves to one, PORT 1..65535;
        checked and resolved when the object is made (``peer``).
    local : str
        The local address to bind, ``IP:PORT`` (port 0: any free one).
    """

    address: str
    local: str = "127.0.0.1:0"
    peer: str = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "peer", _resolve(self.address))


#: A device a loop runs on.
Device = SimDevice | UdpDevice


def parse_device(text: str, subject: VirtualSubject | None = None) -> Device:
    """The device a user names: ``"sim"`` (the simulated robot with `subject`, a healthy one by
    default) or ``"udp://HOST:PORT"``.

    Raises
    ------
    InputError
        For anything else, naming what is wrong: another scheme, a port missing or outside
        1..65535, an IPv6 address (the UDP bridge speaks IPv4), a host that does not resolve.
    """
    if text == "sim":
        return SimDevice(subject if subject is not None else VirtualSubject())
    return UdpDevice(text)


def device_json(device: Device) -> dict[str, Any]:
    """A device as a session's stored configuration names it."""
    if isinstance(device, SimDevice):
        s = device.subject
        return {"address": "sim", "fm_ue": dict(s.fm_ue), "effort_n": s.effort_n, "seed": s.seed}
    return {"address": device.address, "peer": device.peer}


def _resolve(device: str) -> str:
    """``udp://HOST:PORT`` -> ``IP:PORT`` (module docstring; InputError for anything else)."""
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
    return f"{found[0][4][0]}:{port}"
