"""What a session runs with beyond its protocol, subject, bench and device
(:class:`RunOptions`), and what it produced (:class:`SessionResult`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import pyarrow as pa

from rehabarm.control.devices import VirtualSubject
from rehabarm.control.settings import LoopSettings
from rehabarm.session.display import DisplayLink
from rehabarm.session.records import EventRecord, RoundRecord

__all__ = ["RunOptions", "SessionResult"]


@dataclass(frozen=True)
class RunOptions:
    """How a session runs, beyond its protocol, subject, bench and device.

    ``seed`` seeds the workspace's sampler (when no workspaces are given) and the in-silico
    sweep (``seed + 1`` its virtual subject, ``seed + 7919`` its levels). ``history`` are
    earlier rounds (``store.rounds(id)`` of earlier sessions): every finished reach round whose
    desired indicators are those of one of the protocol's difficulty levels gives that level's
    controllers its k and errors (Eq 20), per side, before the first round.
    """

    seed: int = 0
    samples: int = 1_000_000  #: joint configurations per side of a workspace built here
    eta0: Mapping[str, float] | None = None  #: start eta per side (None: the protocol's)
    pretrain: bool = True  #: play the protocol's in-silico pre-training sweep
    history: Sequence[RoundRecord] = ()
    #: the sweep's virtual subject on a robot (None: a healthy one; in silico: the device's)
    sweep_subject: VirtualSubject | None = None
    keep_samples: bool = False  #: keep the samples in the result too
    realtime: bool = False  #: a simulated session at the robot's pace (a robot runs so always)
    #: an operator is there (the dashboard): a fault that needs one waits for their reset and
    #: resume (an e-stop always) instead of ending the session
    operator: bool = False
    subject_name: str = ""  #: the pseudonym the store keeps (default from the height)
    subject_id: int | None = None  #: the store's row of the subject, if it has one already
    loop: LoopSettings = field(default_factory=LoopSettings)
    #: the subject's display (:mod:`rehabarm.session.display`): watched while rounds run
    display: DisplayLink | None = None


@dataclass
class SessionResult:
    """What a session produced (also in the store when one was given)."""

    rounds: list[RoundRecord]
    events: list[EventRecord]
    status: str  #: "finished" or "aborted"
    reason: str = ""
    session_id: int | None = None
    samples: pa.Table | None = None  #: kept when ``keep_samples``
    eta_final: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    simulated_s: float = 0.0
    #: wall time [s] in the loop (simulation or robot), in the store, in pre-training
    timing: dict[str, float] = field(default_factory=dict)
