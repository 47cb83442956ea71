"""Performance indicators of a reaching round: the paper's three and the clinical extras.

The paper's indicators (Miao et al. 2024, after Bosecker et al. 2010), for one round's samples
``(t_i, P_i)``, ``Delta d_i = |P_i - P_{i-1}|``, ``Delta t_i = t_i - t_{i-1}``:

* peak speed ``P = max(Delta d_i / Delta t_i)`` (Eq 12),
* smoothness ``S = sum(Delta d_i) / (sum(Delta t_i) P)``, mean over peak speed (Eq 13),
* duration ``D = sum(Delta t_i)`` (Eq 14).

Finite differences of real sensor data amplify noise (0.2 mm of position noise at 1 kHz is
about 280 mm/s of speed noise), so by default the trajectory is first low-pass filtered with a
zero-phase Butterworth filter (``scipy.signal.sosfiltfilt``'s procedure, with the design and
initial conditions computed once per rate; order 2 per pass, so 4th order
overall, cutoff 8 Hz: the motor-control habit, e.g. Winter 2009) on a uniform time grid (an
irregular recording is resampled by a cubic spline, at the step nearest its median interval
that spans it exactly), and Eq 12-14 are applied to the filtered samples.
``filter="none"`` applies Eq 12-14 to the raw samples exactly, for checking.

Beyond the paper, the measures clinical robotics reports beside these, on the same filtered
speed profile:

* SPARC, the spectral arc length of the speed profile (Balasubramanian, Melendez-Calderon,
  Roby-Brami & Burdet 2015, J NeuroEng Rehabil 12:112): cutoff 10 Hz, amplitude threshold 0.05,
  zero padding 4 (their defaults); closer to 0 is smoother (about -1.6 for a minimum-jerk reach).
* the number of speed peaks (local maxima with a prominence of at least 5 % of the peak speed;
  Rohrer et al. 2002, J Neurosci 22:8297): 1 for a single smooth reach.
* normalised (dimensionless) jerk, ``sqrt(D^5 / (2 L^2) integral |jerk|^2 dt`` with L the path
  length (Hogan & Sternad 2009, J Mot Behav 41:529): sqrt(360) = 18.97 for a minimum-jerk reach.
* path length ratio, path length over the straight distance from start to end (Rohrer 2002):
  1 for a straight reach.

A round is by default its whole sample window (``segmentation="window"``). ``"targets"`` cuts
it at departure from the start target and arrival at the end target (given with their
radius): from the last sample within the start target to the first sample within the end
target after it. ``"speed"`` cuts it at onset and offset: the filtered speed first rises above,
and then falls back below, ``onset_fraction`` (default 5 %) of its peak around the peak.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated, Any, Literal

import numpy as np
import scipy.fft
from numpy.typing import ArrayLike, NDArray
from pydantic import Field
from scipy import interpolate, signal

from rehabarm.assess.recordings import MAX_POSITION_MM, Recording, check_round
from rehabarm.config import ConfigModel, within
from rehabarm.errors import InputError

__all__ = [
    "INDICATOR_KEYS",
    "IndicatorSettings",
    "Indicators",
    "RoundIndicators",
    "Targets",
    "measure",
    "measure_recording",
    "sparc",
]

FloatArray = NDArray[np.float64]

#: The indicators of Eq 12-14 that the paper's learning uses, in the order of Eq 20-21: peak
#: speed [m/s], smoothness [1], duration [s].
INDICATOR_KEYS = ("peak_speed_m_s", "smoothness", "duration_s")


class IndicatorSettings(ConfigModel):
    """How indicators are measured (all tunable between rounds)."""

    filter: Literal["butterworth", "none"] = Field(
        "butterworth", description="zero-phase low-pass of the positions, or none (Eq 12-14 raw)"
    )
    cutoff_hz: Annotated[float, within(0.5, 100.0, "Hz")] = Field(
        8.0, description="Butterworth cutoff"
    )
    order: Annotated[int, within(1, 8, "per pass")] = Field(
        2, description="Butterworth order per pass (forward-backward doubles it)"
    )
    segmentation: Literal["window", "targets", "speed"] = Field(
        "window", description="how a round's movement is cut out of its samples"
    )
    onset_fraction: Annotated[float, within(0.01, 0.5, "of the peak speed")] = Field(
        0.05, description="speed threshold of segmentation='speed'"
    )
    min_peak_speed_mm_s: Annotated[float, within(0.1, 1000.0, "mm/s")] = Field(
        10.0, description="below this peak speed the movement never started"
    )
    peak_prominence: Annotated[float, within(0.0, 1.0, "of the peak speed")] = Field(
        0.05, description="prominence of a counted speed peak"
    )
    sparc_cutoff_hz: Annotated[float, within(1.0, 50.0, "Hz")] = Field(10.0)
    sparc_amplitude: Annotated[float, within(0.001, 0.5, "of the peak magnitude")] = Field(0.05)
    sparc_padlevel: Annotated[int, within(0, 8, "powers of two")] = Field(4)


@dataclass(frozen=True)
class Targets:
    """Start and end targets of a reach (device frame [m]) and their radius [m]."""

    start_m: tuple[float, ...]
    end_m: tuple[float, ...]
    radius_m: float

    def __post_init__(self) -> None:
        for name in ("start_m", "end_m"):
            point = np.asarray(getattr(self, name), dtype=float)
            if (
                point.shape not in ((2,), (3,))
                or not (np.abs(point) <= MAX_POSITION_MM * 1e-3).all()
            ):
                raise InputError(
                    f"target {name} = {getattr(self, name)!r}: expected 2 or 3 coordinates "
                    f"within {MAX_POSITION_MM * 1e-3:g} m of the device-frame origin"
                )
        if not 0.0 < self.radius_m <= 1.0:
            raise InputError(f"target radius_m = {self.radius_m!r}: expected 0 < radius_m <= 1 m")


@dataclass(frozen=True)
class Indicators:
    """One round's indicators (SI units; :meth:`to_dict` gives millimetres)."""

    peak_speed_m_s: float  #: Eq 12
    smoothness: float  #: Eq 13
    duration_s: float  #: Eq 14
    path_length_m: float
    sparc: float
    speed_peaks: int
    normalized_jerk: float
    path_length_ratio: float | None  #: None when start and end coincide (within 1 mm)
    start_s: float  #: start of the measured window
    end_s: float  #: end of the measured window

    def to_dict(self) -> dict[str, Any]:
        return {
            "peak_speed_mm_s": self.peak_speed_m_s * 1e3,
            "smoothness": self.smoothness,
            "duration_s": self.duration_s,
            "path_length_mm": self.path_length_m * 1e3,
            "sparc": self.sparc,
            "speed_peaks": self.speed_peaks,
            "normalized_jerk": self.normalized_jerk,
            "path_length_ratio": self.path_length_ratio,
            "start_s": self.start_s,
            "end_s": self.end_s,
        }


