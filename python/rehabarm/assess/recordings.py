"""Recorded handle trajectories: the CSV files that ``rehabarm calibrate`` and
``rehabarm indicators`` read.

A recording is a UTF-8 CSV text with a header (a leading byte-order mark, as Excel writes, is
skipped). Columns ``t_s``, ``x_mm`` and ``y_mm`` (optionally ``z_mm``), and, where the file
holds several rounds or both handles, ``round`` (an integer >= 0) and ``side`` (``left`` or
``right``); other columns (forces, status) are ignored. Positions are device-frame millimetres
at the edge and metres inside.

The reader never repairs a recording: what cannot be a handle's motion is refused, naming the
file, the line and the column (:func:`check_round` holds the limits, which
:func:`rehabarm.assess.indicators.measure` applies to arrays too; the user guide's
``indicators.md``, "What a recording may hold", gives the reasons):

* a coordinate beyond ``MAX_POSITION_MM`` (2000 mm) of the device-frame origin: no handle's
  travel reaches that far (a setup's travel is within 1500 mm), so it is a sensor spike or
  another unit;
* a time beyond ``MAX_TIME_S`` (1e10 s, Unix time in the year 2286);
* within a round of a side, a time that does not increase by at least ``MIN_STEP_S`` (1 us)
  from the sample before: a repeated or reordered sample, or a clock artefact;
* within a round of a side, a step longer than ``MAX_GAP_S`` (50 ms) and ``GAP_STEPS`` (10)
  times the round's median step: a lost stretch, or two recordings pasted into one round.
  50 ms is the longest step that keeps a reach's content up to 10 Hz (the band the indicators
  measure, which needs 20 samples a second); a recording sampled slower than that may step by
  up to ten of its own intervals.
"""

from __future__ import annotations

import codecs
import csv
import io
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rehabarm.errors import InputError
from rehabarm.model.subject import SIDES

__all__ = [
    "GAP_STEPS",
    "MAX_GAP_S",
    "MAX_POSITION_MM",
    "MAX_ROUND",
    "MAX_TIME_S",
    "MIN_STEP_S",
    "Recording",
    "check_round",
    "read_recording",
]

MAX_POSITION_MM = 2000.0  #: largest |coordinate| of a handle, device frame [mm]
MAX_TIME_S = 1e10  #: largest |t_s| [s]
MIN_STEP_S = 1e-6  #: shortest step between two samples of a round [s]
MAX_GAP_S = 0.05  #: longest step between two samples of a round [s] ...
GAP_STEPS = 10  #: ... unless within this many median steps of the round
MAX_ROUND = 2**31 - 1  #: largest round number (the store's 32-bit round column)

_AXES = ("x_mm", "y_mm", "z_mm")
#: Signatures of files that are not CSV text, and what they are.
_NOT_TEXT = {
    codecs.BOM_UTF16_LE: "UTF-16 text (save it as 'CSV UTF-8')",
    codecs.BOM_UTF16_BE: "UTF-16 text (save it as 'CSV UTF-8')",
    b"PK\x03\x04": "a zip archive (an .xlsx workbook? export it as 'CSV UTF-8')",
    b"PAR1": "a Parquet file (rehabarm export --format csv writes CSV)",
}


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


