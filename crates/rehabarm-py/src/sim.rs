//! `rehabarm._core.simulate`: a simulated session's rounds, run in Rust without the GIL.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehabarm_core::{
    AxisParams, Controller, ControllerConfig, CoreError, LevelMapping, Polygon, SafetyLimits,
    Supervisor,
};
use rehabarm_sim::{run_rounds, RoundSpec, Row, SimDevice, SubjectParams, Task, VirtualSubject};

use crate::{core_error, raise};

/// A task as Python describes it: ("reach", [from, to], duration_s, start_s), ("trace", path,
/// speed_m_s, start_s) or ("rest", [], 0, 0).
pub(crate) type TaskSpec = (String, Vec<[f64; 2]>, f64, f64);

pub(crate) fn task(py: Python<'_>, spec: &TaskSpec) -> PyResult<Task> {
    let (kind, points, value, start_s) = spec;
    match kind.as_str() {
        "rest" => Ok(Task::Rest),
        "reach" if points.len() == 2 => {
            Ok(Task::Reach { from: points[0], to: points[1], duration_s: *value, start_s: *start_s })
        }
        "trace" if points.len() >= 3 => {
            Ok(Task::Trace { path: points.clone(), speed_m_s: *value, start_s: *start_s })
        }
        _ => Err(raise(
            py,
            "InputError",
            format!("task {kind:?} with {} points: expected reach (2 points), trace (3 or more) or rest", points.len()),
            "",
            &[],
        )),
    }
}

fn polygon(
    py: Python<'_>,
    array: &PyReadonlyArray2<'_, f64>,
    reference: [f64; 2],
) -> PyResult<Polygon> {
    let a = array.as_array();
    let v: Vec<[f64; 2]> = a.rows().into_iter().map(|r| [r[0], r[1]]).collect();
    Polygon::new(&v, reference).map_err(|e| core_error(py, e, ""))
}

/// The bench as Python describes it: each handle's field boundary and hard wall (device frame
/// x-y, m), travel and start; validated once, shared by `simulate` and `ControlLoop`.
pub(crate) struct Bench {
    fields: [Polygon; 2],
    walls: [Polygon; 2],
    travel_m: [[[f64; 2]; 3]; 2],
}

/// The supervisor's limits as Python gives them: a mapping with these keys, SI units
/// (`rehabarm.setup.BenchLimits.core()`; docs/safety.md).
#[derive(FromPyObject, Clone, Copy)]
#[pyo3(from_item_all)]
pub(crate) struct LimitsArg {
    max_force_n: f64,
    max_speed_m_s: f64,
    sensor_range_n: f64,
    max_sample_age_s: f64,
    clock_tolerance_s: f64,
    max_clock_drift: f64,
    device_timeout_s: f64,
    session_timeout_s: f64,
    small_force_n: f64,
}

/// The controller's settings that are not geometry.
pub(crate) struct LoopSettings {
    pub mass_kg: f64,
    pub d0_m: f64,
    pub gain_nm: f64,
    pub ramp_s: f64,
    pub limits: LimitsArg,
}

impl Bench {
    pub(crate) fn new(
        py: Python<'_>,
        boundaries: (PyReadonlyArray2<'_, f64>, PyReadonlyArray2<'_, f64>),
        references: [[f64; 2]; 2],
        walls: (PyReadonlyArray2<'_, f64>, PyReadonlyArray2<'_, f64>),
        travel_m: [[[f64; 2]; 3]; 2],
    ) -> PyResult<Self> {
        Ok(Bench {
            fields: [
                polygon(py, &boundaries.0, references[0])?,
                polygon(py, &boundaries.1, references[1])?,
            ],
            walls: [
                polygon(py, &walls.0, references[0])?,
                polygon(py, &walls.1, references[1])?,
            ],
            travel_m,
        })
    }

    /// The controller (velocity admittance, Eq 27-29) and its supervisor on this bench.
    pub(crate) fn controller(
        &self,
        s: &LoopSettings,
        k: [f64; 2],
        eta: [f64; 2],
    ) -> Result<Controller, CoreError> {
        let l = s.limits;
        let safety = SafetyLimits {
            max_force_n: l.max_force_n,
            max_speed_m_s: l.max_speed_m_s,
            sensor_range_n: l.sensor_range_n,
            max_sample_age_s: l.max_sample_age_s,
            clock_tolerance_s: l.clock_tolerance_s,
            max_clock_drift: l.max_clock_drift,
            device_timeout_s: l.device_timeout_s,
            session_timeout_s: l.session_timeout_s,
            small_force_n: l.small_force_n,
            ramp_s: SafetyLimits::DEFAULT_RAMP_S,
            walls: [Some(self.walls[0].clone()), Some(self.walls[1].clone())],
            travel_m: self.travel_m,
        };
        let config = ControllerConfig {
            boundaries: self.fields.clone(),
            base: AxisParams::new(s.mass_kg, 1.0, 0.0, 0.0)?,
            mapping: LevelMapping::Compliance,
            d0_m: s.d0_m,
            gain_nm: s.gain_nm,
            ramp_s: s.ramp_s,
            k0: k,
            eta0: eta,
        };
        Controller::new(config, Supervisor::new(safety)?)
    }
}

