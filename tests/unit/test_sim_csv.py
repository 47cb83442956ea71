"""SimResult.write_csv (the core's fixed-point writer): its text reads back to numpy.round's
values exactly, and is what pyarrow's CSV writer (the writer it replaced) writes."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rehabarm import _core
from rehabarm.errors import InputError
from rehabarm.model.subject import SIDES
from rehabarm.session.simulate import CSV_COLUMNS, SimResult

#: Decimals of each value column, as SimResult.write_csv documents them (1 us, 0.1 um, 10 uN).
DECIMALS = {"t_s": 6, "x_mm": 4, "y_mm": 4, "fx_human_n": 5, "fy_human_n": 5}
DECIMALS |= {"fx_rep_n": 5, "fy_rep_n": 5}


def result(values: np.ndarray, rounds: np.ndarray) -> SimResult:
    """A SimResult of len(rounds) rows whose 13 columns are cut from `values`."""
    rows = len(rounds)
    v = values.reshape(13, rows)
    return SimResult(
        round=rounds.astype(np.uint32),
        t_s=v[0],
        position_m=v[1:5].T.reshape(rows, 2, 2),
        force_human_n=v[5:9].T.reshape(rows, 2, 2),
        force_rep_n=v[9:13].T.reshape(rows, 2, 2),
        inside=np.ones((rows, 2), dtype=bool),
        simulated_s=0.0,
        sim_wall_s=0.0,
    )


def expected_columns(r: SimResult) -> dict[str, np.ndarray]:
    """The columns as numpy rounds them, left rows then right rows (huge values overflow to
    infinity there, as in the writer)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _expected_columns(r)


def _expected_columns(r: SimResult) -> dict[str, np.ndarray]:
    both = lambda f: np.concatenate([f(h) for h in range(2)])  # noqa: E731
    return {
        "t_s": np.round(np.concatenate([r.t_s, r.t_s]), 6),
        "x_mm": both(lambda h: np.round(r.position_m[:, h, 0] * 1e3, 4)),
        "y_mm": both(lambda h: np.round(r.position_m[:, h, 1] * 1e3, 4)),
        "fx_human_n": both(lambda h: np.round(r.force_human_n[:, h, 0], 5)),
        "fy_human_n": both(lambda h: np.round(r.force_human_n[:, h, 1], 5)),
        "fx_rep_n": both(lambda h: np.round(r.force_rep_n[:, h, 0], 5)),
        "fy_rep_n": both(lambda h: np.round(r.force_rep_n[:, h, 1], 5)),
    }


def pyarrow_text(r: SimResult) -> bytes:
    """The previous writer: numpy's rounding, then pyarrow's CSV writer (the peer)."""
    rows = len(r.t_s)
    cols = expected_columns(r)
    table = pa.table(
        {
            "round": pa.array(np.concatenate([r.round, r.round]).astype(np.int64)),
            "side": pa.array(np.repeat(np.array(SIDES), rows)),
            **{name: pa.array(cols[name]) for name in DECIMALS},
        }
    )
    out = io.BytesIO()
    out.write((",".join(CSV_COLUMNS) + "\n").encode())
    options = pa_csv.WriteOptions(include_header=False, quoting_style="none")
    pa_csv.write_csv(table, out, write_options=options)
    return out.getvalue()


def same_double(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (
        a == b and math.copysign(1, a) == math.copysign(1, b)
    )


# values a session produces (times, mm-scale positions in m, forces), halves that round to even,
# negative zeros, and the odd huge or non-finite value
finite = st.one_of(
    st.floats(-1e3, 1e3, allow_nan=False),
    st.integers(-(10**9), 10**9).map(lambda k: k / 2e6),  # ties at 6 places and below
    st.integers(-(10**7), 10**7).map(lambda k: k * 5e-6),
    st.sampled_from([0.0, -0.0, -4.9e-6, 1.5e-5, 2.5e-6, 0.12345, 1.00005, 1e-7]),
)
wild = st.one_of(
    finite,
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e21, -3e17, 9.1e15, float("nan"), float("inf"), -float("inf")]),
)


def samples(elements: st.SearchStrategy[float]) -> st.SearchStrategy[SimResult]:
    """SimResults of 1 to 12 rows of `elements`, rounds up to 10,000."""
    return st.integers(1, 12).flatmap(
        lambda n: st.builds(
            result,
            hnp.arrays(np.float64, 13 * n, elements=elements),
            hnp.arrays(np.int64, n, elements=st.integers(0, 10_000)),
        )
    )


@settings(max_examples=150, deadline=None, derandomize=True)
@given(samples(wild))
def test_reads_back_to_the_rounded_values(
    tmp_path_factory: pytest.TempPathFactory, r: SimResult
) -> None:
    rows = len(r.t_s)
    path = tmp_path_factory.mktemp("csv") / "s.csv"
    r.write_csv(path)
    with path.open() as f:
        table = list(csv.DictReader(f))
    assert tuple(table[0]) == CSV_COLUMNS
    assert [t["side"] for t in table] == ["left"] * rows + ["right"] * rows
    assert [int(t["round"]) for t in table] == list(np.concatenate([r.round, r.round]))
    for name, column in expected_columns(r).items():
        for text, want in zip([t[name] for t in table], column, strict=True):
            assert same_double(float(text), float(want)), (name, text, want)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(samples(finite))
def test_the_text_is_pyarrows(tmp_path_factory: pytest.TempPathFactory, r: SimResult) -> None:
    # at session magnitudes (up to 15 significant digits) the shortest text is the fixed one
    path = tmp_path_factory.mktemp("csv") / "s.csv"
    r.write_csv(path)
    assert path.read_bytes() == pyarrow_text(r)


def test_a_session_is_written_as_pyarrow_wrote_it(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    n = 70_000  # more than one chunk of the writer
    r = result(rng.normal(0, 0.3, 13 * n), np.arange(n) // 3000)
    r.write_csv(tmp_path / "s.csv")
    assert (tmp_path / "s.csv").read_bytes() == pyarrow_text(r)


def test_errors_are_those_of_open_and_of_shapes(tmp_path: Path) -> None:
    r = result(np.zeros(39), np.zeros(3, dtype=np.int64))
    with pytest.raises(FileNotFoundError, match="No such file"):
        r.write_csv(tmp_path / "missing" / "s.csv")
    with pytest.raises(InputError, match=r"\(N, 2, 2\)"):
        _core.write_samples_csv(
            str(tmp_path / "s.csv"),
            "h",
            ("left", "right"),
            np.zeros(3, dtype=np.int64),
            np.zeros(3),
            np.zeros((3, 2, 2)),
            np.zeros((3, 2, 2)),
            np.zeros((2, 2, 2)),
        )
