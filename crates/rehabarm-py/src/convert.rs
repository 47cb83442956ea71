//! The conversions of the loop's values to Python's: its telemetry to columns, its faults and
//! its report to dicts.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehabarm_core::{FaultCause, FaultEvent, Latest, LoopReport, PeriodStats, TickSample};

const SIDES: [&str; 2] = ["left", "right"];

/// How one column is read from a tick's telemetry.
type Column = Box<dyn Fn(&TickSample) -> f64>;

/// What a column holds.
#[derive(Clone, Copy)]
enum Kind {
    Float,
    State,
    Flag,
}

/// The telemetry's columns in order (rehabarm.records.SAMPLE_SCHEMA without round): name,
/// kind, and how each is read from a tick. The one list both conversions below read.
fn columns() -> Vec<(String, Kind, Column)> {
    let mut out: Vec<(String, Kind, Column)> = vec![
        ("t_s".into(), Kind::Float, Box::new(|r| r.time_s)),
        (
            "state".into(),
            Kind::State,
            Box::new(|r| r.state as u8 as f64),
        ),
        (
            "output_scale".into(),
            Kind::Float,
            Box::new(|r| r.output_scale),
        ),
    ];
    for (h, side) in SIDES.iter().enumerate() {
        let named: [(&str, Column); 14] = [
            ("x_m", Box::new(move |r| r.sample.handles[h].position_m[0])),
            ("y_m", Box::new(move |r| r.sample.handles[h].position_m[1])),
            (
                "vx_m_s",
                Box::new(move |r| r.sample.handles[h].velocity_m_s[0]),
            ),
            (
                "vy_m_s",
                Box::new(move |r| r.sample.handles[h].velocity_m_s[1]),
            ),
            (
                "fx_human_n",
                Box::new(move |r| r.sample.handles[h].force_n[0]),
            ),
            (
                "fy_human_n",
                Box::new(move |r| r.sample.handles[h].force_n[1]),
            ),
            ("fx_rep_n", Box::new(move |r| r.force_rep_n[h][0])),
            ("fy_rep_n", Box::new(move |r| r.force_rep_n[h][1])),
            ("fx_coupling_n", Box::new(move |r| r.force_coupling_n[h][0])),
            ("fy_coupling_n", Box::new(move |r| r.force_coupling_n[h][1])),
            ("vx_cmd_m_s", Box::new(move |r| r.command_m_s[h][0])),
            ("vy_cmd_m_s", Box::new(move |r| r.command_m_s[h][1])),
            ("k", Box::new(move |r| r.k[h])),
            ("eta_per_m2", Box::new(move |r| r.eta[h])),
        ];
        for (name, get) in named {
            out.push((format!("{side}_{name}"), Kind::Float, get));
        }
        let inside: Column = Box::new(move |r| f64::from(u8::from(r.inside[h])));
        out.push((format!("{side}_inside"), Kind::Flag, inside));
    }
    out
}

/// One column's values.
enum Values {
    Float(Vec<f64>),
    State(Vec<u8>),
    Flag(Vec<bool>),
}

/// The telemetry of some ticks as named columns, in order, gathered without the GIL
/// (`Columns::gather`) and handed to Python by moving each into an array
/// (`Columns::into_dict`), so that a long advance or drain holds the GIL only to wrap them.
pub(crate) struct Columns(Vec<(String, Values)>);

impl Columns {
    pub(crate) fn gather(rows: &[TickSample]) -> Self {
        let gathered = columns().into_iter().map(|(name, kind, get)| {
            let values = match kind {
                Kind::Float => Values::Float(rows.iter().map(&get).collect()),
                Kind::State => Values::State(rows.iter().map(|r| r.state as u8).collect()),
                Kind::Flag => Values::Flag(rows.iter().map(|r| get(r) != 0.0).collect()),
            };
            (name, values)
        });
        Columns(gathered.collect())
    }

    pub(crate) fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let out = PyDict::new(py);
        for (name, values) in self.0 {
            match values {
                Values::Float(v) => out.set_item(name, v.into_pyarray(py))?,
                Values::State(v) => out.set_item(name, v.into_pyarray(py))?,
                Values::Flag(v) => out.set_item(name, v.into_pyarray(py))?,
            }
        }
        Ok(out)
    }
}

/// The newest tick as one row: the telemetry's columns as Python numbers, and
/// ``tick_monotonic_s`` (when it began, on time.monotonic's clock) and ``tick`` (its number).
pub(crate) fn latest_dict<'py>(py: Python<'py>, latest: &Latest) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let r = &latest.sample;
    for (name, kind, get) in columns() {
        match kind {
            Kind::Float => out.set_item(name, get(r))?,
            Kind::State => out.set_item(name, r.state as u8)?,
            Kind::Flag => out.set_item(name, get(r) != 0.0)?,
        }
    }
    out.set_item("tick_monotonic_s", latest.monotonic_ns as f64 * 1e-9)?;
    out.set_item("tick", latest.tick)?;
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