/// The two sides of a virtual subject with Fugl-Meyer scores `fm_ue`, seeded; `effort_n`
/// replaces the healthy comfortable effort (before the impairment scales it).
pub(crate) fn subjects(
    py: Python<'_>,
    fm_ue: [f64; 2],
    seed: u64,
    effort_n: Option<f64>,
) -> PyResult<[VirtualSubject; 2]> {
    let mut base = SubjectParams::healthy();
    if let Some(effort) = effort_n {
        if !(effort.is_finite() && effort > 0.0) {
            let why = format!("effort_n = {effort}: expected a finite force > 0 [N]");
            return Err(raise(py, "InputError", why, "", &[]));
        }
        base.effort_n = effort;
    }
    let side = |i: usize| base.with_impairment(fm_ue[i]);
    Ok([
        VirtualSubject::new(side(0), seed.wrapping_mul(2)),
        VirtualSubject::new(side(1), seed.wrapping_mul(2) + 1),
    ])
}

/// Run rounds of the virtual subject on the simulated robot under the controller.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (boundaries, references, walls, travel_m, start_m, left, right, durations_s,
                    k, eta, fm_ue, seed, limits, dt_s=0.001, mass_kg=0.5, d0_m=0.1, gain_nm=1.0,
                    ramp_s=0.1, effort_n=None))]
pub fn simulate<'py>(
    py: Python<'py>,
    boundaries: (PyReadonlyArray2<'py, f64>, PyReadonlyArray2<'py, f64>),
    references: [[f64; 2]; 2],
    walls: (PyReadonlyArray2<'py, f64>, PyReadonlyArray2<'py, f64>),
    travel_m: [[[f64; 2]; 3]; 2],
    start_m: [[f64; 3]; 2],
    left: Vec<TaskSpec>,
    right: Vec<TaskSpec>,
    durations_s: Vec<f64>,
    k: [f64; 2],
    eta: [f64; 2],
    fm_ue: [f64; 2],
    seed: u64,
    limits: LimitsArg,
    dt_s: f64,
    mass_kg: f64,
    d0_m: f64,
    gain_nm: f64,
    ramp_s: f64,
    effort_n: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    if left.len() != durations_s.len() || right.len() != durations_s.len() {
        return Err(raise(
            py,
            "InputError",
            "left, right and durations_s: expected one entry per round".into(),
            "",
            &[],
        ));
    }
    let bench = Bench::new(py, boundaries, references, walls, travel_m)?;
    let sides = subjects(py, fm_ue, seed, effort_n)?;
    let rounds = durations_s
        .iter()
        .zip(left.iter().zip(&right))
        .map(|(d, (l, r))| {
            Ok(RoundSpec {
                left: task(py, l)?,
                right: task(py, r)?,
                duration_s: *d,
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    let setup = || -> Result<(Controller, SimDevice), CoreError> {
        let settings = LoopSettings {
            mass_kg,
            d0_m,
            gain_nm,
            ramp_s,
            limits,
        };
        let controller = bench.controller(&settings, k, eta)?;
        let device = SimDevice::new(sides, start_m, travel_m, SimDevice::DEFAULT_LAG_S)?;
        Ok((controller, device))
    };
    let (mut controller, mut device) = setup().map_err(|e| core_error(py, e, ""))?;
    let total: f64 = rounds.iter().map(|r| r.duration_s).sum();
    let mut rows: Vec<Row> = Vec::with_capacity((total / dt_s) as usize + rounds.len() + 1);
    let started = std::time::Instant::now();
    let result = py.detach(|| run_rounds(&mut controller, &mut device, &rounds, dt_s, &mut rows));
    let wall_s = started.elapsed().as_secs_f64();
    let simulated_s = result.map_err(|e| core_error(py, e, ""))?;
    let n = rows.len();
    let round = Array1::from_iter(rows.iter().map(|r| r.round));
    let t = Array1::from_iter(rows.iter().map(|r| r.t_s));
    let pick = |f: &dyn Fn(&Row) -> [[f64; 2]; 2]| {
        Array3::from_shape_fn((n, 2, 2), |(i, h, a)| f(&rows[i])[h][a])
    };
    let position = pick(&|r| r.position_m);
    let human = pick(&|r| r.force_human_n);
    let rep = pick(&|r| r.force_rep_n);
    let inside = Array2::from_shape_fn((n, 2), |(i, h)| rows[i].inside[h]);
    let out = PyDict::new(py);
    out.set_item("round", round.into_pyarray(py))?;
    out.set_item("t_s", t.into_pyarray(py))?;
    out.set_item("position_m", position.into_pyarray(py))?;
    out.set_item("force_human_n", human.into_pyarray(py))?;
    out.set_item("force_rep_n", rep.into_pyarray(py))?;
    out.set_item("inside", inside.into_pyarray(py))?;
    out.set_item("simulated_s", simulated_s)?;
    out.set_item("sim_wall_s", wall_s)?;
    Ok(out)
}

/// The emulator's clock as Python describes it: ("none" | "freeze" | "back" | "ahead") with
/// its start and step, beside an offset and a drift (docs/protocol.md, `rehabarm emulate`).
fn emulator_clock(
    py: Python<'_>,
    offset_s: f64,
    drift_ppm: f64,
    fault: &str,
    fault_at_s: f64,
    step_s: f64,
) -> PyResult<rehabarm_sim::EmulatorClock> {
    use rehabarm_sim::ClockFault;
    let fault = match fault {
        "none" => None,
        "freeze" => Some(ClockFault::Freeze),
        "back" => Some(ClockFault::StepBack { step_s }),
        "ahead" => Some(ClockFault::StepAhead { step_s }),
        _ => {
            let why = format!("clock fault {fault:?}: expected none, freeze, back or ahead");
            return Err(raise(py, "InputError", why, "", &[]));
        }
    };
    Ok(rehabarm_sim::EmulatorClock {
        offset_s,
        drift: drift_ppm * 1e-6,
        fault,
        fault_at_s,
    })
}

/// Serve the UDP robot protocol from a simulated robot with resting virtual subjects, until
/// `duration_s` has passed (0: until interrupted); `on_listen()` is called once the settings
/// are checked and the socket is bound. Returns the emulator's counters.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (host, port, start_m, travel_m, rate_hz=1000.0, loss=0.0, seed=0,
                    duration_s=0.0, peer_timeout_s=1.0, clock_offset_s=0.0, clock_drift_ppm=0.0,
                    clock_fault="none", clock_fault_at_s=0.0, clock_step_s=0.0, estop=None,
                    silence=None, on_listen=None))]
