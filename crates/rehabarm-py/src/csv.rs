//! `rehabarm._core.write_samples_csv`: a simulated run's samples as CSV, formatted here.
//!
//! Every value is rounded as `numpy.round(x, decimals)` rounds it (`x * 10^d`, rounded half to
//! even, over `10^d`) and written in fixed point from that integer, trailing zeros dropped:
//! no float formatting, one buffer per chunk of rows, written without the GIL. The text reads
//! back to the rounded value exactly (the division by `10^d` and the parse both round to the
//! nearest double of the same decimal) and, up to 15 significant digits, is the shortest
//! text that does: what pyarrow's CSV writer wrote before (double-conversion's shortest form).

use std::fs::File;
use std::io::Write;

use numpy::{PyReadonlyArray1, PyReadonlyArray3};
use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::raise;

/// Rows formatted between two writes.
const CHUNK: usize = 32_768;

/// Integers up to this are exact doubles (2^53): the fixed-point path's range.
const EXACT: f64 = 9_007_199_254_740_992.0;

/// Powers of ten, exact as doubles up to 10^15.
const POW10: [u64; 16] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
];

/// `y` rounded to an integer, half to even: `f64::round_ties_even` without a libm call
/// (below 2^52, adding 2^52 leaves a unit in the last place of 1, and the sum rounds half to
/// even; at and above it every double is an integer already).
fn round_half_even(y: f64) -> f64 {
    const BIG: f64 = 4_503_599_627_370_496.0;
    let a = y.abs();
    if a.is_nan() || a >= BIG {
        return y;
    }
    ((a + BIG) - BIG).copysign(y)
}

/// Append `x` rounded to `D` (at most 15) places, as the module docs say.
fn push_fixed<const D: usize>(out: &mut Vec<u8>, x: f64) {
    let unit = POW10[D];
    let scale = unit as f64; // exact
    let m = round_half_even(x * scale);
    if m.is_nan() || m.abs() >= EXACT {
        // NaN, infinite or too large for fixed point: the rounded value's shortest text
        let value = m / scale;
        if value.is_nan() {
            out.extend_from_slice(b"nan");
        } else if value.is_infinite() {
            out.extend_from_slice(if value > 0.0 { b"inf" } else { b"-inf" });
        } else {
            let _ = write!(out, "{value}"); // writing to a Vec cannot fail
        }
        return;
    }
    if m.is_sign_negative() {
        out.push(b'-'); // "-0" too, as numpy's rounding and pyarrow's text give
    }
    let digits = m.abs() as u64; // exact: an integer under 2^53
    push_integer(out, digits / unit);
    let mut fraction = digits % unit;
    if fraction != 0 {
        let mut places = D;
        while fraction.is_multiple_of(10) {
            fraction /= 10;
            places -= 1;
        }
        let mut text = [b'0'; 16];
        for slot in text[..places].iter_mut().rev() {
            *slot = b'0' + (fraction % 10) as u8;
            fraction /= 10;
        }
        out.push(b'.');
        out.extend_from_slice(&text[..places]);
    }
}

fn push_integer(out: &mut Vec<u8>, mut n: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[i..]);
}

/// The OSError Python's `open` would raise (its subclass from the errno, with the path).
fn os_error(py: Python<'_>, err: &std::io::Error, path: &str) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let Some(code) = err.raw_os_error() else {
            return Ok(PyOSError::new_err(format!("{path}: {err}")));
        };
        let message = py.import("os")?.call_method1("strerror", (code,))?;
        let value = PyType::new::<PyOSError>(py).call1((code, message, path))?;
        Ok(PyErr::from_value(value))
    };
    build().unwrap_or_else(|e| e)
}

/// One row of one side, copied out of the arrays (under the GIL) to be formatted without it.
#[derive(Clone, Copy)]
struct Line {
    round: i64,
    t_s: f64,
    position_mm: [f64; 2],
    human_n: [f64; 2],
    rep_n: [f64; 2],
}

fn format_lines(out: &mut Vec<u8>, side: &[u8], lines: &[Line]) {
    for line in lines {
        if line.round < 0 {
            out.push(b'-');
        }
        push_integer(out, line.round.unsigned_abs());
        out.push(b',');
        out.extend_from_slice(side);
        out.push(b',');
        push_fixed::<6>(out, line.t_s);
        for value in line.position_mm {
            out.push(b',');
            push_fixed::<4>(out, value);
        }
        for value in line.human_n.into_iter().chain(line.rep_n) {
            out.push(b',');
            push_fixed::<5>(out, value);
        }
        out.push(b'\n');
    }
}

