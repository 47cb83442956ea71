//! `rehabarm._core.write_samples_csv`: a simulated run's samples, checked and copied out of
//! the arrays here, formatted and written by `rehabarm_sim::SamplesCsv` without the GIL.

use std::fs::File;

use numpy::{PyReadonlyArray1, PyReadonlyArray3};
use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use pyo3::types::PyType;
use rehabarm_sim::{SampleLine, SamplesCsv, CSV_CHUNK};

use crate::raise;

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
    let file = File::create(path).map_err(|e| os_error(py, &e, path))?;
    let mut csv = SamplesCsv::new(file, header);
    let mut lines: Vec<SampleLine> = Vec::with_capacity(CSV_CHUNK.min(n));
    for (h, side) in [sides.0.as_str(), sides.1.as_str()].into_iter().enumerate() {
        for start in (0..n).step_by(CSV_CHUNK) {
            // copied under the GIL, which guards the arrays; formatted and written without it
            lines.clear();
            lines.extend((start..(start + CSV_CHUNK).min(n)).map(|i| SampleLine {
                round: round[i],
                t_s: t_s[i],
                position_m: [position[[i, h, 0]], position[[i, h, 1]]],
                force_human_n: [human[[i, h, 0]], human[[i, h, 1]]],
                force_rep_n: [rep[[i, h, 0]], rep[[i, h, 1]]],
            }));
            py.detach(|| csv.write(side, &lines))
                .map_err(|e| os_error(py, &e, path))?;
        }
    }
    Ok(())
}
