"""The checks and schemas of request fields that pydantic's types do not carry: a device, a
whole number written as a float, the joint ranges of a subject (:mod:`rehabarm.apps.server.messages`
uses them)."""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import WithJsonSchema

from rehabarm.control.devices import parse_device
from rehabarm.errors import InputError
from rehabarm.model.subject import JointRanges

__all__ = ["DEVICE_PATTERN", "Rom", "check_device", "whole_number"]

#: A device as the dashboard takes it: sim, or udp:// with a host name or an IPv4 address and a
#: port of 1-65535 (what rehabarm.control.devices.parse_device reads).
DEVICE_PATTERN = (
    r"^(sim|udp://[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?:"
    r"([1-9][0-9]{0,3}|[1-5][0-9]{4}|6[0-4][0-9]{3}|65[0-4][0-9]{2}|655[0-2][0-9]|6553[0-5]))$"
)


def check_device(device: str | None) -> str | None:
    """A device of DEVICE_PATTERN that parse_device reads (a ValueError, so a 422, for any
    other: the schema's pattern and this check accept the same)."""
    if device is None:
        return None
    if not re.fullmatch(DEVICE_PATTERN, device):
        raise ValueError("expected sim or udp://HOST:PORT with a port of 1-65535")
    try:
        parse_device(device)  # a host that does not resolve, an IPv6 address
    except InputError as exc:
        raise ValueError(str(exc)) from None
    return device


def whole_number(value: Any) -> Any:
    """A float with no fraction as an int: JSON's (and its schema's) 7.0 is the integer 7."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _rom_schema() -> dict[str, Any]:
    """The JSON schema of SubjectIn.rom: per side, some of JointRanges' joints, each a
    [min, max] within that joint's bounds (its validation is Subject's, when the subject is
    checked)."""
    joints = {
        name: {k: v for k, v in field.items() if k not in ("default", "title")}
        for name, field in JointRanges.model_json_schema()["properties"].items()
    }
    side = {"type": "object", "properties": joints, "additionalProperties": False}
    sides = {"type": "object", "properties": {"left": side, "right": side}}
    return {"anyOf": [{**sides, "additionalProperties": False}, {"type": "null"}]}


Rom = Annotated[
    dict[Literal["left", "right"], dict[str, list[float]]] | None, WithJsonSchema(_rom_schema())
]
