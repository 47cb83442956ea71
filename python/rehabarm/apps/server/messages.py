"""The dashboard's wire schema: every REST payload and WebSocket message, defined once.

The server builds its answers and messages from these models; :func:`javascript` renders the
browser's side of the same schema, ``static/messages.js`` (field names of each message and a
``checkMessage(msg)`` that throws on an unknown type or a missing field), and a test checks that
the committed file is current (STYLE.md rule 12, after viser). Regenerate it with::

    python -m rehabarm.apps.server.messages > python/rehabarm/apps/server/static/messages.js

Units are in the names (millimetres and degrees at this edge, as on the command line); a value
that is not a number (NaN, a round without a measurement) is ``null``.
"""

from __future__ import annotations

import json
import sys
import types
import typing
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field

from rehabarm.apps.server.fields import DEVICE_PATTERN, Rom, check_device, whole_number
from rehabarm.config import within
from rehabarm.store.schema import MAX_ID

__all__ = [
    "MESSAGES",
    "PAYLOADS",
    "CommandResult",
    "CurrentSession",
    "Error",
    "EventMsg",
    "EventOut",
    "Frame",
    "Health",
    "Hello",
    "PhaseInfo",
    "Profile",
    "ProtocolInfo",
    "RoundMsg",
    "RoundRow",
    "RoundSide",
    "SessionDetail",
    "SessionMsg",
    "SessionStart",
    "SessionStarted",
    "SessionSummary",
    "Side",
    "SideWorkspace",
    "Subject",
    "SubjectIn",
    "WorkspaceMsg",
    "WorkspaceOut",
    "javascript",
]

SideName = Literal["left", "right"]
State = Literal["idle", "ready", "running", "paused", "fault"]
#: The supervisor's states by the code of the ``state`` column of the samples (records.py).
STATE_NAMES: tuple[State, ...] = ("idle", "ready", "running", "paused", "fault")
Point = list[float]  #: [x, y] in the device frame [mm]


class _In(BaseModel):
    """A request body: strict, unknown keys refused."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class _Out(BaseModel):
    """An answer or a message."""

    model_config = ConfigDict(extra="forbid")


# -- REST payloads -------------------------------------------------------------------------


class Error(_Out):
    """Every error answer: one line naming the field (if any), what came and what was
    expected."""

    detail: str


class Health(_Out):
    version: str
    device: str  #: the server's default device
    db: str  #: the database URL (password masked)
    session_running: bool


class SubjectIn(_In):
    """A subject as the therapist enters it (pseudonym only: never a name)."""

    # fm_ue below 66 needs an affected side (Context.subject_config checks it)
    model_config = ConfigDict(
        json_schema_extra={
            "if": {"properties": {"affected_side": {"const": "none"}}},
            "then": {"properties": {"fm_ue": {"const": 66}}},
        }
    )

    pseudonym: str = Field(
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$",
        description="a code such as S07: 1-64 letters, digits, '_' or '-', starting with a "
        "letter or digit (never a name)",
    )
    height_mm: Annotated[float, within(1000, 2300, "mm")]
    affected_side: Literal["none", "left", "right"] = "none"
    fm_ue: Annotated[float, within(0, 66, "Fugl-Meyer UE points")] = 66.0
    #: per side ("left"/"right") joint ranges [deg] as rehabarm.model.subject.JointRanges takes
    #: them, e.g. {"left": {"elbow_flexion_deg": [0, 120]}}; a side or joint left out keeps the norm
    rom: Rom = None


class Subject(_Out):
    id: int
    pseudonym: str
    height_mm: float
    affected_side: Literal["none", "left", "right"]
    fm_ue: float
    rom: dict[SideName, dict[str, list[float]]] | None = None


class SideWorkspace(_Out):
    boundary_mm: list[Point]
    area_mm2: float
    centroid_mm: Point


class WorkspaceOut(_Out):
    left: SideWorkspace
    right: SideWorkspace
    targets_mm: dict[SideName, list[Point]]  #: the paper's reach targets, from and to


class PhaseInfo(_Out):
    name: str
    task: str
    rounds: int
    learner: str


class ProtocolInfo(_Out):
    name: str
    description: str
    phases: list[PhaseInfo]


class SessionStart(_In):
    # lt, not le: FastAPI's schema writes bounds as floats, in which 2^63 - 1 is 2^63
    subject_id: Annotated[int, BeforeValidator(whole_number)] = Field(
        ge=1, lt=MAX_ID + 1, description="a subject's id"
    )
    protocol: str = Field(
        pattern=r"^[a-z0-9_-]{1,64}$", description="a name from GET /api/protocols"
    )
    device: Annotated[str | None, AfterValidator(check_device)] = Field(
        None,
        json_schema_extra={"pattern": DEVICE_PATTERN},
        description="sim or udp://HOST:PORT (default: the server's --device)",
    )


class SessionStarted(_Out):
    session_id: int


class SessionSummary(_Out):
    id: int
    subject: str
    protocol: str
    status: Literal["running", "finished", "aborted"]
    reason: str
    rounds: int  #: rounds stored
    started_at: str  #: ISO 8601, UTC
    finished_at: str | None


class CurrentSession(_Out):
    running: bool
    session_id: int | None
    round: int | None  #: the planned round (0-based)
    of: int | None  #: rounds planned
    phase: str | None
    state: State | None  #: the safety supervisor's state
    status: Literal["running", "finished", "aborted"] | None  #: of the latest session


class DisplayStatus(_Out):
    """The subject's display: whether it is connected and how late it draws."""

    connected: bool
    session_id: int | None
    status: str  #: waiting, running, finished or aborted (the latest session)
    frames_drawn: int  #: the session's acknowledged frames whose latency is kept (<= 20000)
    latency_median_ms: float | None  #: from the tick a frame shows to its drawing
    latency_p99_ms: float | None
    rate_hz: float  #: frames pushed a second


