//! A simulated run's samples as CSV (behind `rehabarm._core.write_samples_csv`).
//!
//! One line a sample of one side: `round,side,t_s,x_mm,y_mm,fx_human_n,fy_human_n,fx_rep_n,
//! fy_rep_n`, the position in mm, rounded to 1 us, 0.1 um and 10 uN. Every value is rounded
//! as `numpy.round(x, decimals)` rounds it (`x * 10^d`, rounded half to even, over `10^d`)
//! and written in fixed point from that integer, trailing zeros dropped: no float
//! formatting, one buffer per chunk of lines ([`SamplesCsv::write`]). The text reads
//! back to the rounded value exactly (the division by `10^d` and the parse both round to the
//! nearest double of the same decimal) and, up to 15 significant digits, is the shortest
//! text that does: what pyarrow's CSV writer wrote before (double-conversion's shortest form).

use std::io::Write;

/// Lines a chunk holds: what [`SamplesCsv`] makes room for, and how many lines a caller
/// gives [`SamplesCsv::write`] at a time.
pub const CSV_CHUNK: usize = 32_768;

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

/// One sample of one side, as a line of the CSV writes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleLine {
    /// The round.
    pub round: i64,
    /// Time since the round's start [s].
    pub t_s: f64,
    /// Position x, y [m] (written in mm).
    pub position_m: [f64; 2],
    /// The person's force x, y [N].
    pub force_human_n: [f64; 2],
    /// The repulsive force x, y [N].
    pub force_rep_n: [f64; 2],
}

fn format_lines(out: &mut Vec<u8>, side: &[u8], lines: &[SampleLine]) {
    for line in lines {
        if line.round < 0 {
            out.push(b'-');
        }
        push_integer(out, line.round.unsigned_abs());
        out.push(b',');
        out.extend_from_slice(side);
        out.push(b',');
        push_fixed::<6>(out, line.t_s);
        for value in line.position_m {
            out.push(b',');
            push_fixed::<4>(out, value * 1e3);
        }
        for value in line.force_human_n.into_iter().chain(line.force_rep_n) {
            out.push(b',');
            push_fixed::<5>(out, value);
        }
        out.push(b'\n');
    }
}

/// The samples' CSV (module docs), written to `out` a chunk of lines at a time: the header
/// goes out with the first chunk.
#[derive(Debug)]
pub struct SamplesCsv<W: Write> {
    out: W,
    text: Vec<u8>,
}

impl<W: Write> SamplesCsv<W> {
    /// A writer to `out` whose first line is `header`.
    pub fn new(out: W, header: &str) -> Self {
        let mut text = Vec::with_capacity(CSV_CHUNK * 64);
        text.extend_from_slice(header.as_bytes());
        text.push(b'\n');
        SamplesCsv { out, text }
    }

    /// Format `lines` of the side named `side` and write them (after the header, the first
    /// time).
    pub fn write(&mut self, side: &str, lines: &[SampleLine]) -> std::io::Result<()> {
        format_lines(&mut self.text, side.as_bytes(), lines);
        let written = self.out.write_all(&self.text);
        self.text.clear();
        written
    }
}

#[cfg(test)]
mod tests {
    use super::{push_fixed, round_half_even, SampleLine, SamplesCsv};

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

    #[test]
    fn lines_of_each_side_after_the_header() -> Result<(), Box<dyn std::error::Error>> {
        let line = |round, t_s, x_m| SampleLine {
            round,
            t_s,
            position_m: [x_m, 0.25],
            force_human_n: [1.5, -0.000_004],
            force_rep_n: [0.0, 2.000_006],
        };
        let mut out = Vec::new();
        let mut csv = SamplesCsv::new(&mut out, "round,side,t_s");
        csv.write(
            "left",
            &[line(0, 0.001, -0.4), line(1, 0.002, 0.123_456_78)],
        )?;
        csv.write("right", &[line(-1, 1e-7, 0.4)])?;
        assert_eq!(
            String::from_utf8(out)?,
            "round,side,t_s\n\
             0,left,0.001,-400,250,1.5,-0,0,2.00001\n\
             1,left,0.002,123.4568,250,1.5,-0,0,2.00001\n\
             -1,right,0,400,250,1.5,-0,0,2.00001\n"
        );
        Ok(())
    }
}
