"""Synthetic records and samples for the storage tests (seeded), and a NaN-aware equality."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pyarrow as pa

from rehabarm.session.records import SAMPLE_SCHEMA, EventRecord, RoundRecord, SideRound

SUBJECT = {"height_mm": 1765.0, "rom": {"left": {"elbow_flexion_deg": [0.0, 140.0]}}}
SETUP = {"table_height_mm": 750.0, "handle_travel_mm": [[-500.0, 0.0], [0.0, 500.0]]}
PROTOCOL = "[[phase]]\nname = 'reach'\nrounds = 3\n"


def sample_table(round_index: int, rows: int, first_tick: int = 0, seed: int = 0) -> pa.Table:
    """`rows` ticks of round `round_index` at 1 kHz from tick `first_tick`, seeded values."""
    rng = np.random.default_rng([seed, round_index, first_tick])
    columns: dict[str, Any] = {}
    for f in SAMPLE_SCHEMA:
        if f.name == "round":
            columns[f.name] = np.full(rows, round_index, np.int32)
        elif f.name == "t_s":
            columns[f.name] = (first_tick + np.arange(rows)) * 1e-3
        elif f.name == "state":
            columns[f.name] = rng.integers(0, 5, rows).astype(np.uint8)
        elif pa.types.is_boolean(f.type):
            columns[f.name] = rng.random(rows) < 0.9
        else:
            columns[f.name] = rng.normal(0.0, 0.1, rows)
    return pa.table(columns, schema=SAMPLE_SCHEMA)


def round_record(index: int, seed: int = 0, task: str = "reach") -> RoundRecord:
    """A round with both sides, the indicators, a learner's decision, and a NaN or two."""
    rng = np.random.default_rng([seed, index])

    def side() -> SideRound:
        measured = {
            "peak_speed_m_s": float(rng.uniform(0.1, 0.4)),
            "smoothness": float(rng.uniform(0.3, 0.9)),
            "duration_s": float(rng.uniform(1.5, 4.0)),
            "sparc": float(-rng.uniform(1.4, 3.0)),
            "speed_peaks": int(rng.integers(1, 6)),
            "normalised_jerk": math.nan,  # a short movement has none
        }
        return SideRound(
            k=float(rng.uniform(0.01, 0.1)),
            eta_per_m2=float(rng.uniform(300, 700)),
            desired={"peak_speed_m_s": 0.3, "smoothness": 0.52, "duration_s": 2.5},
            measured=measured,
            mean_force_human_n=float(rng.uniform(1, 10)),
            mean_force_rep_n=float(rng.uniform(0, 3)),
            max_force_rep_n=float(rng.uniform(3, 9)),
            deviation_m=float(rng.uniform(0, 0.03)) if task == "trace" else None,
            left_workspace_s=float(rng.uniform(0, 0.5)),
            decision={"level": int(rng.integers(0, 5)), "scores": rng.random(3).tolist(),
                      "rule": "topsis", "regret": math.inf},
        )  # fmt: skip

    return RoundRecord(
        index=index,
        phase="training" if index else "baseline",
        task=task,  # type: ignore[arg-type]
        level=None if index == 0 else index % 5,
        started_s=12.5 * index,
        duration_s=float(rng.uniform(8, 12)),
        status="faulted" if index == 2 else "done",
        sides={"left": side(), "right": side()},
        pretrain=index == 1,
    )


def event(i: int, round_index: int | None = 0) -> EventRecord:
    return EventRecord(
        time_s=3.25 + i,
        round=round_index,
        kind="fault" if i % 2 else "operator",
        cause="ForceLimit" if i % 2 else "Pause",
        values={"force_n": 41.5 + i, "limit_n": 40.0, "side": "left", "nested": {"a": [1, 2]}},
    )


def same(a: Any, b: Any) -> bool:
    """Equality in which NaN equals NaN (and records compare field by field)."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        return type(a) is type(b) and same(dataclasses.asdict(a), dataclasses.asdict(b))  # type: ignore[arg-type]
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b