def check_round(
    t_s: NDArray[np.float64], p_m: NDArray[np.float64], where: Callable[[int], str]
) -> None:
    """Refuse samples of one round that cannot be a handle's motion (the module's limits).

    Parameters
    ----------
    t_s : (N,) float, time [s]
    p_m : (N, 2) or (N, 3) float, device-frame position [m]
    where : ``where(row) -> str`` naming a sample in messages (a file and line)
    """
    bad = np.flatnonzero(~(np.isfinite(t_s) & np.isfinite(p_m).all(axis=1)))
    if bad.size:
        raise InputError(f"{where(int(bad[0]))}: time or position is not finite")
    far = np.abs(p_m) > MAX_POSITION_MM * 1e-3
    if far.any():
        row, axis = (int(i) for i in np.argwhere(far)[0])
        raise InputError(
            f"{where(row)}: column {_AXES[axis]!r} = {p_m[row, axis] * 1e3:g}: expected "
            f"|{_AXES[axis]}| <= {MAX_POSITION_MM:g} mm from the device-frame origin "
            "(a sensor spike, or a unit other than mm?)"
        )
    late = np.flatnonzero(np.abs(t_s) > MAX_TIME_S)
    if late.size:
        row = int(late[0])
        raise InputError(
            f"{where(row)}: column 't_s' = {t_s[row]:g}: expected |t_s| <= {MAX_TIME_S:g} s"
        )
    dt = np.diff(t_s)
    if not dt.size:
        return
    limit = max(MAX_GAP_S, GAP_STEPS * float(np.percentile(dt, 50, method="lower")))
    # the shortest step to the rounding of timestamps; the first bad step in time order
    bad = np.flatnonzero((dt < MIN_STEP_S * (1 - 1e-6)) | (dt > limit))
    if not bad.size:
        return
    i = int(bad[0]) + 1
    step = float(dt[i - 1])
    if step > limit:
        raise InputError(
            f"{where(i)}: t_s = {t_s[i]:.15g} is {step:.6g} s after the previous sample's: "
            f"expected at most {limit:g} s between the samples of a round (a lost stretch, "
            "or two recordings in one round? give each its own 'round')"
        )
    what = "repeats" if step == 0 else "comes before" if step < 0 else f"is {step:.3g} s after"
    raise InputError(
        f"{where(i)}: t_s = {t_s[i]:.15g} {what} the previous sample's ({t_s[i - 1]:.15g}): "
        f"expected increasing timestamps within a round, at least {MIN_STEP_S:g} s apart "
        "(several rounds in one? give each its own 'round')"
    )


def _position(data: bytes, offset: int) -> tuple[int, int]:
    """Line and byte within the line (both from 1) of a byte offset."""
    return data.count(b"\n", 0, offset) + 1, offset - (data.rfind(b"\n", 0, offset) + 1) + 1


def _text(data: bytes, name: str) -> str:
    """The file's text: UTF-8 after an optional byte-order mark, else an InputError."""
    expected = "expected a UTF-8 CSV text"
    for signature, what in _NOT_TEXT.items():
        if data.startswith(signature):
            raise InputError(f"{name}: {what}: {expected}")
    nul = data.find(b"\0")
    if nul >= 0:
        line, byte = _position(data, nul)
        raise InputError(
            f"{name}:{line}: a NUL byte (byte {byte} of the line): {expected}, not a binary "
            "file (or a file cut short by a crash?)"
        )
    skip = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        offset = skip + exc.start
        line, byte = _position(data, offset)
        raise InputError(
            f"{name}:{line}: byte {byte} of the line (0x{data[offset]:02x}) is not UTF-8: "
            f"{expected} (Latin-1 or Windows-1252? save it as 'CSV UTF-8')"
        ) from None