class CommandResult(_Out):
    ok: bool
    state: str  #: the supervisor's state after the command (or "stopping")


class Indicators(_Out):
    peak_speed_m_s: float | None
    smoothness: float | None
    duration_s: float | None


class RoundSide(_Out):
    k: float | None  #: [(m/s)/N]
    eta_per_m2: float | None
    desired: Indicators | None
    measured: Indicators | None
    mean_force_human_n: float | None
    deviation_m: float | None  #: a trace round's mean deviation (Eq 11)


class RoundRow(_Out):
    index: int  #: the stored round (a faulted attempt and its rerun are two rounds)
    phase: str
    task: str
    level: int | None
    status: Literal["done", "faulted"]
    started_s: float
    duration_s: float
    sides: dict[SideName, RoundSide]


class EventOut(_Out):
    time_s: float | None
    round: int | None
    kind: str
    cause: str
    values: dict[str, Any]


class SessionDetail(_Out):
    """A session with its rounds and events (``rounds`` is the list here, not the count)."""

    id: int
    subject: str
    protocol: str
    status: Literal["running", "finished", "aborted"]
    reason: str
    started_at: str
    finished_at: str | None
    rounds: list[RoundRow]
    events: list[EventOut]


# -- WebSocket messages (server -> client) ------------------------------------------------


class Hello(_Out):
    type: Literal["hello"] = "hello"
    version: str
    device: str


class Side(_Out):
    x_mm: float
    y_mm: float
    speed_mm_s: float
    f_human_n: Point
    f_rep_n: Point
    k: float
    eta_per_m2: float
    inside: bool
    target_mm: Point | None


class Frame(_Out):
    type: Literal["frame"] = "frame"
    seq: int
    session_id: int | None
    round: int | None  #: the planned round (0-based)
    of: int | None
    phase: str | None
    state: State
    t_s: float  #: the loop's time of the tick shown [s]
    tick_unix_s: float  #: wall time of that tick, estimated at the server [s since 1970]
    sent_unix_s: float  #: wall time the frame was sent [s since 1970]
    sides: dict[SideName, Side]


class Profile(_Out):
    type: Literal["profile"] = "profile"
    round: int
    side: SideName
    t_s: list[float]  #: since the round's start [s]
    speed_mm_s: list[float]
    desired_mm_s: list[float] | None  #: the minimum-jerk reach (Eq 16-17); None for a trace


class RoundMsg(RoundRow):
    type: Literal["round"] = "round"


class EventMsg(EventOut):
    type: Literal["event"] = "event"


class SessionMsg(_Out):
    type: Literal["session"] = "session"
    session_id: int | None
    status: Literal["running", "finished", "aborted"]
    reason: str


class BoundaryOnly(_Out):
    boundary_mm: list[Point]


class WorkspaceMsg(_Out):
    type: Literal["workspace"] = "workspace"
    subject_id: int
    left: BoundaryOnly
    right: BoundaryOnly


#: Every WebSocket message by its ``type``.
MESSAGES: dict[str, type[BaseModel]] = {
    "hello": Hello,
    "frame": Frame,
    "profile": Profile,
    "round": RoundMsg,
    "event": EventMsg,
    "session": SessionMsg,
    "workspace": WorkspaceMsg,
}
#: Every REST payload by its name.
PAYLOADS: dict[str, type[BaseModel]] = {
    m.__name__: m
    for m in (
        Error,
        Health,
        SubjectIn,
        Subject,
        WorkspaceOut,
        ProtocolInfo,
        SessionStart,
        SessionStarted,
        SessionSummary,
        SessionDetail,
        CurrentSession,
        CommandResult,
        RoundRow,
        EventOut,
    )
}


