"""Schemathesis hooks of the dashboard's run (tests/integration/test_server_schema.py): what a
generated request is kept from doing, each for a reason the schema cannot carry.

* A session never starts on a ``udp://`` device: a schema-valid one names any host, and the
  session would send its frames there. Such a device becomes ``sim``, which leaves a request
  as valid, or as invalid, as it was.
* A joint range is a [min, max] with min <= max, which JSON Schema cannot say (both items
  have the same bounds there): a generated pair is put in order, which leaves it as valid, or
  as invalid, as it was.
"""

from __future__ import annotations

import re
from typing import Any

import schemathesis

from rehabarm.apps.server.fields import DEVICE_PATTERN


@schemathesis.hook
def map_case(context: Any, case: Any) -> Any:
    operation = context.operation
    body = case.body
    if operation is None or not isinstance(body, dict):
        return case
    label = f"{operation.method.upper()} {operation.path}"
    if label == "POST /api/sessions":
        device = body.get("device")
        if isinstance(device, str) and device != "sim" and re.fullmatch(DEVICE_PATTERN, device):
            body["device"] = "sim"
    elif label in ("POST /api/subjects", "PUT /api/subjects/{subject_id}"):
        rom = body.get("rom")
        for joints in rom.values() if isinstance(rom, dict) else ():
            for name, pair in joints.items() if isinstance(joints, dict) else ():
                if isinstance(pair, list) and len(pair) == 2 and all(_number(x) for x in pair):
                    joints[name] = sorted(pair)
    return case


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)
