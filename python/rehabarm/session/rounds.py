"""Measuring a round, as pure functions of its telemetry: a side's positions, its reach's
indicators (Eq 12-14), its forces over the movement, the time it spent outside its workspace,
and a part of the telemetry as stored samples. The runner and the pre-training sweep measure
with the same functions."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from rehabarm.assess.indicators import Indicators, IndicatorSettings, measure
from rehabarm.errors import InputError
from rehabarm.session.records import SAMPLE_SCHEMA

__all__ = ["Columns", "SideTrack", "reach_of", "samples_table", "track"]

Columns = Mapping[str, NDArray[Any]]


@dataclass(frozen=True)
class SideTrack:
    """One side's part of a round's telemetry: time from the round's first sample [s],
    positions (N, 2) [m], the human and repulsive forces' magnitudes [N], and whether each
    sample was inside the workspace."""

    t_s: NDArray[np.float64]
    p_m: NDArray[np.float64]
    force_human_n: NDArray[np.float64]
    force_rep_n: NDArray[np.float64]
    inside: NDArray[np.bool_]

    @property
    def outside_s(self) -> float:
        """Time spent outside the workspace [s]."""
        dt = np.diff(self.t_s, prepend=self.t_s[0])
        return float(dt[~self.inside].sum())

    def mean_human_force_n(self, start_s: float, end_s: float) -> float:
        """The mean human force over the movement, ``start_s <= t <= end_s`` [N] (NaN for an
        empty window)."""
        window = (self.t_s >= start_s) & (self.t_s <= end_s)
        return float(self.force_human_n[window].mean()) if window.any() else float("nan")

    def window(self, start_s: float, end_s: float) -> NDArray[np.float64]:
        """The positions over the movement [m]."""
        return self.p_m[(self.t_s >= start_s) & (self.t_s <= end_s)]


def track(rows: Columns, side: str) -> SideTrack:
    """`side`'s track in a round's telemetry."""
    return SideTrack(
        t_s=rows["t_s"] - rows["t_s"][0],
        p_m=np.column_stack([rows[f"{side}_x_m"], rows[f"{side}_y_m"]]),
        force_human_n=np.hypot(rows[f"{side}_fx_human_n"], rows[f"{side}_fy_human_n"]),
        force_rep_n=np.hypot(rows[f"{side}_fx_rep_n"], rows[f"{side}_fy_rep_n"]),
        inside=np.asarray(rows[f"{side}_inside"], dtype=bool),
    )


def reach_of(side: SideTrack, settings: IndicatorSettings) -> Indicators | str:
    """The reach's indicators (Eq 12-14), or why there are none (the hand did not move)."""
    try:
        return measure(side.t_s, side.p_m, settings)
    except InputError as exc:
        return str(exc)


def samples_table(rows: Columns, round_index: int, t_first: float) -> pa.Table:
    """A part of a round's telemetry as a table of SAMPLE_SCHEMA (t_s from the round's first
    sample, `t_first`)."""
    n = len(rows["t_s"])
    columns = {"round": np.full(n, round_index, dtype=np.int32), "t_s": rows["t_s"] - t_first}
    for name in SAMPLE_SCHEMA.names[2:]:
        columns[name] = rows[name]
    return pa.table(columns, schema=SAMPLE_SCHEMA)