@dataclass(frozen=True)
class RoundIndicators:
    """Indicators of one round of one side of a recording."""

    side: str | None
    round: int | None
    indicators: Indicators

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.round is not None:
            out["round"] = self.round
        if self.side is not None:
            out["side"] = self.side
        return out | self.indicators.to_dict()


def sparc(
    speed: ArrayLike,
    fs_hz: float,
    padlevel: int = 4,
    cutoff_hz: float = 10.0,
    amplitude: float = 0.05,
) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al. 2015).

    The arc length of the normalised magnitude spectrum of `speed` (sampled at `fs_hz`, zero
    padded to ``2^(ceil(log2 N) + padlevel)`` points), over frequencies up to the last at or
    below `cutoff_hz` whose magnitude is at least `amplitude`; negative, closer to 0 smoother.
    """
    v = np.asarray(speed, dtype=float)
    nfft = int(2 ** (np.ceil(np.log2(len(v))) + padlevel))
    spectrum = np.abs(scipy.fft.rfft(v, nfft))
    # the magnitude is normalised by its maximum, the DC term for a non-negative speed profile
    # (taken over the whole spectrum all the same); only bins up to the cutoff are used
    keep = int(np.floor(cutoff_hz * nfft / fs_hz)) + 1
    magnitude = spectrum[:keep] / spectrum.max()
    f = np.arange(len(magnitude)) * (fs_hz / nfft)
    above = np.flatnonzero(magnitude >= amplitude)
    f, magnitude = f[above[0] : above[-1] + 1], magnitude[above[0] : above[-1] + 1]
    if len(f) < 2:
        return 0.0
    df = np.diff(f) / (f[-1] - f[0])
    return float(-np.sum(np.sqrt(df**2 + np.diff(magnitude) ** 2)))


def _check(t: FloatArray, p: FloatArray, where: Any) -> None:
    if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] not in (2, 3):
        raise InputError(
            f"expected t_s of shape (N,) and p_m of shape (N, 2) or (N, 3), got "
            f"{t.shape} and {p.shape}"
        )
    if len(t) < 3:
        raise InputError(f"{where(0)}: {len(t)} samples: expected at least 3 in a round")
    check_round(t, p, where)


def _uniform(t: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """The samples on a uniform grid at the median interval (cubic spline if irregular)."""
    dt = np.diff(t)
    step = float(np.median(dt))
    if np.all(np.abs(dt - step) <= 1e-6 * step):
        return t, p, step
    # the nearest step to the median that fits the recording's span a whole number of times
    n = max(3, round((t[-1] - t[0]) / step) + 1)
    grid = np.linspace(t[0], t[-1], n)
    return grid, interpolate.CubicSpline(t, p, axis=0)(grid), float(grid[1] - grid[0])


def _lowpass(p: FloatArray, step: float, settings: IndicatorSettings, where: Any) -> FloatArray:
    fs = 1.0 / step
    if settings.cutoff_hz >= 0.5 * fs:
        raise InputError(
            f"{where(0)}: cutoff {settings.cutoff_hz:g} Hz is not below the Nyquist "
            f"frequency {0.5 * fs:g} Hz of this {fs:g} Hz recording"
        )
    sos, zi, pad = _butter(settings.order, settings.cutoff_hz, fs)
    if len(p) <= pad:
        raise InputError(
            f"{where(0)}: {len(p)} samples are too few for the filter (more than "
            f"{pad} needed): use filter='none'"
        )
    return _sosfiltfilt(sos, zi, np.ascontiguousarray(p.T), pad).T


@lru_cache(maxsize=32)
def _butter(order: int, cutoff_hz: float, fs_hz: float) -> tuple[FloatArray, FloatArray, int]:
    """The filter design, its steady-state initial conditions and sosfiltfilt's default padding,
    once per (order, cutoff, rate): computing them costs as much as filtering a 10 s round."""
    sos = signal.butter(order, cutoff_hz, fs=fs_hz, output="sos")
    zeros = min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return sos, signal.sosfilt_zi(sos), 3 * (2 * len(sos) + 1 - zeros)


def _sosfiltfilt(sos: FloatArray, zi: FloatArray, x: FloatArray, pad: int) -> FloatArray:
    """``scipy.signal.sosfiltfilt(sos, x, axis=-1)`` (odd padding of `pad` samples) with the
    initial conditions `zi` computed once; equal to it to rounding (tested)."""
    ext = np.concatenate(
        [2 * x[:, :1] - x[:, pad:0:-1], x, 2 * x[:, -1:] - x[:, -2 : -pad - 2 : -1]], axis=1
    )
    zi_rows = zi[:, None, :]  # (sections, 1, 2), broadcast over the rows of x
    y, _ = signal.sosfilt(sos, ext, axis=-1, zi=zi_rows * ext[None, :, :1])
    y, _ = signal.sosfilt(sos, y[:, ::-1], axis=-1, zi=zi_rows * y[None, :, -1:])
    return np.ascontiguousarray(y[:, ::-1][:, pad:-pad])


def _window(
    t: FloatArray,
    p: FloatArray,
    speed: FloatArray,
    settings: IndicatorSettings,
    targets: Targets | None,
    where: Any,
) -> tuple[int, int]:
    """First and last sample index of the movement (inclusive)."""
    if settings.segmentation == "window":
        return 0, len(t) - 1
    if settings.segmentation == "speed":
        k = int(np.argmax(speed))  # speed[i] is over samples i, i + 1
        threshold = settings.onset_fraction * speed[k]
        below = speed < threshold
        before = np.flatnonzero(below[:k])
        after = np.flatnonzero(below[k:])
        first = int(before[-1]) + 1 if before.size else 0
        last = k + int(after[0]) if after.size else len(t) - 1
        return first, max(last, first + 2)
    if targets is None:
        raise InputError("segmentation='targets' needs the start and end targets and a radius")
    start = np.asarray(targets.start_m, dtype=float)[: p.shape[1]]
    end = np.asarray(targets.end_m, dtype=float)[: p.shape[1]]
    in_start = np.linalg.norm(p - start, axis=1) <= targets.radius_m
    in_end = np.linalg.norm(p - end, axis=1) <= targets.radius_m
    left = np.flatnonzero(~in_start)
    if not in_start.any() or not left.size:
        raise InputError(
            f"{where(0)}: the movement never leaves the start target "
            f"{np.round(start * 1e3, 1).tolist()} mm (radius "
            f"{targets.radius_m * 1e3:g} mm)"
        )
    leave = int(left[0])
    first = int(np.flatnonzero(in_start[:leave])[-1]) if in_start[:leave].any() else leave
    arrive = np.flatnonzero(in_end[leave:])
    if not arrive.size:
        raise InputError(
            f"{where(leave)}: the movement never reaches the end target "
            f"{np.round(end * 1e3, 1).tolist()} mm"
        )
    return first, leave + int(arrive[0])


def measure(
    t_s: ArrayLike,
    p_m: ArrayLike,
    settings: IndicatorSettings | None = None,
    *,
    targets: Targets | None = None,
    where: Any = None,
) -> Indicators:
    """Indicators of one round from its samples (Eq 12-14, and the extras of the module doc).

    Parameters
    ----------
    t_s : array_like, shape (N,)
        Sample times [s], increasing by irregular steps within the limits of
        :func:`rehabarm.assess.recordings.check_round` (1 us to 50 ms, or to ten median steps).
    p_m : array_like, shape (N, 2) or (N, 3)
        Handle positions [m], device frame, each coordinate within 2 m of the origin.
    settings : IndicatorSettings, optional
    targets : Targets, optional
        For ``segmentation="targets"``.
    where : callable, optional
        ``where(row) -> str`` naming a sample in error messages (a file and line).

    Examples
    --------
    >>> from rehabarm.assess.desired import minimum_jerk
    >>> t = np.linspace(0.0, 1.5, 1501)
    >>> s, _ = minimum_jerk(t, 0.22672, 1.5)
    >>> m = measure(t, np.column_stack([s, 0 * s]))
    >>> round(m.peak_speed_m_s * 1e3, 1), round(m.smoothness, 3), m.duration_s
    (283.4, 0.533, 1.5)
    """
    settings = settings or IndicatorSettings()
    where = where or (lambda row: f"sample {row}")
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(p_m, dtype=float)
    _check(t, p, where)
    grid, uniform, step = _uniform(t, p)
    smooth = uniform if settings.filter == "none" else _lowpass(uniform, step, settings, where)
    speed_grid = np.linalg.norm(np.diff(smooth, axis=0), axis=1) / step
    first, last = _window(grid, smooth, speed_grid, settings, targets, where)
    if settings.filter == "none":  # Eq 12-14 on the raw samples, exactly
        if settings.segmentation == "window":
            raw_first, raw_last = 0, len(t) - 1
        else:  # the raw samples at or before the window's start, at or after its end
            raw_first = max(0, int(np.searchsorted(t, grid[first], "right")) - 1)
            raw_last = min(len(t) - 1, int(np.searchsorted(t, grid[last], "left")))
        tw, pw = t[raw_first : raw_last + 1], p[raw_first : raw_last + 1]
    else:
        tw, pw = grid[first : last + 1], smooth[first : last + 1]
    dd = np.linalg.norm(np.diff(pw, axis=0), axis=1)
    dt = np.diff(tw)
    peak = float(np.max(dd / dt))
    path = float(dd.sum())
    duration = float(dt.sum())
    if peak * 1e3 < settings.min_peak_speed_mm_s:
        raise InputError(
            f"{where(0)}: the movement never starts: peak speed {peak * 1e3:.2f} "
            f"mm/s is below {settings.min_peak_speed_mm_s:g} mm/s"
        )
    # the extras look at the profile below 10 Hz only: a filtered profile sampled at 1 kHz is
    # decimated to about 100 Hz first (SPARC's zero padding keeps its frequency resolution)
    q = max(1, int(0.01 / step)) if settings.filter == "butterworth" else 1
    v = speed_grid[first:last:q]
    straight = float(np.linalg.norm(pw[-1] - pw[0]))
    return Indicators(
        peak_speed_m_s=peak,
        smoothness=path / (duration * peak),
        duration_s=duration,
        path_length_m=path,
        sparc=sparc(
            v,
            1.0 / (step * q),
            settings.sparc_padlevel,
            settings.sparc_cutoff_hz,
            settings.sparc_amplitude,
        ),
        speed_peaks=len(signal.find_peaks(v, prominence=settings.peak_prominence * v.max())[0]),
        normalized_jerk=_normalized_jerk(smooth[first : last + 1], step, duration, path),
        path_length_ratio=path / straight if straight > 1e-3 else None,
        start_s=float(tw[0]),
        end_s=float(tw[-1]),
    )


def _normalized_jerk(p: FloatArray, step: float, duration: float, path: float) -> float:
    if len(p) < 7 or path <= 0:
        return float("nan")
    jerk = np.diff(p, n=3, axis=0) / step**3  # third differences, centred between samples
    integral = float(np.sum(jerk**2) * step)
    return float(np.sqrt(0.5 * integral * duration**5 / path**2))


def measure_recording(
    recording: Recording,
    settings: IndicatorSettings | None = None,
    targets: dict[str, Targets] | None = None,
) -> list[RoundIndicators]:
    """Indicators of every round of every side of a recording (rounds in order).

    `targets` maps a side (``""`` for a recording without sides) to its targets, for
    ``segmentation="targets"``.
    """
    out = []
    for side, number, rows in recording.groups():

        def where(row: int, rows: NDArray[np.intp] = rows) -> str:
            return recording.where(int(rows[min(row, len(rows) - 1)]))

        target = (targets or {}).get(side or "")
        m = measure(recording.t_s[rows], recording.p_m[rows], settings, targets=target, where=where)
        out.append(RoundIndicators(side=side, round=number, indicators=m))
    return out
