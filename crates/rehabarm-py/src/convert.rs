//! The conversions of the loop's values to Python's: its telemetry to columns, its faults and
//! its report to dicts.

use numpy::ndarray::Array1;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehabarm_core::{FaultCause, FaultEvent, LoopReport, PeriodStats, TickSample};

const SIDES: [&str; 2] = ["left", "right"];

/// How one column is read from a tick's telemetry.
type Column<'a> = dyn Fn(&TickSample) -> f64 + 'a;

pub(crate) fn columns<'py>(py: Python<'py>, rows: &[TickSample]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let f = |g: &dyn Fn(&TickSample) -> f64| Array1::from_iter(rows.iter().map(g));
    out.set_item("t_s", f(&|r| r.time_s).into_pyarray(py))?;
    let state = Array1::from_iter(rows.iter().map(|r| r.state as u8));
    out.set_item("state", state.into_pyarray(py))?;
    out.set_item("output_scale", f(&|r| r.output_scale).into_pyarray(py))?;
    for (h, side) in SIDES.iter().enumerate() {
        let handle = |r: &TickSample| r.sample.handles[h];
        let named: [(&str, &Column<'_>); 14] = [
            ("x_m", &|r| handle(r).position_m[0]),
            ("y_m", &|r| handle(r).position_m[1]),
            ("vx_m_s", &|r| handle(r).velocity_m_s[0]),
            ("vy_m_s", &|r| handle(r).velocity_m_s[1]),
            ("fx_human_n", &|r| handle(r).force_n[0]),
            ("fy_human_n", &|r| handle(r).force_n[1]),
            ("fx_rep_n", &|r| r.force_rep_n[h][0]),
            ("fy_rep_n", &|r| r.force_rep_n[h][1]),
            ("fx_coupling_n", &|r| r.force_coupling_n[h][0]),
            ("fy_coupling_n", &|r| r.force_coupling_n[h][1]),
            ("vx_cmd_m_s", &|r| r.command_m_s[h][0]),
            ("vy_cmd_m_s", &|r| r.command_m_s[h][1]),
            ("k", &|r| r.k[h]),
            ("eta_per_m2", &|r| r.eta[h]),
        ];
        for (name, get) in named {
            out.set_item(format!("{side}_{name}"), f(get).into_pyarray(py))?;
        }
        let inside = Array1::from_iter(rows.iter().map(|r| r.inside[h]));
        out.set_item(format!("{side}_inside"), inside.into_pyarray(py))?;
    }
    Ok(out)
}

/// A fault as Python sees it: {"time_s", "cause", and the cause's values}.
pub(crate) fn fault_dict<'py>(py: Python<'py>, event: &FaultEvent) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time_s", event.time_s)?;
    d.set_item("cause", event.cause.name())?;
    let (handle, values): (Option<usize>, &[(&str, f64)]) = match event.cause {
        FaultCause::NonFiniteSensor { handle } => (Some(handle), &[]),
        FaultCause::SensorOutOfRange { handle, force_n }
        | FaultCause::ForceLimit { handle, force_n } => (Some(handle), &[("force_n", force_n)]),
        FaultCause::SpeedLimit { handle, speed_m_s } => (Some(handle), &[("speed_m_s", speed_m_s)]),
        FaultCause::WallCrossed { handle, x_m, y_m } => {
            (Some(handle), &[("x_m", x_m), ("y_m", y_m)])
        }
        FaultCause::TravelLimit {
            handle,
            axis,
            position_m,
        } => {
            d.set_item("axis", axis)?;
            (Some(handle), &[("position_m", position_m)])
        }
        FaultCause::StaleSample { age_s } => (None, &[("age_s", age_s)]),
        FaultCause::ClockFrozen { time_s } => (None, &[("robot_time_s", time_s)]),
        FaultCause::ClockBackwards { step_s } => (None, &[("step_s", step_s)]),
        FaultCause::ClockDrift { lead_s } => (None, &[("lead_s", lead_s)]),
        FaultCause::DeviceLinkLost { silent_s } | FaultCause::SessionSilent { silent_s } => {
            (None, &[("silent_s", silent_s)])
        }
        _ => (None, &[]),
    };
    if let Some(h) = handle {
        d.set_item("side", SIDES[h.min(1)])?;
    }
    for (name, value) in values {
        d.set_item(*name, *value)?;
    }
    Ok(d)
}

fn stats_dict<'py>(py: Python<'py>, s: &PeriodStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("count", s.count())?;
    d.set_item("median_s", s.quantile_s(0.5))?;
    d.set_item("p99_s", s.quantile_s(0.99))?;
    d.set_item("max_s", s.max_s())?;
    d.set_item("overruns", s.overruns())?;
    Ok(d)
}

pub(crate) fn report_dict<'py>(py: Python<'py>, r: &LoopReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("ticks", r.ticks)?;
    d.set_item("dropped", r.dropped)?;
    d.set_item("periods", stats_dict(py, &r.periods)?)?;
    d.set_item("lateness", stats_dict(py, &r.lateness)?)?;
    d.set_item("realtime_priority", r.realtime.is_ok())?;
    d.set_item(
        "realtime_reason",
        r.realtime.as_ref().err().cloned().unwrap_or_default(),
    )?;
    d.set_item("memory_locked", r.memory_locked.is_ok())?;
    d.set_item(
        "refused",
        r.refused.map(|e| e.to_string()).unwrap_or_default(),
    )?;
    Ok(d)
}
