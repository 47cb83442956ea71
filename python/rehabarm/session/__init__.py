"""Sessions: protocols (TOML), their rounds as planned, the runner that plays them on a robot
with learning between rounds, what follows a fault, and the records a session leaves."""

from rehabarm.session.protocol import Phase, Protocol, ProtocolSource, load_protocol, read_protocol
from rehabarm.session.runner import SessionResult, SessionRunner

__all__ = [
    "Phase",
    "Protocol",
    "ProtocolSource",
    "SessionResult",
    "SessionRunner",
    "load_protocol",
    "read_protocol",
]