# -- the browser's side ---------------------------------------------------------------------


def _model_of(annotation: Any) -> tuple[str, type[BaseModel], list[str] | None] | None:
    """("model", M, None) for a model field, ("each", M, keys) for a dict of models."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "model", annotation, None
    if typing.get_origin(annotation) is dict:
        key, value = typing.get_args(annotation)
        if isinstance(value, type) and issubclass(value, BaseModel):
            keys = list(typing.get_args(key)) if typing.get_origin(key) is Literal else None
            return "each", value, keys
        return None
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and len(args) == 1:
        return _model_of(args[0])
    return None


def describe(model: type[BaseModel]) -> dict[str, Any]:
    """A model's field names (by their JSON names) and those of its nested models."""
    fields, nested, optional = [], {}, []
    for name, info in model.model_fields.items():
        key = info.alias or name
        fields.append(key)
        if not info.is_required() and issubclass(model, _In):  # answers carry every field
            optional.append(key)
        inner = _model_of(info.annotation)
        if inner is not None:
            kind, sub, keys = inner
            entry: dict[str, Any] = {"kind": kind, **describe(sub)}
            if keys is not None:
                entry["keys"] = keys
            nested[key] = entry
    out: dict[str, Any] = {"fields": fields}
    if optional:
        out["optional"] = optional
    if nested:
        out["nested"] = nested
    return out


_CHECK = """
function rehabarmCheckFields(obj, spec, where) {
  if (obj === null || typeof obj !== "object" || Array.isArray(obj)) {
    throw new Error(`${where}: expected an object, got ${JSON.stringify(obj)}`);
  }
  const optional = spec.optional || [];
  for (const name of spec.fields) {
    if (!(name in obj) && !optional.includes(name)) {
      throw new Error(`${where}: missing field ${JSON.stringify(name)}`);
    }
  }
  for (const [name, sub] of Object.entries(spec.nested || {})) {
    const value = obj[name];
    if (value === null || value === undefined) continue;
    if (sub.kind === "model") {
      rehabarmCheckFields(value, sub, `${where}.${name}`);
      continue;
    }
    for (const key of sub.keys || []) {
      if (!(key in value)) throw new Error(`${where}.${name}: missing key ${JSON.stringify(key)}`);
    }
    for (const [key, item] of Object.entries(value)) {
      rehabarmCheckFields(item, sub, `${where}.${name}.${key}`);
    }
  }
}

/** Throws unless `msg` is a known WebSocket message with every field; returns it. */
function checkMessage(msg) {
  if (msg === null || typeof msg !== "object" || typeof msg.type !== "string") {
    throw new Error(`a message needs a "type": ${JSON.stringify(msg)}`);
  }
  const spec = REHABARM_MESSAGES[msg.type];
  if (spec === undefined) throw new Error(`unknown message type ${JSON.stringify(msg.type)}`);
  rehabarmCheckFields(msg, spec, msg.type);
  return msg;
}

/** Throws unless `obj` has every field of the REST payload `name`; returns it. */
function checkPayload(name, obj) {
  const spec = REHABARM_PAYLOADS[name];
  if (spec === undefined) throw new Error(`unknown payload ${JSON.stringify(name)}`);
  rehabarmCheckFields(obj, spec, name);
  return obj;
}

globalThis.REHABARM_MESSAGES = REHABARM_MESSAGES;
globalThis.REHABARM_PAYLOADS = REHABARM_PAYLOADS;
globalThis.checkMessage = checkMessage;
globalThis.checkPayload = checkPayload;
"""


def javascript() -> str:
    """The text of ``static/messages.js``: a plain script (also importable as a module for its
    side effect) defining ``REHABARM_MESSAGES``, ``REHABARM_PAYLOADS``, ``checkMessage(msg)``
    and ``checkPayload(name, obj)`` on ``globalThis``."""
    messages = {t: describe(m) for t, m in MESSAGES.items()}
    payloads = {n: describe(m) for n, m in PAYLOADS.items()}
    head = (
        "// The dashboard's wire schema, generated from rehabarm/apps/server/messages.py:\n"
        "// do not edit; regenerate with\n"
        "//   python -m rehabarm.apps.server.messages"
        " > python/rehabarm/apps/server/static/messages.js\n"
        '"use strict";\n'
    )
    return (
        head
        + f"const REHABARM_MESSAGES = {json.dumps(messages, indent=2)};\n\n"
        + f"const REHABARM_PAYLOADS = {json.dumps(payloads, indent=2)};\n"
        + _CHECK
    )


if __name__ == "__main__":
    sys.stdout.write(javascript())