pub fn emulate<'py>(
    py: Python<'py>,
    host: String,
    port: u16,
    start_m: [[f64; 3]; 2],
    travel_m: [[[f64; 2]; 3]; 2],
    rate_hz: f64,
    loss: f64,
    seed: u64,
    duration_s: f64,
    peer_timeout_s: f64,
    clock_offset_s: f64,
    clock_drift_ppm: f64,
    clock_fault: &str,
    clock_fault_at_s: f64,
    clock_step_s: f64,
    estop: Option<(f64, f64)>,
    silence: Option<(f64, f64)>,
    on_listen: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    let config = rehabarm_sim::EmulatorConfig {
        rate_hz,
        loss,
        seed,
        duration_s,
        peer_timeout_s,
        clock: emulator_clock(
            py,
            clock_offset_s,
            clock_drift_ppm,
            clock_fault,
            clock_fault_at_s,
            clock_step_s,
        )?,
        estop: estop.map(|(at_s, for_s)| rehabarm_sim::Window { at_s, for_s }),
        silence: silence.map(|(at_s, for_s)| rehabarm_sim::Window { at_s, for_s }),
    };
    config
        .validate()
        .map_err(|e| core_error(py, e, "emulate"))?;
    let subjects = [
        VirtualSubject::new(SubjectParams::healthy(), seed.wrapping_mul(2)),
        VirtualSubject::new(SubjectParams::healthy(), seed.wrapping_mul(2) + 1),
    ];
    let sim = SimDevice::new(subjects, start_m, travel_m, SimDevice::DEFAULT_LAG_S)
        .map_err(|e| core_error(py, e, ""))?;
    let socket = std::net::UdpSocket::bind((host.as_str(), port)).map_err(|e| {
        raise(
            py,
            "InputError",
            format!("cannot listen on {host}:{port}: {e}"),
            "",
            &[],
        )
    })?;
    if let Some(callback) = on_listen {
        callback.call0()?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let stop_thread = Arc::clone(&stop);
    let worker =
        std::thread::spawn(move || rehabarm_sim::serve(&socket, sim, config, &stop_thread));
    while !worker.is_finished() {
        py.detach(|| std::thread::sleep(std::time::Duration::from_millis(50)));
        if let Err(interrupted) = py.check_signals() {
            stop.store(true, Ordering::Relaxed);
            let _ = worker.join();
            return Err(interrupted);
        }
    }
    let stats = worker
        .join()
        .map_err(|_| {
            raise(
                py,
                "RehabarmError",
                "the emulator thread panicked".into(),
                "",
                &[],
            )
        })?
        .map_err(|e| core_error(py, e, ""))?;
    let out = PyDict::new(py);
    out.set_item("sent", stats.sent)?;
    out.set_item("dropped", stats.dropped)?;
    out.set_item("commands", stats.commands)?;
    out.set_item("refused", stats.refused)?;
    out.set_item("non_finite", stats.non_finite)?;
    out.set_item("foreign", stats.foreign)?;
    Ok(out)
}