def _number(text: str, path: str, line: int, column: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{path}:{line}: column {column!r}: {text!r} is not a number") from None


def _header(row: list[str] | None, name: str, needed: Sequence[str]) -> tuple[dict[str, int], int]:
    """Column name -> field index, and the number of fields; every needed column present, no
    name twice (unnamed columns are ignored)."""
    if row is None:
        raise InputError(f"{name}: empty file: expected a header line")
    header = [h.strip() for h in row]
    missing = [c for c in needed if c not in header]
    if missing:
        raise InputError(
            f"{name}:1: missing column {missing[0]!r}: expected a header with "
            f"{', '.join(needed)} (found {', '.join(header) or 'nothing'})"
        )
    col: dict[str, int] = {}
    for i, h in enumerate(header):
        if h and h in col:
            raise InputError(
                f"{name}:1: column {h!r} appears twice (fields {col[h] + 1} and {i + 1}): "
                "expected each column once"
            )
        col[h] = i
    return col, len(header)


def read_recording(path: str | Path, require: Sequence[str] = ("t_s", "x_mm", "y_mm")) -> Recording:
    """Read a recording CSV; errors name the file, the line and the column.

    Refused: text that is not UTF-8 (a binary file, Latin-1), a header without the needed
    columns or with a name twice, a row with another number of fields than the header, a value
    that is not a finite number, a round that is not an integer from 0 to ``MAX_ROUND``, a side
    other than left or right, and the samples of a round of a side that break the limits of
    :func:`check_round`.

    Parameters
    ----------
    path : path of the CSV file
    require : columns that must be present (beyond ``t_s``, ``x_mm``, ``y_mm``, which always
        are), e.g. ``("round", "side")`` for a calibration trace.
    """
    path = Path(path)
    name = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{name}: file not found") from None
    except OSError as exc:
        raise InputError(f"{name}: cannot be read ({exc.strerror})") from None
    reader = csv.reader(io.StringIO(_text(data, name), newline=""))
    del data
    t, p, rounds, sides, lines = [], [], [], [], []
    line = 0  # the last line read: a CSV error is in the record after it
    try:
        needed = ["t_s", "x_mm", "y_mm", *[c for c in require if c not in ("t_s", "x_mm", "y_mm")]]
        col, width = _header(next(reader, None), name, needed)
        line = reader.line_num
        axes = ["x_mm", "y_mm"] + (["z_mm"] if "z_mm" in col else [])
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != width:
                extra = (
                    f" (an extra field {row[width]!r} after the last column)"
                    if len(row) > width
                    else ""
                )
                raise InputError(
                    f"{name}:{line}: {len(row)} fields: expected {width} as in the header{extra}"
                )
            values = [_number(row[col[a]], name, line, a) for a in ("t_s", *axes)]
            bad = [a for a, v in zip(("t_s", *axes), values, strict=True) if not np.isfinite(v)]
            if bad:
                raise InputError(f"{name}:{line}: column {bad[0]!r} is not finite")
            t.append(values[0])
            p.append(values[1:])
            lines.append(line)
            if "round" in col:
                rounds.append(_round(row[col["round"]], name, line))
            if "side" in col:
                side = row[col["side"]].strip()
                if side not in SIDES:
                    raise InputError(
                        f"{name}:{line}: column 'side': {side!r}: expected 'left' or 'right'"
                    )
                sides.append(side)
    except csv.Error as exc:
        raise InputError(
            f"{name}:{line + 1}: {exc}: expected a CSV row (a quote opened here and not closed?)"
        ) from None
    if not t:
        raise InputError(f"{name}: no samples after the header")
    arrays = [np.asarray(t), np.asarray(p) * 1e-3]
    for a in arrays:
        a.setflags(write=False)
    recording = Recording(
        t_s=arrays[0],
        p_m=arrays[1],
        round=np.asarray(rounds, dtype=np.int64) if "round" in col else None,
        side=np.asarray(sides) if "side" in col else None,
        source=name,
        line=np.asarray(lines, dtype=np.int64),
    )
    for _, _, rows in recording.groups():
        check_round(recording.t_s[rows], recording.p_m[rows], _where(recording, rows))
    return recording


def _where(recording: Recording, rows: NDArray[np.intp]) -> Callable[[int], str]:
    """``where`` of the samples `rows` of `recording`: row i is ``rows[i]``."""
    return lambda row: recording.where(int(rows[row]))


def _round(text: str, name: str, line: int) -> int:
    text = text.strip()
    if re.fullmatch("[0-9]+", text) and int(text) <= MAX_ROUND:
        return int(text)
    kind = "is out of range" if re.fullmatch("-?[0-9]+", text) else "is not an integer"
    raise InputError(
        f"{name}:{line}: column 'round': {text!r} {kind}: expected an integer from 0 to {MAX_ROUND}"
    )
