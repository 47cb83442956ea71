"""What a session leaves behind: the records shared by the runner, the store and the analysis.

Three tiers (DESIGN "Data"): a :class:`SessionInfo` per session, a :class:`RoundRecord` per
round (with one :class:`SideRound` per handle), :class:`EventRecord` for safety and operator
events, and the 1 kHz samples as Arrow tables of :data:`SAMPLE_SCHEMA` (one row per tick, both
handles). SI units throughout; every name carries its unit.

These are plain, immutable values: the session runner makes them, the store keeps them
(:mod:`rehabarm.store`), the analysis and the report read them back from either.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from datetime import datetime
from typing import Any, Literal

import pyarrow as pa

__all__ = [
    "SAMPLE_SCHEMA",
    "TASKS",
    "EventRecord",
    "RoundRecord",
    "SessionInfo",
    "SideRound",
]

#: The tasks of a round (mirror_*: the two handles coupled, one leading).
TASKS = ("reach", "trace", "mirror_reach", "mirror_trace")
Task = Literal["reach", "trace", "mirror_reach", "mirror_trace"]


def _side_columns(side: str) -> list[tuple[str, pa.DataType]]:
    names = [
        "x_m",
        "y_m",
        "vx_m_s",
        "vy_m_s",
        "fx_human_n",
        "fy_human_n",
        "fx_rep_n",
        "fy_rep_n",
        "fx_coupling_n",
        "fy_coupling_n",
        "vx_cmd_m_s",
        "vy_cmd_m_s",
    ]
    columns: list[tuple[str, pa.DataType]] = [(f"{side}_{n}", pa.float64()) for n in names]
    columns.append((f"{side}_inside", pa.bool_()))
    columns.append((f"{side}_k", pa.float64()))
    columns.append((f"{side}_eta_per_m2", pa.float64()))
    return columns


_SAMPLE_COLUMNS: list[tuple[str, pa.DataType]] = [  # typed: mypy joins these types to object
    ("round", pa.int32()),
    ("t_s", pa.float64()),
    ("state", pa.uint8()),
    ("output_scale", pa.float64()),
    *_side_columns("left"),
    *_side_columns("right"),
]

#: One row per tick: the round, the time since the round started, the supervisor's state
#: (0 idle, 1 ready, 2 running, 3 paused, 4 fault) and output scale, then per handle (prefix
#: ``left_`` / ``right_``) position, velocity, the person's force, the repulsive force, the
#: mirror coupling's force, the commanded velocity, whether inside the field boundary, and
#: the k and eta in force.
SAMPLE_SCHEMA = pa.schema(_SAMPLE_COLUMNS)


@dataclass(frozen=True)
class SideRound:
    """One handle's part of a round.

    ``desired`` and ``measured`` map :data:`~rehabarm.assess.indicators.INDICATOR_KEYS` (and, for
    ``measured``, the other keys of :meth:`rehabarm.assess.indicators.Indicators.to_dict`) to
    values; None for a round without indicators (a boundary trace). ``decision`` is the learner's
    record after the round (:meth:`rehabarm.field.learning.EtaDecision` or
    :meth:`rehabarm.adapt.difficulty.Decision.to_dict` as a dict), None when no learner ran.
    """

    k: float  #: difficulty level in force [(m/s)/N]
    eta_per_m2: float  #: field eta in force [1/m^2]
    desired: dict[str, float] | None = None
    measured: dict[str, Any] | None = None
    mean_force_human_n: float = float("nan")  #: mean |F_human| during the movement [N]
    mean_force_rep_n: float = float("nan")  #: mean |F_rep| over the round [N]
    max_force_rep_n: float = float("nan")  #: largest |F_rep| of the round [N]
    deviation_m: float | None = None  #: mean |^C d - d_i| of a trace round (Eq 11) [m]
    left_workspace_s: float = 0.0  #: time spent outside the field boundary [s]
    decision: dict[str, Any] | None = None


@dataclass(frozen=True)
class RoundRecord:
    """One finished round of a session (0-based ``index`` in the session)."""

    index: int
    phase: str  #: name of the protocol phase
    task: Task
    level: int | None  #: difficulty level of the phase (0-based), None if it has none
    started_s: float  #: session time at its start [s]: the loop's clock at its first sample
    duration_s: float  #: its length [s]
    status: Literal["done", "faulted"]
    sides: dict[str, SideRound]  #: "left", "right"
    pretrain: bool = False  #: an in-silico pre-training round, not part of the session proper

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RoundRecord:
        sides = {s: SideRound(**v) for s, v in data["sides"].items()}
        return cls(**{**data, "sides": sides})


@dataclass(frozen=True)
class EventRecord:
    """A safety or operator event: when, in which round, what, and the values behind it."""

    time_s: float  #: session time when it took effect [s]: the session loop's clock
    round: int | None
    kind: Literal["fault", "operator", "session"]
    cause: str  #: e.g. "ForceLimit", "Pause", "Aborted"
    values: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SessionInfo:
    """A session's metadata as stored."""

    id: int
    subject: str  #: pseudonym
    protocol: str  #: protocol name
    status: Literal["running", "finished", "aborted"]
    started_at: datetime
    finished_at: datetime | None
    software_version: str
    seed: int | None
    config: dict[str, Any]  #: the fully resolved configuration (subject, setup, protocol)
    reason: str = ""  #: why it was aborted
    rounds: int = 0  #: finished rounds stored