/// Write `header`, then every row of the left side, then of the right: `round,side,t_s,x_mm,
/// y_mm,fx_human_n,fy_human_n,fx_rep_n,fy_rep_n`, rounded to 1 us, 0.1 um and 10 uN.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn write_samples_csv<'py>(
    py: Python<'py>,
    path: &str,
    header: &str,
    sides: (String, String),
    round: PyReadonlyArray1<'py, i64>,
    t_s: PyReadonlyArray1<'py, f64>,
    position_m: PyReadonlyArray3<'py, f64>,
    force_human_n: PyReadonlyArray3<'py, f64>,
    force_rep_n: PyReadonlyArray3<'py, f64>,
) -> PyResult<()> {
    let (round, t_s) = (round.as_array(), t_s.as_array());
    let (position, human, rep) = (
        position_m.as_array(),
        force_human_n.as_array(),
        force_rep_n.as_array(),
    );
    let n = t_s.len();
    let per_side = [n, 2, 2];
    if round.len() != n
        || position.shape() != per_side
        || human.shape() != per_side
        || rep.shape() != per_side
    {
        return Err(raise(
            py,
            "InputError",
            format!(
                "samples: expected round and t_s of N = {n} rows and (N, 2, 2) position_m, \
                 force_human_n and force_rep_n; got round {:?}, position_m {:?}, \
                 force_human_n {:?}, force_rep_n {:?}",
                round.shape(),
                position.shape(),
                human.shape(),
                rep.shape()
            ),
            "",
            &[],
        ));
    }
    let mut file = File::create(path).map_err(|e| os_error(py, &e, path))?;
    let mut text: Vec<u8> = Vec::with_capacity(CHUNK * 64);
    text.extend_from_slice(header.as_bytes());
    text.push(b'\n');
    let mut lines: Vec<Line> = Vec::with_capacity(CHUNK.min(n));
    for (h, side) in [sides.0.as_bytes(), sides.1.as_bytes()]
        .into_iter()
        .enumerate()
    {
        for start in (0..n).step_by(CHUNK) {
            lines.clear();
            lines.extend((start..(start + CHUNK).min(n)).map(|i| Line {
                round: round[i],
                t_s: t_s[i],
                position_mm: [position[[i, h, 0]] * 1e3, position[[i, h, 1]] * 1e3],
                human_n: [human[[i, h, 0]], human[[i, h, 1]]],
                rep_n: [rep[[i, h, 0]], rep[[i, h, 1]]],
            }));
            py.detach(|| {
                format_lines(&mut text, side, &lines);
                let written = file.write_all(&text);
                text.clear();
                written
            })
            .map_err(|e| os_error(py, &e, path))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{push_fixed, round_half_even};

    fn fixed<const D: usize>(x: f64) -> String {
        let mut out = Vec::new();
        push_fixed::<D>(&mut out, x);
        String::from_utf8(out).unwrap_or_default()
    }

    #[test]
    fn fixed_point_text() {
        assert_eq!(fixed::<6>(0.001), "0.001");
        assert_eq!(fixed::<4>(-400.0), "-400");
        assert_eq!(fixed::<4>(199.99987), "199.9999");
        assert_eq!(fixed::<5>(0.000_004_9), "0");
        assert_eq!(fixed::<5>(-0.000_004_9), "-0");
        assert_eq!(fixed::<5>(0.000_015), "0.00002"); // 1.5: half to even, 2
        assert_eq!(fixed::<6>(2.5e-6), "0.000002"); // 2.5: half to even, 2
        assert_eq!(fixed::<4>(0.12345), "0.1234"); // 1234.5
        assert_eq!(fixed::<4>(1.00005), "1.0001"); // 10000.500000000002
        assert_eq!(fixed::<5>(1e21), "1000000000000000000000");
        assert_eq!(fixed::<5>(f64::NAN), "nan");
        assert_eq!(fixed::<5>(f64::NEG_INFINITY), "-inf");
    }

    #[test]
    fn half_to_even_as_the_standard_library() {
        let mut x: f64 = 1e-3;
        let mut values = vec![
            0.5,
            1.5,
            2.5,
            -0.5,
            -2.5,
            -0.0,
            0.49999999999999994,
            4503599627370495.5,
        ];
        for _ in 0..2000 {
            x = (x * 1.37 + 0.123).rem_euclid(1e7);
            values.extend([x, -x, x.floor() + 0.5, -(x.floor() + 0.5)]);
        }
        for v in values {
            let (a, b) = (round_half_even(v), v.round_ties_even());
            assert_eq!(a.to_bits(), b.to_bits(), "{v}");
        }
    }
}
