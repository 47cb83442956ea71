"""Recorded handle trajectories: the CSV files that ``rehabarm calibrate`` (and later
``rehabarm indicators``) read.

A recording is a CSV file with a header. Columns ``t_s``, ``x_mm`` and ``y_mm`` (optionally
``z_mm``), and, where the file holds several rounds or both handles, ``round`` (an integer) and
``side`` (``left`` or ``right``); other columns (forces, status) are ignored. Positions are
device-frame millimetres at the edge and metres inside.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rehabarm.errors import InputError
from rehabarm.subject import SIDES

__all__ = ["Recording", "read_recording"]


@dataclass(frozen=True)
class Recording:
    """Samples of a recording, in file order (immutable arrays).

    Attributes
    ----------
    t_s : (N,) float, time [s]
    p_m : (N, 2) or (N, 3) float, device-frame position [m]
    round : (N,) int, or None when the file has no ``round`` column
    side : (N,) str, or None when the file has no ``side`` column
    source : str, where it was read from
    line : (N,) int, the file line of each sample (for error messages), or None
    """

    t_s: NDArray[np.float64]
    p_m: NDArray[np.float64]
    round: NDArray[np.int64] | None
    side: NDArray[np.str_] | None
    source: str = "<memory>"
    line: NDArray[np.int64] | None = None

    def where(self, row: int) -> str:
        """``file:line`` of a sample, for messages."""
        if self.line is None:
            return f"{self.source} sample {row}"
        return f"{self.source}:{int(self.line[row])}"

    def __len__(self) -> int:
        return len(self.t_s)

    def groups(self) -> Iterator[tuple[str | None, int | None, NDArray[np.intp]]]:
        """(side, round, row indices) of each round of each side, sides in SIDES order and rounds
        ascending; rows keep file order."""
        sides: Sequence[str | None] = (
            [s for s in SIDES if self.side is not None and (self.side == s).any()]
            if self.side is not None
            else [None]
        )
        for side in sides:
            rows = np.arange(len(self)) if side is None else np.flatnonzero(self.side == side)
            if self.round is None:
                yield side, None, rows
                continue
            for r in np.unique(self.round[rows]):
                yield side, int(r), rows[self.round[rows] == r]


def _number(text: str, path: str, line: int, column: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{path}:{line}: column {column!r}: {text!r} is not a number") from None


def read_recording(path: str | Path, require: Sequence[str] = ("t_s", "x_mm", "y_mm")) -> Recording:
    """Read a recording CSV; errors name the file, the line and the column.

    Parameters
    ----------
    path : path of the CSV file
    require : columns that must be present (beyond ``t_s``, ``x_mm``, ``y_mm``, which always
        are), e.g. ``("round", "side")`` for a calibration trace.
    """
    path = Path(path)
    name = str(path)
    try:
        handle = path.open(newline="", encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{name}: file not found") from None
    except OSError as exc:
        raise InputError(f"{name}: cannot be read ({exc.strerror})") from None
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise InputError(f"{name}: empty file: expected a header line")
        header = [h.strip() for h in header]
        needed = ["t_s", "x_mm", "y_mm", *[c for c in require if c not in ("t_s", "x_mm", "y_mm")]]
        missing = [c for c in needed if c not in header]
        if missing:
            raise InputError(
                f"{name}:1: missing column {missing[0]!r}: expected a header with "
                f"{', '.join(needed)} (found {', '.join(header) or 'nothing'})"
            )
        col = {c: header.index(c) for c in header}
        axes = ["x_mm", "y_mm"] + (["z_mm"] if "z_mm" in col else [])
        t, p, rounds, sides, lines = [], [], [], [], []
        for line, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) < len(header):
                raise InputError(
                    f"{name}:{line}: {len(row)} fields: expected {len(header)} as in the header"
                )
            values = [_number(row[col[a]], name, line, a) for a in ("t_s", *axes)]
            bad = [a for a, v in zip(("t_s", *axes), values, strict=True) if not np.isfinite(v)]
            if bad:
                raise InputError(f"{name}:{line}: column {bad[0]!r} is not finite")
            t.append(values[0])
            p.append(values[1:])
            lines.append(line)
            if "round" in col:
                text = row[col["round"]].strip()
                if not text.lstrip("-").isdigit():
                    raise InputError(f"{name}:{line}: column 'round': {text!r} is not an integer")
                rounds.append(int(text))
            if "side" in col:
                side = row[col["side"]].strip()
                if side not in SIDES:
                    raise InputError(
                        f"{name}:{line}: column 'side': {side!r}: expected 'left' or 'right'"
                    )
                sides.append(side)
    if not t:
        raise InputError(f"{name}: no samples after the header")
    arrays = [np.asarray(t), np.asarray(p) * 1e-3]
    for a in arrays:
        a.setflags(write=False)
    return Recording(
        t_s=arrays[0],
        p_m=arrays[1],
        round=np.asarray(rounds, dtype=np.int64) if "round" in col else None,
        side=np.asarray(sides) if "side" in col else None,
        source=name,
        line=np.asarray(lines, dtype=np.int64),
    )
